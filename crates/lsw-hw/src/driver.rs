//! Generic drivers written only against the traits: [`record`] copies a [`Recorder`]
//! into a [`BlockSink`], handling retryable errors by their [`ErrorKind`]; [`play`]
//! feeds a [`Generator`] into an [`Exciter`].

use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::error::Error;
use crate::generator::Generator;
use crate::traits::{BlockInfo, BlockSink, Exciter, Recorder};
use lsw_core::ErrorKind;

/// An error of a driver that connects a source to a sink.
///
/// As every error of this crate (see [`HwError`](crate::HwError)), the message is complete on
/// its own: [`Source`](DriverError::Source) and [`Sink`](DriverError::Sink) include
/// the wrapped error's text and return no `source()`, so a chain printer shows the
/// cause once. Match on the variant to get at the wrapped error.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DriverError<A, B> {
    /// The source (recorder) failed, with a non-retryable error or too many retryable
    /// ones in a row.
    #[error("source: {0}")]
    Source(A),
    /// The sink (block sink, exciter) failed.
    #[error("sink: {0}")]
    Sink(B),
    /// Source and sink run at different sample rates.
    #[error("sample rate mismatch: source {source_rate} Hz, sink {sink_rate} Hz")]
    SampleRateMismatch {
        /// The source's rate, Hz.
        source_rate: u32,
        /// The sink's rate, Hz.
        sink_rate: u32,
    },
    /// The scratch buffer given is empty.
    #[error("the scratch buffer is empty")]
    EmptyBuffer,
}

impl<A: Error + 'static, B: Error + 'static> Error for DriverError<A, B> {
    fn kind(&self) -> ErrorKind {
        match self {
            DriverError::Source(e) => e.kind(),
            DriverError::Sink(e) => e.kind(),
            DriverError::SampleRateMismatch { .. } => ErrorKind::Unsupported,
            DriverError::EmptyBuffer => ErrorKind::InvalidInput,
        }
    }
}

/// Settings of [`record`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordOptions {
    /// Stop after this much stream time (dropped samples count); `None`: until the
    /// end of the stream.
    pub duration: Option<Duration>,
    /// How many retryable errors ([`ErrorKind::is_retryable`]) in a row are tolerated
    /// before giving up. Default 10.
    pub max_consecutive_retries: u32,
}

impl Default for RecordOptions {
    fn default() -> Self {
        RecordOptions {
            duration: None,
            max_consecutive_retries: 10,
        }
    }
}

/// Why [`record`] stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecordEnd {
    /// The requested duration was reached.
    Duration,
    /// The recorder's stream ended.
    EndOfStream,
}

/// What [`record`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct RecordStats {
    /// Blocks written to the sink.
    pub blocks: u64,
    /// Samples written to the sink (excluding gaps).
    pub samples: u64,
    /// Samples the recorder lost (sum of [`BlockInfo::dropped`]).
    pub dropped: u64,
    /// Retryable errors that were retried.
    pub retried: u64,
    /// Why it stopped.
    pub end: RecordEnd,
}

