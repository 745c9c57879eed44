//! Whole-file mono WAV reading and writing.
//!
//! Samples are `f32` in `[-1, 1)`: integer WAVs of `b` bits are scaled by `2^-(b-1)`
//! (so a 16-bit `-32768` reads as `-1.0` and `32767` as `32767/32768`; a 32-bit
//! full-scale positive sample, which rounds to 1.0 in `f32`, is kept at the largest
//! `f32` below 1.0); 32-bit float
//! WAVs are read as stored. [`write_mono`] writes 32-bit float, which round-trips
//! every `f32` exactly.
//!
//! For streaming (block by block, interruption-safe) use
//! [`WavRecorder`](crate::WavRecorder) and [`WavSink`](crate::WavSink).
//!
//! # Surviving interruption
//!
//! A WAV header holds the data length, which is only known at the end; hound patches it
//! on `finalize`, so a killed writer leaves a header that claims less data than the file
//! holds. The writers here therefore:
//!
//! 1. write to `NAME.partial` (see [`partial_path`]) and rename it to `NAME` only in
//!    `finish`, so a complete `NAME` is always a finished recording;
//! 2. hand every block to the operating system in one `write` call (no user-space
//!    buffer), so a block whose write returned `Ok` survives the process being killed;
//! 3. patch the header every [`WavSinkConfig::header_interval_s`](crate::WavSinkConfig::header_interval_s) seconds of audio, so
//!    even an unrepaired `.partial` reads back up to the last patch; with
//!    [`Durability::PowerLoss`](crate::Durability::PowerLoss) they also `fsync` then;
//! 4. patch the header when dropped without `finish` (leaving the `.partial`).
//!
//! [`repair`] makes the header of a killed recording match its data (truncating a torn
//! last sample) and [`recover_partial`] repairs `NAME.partial` and renames it to `NAME`.

use std::io::Read;
use std::path::Path;

use crate::error::{check_finite, HwError, Result};

/// Reads a mono WAV file into `f32` samples in `[-1, 1)`.
///
/// `expected_sample_rate`: `Some(rate)` requires the header's rate to equal `rate` Hz;
/// `None` accepts any rate (use [`read_mono_with_rate`] to learn it).
///
/// # Errors
/// - [`HwError::Io`] naming the path if the file cannot be opened (missing: `NotFound`);
/// - [`HwError::WavFormat`] naming expected and actual rate and channel count if the
///   file is not mono or has another rate;
/// - [`HwError::WavSampleFormat`] for encodings other than 8/16/24/32-bit int and
///   32-bit float;
/// - [`HwError::Wav`] for a malformed or truncated file;
/// - [`HwError::NonFinite`] if a float file holds NaN or infinity.
pub fn read_mono(path: impl AsRef<Path>, expected_sample_rate: Option<u32>) -> Result<Vec<f32>> {
    let path = path.as_ref();
    let reader = open_mono(path, expected_sample_rate)?;
    decode_all(path, reader)
}

/// Reads a mono WAV file of any sample rate; returns the samples and the rate in Hz.
///
/// # Errors
/// As [`read_mono`].
pub fn read_mono_with_rate(path: impl AsRef<Path>) -> Result<(Vec<f32>, u32)> {
    let path = path.as_ref();
    let reader = open_mono(path, None)?;
    let rate = reader.spec().sample_rate;
    Ok((decode_all(path, reader)?, rate))
}

/// Writes `samples` as a mono 32-bit float WAV file at `sample_rate` Hz, replacing
/// any existing file.
///
/// # Errors
/// - [`HwError::InvalidParameter`] if `sample_rate` is 0;
/// - [`HwError::NonFinite`] if a sample is NaN or infinite (nothing is written);
/// - [`HwError::Io`] / [`HwError::Wav`] if the file cannot be written.
pub fn write_mono(path: impl AsRef<Path>, samples: &[f32], sample_rate: u32) -> Result<()> {
    let path = path.as_ref();
    check_rate(sample_rate)?;
    check_finite(samples)?;
    let mut writer = hound::WavWriter::create(path, float_spec(sample_rate))
        .map_err(|e| HwError::wav(path, e))?;
    for &s in samples {
        writer.write_sample(s).map_err(|e| HwError::wav(path, e))?;
    }
    writer.finalize().map_err(|e| HwError::wav(path, e))
}

