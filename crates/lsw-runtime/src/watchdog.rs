//! See [`Watchdog`]: its documentation is this module's.
use std::fmt;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use lsw_dsp::frontend::{FrontEnd, FrontEndConfig};
use lsw_dsp::Complex32;
use serde::{Deserialize, Serialize};

use crate::error::{Result, RuntimeError};
use crate::event::Fault;

/// Largest accepted chunk, seconds.
const MAX_CHECK_S: f64 = 0.05;
/// Largest accepted wall-clock limit or hold, seconds.
const MAX_LIMIT_S: f64 = 3600.0;

/// Calibration margins (see [`WatchdogCalibrator::finish`]).
const CARRIER_LOW_MARGIN: f64 = 4.0;
const CARRIER_HIGH_MARGIN: f64 = 4.0;
const DISCONNECT_MARGIN: f64 = 1000.0;
const DC_MARGIN: f64 = 3.0;
const DC_FLOOR: f64 = 0.01;

/// The watchdog's thresholds (see [`Watchdog`] for what each one checks).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WatchdogConfig {
    /// Whether the watchdog runs at all (default true; turning it off leaves only the
    /// recorder's own errors as faults).
    pub enabled: bool,
    /// Length of a signal-check chunk, s (default 0.005; at most 0.05).
    pub check_s: f64,
    /// Lowest healthy carrier RMS `|z|` over a chunk, full scale (default 1e-3).
    pub carrier_min_rms: f64,
    /// Highest healthy carrier RMS, full scale (default 1.0: off).
    pub carrier_max_rms: f64,
    /// Lowest healthy standard deviation of the raw input over a chunk (default 1e-6).
    pub disconnect_rms: f64,
    /// A sample at or beyond this magnitude counts as clipped (default 0.999).
    pub clip_level: f64,
    /// Clipped samples in one chunk that make a fault (default 3; at least 1).
    pub clip_samples: u32,
    /// The healthy DC level of the raw input (default 0).
    pub dc_center: f64,
    /// Largest healthy deviation of a chunk's mean from `dc_center` (default 0.05).
    pub dc_max: f64,
    /// Longest wall-clock time between blocks, s (default 0.04; `None`: not checked).
    pub stall_s: Option<f64>,
    /// Longest wall-clock time from a block's arrival to the end of its processing, s
    /// (default 0.05; `None`: not checked).
    pub deadline_s: Option<f64>,
    /// Healthy time before a fault stop may clear, s (default 0.5).
    pub clear_after_s: f64,
    /// Longest gap of dropped samples that is bridged (zero-filled, with a
    /// `dropped-blocks` fault), s (default 1); a longer gap ends the stream with an
    /// error.
    pub max_gap_s: f64,
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            check_s: 0.005,
            carrier_min_rms: 1e-3,
            carrier_max_rms: 1.0,
            disconnect_rms: 1e-6,
            clip_level: 0.999,
            clip_samples: 3,
            dc_center: 0.0,
            dc_max: 0.05,
            stall_s: Some(0.04),
            deadline_s: Some(0.05),
            clear_after_s: 0.5,
            max_gap_s: 1.0,
        }
    }
}

impl WatchdogConfig {
    /// The watchdog switched off.
    pub fn disabled() -> Self {
        Self {
            enabled: false,
            ..Self::default()
        }
    }

    /// The same thresholds without the wall-clock checks (stall, deadline): for runs
    /// over files, whose pace is the machine's, not the sensor's.
    pub fn without_wall_clock(mut self) -> Self {
        self.stall_s = None;
        self.deadline_s = None;
        self
    }

