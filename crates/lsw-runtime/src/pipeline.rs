//! The streaming pipeline: recorder → front end → CNN scorer → detector → stop sink.
//!
//! ```text
//! Recorder::read ─► FrontEnd (band-pass, analytic z, aligned) ─► StreamScorer (0.3 s context,
//!   one p per 0.01 s window) ─► MeanDetector (mean of 30, every 10) ─► State ─► StopSink
//!                                                           └─► Output: windows, decisions, events
//! ```
//!
//! # Time base
//!
//! Every output is placed on the recorder's sample clock ([`StreamTime`]): window `j`
//! ends (exclusive) at sample `origin + C + j·W`, where `origin` is the front end's
//! [`FrontEnd::origin_samples`] (the warm-up with latency alignment), `C` the CNN's
//! normalisation context and `W` its window. A decision ends with the window that
//! completes it and averages the `N` windows before.
//!
//! # States and the sink
//!
//! The pipeline starts in `Stop(Starting)`: until its first decision it has no evidence
//! that the surface is clear. The first decision moves it to `Clear` or
//! `Stop(Obstacle)`; later the detector's own Stop / Clear events (with its hold and
//! re-arm rules) drive it. A recorder error, dropped samples or unprocessable samples
//! are faults: the state becomes `Stop(Fault(..))`, the sink hears it, and the call
//! returns the error (the pipeline must be rebuilt).
//!
//! The sink is told the **current state after every block** (`stop` while stopped,
//! `resume` while clear): a heartbeat link ([`crate::UdpHeartbeat`]) sends that as its
//! beat, so a stalled pipeline falls silent and the robot side stops. A sink that wants
//! only changes looks at [`Output::Event`]s instead, or wraps itself in
//! [`lsw_hw::StopLatch`].
//!
//! # Cost
//!
//! All buffers are allocated in [`Pipeline::new`]; `step` allocates nothing of its own.
//! The candle forward pass inside the scorer allocates its tensors (replaced by a
//! preallocated engine later). The result for any `block_len` is the same (windows,
//! decisions and events are identical; property-tested).

use lsw_detect::{DetectorConfig, MeanDetector};
use lsw_dsp::frontend::FrontEnd;
use lsw_dsp::Complex32;
use lsw_hw::{BlockInfo, Error as _, Recorder, StopSink};
use lsw_nn::StreamScorer;
use serde::{Deserialize, Serialize};

use crate::error::{Result, RuntimeError};
use crate::event::{
    DecisionInfo, Event, EventKind, Fault, Output, Reason, State, StreamTime, WindowScore,
};
use crate::model::Model;

/// Default samples per recorder read: 960 = 0.01 s at 96 kHz.
pub const DEFAULT_BLOCK_LEN: usize = 960;
/// Largest accepted block, samples (10 s at 96 kHz).
pub const MAX_BLOCK_LEN: usize = 960_000;
/// Largest accepted scorer batch, windows.
pub const MAX_BATCH: usize = 4096;

/// How the pipeline runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineConfig {
    /// Samples asked of the recorder per read (default 960, 0.01 s; at most 960 000).
    pub block_len: usize,
    /// Windows the scorer stages before one forward pass (default 32; a block never
    /// waits for a batch to fill: what it finishes is scored at its end).
    pub max_batch: usize,
    /// The detector; `None` (the default) takes the model's, with the threshold chosen
    /// when it was trained.
    pub detector: Option<DetectorConfig>,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self {
            block_len: DEFAULT_BLOCK_LEN,
            max_batch: lsw_nn::stream::DEFAULT_MAX_BATCH,
            detector: None,
        }
    }
}

impl PipelineConfig {
    /// Checks every field.
    ///
    /// # Errors
    /// [`RuntimeError::InvalidParameter`] for a block of 0 or more than
    /// [`MAX_BLOCK_LEN`] samples, a batch of 0 or more than [`MAX_BATCH`], or the
    /// detector's own errors.
    pub fn validate(&self) -> Result<()> {
        if !(1..=MAX_BLOCK_LEN).contains(&self.block_len) {
            return Err(RuntimeError::invalid(
                "block_len",
                self.block_len as f64,
                format!("must lie in 1..={MAX_BLOCK_LEN} samples"),
            ));
        }
        if !(1..=MAX_BATCH).contains(&self.max_batch) {
            return Err(RuntimeError::invalid(
                "max_batch",
                self.max_batch as f64,
                format!("must lie in 1..={MAX_BATCH}"),
            ));
        }
        if let Some(d) = &self.detector {
            d.validate()?;
        }
        Ok(())
    }
}

/// Counts of what a pipeline has processed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct PipelineStats {
    /// Blocks read.
    pub blocks: u64,
    /// Samples read.
    pub samples: u64,
    /// Windows scored.
    pub windows: u64,
    /// Detector decisions.
    pub decisions: u64,
    /// Stop events.
    pub stops: u64,
    /// Clear events.
    pub clears: u64,
}

