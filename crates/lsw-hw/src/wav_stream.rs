//! Streaming WAV I/O (re-exported from the crate root and [`crate::wav`]); see the
//! [`crate::wav`] module docs for how the writers survive interruption.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{ErrorType, HwError, Result};
use crate::memory::check_block;
use crate::traits::{BlockInfo, BlockSink, Exciter, GapPolicy, Recorder};
use crate::wav::{check_rate, decode_into, open_mono};
use lsw_core::check_finite;

/// The length of the canonical header the writers emit.
const HEADER_LEN: u64 = 44;
/// Bytes per sample (mono 32-bit float).
const BYTES_PER_SAMPLE: u64 = 4;
/// The most samples a RIFF file of mono f32 holds (the RIFF size is a `u32`).
pub const MAX_WAV_SAMPLES: u64 = (u32::MAX as u64 - (HEADER_LEN - 8)) / BYTES_PER_SAMPLE;

/// The file a writer for `path` writes to until `finish`: `path` with `.partial`
/// appended (`rec.wav` -> `rec.wav.partial`).
pub fn partial_path(path: impl AsRef<Path>) -> PathBuf {
    let mut s = path.as_ref().as_os_str().to_os_string();
    s.push(".partial");
    PathBuf::from(s)
}

/// How hard a [`WavSink`] tries to keep data across failures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Durability {
    /// Every block goes to the operating system at once: nothing is lost if the
    /// process dies; the OS writes it to disk in its own time (the default).
    #[default]
    Process,
    /// Like `Process`, plus `fsync` at every header patch: at most
    /// `header_interval_s` of audio is lost on power loss. Costs a disk flush per
    /// interval.
    PowerLoss,
}

/// Settings of a [`WavSink`] / [`WavExciter`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WavSinkConfig {
    /// Audio time between header patches, s (> 0). Default 1.0.
    pub header_interval_s: f64,
    /// What survives a crash.
    pub durability: Durability,
    /// What to do with samples the recorder lost ([`BlockSink`] only).
    pub gap_policy: GapPolicy,
}

impl Default for WavSinkConfig {
    fn default() -> Self {
        WavSinkConfig {
            header_interval_s: 1.0,
            durability: Durability::Process,
            gap_policy: GapPolicy::ZeroFill,
        }
    }
}

impl WavSinkConfig {
    /// Checks the fields.
    ///
    /// # Errors
    /// [`HwError::InvalidParameter`] if `header_interval_s` is not a positive finite
    /// number.
    pub fn validate(&self) -> Result<()> {
        if !(self.header_interval_s.is_finite() && self.header_interval_s > 0.0) {
            return Err(HwError::invalid(
                "header_interval_s",
                self.header_interval_s,
                "must be a positive number of seconds",
            ));
        }
        Ok(())
    }
}

/// The shared writer behind [`WavSink`] and [`WavExciter`].
#[derive(Debug)]
struct PartialWav {
    file: File,
    partial: PathBuf,
    target: PathBuf,
    sample_rate: u32,
    samples: u64,
    header_samples: u64,
    header_interval: u64,
    durability: Durability,
    bytes: Vec<u8>,
    finished: bool,
}

fn header(sample_rate: u32, samples: u64) -> [u8; HEADER_LEN as usize] {
    let data = (samples * BYTES_PER_SAMPLE) as u32;
    let mut h = [0u8; HEADER_LEN as usize];
    h[0..4].copy_from_slice(b"RIFF");
    h[4..8].copy_from_slice(&(data + (HEADER_LEN as u32 - 8)).to_le_bytes());
    h[8..12].copy_from_slice(b"WAVE");
    h[12..16].copy_from_slice(b"fmt ");
    h[16..20].copy_from_slice(&16u32.to_le_bytes());
    h[20..22].copy_from_slice(&3u16.to_le_bytes()); // WAVE_FORMAT_IEEE_FLOAT
    h[22..24].copy_from_slice(&1u16.to_le_bytes());
    h[24..28].copy_from_slice(&sample_rate.to_le_bytes());
    h[28..32].copy_from_slice(&(sample_rate.wrapping_mul(4)).to_le_bytes());
    h[32..34].copy_from_slice(&4u16.to_le_bytes());
    h[34..36].copy_from_slice(&32u16.to_le_bytes());
    h[36..40].copy_from_slice(b"data");
    h[40..44].copy_from_slice(&data.to_le_bytes());
    h
}