    /// Checks every field.
    ///
    /// # Errors
    /// [`RuntimeError::InvalidParameter`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        let pos = |name: &'static str, v: f64, max: f64| -> Result<()> {
            if v.is_finite() && v > 0.0 && v <= max {
                Ok(())
            } else {
                Err(RuntimeError::invalid(
                    name,
                    v,
                    format!("must lie in (0, {max}]"),
                ))
            }
        };
        pos("check_s", self.check_s, MAX_CHECK_S)?;
        pos("carrier_min_rms", self.carrier_min_rms, 1.0)?;
        pos("carrier_max_rms", self.carrier_max_rms, 2.0)?;
        if self.carrier_max_rms <= self.carrier_min_rms {
            return Err(RuntimeError::invalid(
                "carrier_max_rms",
                self.carrier_max_rms,
                "must exceed carrier_min_rms",
            ));
        }
        pos("disconnect_rms", self.disconnect_rms, 1.0)?;
        pos("clip_level", self.clip_level, 1.0)?;
        if self.clip_samples == 0 {
            return Err(RuntimeError::invalid(
                "clip_samples",
                0.0,
                "must be at least 1",
            ));
        }
        if !(self.dc_center.is_finite() && self.dc_center.abs() < 1.0) {
            return Err(RuntimeError::invalid(
                "dc_center",
                self.dc_center,
                "must lie in (-1, 1)",
            ));
        }
        pos("dc_max", self.dc_max, 2.0)?;
        if let Some(s) = self.stall_s {
            pos("stall_s", s, MAX_LIMIT_S)?;
        }
        if let Some(s) = self.deadline_s {
            pos("deadline_s", s, MAX_LIMIT_S)?;
        }
        if !(self.clear_after_s.is_finite() && (0.0..=MAX_LIMIT_S).contains(&self.clear_after_s)) {
            return Err(RuntimeError::invalid(
                "clear_after_s",
                self.clear_after_s,
                format!("must lie in [0, {MAX_LIMIT_S}]"),
            ));
        }
        pos("max_gap_s", self.max_gap_s, MAX_LIMIT_S)?;
        Ok(())
    }
}

/// A source of wall-clock time for the stall and deadline checks.
pub trait Clock: fmt::Debug + Send {
    /// Time since an arbitrary, fixed origin; never decreases.
    fn now(&self) -> Duration;
}

/// The operating system's monotonic clock ([`Instant`]).
#[derive(Debug, Clone, Copy)]
pub struct MonotonicClock {
    origin: Instant,
}

impl MonotonicClock {
    /// A clock whose origin is now.
    pub fn new() -> Self {
        Self {
            origin: Instant::now(),
        }
    }
}

impl Default for MonotonicClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for MonotonicClock {
    fn now(&self) -> Duration {
        self.origin.elapsed()
    }
}

/// A clock that moves only when told: for tests and fault injection. Clones share the
/// same time.
#[derive(Debug, Clone, Default)]
pub struct ManualClock {
    nanos: Arc<AtomicU64>,
}

impl ManualClock {
    /// A clock at 0.
    pub fn new() -> Self {
        Self::default()
    }

    /// Moves the clock forward by `d`.
    pub fn advance(&self, d: Duration) {
        let n = u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
        self.nanos.fetch_add(n, Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Duration {
        Duration::from_nanos(self.nanos.load(Ordering::SeqCst))
    }
}

/// How often each fault was seen (every detection, latched or not).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct FaultCounts {
    /// `fault:non-finite` chunks.
    pub non_finite: u64,
    /// `fault:disconnect` chunks.
    pub disconnect: u64,
    /// `fault:clipping` chunks.
    pub clipping: u64,
    /// `fault:dc-drift` chunks.
    pub dc_drift: u64,
    /// `fault:carrier-loss` chunks.
    pub carrier_loss: u64,
    /// `fault:carrier-high` chunks.
    pub carrier_high: u64,
    /// `fault:dropped-blocks` gaps, repeats and overruns.
    pub dropped_blocks: u64,
    /// `fault:stall` detections.
    pub stall: u64,
    /// `fault:deadline` overruns.
    pub deadline: u64,
    /// Any other fault (recorder, processing, sink).
    pub other: u64,
}

impl FaultCounts {
    fn add(&mut self, f: Fault) {
        let c = match f {
            Fault::NonFinite => &mut self.non_finite,
            Fault::Disconnect => &mut self.disconnect,
            Fault::Clipping => &mut self.clipping,
            Fault::DcDrift => &mut self.dc_drift,
            Fault::CarrierLoss => &mut self.carrier_loss,
            Fault::CarrierHigh => &mut self.carrier_high,
            Fault::DroppedBlocks => &mut self.dropped_blocks,
            Fault::Stall => &mut self.stall,
            Fault::Deadline => &mut self.deadline,
            Fault::Recorder | Fault::Processing | Fault::Sink => &mut self.other,
        };
        *c += 1;
    }