/// The streaming pipeline (see the module docs).
#[derive(Debug)]
pub struct Pipeline<R, S> {
    recorder: R,
    sink: S,
    front: FrontEnd,
    scorer: StreamScorer,
    detector: MeanDetector,
    sample_rate: u32,
    buf: Vec<f32>,
    z: Vec<Complex32>,
    probs: Vec<f32>,
    state: State,
    stats: PipelineStats,
    /// Input sample of front-end output 0.
    origin: i64,
    context: u64,
    window: u64,
    span_windows: u64,
    ended: bool,
}

fn clock(sample: i64, sample_rate: u32) -> StreamTime {
    StreamTime {
        sample: u64::try_from(sample).unwrap_or(0),
        sample_rate,
    }
}

impl<R: Recorder, S: StopSink> Pipeline<R, S> {
    /// Builds the pipeline for `model` reading from `recorder` and telling `sink`.
    ///
    /// # Errors
    /// [`RuntimeError::SampleRateMismatch`] when the recorder's rate is not the model's,
    /// [`RuntimeError::InvalidParameter`] for a bad config, the front end's, scorer's or
    /// detector's construction errors.
    pub fn new(recorder: R, model: &Model, config: &PipelineConfig, sink: S) -> Result<Self> {
        config.validate()?;
        let sample_rate = recorder.sample_rate();
        model.check_signal(f64::from(sample_rate), None)?;
        let front = FrontEnd::new(model.front_end())?;
        let scorer = StreamScorer::with_max_batch(model.cnn(), config.max_batch)?;
        let det_cfg = config
            .detector
            .clone()
            .unwrap_or_else(|| model.detector().detector.clone());
        let detector = MeanDetector::new(&det_cfg)?;
        let cnn = model.cnn().config();
        let probs = vec![0.0; scorer.max_outputs(config.block_len)];
        Ok(Self {
            recorder,
            sink,
            origin: front.origin_samples(),
            front,
            scorer,
            detector,
            sample_rate,
            buf: vec![0.0; config.block_len],
            z: vec![Complex32::default(); config.block_len],
            probs,
            state: State::Stop(Reason::Starting),
            stats: PipelineStats::default(),
            context: cnn.context as u64,
            window: cnn.window as u64,
            span_windows: det_cfg.n_windows as u64,
            ended: false,
        })
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// What has been processed so far.
    pub fn stats(&self) -> PipelineStats {
        self.stats
    }

    /// The recorder's sample rate, Hz.
    pub fn sample_rate(&self) -> u32 {
        self.sample_rate
    }

    /// The sample (on the recorder's clock) where window 0 starts: windows are
    /// consecutive `W`-sample stretches from there.
    pub fn first_window_start(&self) -> i64 {
        self.origin + self.context as i64 - self.window as i64
    }

    /// Samples per window.
    pub fn window_len(&self) -> usize {
        self.window as usize
    }

    /// The sink.
    pub fn sink(&self) -> &S {
        &self.sink
    }

    /// The sink, mutably.
    pub fn sink_mut(&mut self) -> &mut S {
        &mut self.sink
    }

    /// The recorder, mutably.
    pub fn recorder_mut(&mut self) -> &mut R {
        &mut self.recorder
    }

    /// Takes the pipeline apart.
    pub fn into_parts(self) -> (R, S) {
        (self.recorder, self.sink)
    }

    /// Reads and processes one block; every window score, decision and event it causes
    /// goes to `out`, in stream order, and then the sink hears the current state.
    /// Returns the block's info, or `None` at the end of the stream.
    ///
    /// # Errors
    /// - a recorder error ([`RuntimeError::Recorder`]) or dropped samples
    ///   ([`RuntimeError::Dropped`]), a front-end or scorer error (non-finite samples):
    ///   each first stops the sink with a fault reason;
    /// - [`RuntimeError::Empty`] at the end of a stream that gave no sample, or too
    ///   few for one window score;
    /// - [`RuntimeError::Sink`] when the sink fails.
    pub fn step(&mut self, out: &mut impl FnMut(Output<'_>)) -> Result<Option<BlockInfo>> {
        if self.ended {
            return Ok(None);
        }
        let info = match self.recorder.read(&mut self.buf) {
            Ok(info) => info,
            Err(e) => {
                let err = RuntimeError::Recorder {
                    kind: e.kind(),
                    message: e.to_string(),
                };
                return Err(self.fault(Fault::Recorder, err, out));
            }
        };
        if info.is_end() {
            self.ended = true;
            return self.end();
        }
        self.stats.blocks += 1;
        if info.dropped > 0 {
            let err = RuntimeError::Dropped {
                dropped: info.dropped,
                at_sample: info.first_sample,
            };
            return Err(self.fault(Fault::DroppedBlocks, err, out));
        }
        if info.sample_rate != self.sample_rate {
            let err = RuntimeError::SampleRateMismatch {
                expected: f64::from(self.sample_rate),
                got: f64::from(info.sample_rate),
            };
            return Err(self.fault(Fault::Recorder, err, out));
        }
        let len = info.len.min(self.buf.len());
        let k = match self.front.process(&self.buf[..len], &mut self.z) {
            Ok(k) => k,
            Err(e) => return Err(self.fault(Fault::Processing, e.into(), out)),
        };
        let n = match self.scorer.process(&self.z[..k], &mut self.probs) {
            Ok(n) => n,
            Err(e) => return Err(self.fault(Fault::Processing, e.into(), out)),
        };
        self.stats.samples += len as u64;
        for i in 0..n {
            let score = self.probs[i];
            if let Err(e) = self.window_scored(score, out) {
                return Err(self.fault(Fault::Processing, e, out));
            }
        }
        let at = StreamTime {
            sample: info.end_sample(),
            sample_rate: self.sample_rate,
        };
        self.tell_sink(at)?;
        Ok(Some(info))
    }

    /// Runs [`Pipeline::step`] until the end of the stream.
    ///
    /// # Errors
    /// As [`Pipeline::step`].
    pub fn run(&mut self, out: &mut impl FnMut(Output<'_>)) -> Result<PipelineStats> {
        while self.step(out)?.is_some() {}
        Ok(self.stats)
    }

    fn window_scored(&mut self, score: f32, out: &mut impl FnMut(Output<'_>)) -> Result<()> {
        let j = self.stats.windows;
        let end = self.origin + (self.context + j * self.window) as i64;
        let w = WindowScore {
            index: j,
            start_sample: u64::try_from(end - self.window as i64).unwrap_or(0),
            end: clock(end, self.sample_rate),
            score,
        };
        self.stats.windows += 1;
        out(Output::Window(&w));
        let Some((d, ev)) = self.detector.step(score)? else {
            return Ok(());
        };
        let decision = DecisionInfo {
            index: self.stats.decisions,
            window: j,
            start_sample: u64::try_from(end - (self.span_windows * self.window) as i64)
                .unwrap_or(0),
            end: w.end,
            mean: d.mean,
            positive: d.positive,
        };
        self.stats.decisions += 1;
        out(Output::Decision(&decision));
        let change = match (self.state, ev.map(|e| e.kind)) {
            (State::Stop(Reason::Starting), _) if d.positive => {
                Some((EventKind::Stop, Reason::Obstacle))
            }
            (State::Stop(Reason::Starting), _) => Some((EventKind::Clear, Reason::Starting)),
            (_, Some(EventKind::Stop)) => Some((EventKind::Stop, Reason::Obstacle)),
            (_, Some(EventKind::Clear)) => Some((EventKind::Clear, Reason::Obstacle)),
            (_, None) => None,
        };
        if let Some((kind, reason)) = change {
            self.state = match kind {
                EventKind::Stop => State::Stop(reason),
                EventKind::Clear => State::Clear,
            };
            match kind {
                EventKind::Stop => self.stats.stops += 1,
                EventKind::Clear => self.stats.clears += 1,
            }
            let e = Event {
                kind,
                reason,
                at: w.end,
                score: d.mean,
                decision: Some(decision),
            };
            out(Output::Event(&e));
        }
        Ok(())
    }

    fn tell_sink(&mut self, at: StreamTime) -> Result<()> {
        let res = match self.state {
            State::Clear => self.sink.resume(at.duration()),
            State::Stop(r) => self.sink.stop(&r.stop_reason(), at.duration()),
        };
        res.map_err(|e| RuntimeError::Sink {
            kind: e.kind(),
            message: e.to_string(),
        })
    }

    /// Enters `Stop(Fault(f))`, reports it, tells the sink, and gives back `err`.
    fn fault(
        &mut self,
        f: Fault,
        err: RuntimeError,
        out: &mut impl FnMut(Output<'_>),
    ) -> RuntimeError {
        self.ended = true;
        let reason = Reason::Fault(f);
        let at = StreamTime {
            sample: self.stats.samples,
            sample_rate: self.sample_rate,
        };
        if self.state != State::Stop(reason) {
            self.state = State::Stop(reason);
            self.stats.stops += 1;
            let e = Event {
                kind: EventKind::Stop,
                reason,
                at,
                score: f64::NAN,
                decision: None,
            };
            out(Output::Event(&e));
        }
        // The original error matters more than a failing sink; a sink error here
        // cannot be reported better than by the error returned.
        let _ = self.tell_sink(at);
        err
    }

    fn end(&mut self) -> Result<Option<BlockInfo>> {
        if self.stats.samples == 0 {
            return Err(RuntimeError::Empty(
                "the stream ended before its first sample: nothing was monitored".into(),
            ));
        }
        if self.stats.windows == 0 {
            let need = self.origin.max(0) as u64 + self.context;
            return Err(RuntimeError::Empty(format!(
                "the stream ended after {} samples, before the first window score \
                 ({need} samples are needed): nothing was monitored",
                self.stats.samples
            )));
        }
        Ok(None)
    }
}
