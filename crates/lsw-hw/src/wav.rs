//! Whole-file mono WAV reading and writing.
//!
//! Samples are `f32` in `[-1, 1)`: integer WAVs of `b` bits are scaled by `2^-(b-1)`
//! (so a 16-bit `-32768` reads as `-1.0` and `32767` as `32767/32768`; a 32-bit
//! full-scale positive sample, which rounds to 1.0 in `f32`, is kept at the largest
//! `f32` below 1.0); 32-bit float
//! WAVs are read as stored. [`write_mono`] writes 32-bit float, which round-trips
//! every `f32` exactly.
//!
//! # What is read, what is refused
//!
//! The int-to-`f32` scaling above is the only conversion. Everything else that is
//! not what the caller asked for is refused with a typed error that says what was
//! expected and what was found, never converted or loaded silently:
//!
//! - another channel count, or another rate than the one required:
//!   [`HwError::WavFormat`] (expected and found channels and rate); a rate of 0 Hz:
//!   [`HwError::Wav`];
//! - another encoding or bit depth (64-bit float, 12-bit int, ADPCM, A-law, ...):
//!   [`HwError::WavSampleFormat`] (found, and the list of what is read);
//! - a header that declares more than the file holds (a data chunk longer than the
//!   bytes after its start, or a RIFF size larger than the file): the file was cut
//!   short or its header is corrupt, [`HwError::WavTruncated`] with the declared and
//!   the present length. Such a file is neither loaded nor truncated to what is
//!   there; a recording whose writer was killed is fixed with [`repair`];
//! - more than [`MAX_WAV_SAMPLES`] samples: [`HwError::WavTooLong`];
//! - a NaN or infinite sample in a float file: [`HwError::NonFinite`] naming the file
//!   and the sample's index.
//!
//! These checks run on the header and the file's size before anything is allocated,
//! so memory is bounded by the file's real size (at most 4 bytes of `f32` per byte
//! of audio), whatever a header declares. [`read_mono`], [`read_mono_with_rate`],
//! [`WavRecorder::open`](crate::WavRecorder::open) and
//! [`Dataset::open`](crate::Dataset::open) share them.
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

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use crate::error::{HwError, Result};
use lsw_core::check_finite;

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
/// - [`HwError::WavTruncated`] if the header declares more data than the file holds
///   (see the [module docs](self));
/// - [`HwError::WavTooLong`] for more than [`MAX_WAV_SAMPLES`] samples;
/// - [`HwError::Wav`] for a malformed header;
/// - [`HwError::NonFinite`] (with the path) if a float file holds NaN or infinity.
pub fn read_mono(path: impl AsRef<Path>, expected_sample_rate: Option<u32>) -> Result<Vec<f32>> {
    let path = path.as_ref();
    let (reader, info) = open_mono(path, expected_sample_rate)?;
    decode_all(path, reader, info)
}

/// Reads a mono WAV file of any sample rate; returns the samples and the rate in Hz.
///
/// # Errors
/// As [`read_mono`].
pub fn read_mono_with_rate(path: impl AsRef<Path>) -> Result<(Vec<f32>, u32)> {
    let path = path.as_ref();
    let (reader, info) = open_mono(path, None)?;
    Ok((decode_all(path, reader, info)?, info.spec.sample_rate))
}

/// Writes `samples` as a mono 32-bit float WAV file at `sample_rate` Hz, replacing
/// any existing file atomically (through `NAME.partial`, synced and renamed: after a
/// failure or a kill either the old file or the complete new one is there).
///
/// # Errors
/// - [`HwError::InvalidParameter`] if `sample_rate` is 0;
/// - [`HwError::NonFinite`] if a sample is NaN or infinite (nothing is written);
/// - [`HwError::Io`] / [`HwError::Wav`] if the file cannot be written.
pub fn write_mono(path: impl AsRef<Path>, samples: &[f32], sample_rate: u32) -> Result<()> {
    let path = path.as_ref();
    check_rate(sample_rate)?;
    check_finite("samples", samples)?;
    // atomically: NAME.partial, synced, then renamed over NAME
    let tmp = partial_path(path);
    let res = (|| {
        let mut writer = hound::WavWriter::create(&tmp, float_spec(sample_rate))
            .map_err(|e| HwError::wav(&tmp, e))?;
        for &s in samples {
            writer.write_sample(s).map_err(|e| HwError::wav(&tmp, e))?;
        }
        writer.finalize().map_err(|e| HwError::wav(&tmp, e))?;
        std::fs::File::open(&tmp)
            .and_then(|f| f.sync_all())
            .map_err(|e| HwError::io(&tmp, e))?;
        std::fs::rename(&tmp, path).map_err(|e| HwError::io(path, e))
    })();
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res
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

/// What a WAV header says, checked against the file: returned with the reader by
/// [`open_mono`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct WavInfo {
    /// The header's format.
    pub(crate) spec: hound::WavSpec,
    /// The samples the data chunk declares; at most what the file holds and at most
    /// [`MAX_WAV_SAMPLES`], so safe to allocate for.
    pub(crate) samples: u64,
}