    /// All detections together.
    pub fn total(&self) -> u64 {
        self.non_finite
            + self.disconnect
            + self.clipping
            + self.dc_drift
            + self.carrier_loss
            + self.carrier_high
            + self.dropped_blocks
            + self.stall
            + self.deadline
            + self.other
    }
}

/// Per-chunk statistics of the raw input.
#[derive(Debug, Clone, Copy, Default)]
struct RawChunk {
    n: u32,
    sum: f64,
    sumsq: f64,
    clipped: u32,
    /// Of those, at the positive rail.
    clipped_pos: u32,
    non_finite: u32,
}

/// The signal-health watchdog: the checks that turn a broken sensing chain into a stop.
///
/// A proximity sensor that fails silently is worse than none: a detached transmitter
/// or a disconnected receiver produces no obstacle scores, so without these checks the
/// arm would keep moving. [`Pipeline`](crate::Pipeline) runs a [`Watchdog`] beside the
/// scorer on every sample it reads; each fault stops the robot with a reason that names
/// it, and the stop is **latched**: it clears only after the signal has been healthy
/// for [`WatchdogConfig::clear_after_s`] (0.5 s by default) *and* a detector decision
/// computed from healthy samples only says that nothing is near.
///
/// # The checks
///
/// The signal checks run on consecutive chunks of [`WatchdogConfig::check_s`] (5 ms)
/// on the recorder's sample clock, aligned to multiples of the chunk length (so the
/// result does not depend on how the stream is split into blocks). A fault is reported
/// at the end of the first chunk that shows it, so a fault that starts at sample `f`
/// is reported by sample `f + 2·check` (10 ms at the defaults), well inside the 50 ms
/// response time.
///
/// | fault | token | what is measured | default threshold |
/// |---|---|---|---|
/// | NaN or ±∞ samples | `fault:non-finite` | any non-finite sample in a chunk (it is replaced by 0 before filtering) | one sample |
/// | receiver disconnected | `fault:disconnect` | the chunk's standard deviation (raw input) | below [`disconnect_rms`](WatchdogConfig::disconnect_rms), 1e-6 |
/// | clipping | `fault:clipping` | samples with `\|x\| ≥ clip_level` in a chunk | [`clip_samples`](WatchdogConfig::clip_samples) = 3 at 0.999 of full scale |
/// | DC offset drift | `fault:dc-drift` | the chunk's mean minus [`dc_center`](WatchdogConfig::dc_center) | beyond ±[`dc_max`](WatchdogConfig::dc_max), 0.05 |
/// | transmitter detached, amplifier off | `fault:carrier-loss` | the RMS of the analytic carrier `\|z\|` (after the band-pass) over a chunk | below [`carrier_min_rms`](WatchdogConfig::carrier_min_rms), 1e-3 |
/// | carrier too strong | `fault:carrier-high` | the same | above [`carrier_max_rms`](WatchdogConfig::carrier_max_rms), 1.0 |
/// | dropped or repeated blocks | `fault:dropped-blocks` | [`BlockInfo`](lsw_hw::BlockInfo) sequence and sample-clock gaps, recorder overruns | any |
/// | stalled stream | `fault:stall` | wall-clock time between blocks (or a recorder time-out) | [`stall_s`](WatchdogConfig::stall_s), 40 ms |
/// | compute deadline | `fault:deadline` | wall-clock time from a block's arrival to the end of its processing | [`deadline_s`](WatchdogConfig::deadline_s), 50 ms |
///
/// When one chunk shows several, the first of non-finite, disconnect, clipping at both
/// rails, DC drift, clipping at one rail names the fault (an offset that drives the
/// signal into one rail is a DC drift); the raw checks of a chunk come before its
/// carrier check.
///
/// The defaults are deliberately wide, so an uncalibrated watchdog never stops a
/// healthy sensor; [`WatchdogCalibrator`] derives tight thresholds from healthy
/// recordings (`aurasense calibrate` reports them, `aurasense train` stores them in the
/// model folder as `watchdog.json`). The two wall-clock checks run on a [`Clock`]
/// ([`MonotonicClock`] by default, [`ManualClock`] in tests); offline runs over files
/// ([`crate::offline`]) switch them off, so their output does not depend on the
/// machine's load.
///
/// Only the first fault of a latched stop names it: a second fault while stopped is
/// counted ([`Watchdog::counts`]) and extends the stop, but does not change the reason.
///
/// The watchdog's state; [`crate::Pipeline`] owns one.
///
/// It allocates nothing after [`Watchdog::new`].
#[derive(Debug, Clone)]
pub struct Watchdog {
    cfg: WatchdogConfig,
    check_len: u64,
    clear_after: u64,
    /// Input sample of analytic output 0.
    origin: i64,
    raw_pos: u64,
    raw: RawChunk,
    /// Input-clock index of the next analytic sample.
    z_pos: i64,
    z_n: u32,
    z_sumsq: f64,
    latched: Option<Fault>,
    /// One past the last faulty sample of the latched fault (input clock).
    fault_end: u64,
    counts: FaultCounts,
}

impl Watchdog {
    /// A watchdog for a stream at `sample_rate` Hz whose analytic output 0 describes
    /// input sample `origin` ([`FrontEnd::origin_samples`]).
    ///
    /// # Errors
    /// [`RuntimeError::InvalidParameter`] for a bad config or a zero rate.
    pub fn new(cfg: &WatchdogConfig, sample_rate: u32, origin: i64) -> Result<Self> {
        cfg.validate()?;
        if sample_rate == 0 {
            return Err(RuntimeError::invalid(
                "sample_rate",
                0.0,
                "must be positive",
            ));
        }
        let fs = f64::from(sample_rate);
        Ok(Self {
            check_len: ((cfg.check_s * fs).round() as u64).max(1),
            clear_after: (cfg.clear_after_s * fs).round() as u64,
            cfg: cfg.clone(),
            origin,
            raw_pos: 0,
            raw: RawChunk::default(),
            z_pos: origin,
            z_n: 0,
            z_sumsq: 0.0,
            latched: None,
            fault_end: 0,
            counts: FaultCounts::default(),
        })
    }

