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
//! Every output is placed on the recorder's sample clock ([`StreamTime`](lsw_core::StreamTime)): window `j`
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
//! re-arm rules) drive it.
//!
//! # Faults
//!
//! The [`Watchdog`](crate::watchdog) checks every sample beside the scorer (carrier
//! level, disconnect, clipping, NaN, DC drift), the block sequence (dropped or
//! repeated blocks) and, on the wall clock, stalls and compute deadlines. A fault
//! stops at once with `Stop(Fault(..))` (an [`Output::Event`] at the end of the
//! samples that showed it, and the sink), and the stop is latched: it clears only
//! after [`WatchdogConfig::clear_after_s`](crate::WatchdogConfig::clear_after_s) of
//! healthy signal and a negative decision whose whole input (its windows and their
//! normalisation context) lies after the fault. The stream goes on through such
//! faults: NaN samples are replaced by zeros, a gap of dropped samples up to
//! [`WatchdogConfig::max_gap_s`](crate::WatchdogConfig::max_gap_s) is zero-filled
//! (so the time base stays true), a repeated block is skipped, and a recorder
//! time-out or overrun ([`ErrorKind::is_retryable`](lsw_core::ErrorKind::is_retryable))
//! returns [`Step::Missed`]. What cannot be recovered from (a recorder that went
//! away or failed otherwise, a longer gap, a processing or sink error) also stops
//! the sink first, then ends the stream with the error.
//!
//! The sink is told the **current state after every block** (`stop` while stopped,
//! `resume` while clear): a heartbeat link ([`crate::UdpHeartbeat`]) sends that as its
//! beat, so a stalled pipeline falls silent and the robot side stops. A sink that wants
//! only changes looks at [`Output::Event`]s instead, or wraps itself in
//! [`lsw_hw::StopLatch`].
//!
//! # Cost
//!
//! All buffers are allocated in [`Pipeline::new`]; `step` allocates nothing (the
//! watchdog included): the scorer runs lsw-nn's candle-free
//! [`Engine`](lsw_nn::engine::Engine) on a preallocated workspace (its GEMM allocates a
//! packing buffer once per thread, on the first call). The result for any `block_len`
//! is the same (windows, decisions and events are identical; property-tested).

use lsw_core::{ErrorKind, StreamTime};
use lsw_detect::{DetectorConfig, MeanDetector};
use lsw_dsp::frontend::FrontEnd;
use lsw_dsp::Complex32;
use lsw_hw::{BlockInfo, Error as _, Recorder, StopSink};
use lsw_nn::engine::Precision;
use lsw_nn::StreamScorer;

use crate::own::OwnClearance;
use serde::{Deserialize, Serialize};

use crate::error::{Result, RuntimeError};
use crate::event::{DecisionInfo, Event, EventKind, Fault, Output, Reason, State, WindowScore};
use crate::model::Model;
use crate::watchdog::{Clock, FaultCounts, MonotonicClock, Watchdog, WatchdogConfig};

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
    /// The watchdog; `None` (the default) takes the model's calibrated one
    /// (`watchdog.json`), or [`WatchdogConfig::default`] for a model without one.
    pub watchdog: Option<WatchdogConfig>,
    /// The CNN's forward pass: [`Precision::F32`] (the default) or [`Precision::Int8`],
    /// which needs the model's int8 calibration (`int8.json`, see
    /// [`Model::calibrate_int8`]).
    pub precision: Precision,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self {
            block_len: DEFAULT_BLOCK_LEN,
            max_batch: lsw_nn::DEFAULT_MAX_BATCH,
            detector: None,
            watchdog: None,
            precision: Precision::F32,
        }
    }
}

impl PipelineConfig {
    /// The detector a pipeline with this config runs for `model`: this config's, else
    /// the model's.
    pub fn detector_for<'a>(&'a self, model: &'a Model) -> &'a DetectorConfig {
        self.detector.as_ref().unwrap_or(&model.detector().detector)
    }