/// A reader that counts the bytes taken from it (to learn where hound found the
/// data chunk).
struct Counted<R> {
    inner: R,
    pos: u64,
}

impl<R: Read> Read for Counted<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.pos += n as u64;
        Ok(n)
    }
}

fn read_u32_at<R: Read + Seek>(path: &Path, r: &mut R, at: u64) -> Result<u32> {
    let mut b = [0u8; 4];
    r.seek(SeekFrom::Start(at))
        .and_then(|_| r.read_exact(&mut b))
        .map_err(|e| HwError::io(path, e))?;
    Ok(u32::from_le_bytes(b))
}

/// Opens `path` and checks it before anything is read or allocated from it: mono,
/// at `expected_rate` if given, a supported sample format, a data chunk no longer
/// than the file (file length minus the data chunk's offset, in whole samples), a
/// RIFF size no larger than the file, and at most [`MAX_WAV_SAMPLES`] samples.
///
/// The returned reader stands at the first sample.
pub(crate) fn open_mono(
    path: &Path,
    expected_rate: Option<u32>,
) -> Result<(hound::WavReader<BufReader<File>>, WavInfo)> {
    let io = |e| HwError::io(path, e);
    let file = File::open(path).map_err(io)?;
    let file_len = file.metadata().map_err(io)?.len();
    let mut counted = Counted {
        inner: BufReader::new(file),
        pos: 0,
    };
    let parsed = hound::WavReader::new(&mut counted).map(|r| (r.spec(), u64::from(r.len())));
    let (spec, declared) = match parsed {
        Ok(v) => v,
        Err(e) => {
            let mut f = counted.inner;
            return Err(explain_format(path, &mut f, expected_rate)
                .unwrap_or_else(|| HwError::wav(path, e)));
        }
    };
    // hound stops right after the data chunk's 8-byte header
    let data_offset = counted.pos;
    check_spec(path, spec, expected_rate)?;
    let mut f = counted.inner;
    let data_bytes = u64::from(read_u32_at(path, &mut f, data_offset.saturating_sub(4))?);
    let riff_len = u64::from(read_u32_at(path, &mut f, 4)?) + 8;
    let present_bytes = file_len.saturating_sub(data_offset);
    // hound checked that the data length is a whole number of samples
    let bytes_per_sample = data_bytes
        .checked_div(declared)
        .unwrap_or(u64::from(spec.bits_per_sample / 8));
    // the containers hound decodes (24-bit samples may sit in 4 bytes)
    let container_ok = declared == 0
        || matches!(
            (spec.sample_format, bytes_per_sample, spec.bits_per_sample),
            (hound::SampleFormat::Int, 1, 8)
                | (hound::SampleFormat::Int, 2, 16)
                | (hound::SampleFormat::Int, 3 | 4, 24)
                | (hound::SampleFormat::Int, 4, 32)
                | (hound::SampleFormat::Float, 4, 32)
        );
    if !container_ok {
        return Err(HwError::WavSampleFormat {
            path: path.to_path_buf(),
            bits: u16::try_from(bytes_per_sample * 8).unwrap_or(u16::MAX),
            format: match spec.sample_format {
                hound::SampleFormat::Int => "int",
                hound::SampleFormat::Float => "float",
            },
        });
    }
    if declared > 0 && data_bytes > present_bytes {
        let bytes_per_sample = bytes_per_sample.max(1);
        return Err(HwError::WavTruncated {
            path: path.to_path_buf(),
            chunk: "data chunk",
            declared,
            present: present_bytes / bytes_per_sample,
            unit: "samples",
        });
    }
    if riff_len > file_len {
        return Err(HwError::WavTruncated {
            path: path.to_path_buf(),
            chunk: "RIFF header",
            declared: riff_len,
            present: file_len,
            unit: "bytes",
        });
    }
    if declared > MAX_WAV_SAMPLES {
        return Err(HwError::WavTooLong {
            path: path.to_path_buf(),
            samples: declared,
            max: MAX_WAV_SAMPLES,
        });
    }
    // parse again from the start, now owning the reader (the header is in the buffer)
    f.seek(SeekFrom::Start(0)).map_err(io)?;
    let reader = hound::WavReader::new(f).map_err(|e| HwError::wav(path, e))?;
    if reader.spec() != spec || u64::from(reader.len()) != declared {
        return Err(HwError::Wav {
            path: path.to_path_buf(),
            cause: hound::Error::FormatError("the header changed while it was being read"),
        });
    }
    Ok((
        reader,
        WavInfo {
            spec,
            samples: declared,
        },
    ))
}