    /// The thresholds.
    pub fn config(&self) -> &WatchdogConfig {
        &self.cfg
    }

    /// Samples per signal-check chunk.
    pub fn check_len(&self) -> u64 {
        self.check_len
    }

    /// Every fault seen so far.
    pub fn counts(&self) -> FaultCounts {
        self.counts
    }

    /// The latched fault, if the stop it causes is still held at input sample `now`.
    pub fn holding(&self, now: u64) -> Option<Fault> {
        self.latched
            .filter(|_| now < self.fault_end.saturating_add(self.clear_after))
    }

    /// The latched fault, even if its hold has run out (until [`Watchdog::release`]).
    pub fn latched(&self) -> Option<Fault> {
        self.latched
    }

    /// One past the last faulty sample of the latched fault.
    pub fn fault_end(&self) -> u64 {
        self.fault_end
    }

    /// Forgets the latched fault (the pipeline calls it when it clears the stop).
    pub fn release(&mut self) {
        self.latched = None;
    }

    /// Records a fault whose faulty samples end (exclusive) at `end_sample`; returns
    /// whether it starts a new latched stop (`false`: a stop was latched already).
    pub fn report(&mut self, fault: Fault, end_sample: u64) -> bool {
        self.counts.add(fault);
        self.fault_end = self.fault_end.max(end_sample);
        if self.latched.is_some() {
            return false;
        }
        self.latched = Some(fault);
        true
    }