impl PartialWav {
    fn create(path: &Path, sample_rate: u32, cfg: &WavSinkConfig) -> Result<Self> {
        check_rate(sample_rate)?;
        cfg.validate()?;
        let partial = partial_path(path);
        let mut file = File::create(&partial).map_err(|e| HwError::io(&partial, e))?;
        file.write_all(&header(sample_rate, 0))
            .map_err(|e| HwError::io(&partial, e))?;
        let header_interval =
            ((cfg.header_interval_s * f64::from(sample_rate)).ceil() as u64).max(1);
        Ok(PartialWav {
            file,
            partial,
            target: path.to_path_buf(),
            sample_rate,
            samples: 0,
            header_samples: 0,
            header_interval,
            durability: cfg.durability,
            bytes: Vec::new(),
            finished: false,
        })
    }

    fn check_room(&self, n: u64) -> Result<()> {
        let total = self.samples + n;
        if total > MAX_WAV_SAMPLES {
            return Err(HwError::WavTooLong {
                path: self.target.clone(),
                samples: total,
                max: MAX_WAV_SAMPLES,
            });
        }
        Ok(())
    }

    /// Appends `n` zeros.
    fn write_zeros(&mut self, mut n: u64) -> Result<()> {
        self.check_room(n)?;
        const CHUNK: [u8; 4096] = [0; 4096];
        while n > 0 {
            let k = n.min(CHUNK.len() as u64 / BYTES_PER_SAMPLE);
            self.file
                .write_all(&CHUNK[..(k * BYTES_PER_SAMPLE) as usize])
                .map_err(|e| HwError::io(&self.partial, e))?;
            self.samples += k;
            n -= k;
        }
        self.maybe_patch()
    }

    fn write(&mut self, samples: &[f32]) -> Result<()> {
        check_finite("samples", samples)?;
        self.check_room(samples.len() as u64)?;
        self.bytes.clear();
        for s in samples {
            self.bytes.extend_from_slice(&s.to_le_bytes());
        }
        self.file
            .write_all(&self.bytes)
            .map_err(|e| HwError::io(&self.partial, e))?;
        self.samples += samples.len() as u64;
        self.maybe_patch()
    }

    fn maybe_patch(&mut self) -> Result<()> {
        if self.samples - self.header_samples >= self.header_interval {
            self.patch_header()?;
            if self.durability == Durability::PowerLoss {
                self.file
                    .sync_data()
                    .map_err(|e| HwError::io(&self.partial, e))?;
            }
        }
        Ok(())
    }

    fn patch_header(&mut self) -> Result<()> {
        let h = header(self.sample_rate, self.samples);
        let io = |e| HwError::io(&self.partial, e);
        self.file.seek(SeekFrom::Start(0)).map_err(io)?;
        self.file.write_all(&h).map_err(io)?;
        self.file.seek(SeekFrom::End(0)).map_err(io)?;
        self.header_samples = self.samples;
        Ok(())
    }

    fn finish(&mut self) -> Result<PathBuf> {
        self.patch_header()?;
        if self.durability == Durability::PowerLoss {
            self.file
                .sync_all()
                .map_err(|e| HwError::io(&self.partial, e))?;
        }
        std::fs::rename(&self.partial, &self.target).map_err(|e| HwError::io(&self.target, e))?;
        self.finished = true;
        Ok(self.target.clone())
    }
}

impl Drop for PartialWav {
    fn drop(&mut self) {
        if !self.finished {
            // best effort: leave a readable `.partial` (errors cannot be reported here)
            let _ = self.patch_header();
        }
    }
}