/// The header of a mono 32-bit float WAV at `sample_rate` Hz.
pub(crate) fn float_spec(sample_rate: u32) -> hound::WavSpec {
    hound::WavSpec {
        channels: 1,
        sample_rate,
        bits_per_sample: 32,
        sample_format: hound::SampleFormat::Float,
    }
}

pub(crate) fn check_rate(sample_rate: u32) -> Result<()> {
    if sample_rate == 0 {
        return Err(HwError::invalid(
            "sample_rate",
            0.0,
            "must be a positive number of samples per second",
        ));
    }
    Ok(())
}

/// Opens `path` and checks that it is mono (and at `expected_rate` if given) with a
/// supported sample format.
pub(crate) fn open_mono(
    path: &Path,
    expected_rate: Option<u32>,
) -> Result<hound::WavReader<std::io::BufReader<std::fs::File>>> {
    let reader = hound::WavReader::open(path).map_err(|e| HwError::wav(path, e))?;
    check_spec(path, reader.spec(), expected_rate)?;
    Ok(reader)
}

pub(crate) fn check_spec(
    path: &Path,
    spec: hound::WavSpec,
    expected_rate: Option<u32>,
) -> Result<()> {
    let rate_ok = expected_rate.is_none_or(|r| r == spec.sample_rate);
    if spec.channels != 1 || !rate_ok {
        return Err(HwError::WavFormat {
            path: path.to_path_buf(),
            expected_rate,
            got_rate: spec.sample_rate,
            expected_channels: 1,
            got_channels: spec.channels,
        });
    }
    match (spec.sample_format, spec.bits_per_sample) {
        (hound::SampleFormat::Int, 8 | 16 | 24 | 32) | (hound::SampleFormat::Float, 32) => Ok(()),
        (fmt, bits) => Err(HwError::WavSampleFormat {
            path: path.to_path_buf(),
            bits,
            format: match fmt {
                hound::SampleFormat::Int => "int",
                hound::SampleFormat::Float => "float",
            },
        }),
    }
}

/// The factor that maps a `bits`-bit integer sample into `[-1, 1)`.
pub(crate) fn int_scale(bits: u16) -> f64 {
    2.0f64.powi(-(i32::from(bits) - 1))
}

/// The largest `f32` below 1.0: integer samples never read as 1.0 or more.
pub(crate) const BELOW_ONE: f32 = 1.0 - f32::EPSILON / 2.0;

/// Decodes up to `out.len()` samples from `samples_iter`-style hound reader into `out`;
/// returns how many were decoded. `index_base` is the file index of `out[0]` (for
/// error reports).
pub(crate) fn decode_into<R: Read>(
    path: &Path,
    reader: &mut hound::WavReader<R>,
    out: &mut [f32],
    index_base: u64,
) -> Result<usize> {
    let spec = reader.spec();
    let mut n = 0;
    match spec.sample_format {
        hound::SampleFormat::Float => {
            for (slot, s) in out.iter_mut().zip(reader.samples::<f32>()) {
                let v = s.map_err(|e| HwError::wav(path, e))?;
                if !v.is_finite() {
                    return Err(HwError::NonFinite {
                        index: usize::try_from(index_base)
                            .unwrap_or(usize::MAX)
                            .saturating_add(n),
                        value: v,
                    });
                }
                *slot = v;
                n += 1;
            }
        }
        hound::SampleFormat::Int => {
            let scale = int_scale(spec.bits_per_sample);
            for (slot, s) in out.iter_mut().zip(reader.samples::<i32>()) {
                let v = s.map_err(|e| HwError::wav(path, e))?;
                // f64 keeps all 32 bits; the clamp keeps 32-bit full scale below 1.0,
                // where the nearest f32 would round up to exactly 1.0.
                *slot = ((f64::from(v) * scale) as f32).min(BELOW_ONE);
                n += 1;
            }
        }
    }
    Ok(n)
}

fn decode_all<R: Read>(path: &Path, mut reader: hound::WavReader<R>) -> Result<Vec<f32>> {
    let len = reader.len() as usize;
    let mut out = vec![0.0f32; len];
    let n = decode_into(path, &mut reader, &mut out, 0)?;
    out.truncate(n);
    Ok(out)
}

pub use crate::wav_stream::{partial_path, recover_partial, repair, RepairReport, MAX_WAV_SAMPLES};