    /// Checks the raw samples `x`, which start at input sample `first_sample` and
    /// follow the previous call's samples; non-finite samples are replaced by 0 in
    /// place. `on_fault(fault, at_sample)` hears each fault at the end of the chunk
    /// that shows it.
    pub fn check_raw(
        &mut self,
        first_sample: u64,
        x: &mut [f32],
        on_fault: &mut impl FnMut(Fault, u64),
    ) {
        if !self.cfg.enabled {
            for v in x.iter_mut().filter(|v| !v.is_finite()) {
                *v = 0.0;
            }
            return;
        }
        if first_sample != self.raw_pos {
            // a gap (zero-filled elsewhere) or a restart: start a fresh chunk here
            self.raw = RawChunk::default();
            self.raw_pos = first_sample;
        }
        let clip = self.cfg.clip_level as f32;
        let mut i = 0;
        while i < x.len() {
            let to_boundary = self.check_len - self.raw_pos % self.check_len;
            let n = (x.len() - i).min(usize::try_from(to_boundary).unwrap_or(usize::MAX));
            for v in &mut x[i..i + n] {
                if !v.is_finite() {
                    self.raw.non_finite += 1;
                    *v = 0.0;
                    continue;
                }
                if v.abs() >= clip {
                    self.raw.clipped += 1;
                    if *v > 0.0 {
                        self.raw.clipped_pos += 1;
                    }
                }
                let d = f64::from(*v);
                self.raw.sum += d;
                self.raw.sumsq += d * d;
            }
            self.raw.n += n as u32;
            self.raw_pos += n as u64;
            i += n;
            if self.raw_pos.is_multiple_of(self.check_len) {
                let c = std::mem::take(&mut self.raw);
                if let Some(f) = self.judge_raw(&c) {
                    on_fault(f, self.raw_pos);
                }
            }
        }
    }

    fn judge_raw(&self, c: &RawChunk) -> Option<Fault> {
        if c.non_finite > 0 {
            return Some(Fault::NonFinite);
        }
        // a chunk cut short by a gap says too little about level and offset
        let full = u64::from(c.n) == self.check_len;
        let finite = f64::from(c.n);
        if full && finite > 0.0 {
            let mean = c.sum / finite;
            let var = (c.sumsq / finite - mean * mean).max(0.0);
            if var.sqrt() < self.cfg.disconnect_rms {
                return Some(Fault::Disconnect);
            }
            // clipping at both rails is an overdrive; at one rail with the mean off, an
            // offset that pushes the signal into that rail: named for its cause
            let clipping = c.clipped >= self.cfg.clip_samples;
            let both_rails = c.clipped_pos > 0 && c.clipped_pos < c.clipped;
            if clipping && both_rails {
                return Some(Fault::Clipping);
            }
            if (mean - self.cfg.dc_center).abs() > self.cfg.dc_max {
                return Some(Fault::DcDrift);
            }
            if clipping {
                return Some(Fault::Clipping);
            }
        } else if c.clipped >= self.cfg.clip_samples {
            return Some(Fault::Clipping);
        }
        None
    }

    /// Checks the analytic samples `z` that follow the previous call's (the front
    /// end's aligned output); `on_fault` as in [`Watchdog::check_raw`].
    pub fn check_analytic(&mut self, z: &[Complex32], on_fault: &mut impl FnMut(Fault, u64)) {
        if !self.cfg.enabled {
            return;
        }
        let len = self.check_len as i64;
        let mut i = 0;
        while i < z.len() {
            let to_boundary = len - self.z_pos.rem_euclid(len);
            let n = (z.len() - i).min(usize::try_from(to_boundary).unwrap_or(usize::MAX));
            for c in &z[i..i + n] {
                self.z_sumsq += f64::from(c.norm_sqr());
            }
            self.z_n += n as u32;
            self.z_pos += n as i64;
            i += n;
            if self.z_pos.rem_euclid(len) == 0 {
                let full = i64::from(self.z_n) == len;
                let rms = (self.z_sumsq / f64::from(self.z_n.max(1))).sqrt();
                self.z_n = 0;
                self.z_sumsq = 0.0;
                let at = u64::try_from(self.z_pos).unwrap_or(0);
                if full && rms < self.cfg.carrier_min_rms {
                    on_fault(Fault::CarrierLoss, at);
                } else if full && rms > self.cfg.carrier_max_rms {
                    on_fault(Fault::CarrierHigh, at);
                }
            }
        }
    }