    /// The same config for a run over a file: the watchdog (this config's, else the
    /// model's, else the default) without its wall-clock checks, which would measure
    /// the machine's load rather than the sensor.
    pub fn for_files(mut self, model: &Model) -> Self {
        let wd = self
            .watchdog
            .take()
            .or_else(|| model.watchdog().cloned())
            .unwrap_or_default();
        self.watchdog = Some(wd.without_wall_clock());
        self
    }

    /// Checks every field.
    ///
    /// # Errors
    /// [`RuntimeError::InvalidParameter`] for a block of 0 or more than
    /// [`MAX_BLOCK_LEN`] samples, a batch of 0 or more than [`MAX_BATCH`], or the
    /// detector's and watchdog's own errors.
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
        if let Some(w) = &self.watchdog {
            w.validate()?;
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
    /// Samples lost by the recorder (zero-filled).
    pub dropped: u64,
    /// Fault stops (latched stops caused by a fault).
    pub fault_stops: u64,
}

/// What one [`Pipeline::step`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// A block was read and processed.
    Block(BlockInfo),
    /// No block this time: the recorder timed out or overran (a `stall` or
    /// `dropped-blocks` fault now holds the robot); call `step` again.
    Missed,
    /// The stream has ended.
    End,
}

impl Step {
    /// Whether the stream has ended.
    pub fn is_end(&self) -> bool {
        matches!(self, Step::End)
    }

    /// The block, if one was processed.
    pub fn block(&self) -> Option<&BlockInfo> {
        match self {
            Step::Block(b) => Some(b),
            _ => None,
        }
    }
}

/// The least own-link clearance of each window, gathered from the clearance of the
/// analytic samples as they are scored (the source is asked once per scored stretch),
/// in a ring of the windows a few blocks can touch. Window `j` covers analytic samples
/// `[start + j * window, start + (j + 1) * window)`.
#[derive(Debug)]
struct WindowMins {
    /// Analytic sample where window 0 starts (`context - window`).
    start: i64,
    window: usize,
    /// The window each slot holds (`u64::MAX`: none) and its least clearance so far.
    index: Vec<u64>,
    least: Vec<f64>,
}

impl WindowMins {
    /// A ring of `slots` windows (none: no clearance is kept).
    fn new(start: i64, window: usize, slots: usize) -> Self {
        Self {
            start,
            window: window.max(1),
            index: vec![u64::MAX; slots],
            least: vec![f64::INFINITY; slots],
        }
    }

    /// Takes the clearance of analytic samples `first, first + 1, ...`.
    fn add(&mut self, first: i64, clearance: &[f64]) {
        let slots = self.index.len() as u64;
        if slots == 0 {
            return;
        }
        let w = self.window as i64;
        let mut k = 0usize;
        while k < clearance.len() {
            let g = first + k as i64;
            if g < self.start {
                // warm-up samples before window 0
                k += usize::try_from(self.start - g)
                    .unwrap_or(usize::MAX)
                    .min(clearance.len() - k);
                continue;
            }
            let j = (g - self.start) / w;
            let next = self.start + (j + 1) * w; // first sample of window j + 1
            let end = usize::try_from(next - first)
                .unwrap_or(usize::MAX)
                .min(clearance.len());
            let least = clearance[k..end]
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            let j = j as u64;
            let slot = (j % slots) as usize;
            if self.index[slot] != j {
                self.index[slot] = j;
                self.least[slot] = f64::INFINITY;
            }
            self.least[slot] = self.least[slot].min(least);
            k = end;
        }
    }

    /// The least clearance of window `j`'s samples, and its slot freed; `None` when its
    /// samples were not seen (or were overwritten: the ring was too short).
    fn take(&mut self, j: u64) -> Option<f64> {
        let slots = self.index.len() as u64;
        if slots == 0 {
            return None;
        }
        let slot = (j % slots) as usize;
        if self.index[slot] != j {
            return None;
        }
        self.index[slot] = u64::MAX;
        Some(self.least[slot])
    }
}

