//! Whole recordings through the same [`Pipeline`] as live streams: every window score,
//! decision and event of a recording, for `score`, `detect` and `eval`.
//!
//! The watchdog runs as in a live stream, except its wall-clock checks (stall,
//! deadline): a file is read at the machine's pace, so they would measure the machine,
//! not the sensor.

use std::path::Path;

use lsw_hw::{MemoryRecorder, Recorder, WavRecorder};

use crate::error::{Result, RuntimeError};
use crate::event::{DecisionInfo, Event, Output, WindowScore};
use crate::model::Model;
use crate::own::OwnClearance;
use crate::pipeline::{Pipeline, PipelineConfig, PipelineStats};
use crate::sink::NullSink;

/// Everything the pipeline said about one recording.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingRun {
    /// Every window's score, in order (consecutive windows).
    pub windows: Vec<WindowScore>,
    /// Every decision.
    pub decisions: Vec<DecisionInfo>,
    /// Every event.
    pub events: Vec<Event>,
    /// The sample where window 0 starts, on the recording's clock.
    pub first_window_start: i64,
    /// Samples per window.
    pub window_len: usize,
    /// The recording's sample rate, Hz.
    pub sample_rate: u32,
    /// Counts.
    pub stats: PipelineStats,
}

impl RecordingRun {
    /// Recording time in seconds at which window 0 starts.
    pub fn start_s(&self) -> f64 {
        self.first_window_start as f64 / f64::from(self.sample_rate)
    }

    /// The window scores alone.
    pub fn scores(&self) -> Vec<f32> {
        self.windows.iter().map(|w| w.score).collect()
    }

    /// Every window's own-link clearance, m, when the run had that input
    /// ([`run_samples_with_own`]); `None` otherwise.
    pub fn clearances(&self) -> Option<Vec<f64>> {
        self.windows.iter().map(|w| w.clearance_m).collect()
    }
}

/// Runs a recorder to its end through a fresh pipeline and collects its outputs.
///
/// # Errors
/// As [`Pipeline::new`] and [`Pipeline::step`].
pub fn run_recorder<R: Recorder>(
    recorder: R,
    model: &Model,
    config: &PipelineConfig,
) -> Result<RecordingRun> {
    run_recorder_with_progress(recorder, model, config, &mut |_| {})
}

/// As [`run_recorder`], calling `progress` with the samples processed so far after
/// every block (for a progress bar; it is not called on the real-time path).
///
/// # Errors
/// As [`run_recorder`].
pub fn run_recorder_with_progress<R: Recorder>(
    recorder: R,
    model: &Model,
    config: &PipelineConfig,
    progress: &mut dyn FnMut(u64),
) -> Result<RecordingRun> {
    run_recorder_own(recorder, model, config, None, progress)
}

/// As [`run_recorder`], with the arm's own-link clearance as the pipeline's second
/// input ([`Pipeline::with_own`]), for a model with own-link channels or a detector
/// with an own-link guard.
///
/// # Errors
/// As [`run_recorder`].
pub fn run_recorder_with_own<R: Recorder>(
    recorder: R,
    model: &Model,
    config: &PipelineConfig,
    own: Box<dyn OwnClearance>,
) -> Result<RecordingRun> {
    run_recorder_own(recorder, model, config, Some(own), &mut |_| {})
}

fn run_recorder_own<R: Recorder>(
    recorder: R,
    model: &Model,
    config: &PipelineConfig,
    own: Option<Box<dyn OwnClearance>>,
    progress: &mut dyn FnMut(u64),
) -> Result<RecordingRun> {
    // files run at the machine's pace: no wall-clock checks, so results are repeatable
    let config = config.clone().for_files(model);
    let mut p = match own {
        Some(own) => Pipeline::with_own(recorder, model, &config, NullSink, own)?,
        None => Pipeline::new(recorder, model, &config, NullSink)?,
    };
    let (mut windows, mut decisions, mut events) = (Vec::new(), Vec::new(), Vec::new());
    let mut collect = |o: Output<'_>| match o {
        Output::Window(w) => windows.push(*w),
        Output::Decision(d) => decisions.push(*d),
        Output::Event(e) => events.push(*e),
    };
    while !p.step(&mut collect)?.is_end() {
        progress(p.stats().samples);
    }
    Ok(RecordingRun {
        windows,
        decisions,
        events,
        first_window_start: p.first_window_start(),
        window_len: p.window_len(),
        sample_rate: p.sample_rate(),
        stats: p.stats(),
    })
}

/// Runs samples held in memory (see [`run_recorder`]).
///
/// # Errors
/// As [`run_recorder`]; [`RuntimeError::Empty`] for no samples.
pub fn run_samples(
    samples: Vec<f32>,
    sample_rate: u32,
    model: &Model,
    config: &PipelineConfig,
) -> Result<RecordingRun> {
    let rec = memory(samples, sample_rate, config)?;
    run_recorder(rec, model, config)
}

/// As [`run_samples`], with the arm's own-link clearance as the pipeline's second
/// input (see [`run_recorder_with_own`]).
///
/// # Errors
/// As [`run_samples`].
pub fn run_samples_with_own(
    samples: Vec<f32>,
    sample_rate: u32,
    model: &Model,
    config: &PipelineConfig,
    own: Box<dyn OwnClearance>,
) -> Result<RecordingRun> {
    let rec = memory(samples, sample_rate, config)?;
    run_recorder_with_own(rec, model, config, own)
}

fn memory(samples: Vec<f32>, sample_rate: u32, config: &PipelineConfig) -> Result<MemoryRecorder> {
    if samples.is_empty() {
        return Err(RuntimeError::Empty("no samples to process".into()));
    }
    MemoryRecorder::new(samples, sample_rate, config.block_len).map_err(|e| {
        RuntimeError::Recorder {
            kind: lsw_hw::Error::kind(&e),
            message: e.to_string(),
        }
    })
}

/// Runs a mono WAV file, streamed block by block (see [`run_recorder`]).
///
/// # Errors
/// [`RuntimeError::Recorder`] for a file that cannot be opened as a mono WAV,
/// [`RuntimeError::SampleRateMismatch`] for another rate than the model's, and as
/// [`run_recorder`].
pub fn run_wav(path: &Path, model: &Model, config: &PipelineConfig) -> Result<RecordingRun> {
    run_wav_with_progress(path, model, config, &mut |_, _| {})
}

/// As [`run_wav`], calling `progress(done, total)` in samples after every block.
///
/// # Errors
/// As [`run_wav`].
pub fn run_wav_with_progress(
    path: &Path,
    model: &Model,
    config: &PipelineConfig,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<RecordingRun> {
    let rec = WavRecorder::open(path, None).map_err(|e| RuntimeError::Recorder {
        kind: lsw_hw::Error::kind(&e),
        message: e.to_string(),
    })?;
    model.check_signal(f64::from(rec.sample_rate()), None)?;
    let total = rec.len();
    run_recorder_with_progress(rec, model, config, &mut |done| progress(done, total))
}