    /// Analytic samples until the end of the current carrier-check chunk (at least 1).
    pub fn analytic_to_boundary(&self) -> usize {
        let len = self.check_len as i64;
        usize::try_from(len - self.z_pos.rem_euclid(len)).unwrap_or(1)
    }

    /// Moves the analytic clock over `n` samples that were bridged (zero-filled) after
    /// a gap, so they are not judged as a carrier loss.
    pub fn skip_analytic(&mut self, n: u64) {
        self.z_pos += i64::try_from(n).unwrap_or(i64::MAX / 2);
        self.z_n = 0;
        self.z_sumsq = 0.0;
    }

    /// The input sample of analytic output 0.
    pub fn origin(&self) -> i64 {
        self.origin
    }
}

/// What a healthy recording looked like, chunk by chunk (see [`WatchdogCalibrator`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct HealthStats {
    /// Chunks measured.
    pub chunks: u64,
    /// Lowest carrier RMS `|z|` of a chunk.
    pub carrier_rms_min: f64,
    /// Highest carrier RMS of a chunk.
    pub carrier_rms_max: f64,
    /// Lowest standard deviation of the raw input over a chunk.
    pub raw_std_min: f64,
    /// Mean of the chunk means (the DC level).
    pub dc_mean: f64,
    /// Largest deviation of a chunk mean from `dc_mean`.
    pub dc_dev_max: f64,
    /// Most clipped samples (at the default clip level) in one chunk.
    pub clipped_max: u32,
    /// Largest `|x|` seen.
    pub peak: f64,
}

/// Derives watchdog thresholds from healthy recordings.
///
/// ```
/// use lsw_runtime::{FrontEndConfig, WatchdogCalibrator};
/// let fe = FrontEndConfig::for_signal(96_000.0, 19_000.0);
/// let x: Vec<f32> = (0..96_000)
///     .map(|i| (0.2 * (std::f64::consts::TAU * 19_000.0 * i as f64 / 96_000.0).sin()) as f32)
///     .collect();
/// let mut cal = WatchdogCalibrator::new(&fe, 0.005)?;
/// cal.add(&x)?;
/// let (stats, cfg) = cal.finish()?;
/// assert!((stats.carrier_rms_min - 0.2).abs() < 0.01);
/// assert!((cfg.carrier_min_rms - 0.05).abs() < 0.01); // a quarter of the lowest level
/// # Ok::<(), lsw_runtime::RuntimeError>(())
/// ```
#[derive(Debug, Clone)]
pub struct WatchdogCalibrator {
    front_end: FrontEndConfig,
    check_s: f64,
    carrier: Vec<f64>,
    raw_std: Vec<f64>,
    means: Vec<f64>,
    clipped_max: u32,
    peak: f64,
}

impl WatchdogCalibrator {
    /// A calibrator for recordings through `front_end`, with chunks of `check_s`.
    ///
    /// # Errors
    /// [`RuntimeError::InvalidParameter`] for a chunk outside (0, 0.05] s, and the
    /// front end's own errors.
    pub fn new(front_end: &FrontEndConfig, check_s: f64) -> Result<Self> {
        WatchdogConfig {
            check_s,
            ..WatchdogConfig::default()
        }
        .validate()?;
        FrontEnd::new(front_end)?;
        Ok(Self {
            front_end: front_end.clone(),
            check_s,
            carrier: Vec::new(),
            raw_std: Vec::new(),
            means: Vec::new(),
            clipped_max: 0,
            peak: 0.0,
        })
    }