/// A [`BlockSink`] that records blocks to a mono 32-bit float WAV file and survives
/// interruption (see the [`wav`](crate::wav) module docs).
///
/// ```
/// use lsw_hw::{wav, BlockInfo, BlockSink, WavSink};
/// # let dir = std::env::temp_dir().join("lsw-hw-doc-wavsink");
/// # std::fs::create_dir_all(&dir)?;
/// let path = dir.join("rec.wav");
/// let mut sink = WavSink::create(&path, 96_000)?;
/// let block = [0.25f32; 960];
/// let info = BlockInfo { sample_rate: 96_000, len: 960, ..BlockInfo::default() };
/// sink.write_block(&block, &info)?;
/// assert!(wav::partial_path(&path).exists()); // not final yet
/// let done = sink.finish()?;
/// assert_eq!(wav::read_mono(&done, Some(96_000))?, block);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct WavSink {
    inner: PartialWav,
    gap_policy: GapPolicy,
}

impl WavSink {
    /// Starts recording to `path` (via `path.partial`) at `sample_rate` Hz with the
    /// default [`WavSinkConfig`].
    ///
    /// # Errors
    /// [`HwError::InvalidParameter`] for a zero rate; [`HwError::Io`] if the
    /// `.partial` file cannot be created.
    pub fn create(path: impl AsRef<Path>, sample_rate: u32) -> Result<Self> {
        Self::with_config(path, sample_rate, &WavSinkConfig::default())
    }

    /// As [`WavSink::create`], with explicit settings.
    ///
    /// # Errors
    /// As [`WavSink::create`], and [`WavSinkConfig::validate`]'s.
    pub fn with_config(
        path: impl AsRef<Path>,
        sample_rate: u32,
        cfg: &WavSinkConfig,
    ) -> Result<Self> {
        Ok(WavSink {
            inner: PartialWav::create(path.as_ref(), sample_rate, cfg)?,
            gap_policy: cfg.gap_policy,
        })
    }

    /// Appends samples with no block description (no gap handling).
    ///
    /// # Errors
    /// [`HwError::NonFinite`] (nothing written), [`HwError::WavTooLong`],
    /// [`HwError::Io`].
    pub fn write_samples(&mut self, samples: &[f32]) -> Result<()> {
        self.inner.write(samples)
    }

    /// Samples in the file so far (gap zeros included).
    pub fn samples_written(&self) -> u64 {
        self.inner.samples
    }

    /// The sample rate, Hz.
    pub fn sample_rate(&self) -> u32 {
        self.inner.sample_rate
    }

    /// The file being written (`NAME.partial`).
    pub fn partial_path(&self) -> &Path {
        &self.inner.partial
    }

    /// Patches the header now, so the `.partial` reads back completely.
    ///
    /// # Errors
    /// [`HwError::Io`].
    pub fn flush(&mut self) -> Result<()> {
        self.inner.patch_header()
    }

    /// Completes the file: patches the header (and, with [`Durability::PowerLoss`],
    /// syncs it to disk), then renames `NAME.partial` to `NAME`. Returns `NAME`.
    ///
    /// # Errors
    /// [`HwError::Io`]; the `.partial` file is left in place then.
    pub fn finish(mut self) -> Result<PathBuf> {
        self.inner.finish()
    }
}

impl ErrorType for WavSink {
    type Error = HwError;
}

impl BlockSink for WavSink {
    /// Writes the block (after `info.dropped` zeros under [`GapPolicy::ZeroFill`]).
    fn write_block(&mut self, samples: &[f32], info: &BlockInfo) -> Result<()> {
        check_block(self.inner.sample_rate, samples, info)?;
        check_finite("samples", samples)?;
        if self.gap_policy == GapPolicy::ZeroFill && info.dropped > 0 {
            self.inner.check_room(info.dropped + samples.len() as u64)?;
            self.inner.write_zeros(info.dropped)?;
        }
        self.inner.write(samples)
    }
}

/// An [`Exciter`] that writes what would be played to a mono 32-bit float WAV file
/// (interruption-safe like [`WavSink`]).
#[derive(Debug)]
pub struct WavExciter {
    inner: PartialWav,
}

impl WavExciter {
    /// Starts writing to `path` (via `path.partial`) at `sample_rate` Hz.
    ///
    /// # Errors
    /// [`HwError::InvalidParameter`] for a zero rate; [`HwError::Io`].
    pub fn create(path: impl AsRef<Path>, sample_rate: u32) -> Result<Self> {
        Ok(WavExciter {
            inner: PartialWav::create(path.as_ref(), sample_rate, &WavSinkConfig::default())?,
        })
    }