/// The streaming pipeline (see the module docs).
#[derive(Debug)]
pub struct Pipeline<R, S> {
    recorder: R,
    sink: S,
    front: FrontEnd,
    scorer: StreamScorer,
    /// The own-link clearance, for a model with own-link channels or a detector with
    /// an own-link guard, its block buffer, and each window's least clearance.
    own: Option<Box<dyn OwnClearance>>,
    own_buf: Vec<f64>,
    own_mins: WindowMins,
    detector: MeanDetector,
    watchdog: Watchdog,
    clock: Box<dyn Clock>,
    sample_rate: u32,
    buf: Vec<f32>,
    zeros: Vec<f32>,
    z: Vec<Complex32>,
    probs: Vec<f32>,
    /// A block's faults: (analytic samples before it, fault, at sample). Sized in
    /// `new` for one raw and one carrier fault per check chunk of a block, so pushing
    /// never reallocates.
    pending: Vec<(usize, Fault, u64)>,
    /// What the robot is told.
    state: State,
    /// What the detector alone says (`Stop(Starting)`, `Clear` or `Stop(Obstacle)`).
    obstacle: State,
    stats: PipelineStats,
    /// Input sample of front-end output 0.
    origin: i64,
    context: u64,
    window: u64,
    span_windows: u64,
    /// The next sample expected from the recorder, and the next block number.
    next_sample: u64,
    next_sequence: u64,
    max_gap: u64,
    last_arrival: Option<std::time::Duration>,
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
        if model.config().needs_own() {
            return Err(RuntimeError::model(
                "",
                "the model's inputs include own-link channels: it needs the arm's own-link \
                 clearance beside the sound (Pipeline::with_own)",
            ));
        }
        if config.detector_for(model).own_guard.is_some() {
            return Err(RuntimeError::model(
                "",
                "the detector has an own-link guard: it needs the arm's own-link clearance \
                 beside the sound (Pipeline::with_own)",
            ));
        }
        Self::build(recorder, model, config, sink, None)
    }

    /// As [`Pipeline::new`], with the arm's own-link clearance as a second input (see
    /// [`crate::own`]): for a model whose inputs include own-link channels, or a
    /// detector with an own-link guard ([`lsw_detect::OwnGuard`]); every window's
    /// least clearance is reported ([`WindowScore::clearance_m`]). A failing `own`
    /// stops the robot with a processing fault, as a failing front end does.
    ///
    /// # Errors
    /// As [`Pipeline::new`].
    pub fn with_own(
        recorder: R,
        model: &Model,
        config: &PipelineConfig,
        sink: S,
        own: Box<dyn OwnClearance>,
    ) -> Result<Self> {
        Self::build(recorder, model, config, sink, Some(own))
    }

    fn build(
        recorder: R,
        model: &Model,
        config: &PipelineConfig,
        sink: S,
        own: Option<Box<dyn OwnClearance>>,
    ) -> Result<Self> {
        config.validate()?;
        let sample_rate = recorder.sample_rate();
        model.check_signal(f64::from(sample_rate), None)?;
        let front = FrontEnd::new(model.front_end())?;
        let scorer = match config.precision {
            Precision::F32 => StreamScorer::with_max_batch(model.weights(), config.max_batch)?,
            Precision::Int8 => {
                let calib = model.int8().ok_or_else(|| {
                    RuntimeError::model(
                        "",
                        "precision int8 needs the model's int8 calibration (int8.json): \
                         make it with `aurasense quantize`",
                    )
                })?;
                StreamScorer::int8(model.weights(), calib, config.max_batch)?
            }
        };
        let det_cfg = config.detector_for(model);
        let detector = MeanDetector::new(det_cfg)?;
        let wd_cfg = config
            .watchdog
            .clone()
            .or_else(|| model.watchdog().cloned())
            .unwrap_or_default();
        let origin = front.origin_samples();
        let watchdog = Watchdog::new(&wd_cfg, sample_rate, origin)?;
        let chunks = config.block_len / usize::try_from(watchdog.check_len()).unwrap_or(1).max(1);
        let pending = 2 * (chunks + 2);
        let cnn = model.config();
        let probs = vec![0.0; scorer.max_outputs(config.block_len)];
        Ok(Self {
            recorder,
            sink,
            origin,
            front,
            scorer,
            own_buf: if own.is_some() {
                vec![0.0; config.block_len]
            } else {
                Vec::new()
            },
            own_mins: WindowMins::new(
                cnn.context as i64 - cnn.window as i64,
                cnn.window,
                if own.is_some() {
                    2 * (config.block_len / cnn.window.max(1) + 2)
                } else {
                    0
                },
            ),
            own,
            detector,
            watchdog,
            clock: Box::new(MonotonicClock::new()),
            sample_rate,
            buf: vec![0.0; config.block_len],
            zeros: vec![0.0; config.block_len],
            z: vec![Complex32::default(); config.block_len],
            probs,
            // at most one raw and one carrier fault per check chunk
            pending: Vec::with_capacity(pending),
            state: State::Stop(Reason::Starting),
            obstacle: State::Stop(Reason::Starting),
            stats: PipelineStats::default(),
            context: cnn.context as u64,
            window: cnn.window as u64,
            span_windows: det_cfg.n_windows as u64,
            next_sample: 0,
            next_sequence: 0,
            max_gap: (wd_cfg.max_gap_s * f64::from(sample_rate)).round() as u64,
            last_arrival: None,
            ended: false,
        })
    }

    /// Uses `clock` for the wall-clock checks (stall, deadline) instead of the
    /// operating system's monotonic clock: a [`crate::ManualClock`] in tests.
    pub fn with_clock(mut self, clock: impl Clock + 'static) -> Self {
        self.clock = Box::new(clock);
        self
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// The precision of the CNN's forward pass.
    pub fn precision(&self) -> Precision {
        self.scorer.precision()
    }

    /// The CNN's GEMM kernel: for f32 `"avx512f"` (lsw-nn's own, where the CPU has
    /// AVX-512F) or `"faer"`; for int8 the kernel chosen by CPUID (`"amx"`,
    /// `"avx512-vnni"`, `"avx2"`, `"portable"`).
    pub fn kernel(&self) -> &'static str {
        self.scorer.kernel()
    }

    /// What has been processed so far.
    pub fn stats(&self) -> PipelineStats {
        self.stats
    }

    /// Every fault the watchdog has seen.
    pub fn fault_counts(&self) -> FaultCounts {
        self.watchdog.counts()
    }

    /// The watchdog's thresholds in use.
    pub fn watchdog_config(&self) -> &WatchdogConfig {
        self.watchdog.config()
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

    /// Reads and processes one block; every fault, window score, decision and event it
    /// causes goes to `out` (a block's signal faults before its windows), and then the
    /// sink hears the current state.
    ///
    /// # Errors
    /// - a recorder error that cannot be retried ([`RuntimeError::Recorder`]), a gap
    ///   longer than the watchdog bridges ([`RuntimeError::Dropped`]), a front-end or
    ///   scorer error: each first stops the sink with a fault reason, then ends the
    ///   stream;
    /// - [`RuntimeError::Empty`] at the end of a stream that gave no sample, or too
    ///   few for one window score;
    /// - [`RuntimeError::Sink`] when the sink fails.
    pub fn step(&mut self, out: &mut impl FnMut(Output<'_>)) -> Result<Step> {
        if self.ended {
            return Ok(Step::End);
        }
        let info = match self.recorder.read(&mut self.buf) {
            Ok(info) => info,
            Err(e) => return self.recorder_error(&e, out),
        };
        let arrival = self.clock.now();
        if info.is_end() {
            self.ended = true;
            return self.end().map(|()| Step::End);
        }
        self.stats.blocks += 1;
        if info.sample_rate != self.sample_rate {
            let err = RuntimeError::SampleRateMismatch {
                expected: f64::from(self.sample_rate),
                got: f64::from(info.sample_rate),
            };
            return Err(self.fatal(Fault::Recorder, err, out));
        }
        if let (Some(limit), Some(last)) = (self.watchdog.config().stall_s, self.last_arrival) {
            if arrival.saturating_sub(last).as_secs_f64() > limit {
                self.fault(Fault::Stall, info.first_sample, out);
            }
        }
        self.last_arrival = Some(arrival);
        let len = info.len.min(self.buf.len());
        // the block sequence: repeats are skipped, gaps bridged with zeros
        let repeated = info.first_sample < self.next_sample
            || (info.sequence < self.next_sequence && self.stats.blocks > 1);
        if repeated {
            self.next_sequence = self.next_sequence.max(info.sequence.saturating_add(1));
            self.fault(Fault::DroppedBlocks, self.next_sample, out);
            self.tell_sink(self.stream_time(self.next_sample))?;
            return Ok(Step::Block(info));
        }
        let gap = info.first_sample - self.next_sample;
        if gap > 0 || info.dropped > 0 || info.sequence > self.next_sequence {
            self.fault(Fault::DroppedBlocks, info.first_sample, out);
            if gap > self.max_gap {
                let err = RuntimeError::Dropped {
                    dropped: gap,
                    at_sample: info.first_sample,
                };
                return Err(self.fatal(Fault::DroppedBlocks, err, out));
            }
            self.bridge(gap, out)?;
        }
        self.next_sequence = info.sequence.saturating_add(1);
        self.next_sample = info.first_sample + len as u64;
        self.process_block(info.first_sample, len, out)?;
        self.stats.samples += len as u64;
        let at = self.stream_time(info.end_sample());
        self.tell_sink(at)?;
        if let Some(limit) = self.watchdog.config().deadline_s {
            if self.clock.now().saturating_sub(arrival).as_secs_f64() > limit
                && self.fault(Fault::Deadline, info.end_sample(), out)
            {
                self.tell_sink(at)?;
            }
        }
        Ok(Step::Block(info))
    }

    /// Runs [`Pipeline::step`] until the end of the stream.
    ///
    /// # Errors
    /// As [`Pipeline::step`].
    pub fn run(&mut self, out: &mut impl FnMut(Output<'_>)) -> Result<PipelineStats> {
        while !self.step(out)?.is_end() {}
        Ok(self.stats)
    }

    fn stream_time(&self, sample: u64) -> StreamTime {
        StreamTime {
            sample,
            sample_rate: self.sample_rate,
        }
    }

    /// The watchdog, front end and scorer over `self.buf[..len]` (input samples from
    /// `first`).
    ///
    /// Chunk by chunk (aligned on the sample clock) the watchdog checks (and sanitises)
    /// the raw samples, the front end filters them and the watchdog checks the carrier;
    /// each fault is noted with the analytic sample it follows. The scorer then runs
    /// over the block's analytic samples in as few calls as the faults allow (one, in
    /// a healthy block: batched), each fault taking effect between the windows before
    /// and after it. So faults and windows interleave the same for any block split.
    fn process_block(
        &mut self,
        first: u64,
        len: usize,
        out: &mut impl FnMut(Output<'_>),
    ) -> Result<()> {
        let check = usize::try_from(self.watchdog.check_len()).unwrap_or(usize::MAX);
        self.pending.clear();
        let mut off = 0;
        let mut k = 0;
        while off < len {
            let pos = first + off as u64;
            let to_boundary = check - usize::try_from(pos % check as u64).unwrap_or(0);
            let n = (len - off).min(to_boundary);
            let mut raw_fault = None;
            self.watchdog
                .check_raw(pos, &mut self.buf[off..off + n], &mut |f, at| {
                    raw_fault = Some((f, at));
                });
            let made = match self
                .front
                .process(&self.buf[off..off + n], &mut self.z[k..])
            {
                Ok(m) => m,
                Err(e) => return Err(self.fatal(Fault::Processing, e.into(), out)),
            };
            let mut i = k;
            while i < k + made {
                let m = (k + made - i).min(self.watchdog.analytic_to_boundary());
                let pending = &mut self.pending;
                self.watchdog
                    .check_analytic(&self.z[i..i + m], &mut |f, at| pending.push((i + m, f, at)));
                i += m;
            }
            k += made;
            if let Some((f, at)) = raw_fault {
                self.pending.push((k, f, at));
            }
            off += n;
        }
        let mut cursor = 0;
        for p in 0..self.pending.len() {
            let (zpos, f, at) = self.pending[p];
            if zpos > cursor {
                self.score(cursor, zpos - cursor, out)?;
                cursor = zpos;
            }
            self.fault(f, at, out);
        }
        if k > cursor {
            self.score(cursor, k - cursor, out)?;
        }
        Ok(())
    }

    /// Front end and scorer over `len` zeros (a bridged gap; the watchdog does not
    /// judge them).
    fn process_zeros(&mut self, len: usize, out: &mut impl FnMut(Output<'_>)) -> Result<()> {
        let k = match self.front.process(&self.zeros[..len], &mut self.z) {
            Ok(k) => k,
            Err(e) => return Err(self.fatal(Fault::Processing, e.into(), out)),
        };
        self.watchdog.skip_analytic(k as u64);
        self.score(0, k, out)
    }

    /// The scorer over `self.z[i..i + n]`, and the windows it finishes.
    fn score(&mut self, i: usize, n: usize, out: &mut impl FnMut(Output<'_>)) -> Result<()> {
        let scored = match &mut self.own {
            Some(own) => {
                // analytic sample g is input sample origin + g
                let first =
                    self.origin + i64::try_from(self.scorer.samples_seen()).unwrap_or(i64::MAX);
                let buf = &mut self.own_buf[..n];
                match own.fill(first, self.sample_rate, buf) {
                    Ok(()) => {
                        self.own_mins.add(first - self.origin, buf);
                        self.scorer
                            .process_with_own(&self.z[i..i + n], buf, &mut self.probs)
                    }
                    Err(reason) => {
                        let err = RuntimeError::invalid(
                            "own",
                            first as f64,
                            format!("own-link clearance: {reason}"),
                        );
                        return Err(self.fatal(Fault::Processing, err, out));
                    }
                }
            }
            None => self.scorer.process(&self.z[i..i + n], &mut self.probs),
        };
        let m = match scored {
            Ok(m) => m,
            Err(e) => return Err(self.fatal(Fault::Processing, e.into(), out)),
        };
        for j in 0..m {
            let score = self.probs[j];
            if let Err(e) = self.window_scored(score, out) {
                return Err(self.fatal(Fault::Processing, e, out));
            }
        }
        Ok(())
    }

    /// Zero-fills `gap` lost samples so the time base stays true.
    fn bridge(&mut self, gap: u64, out: &mut impl FnMut(Output<'_>)) -> Result<()> {
        let mut left = gap;
        while left > 0 {
            let n = usize::try_from(left)
                .unwrap_or(usize::MAX)
                .min(self.zeros.len());
            self.process_zeros(n, out)?;
            left -= n as u64;
        }
        self.stats.dropped += gap;
        self.stats.samples += gap;
        Ok(())
    }

    fn recorder_error<E: lsw_hw::Error>(
        &mut self,
        e: &E,
        out: &mut impl FnMut(Output<'_>),
    ) -> Result<Step> {
        let kind = e.kind();
        let at = self.next_sample;
        match kind {
            ErrorKind::Timeout => {
                self.fault(Fault::Stall, at, out);
            }
            ErrorKind::Overrun | ErrorKind::Dropout => {
                self.fault(Fault::DroppedBlocks, at, out);
            }
            _ => {
                let fault = if kind == ErrorKind::Disconnected {
                    Fault::Disconnect
                } else {
                    Fault::Recorder
                };
                let err = RuntimeError::Recorder {
                    kind,
                    message: e.to_string(),
                };
                return Err(self.fatal(fault, err, out));
            }
        }
        self.tell_sink(self.stream_time(at))?;
        Ok(Step::Missed)
    }

    fn window_scored(&mut self, score: f32, out: &mut impl FnMut(Output<'_>)) -> Result<()> {
        let j = self.stats.windows;
        let end = self.origin + (self.context + j * self.window) as i64;
        let clearance_m = if self.own.is_some() {
            let least = self.own_mins.take(j).ok_or_else(|| {
                RuntimeError::invalid(
                    "own",
                    j as f64,
                    "the own-link clearance of this window's samples was not seen",
                )
            })?;
            Some(least)
        } else {
            None
        };
        let w = WindowScore {
            index: j,
            start_sample: u64::try_from(end - self.window as i64).unwrap_or(0),
            end: clock(end, self.sample_rate),
            score,
            clearance_m,
        };
        self.stats.windows += 1;
        out(Output::Window(&w));
        let stepped = match clearance_m {
            Some(c) => self.detector.step_with_clearance(score, c)?,
            None => self.detector.step(score)?,
        };
        let Some((d, ev)) = stepped else {
            return Ok(());
        };
        let start = end - (self.span_windows * self.window) as i64;
        let decision = DecisionInfo {
            index: self.stats.decisions,
            window: j,
            start_sample: u64::try_from(start).unwrap_or(0),
            end: w.end,
            mean: d.mean,
            threshold: d.threshold,
            positive: d.positive,
        };
        self.stats.decisions += 1;
        out(Output::Decision(&decision));
        // what the detector alone says
        self.obstacle = match (self.obstacle, ev.map(|e| e.kind)) {
            (State::Stop(Reason::Starting), _) if d.positive => State::Stop(Reason::Obstacle),
            (State::Stop(Reason::Starting), _) => State::Clear,
            (_, Some(EventKind::Stop)) => State::Stop(Reason::Obstacle),
            (_, Some(EventKind::Clear)) => State::Clear,
            (s, None) => s,
        };
        // a fault holds until its hold has run out and this decision saw no faulty sample
        let target = match self.watchdog.latched() {
            Some(f) => {
                let input_start = start - self.context as i64 + self.window as i64;
                let clean = input_start >= self.watchdog.fault_end() as i64;
                if self.watchdog.holding(w.end.sample).is_some() || !clean {
                    State::Stop(Reason::Fault(f))
                } else if self.obstacle == State::Clear && d.positive {
                    // the detector's hold keeps it clear, but this decision is positive
                    State::Stop(Reason::Fault(f))
                } else {
                    self.watchdog.release();
                    self.obstacle
                }
            }
            None => self.obstacle,
        };
        if target != self.state {
            let (kind, reason) = match (target, self.state) {
                (State::Stop(r), _) => (EventKind::Stop, r),
                (State::Clear, State::Stop(r)) => (EventKind::Clear, r),
                (State::Clear, State::Clear) => return Ok(()),
            };
            self.state = target;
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

    /// Records a fault whose faulty samples end at `at`; enters `Stop(Fault(f))` with
    /// an event unless a fault stop is latched already. Returns whether it did.
    fn fault(&mut self, f: Fault, at: u64, out: &mut impl FnMut(Output<'_>)) -> bool {
        if !self.watchdog.report(f, at) {
            return false;
        }
        self.enter_fault(f, self.stream_time(at), out);
        true
    }

    /// `Stop(Fault(f))` with its event.
    fn enter_fault(&mut self, f: Fault, at: StreamTime, out: &mut impl FnMut(Output<'_>)) {
        let reason = Reason::Fault(f);
        self.state = State::Stop(reason);
        self.stats.stops += 1;
        self.stats.fault_stops += 1;
        let e = Event {
            kind: EventKind::Stop,
            reason,
            at,
            score: f64::NAN,
            decision: None,
        };
        out(Output::Event(&e));
    }

    /// A fault the stream cannot go on from: stops (with an event if the reason is
    /// new), tells the sink, ends the stream and gives back `err`.
    fn fatal(
        &mut self,
        f: Fault,
        err: RuntimeError,
        out: &mut impl FnMut(Output<'_>),
    ) -> RuntimeError {
        self.ended = true;
        let reason = Reason::Fault(f);
        let at = self.stream_time(self.next_sample.max(self.stats.samples));
        if self.state != State::Stop(reason) {
            self.watchdog.report(f, at.sample);
            self.enter_fault(f, at, out);
        }
        // The original error matters more than a failing sink; a sink error here
        // cannot be reported better than by the error returned.
        let _ = self.tell_sink(at);
        err
    }

    fn end(&mut self) -> Result<()> {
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
        Ok(())
    }
}