    /// Adds one healthy recording.
    ///
    /// # Errors
    /// [`RuntimeError::Dsp`] for non-finite samples (a healthy recording has none);
    /// [`RuntimeError::Empty`] for a recording shorter than two chunks after the
    /// front end's warm-up.
    pub fn add(&mut self, x: &[f32]) -> Result<()> {
        let z = FrontEnd::analytic(&self.front_end, x)?;
        let fs = self.front_end.sample_rate;
        let len = ((self.check_s * fs).round() as usize).max(1);
        if z.len() < 2 * len {
            return Err(RuntimeError::Empty(format!(
                "a calibration recording of {} samples is too short: it needs at least {} \
                 after the warm-up",
                x.len(),
                2 * len
            )));
        }
        for c in z.chunks_exact(len) {
            let ms = c.iter().map(|v| f64::from(v.norm_sqr())).sum::<f64>() / len as f64;
            self.carrier.push(ms.sqrt());
        }
        let clip = WatchdogConfig::default().clip_level as f32;
        for c in x.chunks_exact(len) {
            let n = len as f64;
            let mean = c.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
            let var = c
                .iter()
                .map(|&v| (f64::from(v) - mean).powi(2))
                .sum::<f64>()
                / n;
            self.raw_std.push(var.sqrt());
            self.means.push(mean);
            let clipped = c.iter().filter(|v| v.abs() >= clip).count() as u32;
            self.clipped_max = self.clipped_max.max(clipped);
            for &v in c {
                self.peak = self.peak.max(f64::from(v.abs()));
            }
        }
        Ok(())
    }

    /// The statistics and the thresholds they give: carrier band from a quarter of the
    /// lowest to four times the highest chunk level (at most 1.0), disconnect at a
    /// thousandth of the lowest chunk deviation, DC centred on the mean level with three
    /// times the largest healthy deviation (at least 0.01), clipping at the default
    /// level but above the most clipped samples seen; the wall-clock limits, the hold
    /// and the gap bridge keep their defaults.
    ///
    /// # Errors
    /// [`RuntimeError::Empty`] when no recording was added;
    /// [`RuntimeError::InvalidParameter`] when the recordings give no usable band
    /// (e.g. silence: no carrier at all).
    pub fn finish(&self) -> Result<(HealthStats, WatchdogConfig)> {
        if self.carrier.is_empty() {
            return Err(RuntimeError::Empty(
                "no healthy recording to calibrate the watchdog from".into(),
            ));
        }
        let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        let dc_mean = self.means.iter().sum::<f64>() / self.means.len() as f64;
        let dc_dev_max = self
            .means
            .iter()
            .map(|m| (m - dc_mean).abs())
            .fold(0.0, f64::max);
        let stats = HealthStats {
            chunks: self.carrier.len() as u64,
            carrier_rms_min: min(&self.carrier),
            carrier_rms_max: max(&self.carrier),
            raw_std_min: min(&self.raw_std),
            dc_mean,
            dc_dev_max,
            clipped_max: self.clipped_max,
            peak: self.peak,
        };
        let cfg = WatchdogConfig {
            check_s: self.check_s,
            carrier_min_rms: stats.carrier_rms_min / CARRIER_LOW_MARGIN,
            carrier_max_rms: (stats.carrier_rms_max * CARRIER_HIGH_MARGIN).min(1.0),
            disconnect_rms: (stats.raw_std_min / DISCONNECT_MARGIN).max(1e-9),
            clip_samples: (stats.clipped_max + 1).max(WatchdogConfig::default().clip_samples),
            dc_center: dc_mean,
            dc_max: (stats.dc_dev_max * DC_MARGIN).max(DC_FLOOR),
            ..WatchdogConfig::default()
        };
        cfg.validate().map_err(|e| {
            RuntimeError::invalid(
                "calibration",
                stats.carrier_rms_min,
                format!(
                    "the healthy recordings give no usable watchdog thresholds ({e}); \
                     is the carrier on?"
                ),
            )
        })?;
        Ok((stats, cfg))
    }
}