    /// Samples written so far.
    pub fn samples_written(&self) -> u64 {
        self.inner.samples
    }

    /// Completes the file and renames it to its final name, which it returns.
    ///
    /// # Errors
    /// [`HwError::Io`].
    pub fn finish(mut self) -> Result<PathBuf> {
        self.inner.finish()
    }
}

impl ErrorType for WavExciter {
    type Error = HwError;
}

impl Exciter for WavExciter {
    fn sample_rate(&self) -> u32 {
        self.inner.sample_rate
    }

    fn write(&mut self, buf: &[f32]) -> Result<()> {
        self.inner.write(buf)
    }
}

/// A [`Recorder`] that streams a mono WAV file (any format [`read_mono`] reads).
///
/// Blocks are as long as the buffer passed to `read` (or `max_block`, if set), except
/// the last; timestamps are `first_sample / sample_rate`; nothing is ever dropped.
///
/// [`read_mono`]: crate::wav::read_mono
pub struct WavRecorder {
    path: PathBuf,
    reader: hound::WavReader<std::io::BufReader<File>>,
    sample_rate: u32,
    len: u64,
    pos: u64,
    sequence: u64,
    max_block: usize,
}

impl std::fmt::Debug for WavRecorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WavRecorder")
            .field("path", &self.path)
            .field("sample_rate", &self.sample_rate)
            .field("len", &self.len)
            .field("pos", &self.pos)
            .finish_non_exhaustive()
    }
}

impl WavRecorder {
    /// Opens `path`, requiring mono (and `expected_sample_rate` Hz if given).
    ///
    /// The header is checked against the file as by
    /// [`read_mono`](crate::wav::read_mono): a file whose header declares more data
    /// than it holds is refused here, not cut short while streaming.
    ///
    /// # Errors
    /// As [`read_mono`](crate::wav::read_mono) ([`HwError::WavTruncated`] among
    /// them); a non-finite sample is reported by the `read` that meets it.
    pub fn open(path: impl AsRef<Path>, expected_sample_rate: Option<u32>) -> Result<Self> {
        let path = path.as_ref();
        let (reader, info) = open_mono(path, expected_sample_rate)?;
        Ok(WavRecorder {
            path: path.to_path_buf(),
            len: info.samples,
            reader,
            sample_rate: info.spec.sample_rate,
            pos: 0,
            sequence: 0,
            max_block: usize::MAX,
        })
    }

    /// Limits every block to at most `max_block` samples (like a device period).
    ///
    /// # Errors
    /// [`HwError::InvalidParameter`] if `max_block` is 0.
    pub fn with_max_block(mut self, max_block: usize) -> Result<Self> {
        if max_block == 0 {
            return Err(HwError::invalid("max_block", 0.0, "must be at least 1"));
        }
        self.max_block = max_block;
        Ok(self)
    }

    /// The number of samples in the file.
    pub fn len(&self) -> u64 {
        self.len
    }

    /// Whether the file holds no samples.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl ErrorType for WavRecorder {
    type Error = HwError;
}

impl Recorder for WavRecorder {
    fn sample_rate(&self) -> u32 {
        self.sample_rate
    }

    fn read(&mut self, buf: &mut [f32]) -> Result<BlockInfo> {
        let want = buf.len().min(self.max_block);
        let first_sample = self.pos;
        let len = decode_into(&self.path, &mut self.reader, &mut buf[..want], first_sample)?;
        self.pos += len as u64;
        let info = BlockInfo {
            sample_rate: self.sample_rate,
            sequence: self.sequence,
            first_sample,
            len,
            timestamp: BlockInfo::clock_time(first_sample, self.sample_rate),
            dropped: 0,
        };
        self.sequence += 1;
        Ok(info)
    }
}

/// What [`repair`] found and did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RepairReport {
    /// The file repaired (for [`recover_partial`]: its final name).
    pub path: PathBuf,
    /// The samples (frames) the file now holds.
    pub samples: u64,
    /// The samples the header claimed before.
    pub header_samples: u64,
    /// Whether the header was already right (then nothing was changed).
    pub was_valid: bool,
    /// Bytes of a torn last sample that were cut off.
    pub truncated_bytes: u64,
}