/// For a header hound refused: reads the `fmt ` chunk itself and, if it names a
/// channel count, rate or encoding this crate does not read, the error that says
/// what was expected and what was found. `None` if the header is malformed in
/// another way (then hound's error stands). Reads at most a few hundred bytes.
fn explain_format<R: Read + Seek>(
    path: &Path,
    r: &mut R,
    expected_rate: Option<u32>,
) -> Option<HwError> {
    let mut riff = [0u8; 12];
    r.seek(SeekFrom::Start(0)).ok()?;
    r.read_exact(&mut riff).ok()?;
    if &riff[0..4] != b"RIFF" || &riff[8..12] != b"WAVE" {
        return None;
    }
    let mut pos = 12u64;
    // look at the first few chunks only
    for _ in 0..16 {
        let mut ch = [0u8; 8];
        r.seek(SeekFrom::Start(pos)).ok()?;
        r.read_exact(&mut ch).ok()?;
        let size = u64::from(u32::from_le_bytes([ch[4], ch[5], ch[6], ch[7]]));
        match &ch[0..4] {
            b"fmt " => {
                let mut fmt = [0u8; 26];
                let n = usize::try_from(size.min(26)).ok()?;
                if n < 16 {
                    return None;
                }
                r.read_exact(&mut fmt[..n]).ok()?;
                let u16_at = |i: usize| u16::from_le_bytes([fmt[i], fmt[i + 1]]);
                let tag = u16_at(0);
                let channels = u16_at(2);
                let rate = u32::from_le_bytes([fmt[4], fmt[5], fmt[6], fmt[7]]);
                let bits = u16_at(14);
                // WAVE_FORMAT_EXTENSIBLE names its encoding in the sub-format GUID
                let tag = if tag == 0xFFFE && n >= 26 {
                    u16_at(24)
                } else {
                    tag
                };
                if channels != 1 || expected_rate.is_some_and(|e| e != rate) {
                    return Some(HwError::WavFormat {
                        path: path.to_path_buf(),
                        expected_rate,
                        got_rate: rate,
                        expected_channels: 1,
                        got_channels: channels,
                    });
                }
                let format = match tag {
                    1 => "int",
                    3 => "float",
                    2 => "ADPCM",
                    6 => "A-law",
                    7 => "mu-law",
                    _ => "non-PCM",
                };
                let supported = matches!((tag, bits), (1, 8 | 16 | 24 | 32) | (3, 32));
                return (!supported).then(|| HwError::WavSampleFormat {
                    path: path.to_path_buf(),
                    bits,
                    format,
                });
            }
            b"data" => return None,
            _ => pos += 8 + size + (size & 1),
        }
    }
    None
}

/// Checks a parsed header: mono, at `expected_rate` if given (and never 0 Hz),
/// 8/16/24/32-bit int or 32-bit float.
pub(crate) fn check_spec(
    path: &Path,
    spec: hound::WavSpec,
    expected_rate: Option<u32>,
) -> Result<()> {
    if spec.sample_rate == 0 {
        return Err(HwError::Wav {
            path: path.to_path_buf(),
            cause: hound::Error::FormatError("the header's sample rate is 0 Hz"),
        });
    }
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
                        path: Some(path.to_path_buf()),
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

/// Decodes every sample. `info.samples` was checked against the file's size by
/// [`open_mono`], so the buffer is at most 4 bytes per byte of the file.
fn decode_all<R: Read>(
    path: &Path,
    mut reader: hound::WavReader<R>,
    info: WavInfo,
) -> Result<Vec<f32>> {
    let len = usize::try_from(info.samples).map_err(|_| HwError::WavTooLong {
        path: path.to_path_buf(),
        samples: info.samples,
        max: usize::MAX as u64,
    })?;
    let mut out = vec![0.0f32; len];
    let n = decode_into(path, &mut reader, &mut out, 0)?;
    if n < len {
        // the file shrank after it was opened
        return Err(HwError::WavTruncated {
            path: path.to_path_buf(),
            chunk: "data chunk",
            declared: info.samples,
            present: n as u64,
            unit: "samples",
        });
    }
    Ok(out)
}

pub use crate::wav_stream::{partial_path, recover_partial, repair, RepairReport, MAX_WAV_SAMPLES};