/// Copies blocks from `recorder` to `sink` until the stream ends or
/// `opts.duration` of stream time is reached, reading through `buf` (its length is
/// the block size asked for). The last block is cut at the duration, so exactly
/// `round(duration * fs)` samples of stream time are covered.
///
/// Errors are handled by kind only: retryable ones (overrun, dropout, timeout) are
/// counted and the read is retried, up to `opts.max_consecutive_retries` in a row;
/// anything else ends the copy.
///
/// ```
/// use std::time::Duration;
/// use lsw_hw::{record, wav, MemoryRecorder, RecordOptions, WavSink};
/// # let dir = std::env::temp_dir().join("lsw-hw-doc-record");
/// # std::fs::create_dir_all(&dir)?;
/// let signal: Vec<f32> = (0..9_600).map(|i| (i as f32 * 0.1).sin()).collect();
/// let recorder = MemoryRecorder::new(signal.clone(), 96_000, 960)?;
/// let mut sink = WavSink::create(dir.join("take.wav"), 96_000)?;
/// let mut buf = vec![0.0f32; 960];
/// let opts = RecordOptions { duration: Some(Duration::from_millis(50)), ..Default::default() };
/// let stats = record(recorder, &mut sink, &mut buf, &opts)?;
/// assert_eq!(stats.samples, 4_800);
/// let path = sink.finish()?;
/// assert_eq!(wav::read_mono(path, Some(96_000))?, signal[..4_800]);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// # Errors
/// [`DriverError::Source`] with the recorder's error (non-retryable, or the last of
/// too many retryable ones), [`DriverError::Sink`] with the sink's,
/// [`DriverError::EmptyBuffer`] for an empty `buf`.
pub fn record<R: Recorder, S: BlockSink>(
    mut recorder: R,
    mut sink: S,
    buf: &mut [f32],
    opts: &RecordOptions,
) -> Result<RecordStats, DriverError<R::Error, S::Error>> {
    if buf.is_empty() {
        return Err(DriverError::EmptyBuffer);
    }
    let rate = recorder.sample_rate();
    let limit = opts
        .duration
        .map(|d| (d.as_secs_f64() * f64::from(rate)).round() as u64);
    let mut stats = RecordStats {
        blocks: 0,
        samples: 0,
        dropped: 0,
        retried: 0,
        end: RecordEnd::EndOfStream,
    };
    let mut consecutive = 0u32;
    loop {
        let mut info = match recorder.read(buf) {
            Ok(info) => {
                consecutive = 0;
                info
            }
            Err(e) if e.kind().is_retryable() && consecutive < opts.max_consecutive_retries => {
                consecutive += 1;
                stats.retried += 1;
                continue;
            }
            Err(e) => return Err(DriverError::Source(e)),
        };
        if info.is_end() {
            stats.end = RecordEnd::EndOfStream;
            return Ok(stats);
        }
        if let Some(limit) = limit {
            // samples before the limit that this block (with its gap) covers
            let start = info.first_sample;
            if start >= limit {
                stats.end = RecordEnd::Duration;
                return Ok(stats);
            }
            let room = usize::try_from(limit - start).unwrap_or(usize::MAX);
            info.len = info.len.min(room);
        }
        let len = info.len;
        sink.write_block(&buf[..len], &info)
            .map_err(DriverError::Sink)?;
        stats.blocks += 1;
        stats.samples += len as u64;
        stats.dropped += info.dropped;
        if limit.is_some_and(|l| info.end_sample() >= l) {
            stats.end = RecordEnd::Duration;
            return Ok(stats);
        }
    }
}

/// Plays `n_samples` of `generator` on `exciter`, through `scratch` (its length is the
/// block size). Call again to continue: the generator keeps its phase.
///
/// ```
/// use lsw_hw::{play, Exciter, MemoryExciter, ToneConfig, ToneSource};
/// let mut dac = MemoryExciter::new(96_000)?;
/// let mut tone = ToneSource::new(&ToneConfig::default())?; // 19 kHz at 96 kHz
/// let mut scratch = [0.0f32; 960];
/// play(&mut dac, &mut tone, 1_500, &mut scratch)?;
/// play(&mut dac, &mut tone, 500, &mut scratch)?;
/// assert_eq!(dac.samples().len(), 2_000);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// # Errors
/// [`DriverError::SampleRateMismatch`] if the rates differ,
/// [`DriverError::EmptyBuffer`] for an empty scratch buffer with `n_samples > 0`,
/// [`DriverError::Sink`] with the exciter's error.
pub fn play<E: Exciter, G: Generator>(
    mut exciter: E,
    mut generator: G,
    n_samples: u64,
    scratch: &mut [f32],
) -> Result<(), DriverError<std::convert::Infallible, E::Error>> {
    if exciter.sample_rate() != generator.sample_rate() {
        return Err(DriverError::SampleRateMismatch {
            source_rate: generator.sample_rate(),
            sink_rate: exciter.sample_rate(),
        });
    }
    if scratch.is_empty() && n_samples > 0 {
        return Err(DriverError::EmptyBuffer);
    }
    let mut left = n_samples;
    while left > 0 {
        let n = usize::try_from(left)
            .unwrap_or(usize::MAX)
            .min(scratch.len());
        generator.fill(&mut scratch[..n]);
        exciter.write(&scratch[..n]).map_err(DriverError::Sink)?;
        left -= n as u64;
    }
    Ok(())
}

/// Reads `recorder` to its end into a vector (gaps zero-filled), for tests and
/// offline tools.
///
/// # Errors
/// The recorder's first error (no retries).
pub fn read_to_end<R: Recorder>(mut recorder: R, block: usize) -> Result<Vec<f32>, R::Error> {
    let mut buf = vec![0.0f32; block.max(1)];
    let mut out = Vec::new();
    loop {
        let info: BlockInfo = recorder.read(&mut buf)?;
        if info.is_end() {
            return Ok(out);
        }
        out.resize(out.len() + usize::try_from(info.dropped).unwrap_or(0), 0.0);
        out.extend_from_slice(&buf[..info.len]);
    }
}