fn bad(path: &Path, reason: &str) -> HwError {
    HwError::Wav {
        path: path.to_path_buf(),
        cause: hound::Error::FormatError(match reason {
            "riff" => "not a RIFF/WAVE file",
            "fmt" => "no fmt chunk before the data chunk",
            _ => "no data chunk",
        }),
    }
}

/// Fixes the header of a WAV file whose writer was killed: sets the data and RIFF
/// lengths to what the file really holds, cutting off a torn last sample.
///
/// Works for any PCM/float WAV whose data chunk is the last chunk (as every writer in
/// this crate, and hound, produce it). A file whose header is already right is left
/// unchanged.
///
/// # Errors
/// [`HwError::Io`] (missing file, permissions); [`HwError::Wav`] if the file is not a
/// RIFF/WAVE file with a `fmt ` chunk followed by a `data` chunk.
pub fn repair(path: impl AsRef<Path>) -> Result<RepairReport> {
    let path = path.as_ref();
    let io = |e| HwError::io(path, e);
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
        .map_err(io)?;
    let file_len = f.metadata().map_err(io)?.len();
    let mut riff = [0u8; 12];
    if f.read_exact(&mut riff).is_err() || &riff[0..4] != b"RIFF" || &riff[8..12] != b"WAVE" {
        return Err(bad(path, "riff"));
    }
    let mut pos = 12u64;
    let mut block_align: Option<u64> = None;
    let data_start = loop {
        let mut ch = [0u8; 8];
        f.seek(SeekFrom::Start(pos)).map_err(io)?;
        if f.read_exact(&mut ch).is_err() {
            return Err(bad(path, "data"));
        }
        let size = u64::from(u32::from_le_bytes([ch[4], ch[5], ch[6], ch[7]]));
        if &ch[0..4] == b"fmt " {
            let mut fmt = [0u8; 16];
            f.read_exact(&mut fmt).map_err(|_| bad(path, "fmt"))?;
            block_align = Some(u64::from(u16::from_le_bytes([fmt[12], fmt[13]])).max(1));
        }
        if &ch[0..4] == b"data" {
            break pos + 8;
        }
        pos += 8 + size + (size & 1);
    };
    let align = block_align.ok_or_else(|| bad(path, "fmt"))?;
    let mut size_field = [0u8; 4];
    f.seek(SeekFrom::Start(data_start - 4)).map_err(io)?;
    f.read_exact(&mut size_field).map_err(io)?;
    let declared = u64::from(u32::from_le_bytes(size_field));
    let present = file_len.saturating_sub(data_start);
    let data = (present / align * align).min(u64::from(u32::MAX).saturating_sub(data_start - 8));
    let truncated_bytes = present - data;
    let riff_declared = u64::from(u32::from_le_bytes([riff[4], riff[5], riff[6], riff[7]]));
    let riff_size = data_start + data - 8;
    let was_valid = declared == data && truncated_bytes == 0 && riff_declared == riff_size;
    if !was_valid {
        if truncated_bytes > 0 {
            f.set_len(data_start + data).map_err(io)?;
        }
        f.seek(SeekFrom::Start(4)).map_err(io)?;
        f.write_all(&(riff_size as u32).to_le_bytes()).map_err(io)?;
        f.seek(SeekFrom::Start(data_start - 4)).map_err(io)?;
        f.write_all(&(data as u32).to_le_bytes()).map_err(io)?;
        f.sync_all().map_err(io)?;
    }
    Ok(RepairReport {
        path: path.to_path_buf(),
        samples: data / align,
        header_samples: declared / align,
        was_valid,
        truncated_bytes,
    })
}

/// Repairs `path.partial` (left by a killed [`WavSink`] or [`WavExciter`]) and renames
/// it to `path`.
///
/// # Errors
/// As [`repair`]; [`HwError::Io`] naming `path.partial` if it does not exist.
pub fn recover_partial(path: impl AsRef<Path>) -> Result<RepairReport> {
    let path = path.as_ref();
    let partial = partial_path(path);
    let mut report = repair(&partial)?;
    std::fs::rename(&partial, path).map_err(|e| HwError::io(path, e))?;
    report.path = path.to_path_buf();
    Ok(report)
}
