//! Streaming detectors: per-window scores (or envelope samples) in, Stop / Clear events out.
//!
//! ```text
//!  score per 0.01 s ─► ring buffer of the last N = 30 ─► every hop (10 windows):
//!                                                      mean >= threshold ? ─► Stop / Clear
//! ```
//!
//! # Event semantics
//!
//! A detector is either [`DetectorState::Armed`] (clear) or [`DetectorState::Stopped`].
//! It starts armed and emits an [`Event`] only when the state changes: `Stop` at the
//! first positive decision while armed, `Clear` when the re-arm rule and the hold time
//! allow it (see [`crate::Rearm`]). Event times are *stream time*: the end of the last
//! input consumed, `index * period`, counted from the first input after construction or
//! [`Detector::reset`].
//!
//! # Mean computation
//!
//! Each score is stored once in a ring buffer; a decision needs only the `hop_windows`
//! new scores. The mean is summed in f64 in chronological order over the buffer at each
//! decision, so it is *exactly* the value [`window_mean`] gives for the same 30 scores:
//! it cannot drift however long the stream runs, and the streaming detector and the
//! offline evaluation ([`crate::evaluate`]) agree bit for bit. The cost is N additions
//! per hop (3 per window at the paper's settings) instead of 2 for a running sum.

use serde::{Deserialize, Serialize};

use crate::config::{DetectorConfig, Rearm};
use crate::error::{check_clearance, check_probabilities, DetectError, Result};

/// What changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// An obstacle is detected: stop the robot.
    Stop,
    /// The detector re-armed: the robot may move again.
    Clear,
}

/// A state change of a detector, in stream time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Stop or Clear.
    pub kind: EventKind,
    /// Number of inputs (score windows or envelope samples) consumed when it fired.
    pub index: u64,
    /// Stream time in seconds: `index * period`, the end of the last input consumed.
    pub time_s: f64,
    /// The detector's statistic at the decision (the mean score, or the CUSUM sum).
    pub statistic: f64,
}

/// One decision of a [`MeanDetector`] (every hop, once the buffer is full).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    /// Number of windows consumed at the decision; the mean covers windows
    /// `index - n_windows .. index`.
    pub index: u64,
    /// Stream time in seconds of the decision (end of the last window averaged).
    pub time_s: f64,
    /// The mean of the last `n_windows` scores.
    pub mean: f64,
    /// The threshold the decision was taken at: the config's, or its
    /// [`OwnGuard::threshold`](crate::OwnGuard::threshold) while the guard applied.
    pub threshold: f64,
    /// Whether `mean >= threshold`.
    pub positive: bool,
}

/// Whether a detector currently asks the robot to stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DetectorState {
    /// Nothing detected (or the stop was cleared).
    Armed,
    /// A Stop fired and has not been cleared.
    Stopped,
}

/// Where a detector's events go.
///
/// Implemented for `Vec<Event>` (reserve capacity up front to keep the hot path free of
/// allocation), for [`FnSink`] around a closure, and for [`EventCount`].
pub trait EventSink {
    /// Receives one event.
    fn event(&mut self, event: Event);
}

impl EventSink for Vec<Event> {
    fn event(&mut self, event: Event) {
        self.push(event);
    }
}

impl<S: EventSink + ?Sized> EventSink for &mut S {
    fn event(&mut self, event: Event) {
        (**self).event(event);
    }
}

/// An [`EventSink`] that calls a closure.
#[derive(Debug, Clone, Copy, Default)]
pub struct FnSink<F>(pub F);

impl<F: FnMut(Event)> EventSink for FnSink<F> {
    fn event(&mut self, event: Event) {
        (self.0)(event);
    }
}

/// An [`EventSink`] that only counts events and keeps the last one.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EventCount {
    /// Stop events seen.
    pub stops: u64,
    /// Clear events seen.
    pub clears: u64,
    /// The most recent event.
    pub last: Option<Event>,
}

impl EventSink for EventCount {
    fn event(&mut self, event: Event) {
        match event.kind {
            EventKind::Stop => self.stops += 1,
            EventKind::Clear => self.clears += 1,
        }
        self.last = Some(event);
    }
}

/// A streaming stop detector.
///
/// Implementations are built from a validated config, preallocate everything, and never
/// allocate in [`Detector::push`] or [`Detector::process`]. Splitting a stream into
/// blocks of any sizes gives the same events as one call. The trait is object safe, so a
/// caller can hold a `Box<dyn Detector>` and choose the CNN-score or the CUSUM detector
/// at run time.
pub trait Detector {
    /// Feeds one input (a window score, or an envelope sample); returns the event it
    /// caused, if any.
    ///
    /// # Errors
    /// The implementation's input checks (non-finite input is always an error); on error
    /// the input is not consumed and the state is unchanged.
    fn push(&mut self, x: f32) -> Result<Option<Event>>;

    /// Checks a block without consuming it.
    ///
    /// # Errors
    /// The error [`Detector::push`] would return for the first bad input.
    fn check_block(&self, input: &[f32]) -> Result<()>;

    /// Feeds a block; events go to `events` in order.
    ///
    /// The block is checked first ([`Detector::check_block`]): a block with a bad input
    /// is rejected whole, with nothing consumed.
    ///
    /// # Errors
    /// As [`Detector::check_block`].
    fn process(&mut self, input: &[f32], events: &mut dyn EventSink) -> Result<()> {
        self.check_block(input)?;
        for &x in input {
            if let Some(e) = self.push(x)? {
                events.event(e);
            }
        }
        Ok(())
    }

    /// Returns to the freshly constructed state (stream time 0, armed, empty history).
    fn reset(&mut self);

    /// The current state.
    fn state(&self) -> DetectorState;

    /// Inputs consumed since construction or the last reset.
    fn consumed(&self) -> u64;

    /// Duration of one input in seconds (the window length, or 1 / sample rate).
    fn period_s(&self) -> f64;
}

impl<D: Detector + ?Sized> Detector for &mut D {
    fn push(&mut self, x: f32) -> Result<Option<Event>> {
        (**self).push(x)
    }
    fn check_block(&self, input: &[f32]) -> Result<()> {
        (**self).check_block(input)
    }
    fn process(&mut self, input: &[f32], events: &mut dyn EventSink) -> Result<()> {
        (**self).process(input, events)
    }
    fn reset(&mut self) {
        (**self).reset();
    }
    fn state(&self) -> DetectorState {
        (**self).state()
    }
    fn consumed(&self) -> u64 {
        (**self).consumed()
    }
    fn period_s(&self) -> f64 {
        (**self).period_s()
    }
}

/// The mean of a run of window scores, summed in f64 in order.
///
/// This is the one definition of a 0.3 s window's score used by both the streaming
/// [`MeanDetector`] and the evaluation, so the two agree exactly. Returns NaN for an
/// empty slice.
pub fn window_mean(scores: &[f32]) -> f64 {
    let mut sum = 0.0f64;
    for &s in scores {
        sum += f64::from(s);
    }
    sum / scores.len() as f64
}

/// The internal stopped state: when the last positive decision was, and how many
/// consecutive "cool" decisions (below the clear level) have followed it.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Armed,
    Stopped { last_positive: u64, cool: u32 },
}

/// The paper's detector: the mean of the last N window scores, decided every hop.
///
/// Scores must be probabilities in `[0, 1]` (the classifier's sigmoid output). With an
/// own-link guard ([`DetectorConfig::own_guard`]) it also takes the arm's own-link
/// clearance beside every score ([`MeanDetector::step_with_clearance`],
/// [`MeanDetector::process_with_clearance`]).
///
/// ```
/// use lsw_detect::{Detector, DetectorConfig, EventKind, MeanDetector};
///
/// let mut det = MeanDetector::new(&DetectorConfig::default())?;
/// let mut events = Vec::with_capacity(8);
/// // 1 s of "nothing near", then 1 s of a confident obstacle, then nothing again.
/// let mut scores = vec![0.1f32; 100];
/// scores.extend(vec![0.95f32; 100]);
/// scores.extend(vec![0.1f32; 100]);
/// det.process(&scores, &mut events)?;
/// assert_eq!(events.len(), 2);
/// assert_eq!(events[0].kind, EventKind::Stop);
/// // Decisions fall every 0.1 s. At 1.2 s the 0.3 s mean is (10 * 0.1 + 20 * 0.95) / 30
/// // = 0.667 < 0.717; at 1.3 s all 30 windows are 0.95: Stop, 130 windows consumed.
/// assert_eq!(events[0].index, 130);
/// assert_eq!(events[1].kind, EventKind::Clear);
/// # Ok::<(), lsw_detect::DetectError>(())
/// ```
#[derive(Debug, Clone)]
pub struct MeanDetector {
    config: DetectorConfig,
    ring: Vec<f32>,
    /// The own-link clearance beside each score of `ring` (same slots), m; empty
    /// without an own-link guard.
    clearance: Vec<f64>,
    /// Next slot to write; when the ring is full it also holds the oldest score.
    head: usize,
    filled: usize,
    consumed: u64,
    next_decision: u64,
    hold_windows: u64,
    phase: Phase,
    last_decision: Option<Decision>,
}

impl MeanDetector {
    /// Builds a detector; allocates its ring buffer once.
    ///
    /// # Errors
    /// Whatever [`DetectorConfig::validate`] reports.
    pub fn new(config: &DetectorConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config: config.clone(),
            ring: vec![0.0; config.n_windows],
            clearance: if config.own_guard.is_some() {
                vec![f64::INFINITY; config.n_windows]
            } else {
                Vec::new()
            },
            head: 0,
            filled: 0,
            consumed: 0,
            next_decision: config.n_windows as u64,
            hold_windows: config.hold_windows(),
            phase: Phase::Armed,
            last_decision: None,
        })
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    /// The most recent decision, if any has been made.
    pub fn last_decision(&self) -> Option<Decision> {
        self.last_decision
    }

    /// Feeds one score and returns the decision it completed (if it completed one) with
    /// the event that decision caused (if any).
    ///
    /// # Errors
    /// [`DetectError::NonFiniteScore`](crate::DetectError::NonFiniteScore) or [`DetectError::ScoreOutOfRange`](crate::DetectError::ScoreOutOfRange); the score is
    /// then not consumed. [`DetectError::MissingClearance`](crate::DetectError::MissingClearance)
    /// for a detector with an own-link guard (use [`MeanDetector::step_with_clearance`]).
    pub fn step(&mut self, score: f32) -> Result<Option<(Decision, Option<Event>)>> {
        self.check_unguarded()?;
        check_probabilities(std::slice::from_ref(&score))?;
        Ok(self.step_checked(score, f64::INFINITY))
    }

    /// [`MeanDetector::step`] with the arm's own-link clearance (m) during the score's
    /// window, for a detector with an [`OwnGuard`](crate::OwnGuard): a decision is
    /// taken at the guard's threshold when any of the windows it averages saw a
    /// clearance below the guard's. A detector without a guard ignores the clearance.
    ///
    /// ```
    /// use lsw_detect::{DetectorConfig, MeanDetector, OwnGuard};
    ///
    /// let config = DetectorConfig {
    ///     threshold: 0.3,
    ///     own_guard: Some(OwnGuard { clearance_m: 0.03, threshold: 0.9 }),
    ///     ..DetectorConfig::default()
    /// };
    /// let mut det = MeanDetector::new(&config)?;
    /// // 0.3 s of a mean of 0.5 with the own hand 2 cm away: below the guard's 0.9
    /// let mut last = None;
    /// for _ in 0..30 {
    ///     last = det.step_with_clearance(0.5, 0.02)?;
    /// }
    /// let (decision, event) = last.ok_or(lsw_detect::DetectError::Empty { what: "decisions" })?;
    /// assert_eq!((decision.threshold, decision.positive, event), (0.9, false, None));
    /// # Ok::<(), lsw_detect::DetectError>(())
    /// ```
    ///
    /// # Errors
    /// As [`MeanDetector::step`], and [`DetectError::InvalidParameter`](crate::DetectError::InvalidParameter)
    /// for a negative or NaN clearance; the score is then not consumed.
    pub fn step_with_clearance(
        &mut self,
        score: f32,
        clearance_m: f64,
    ) -> Result<Option<(Decision, Option<Event>)>> {
        check_probabilities(std::slice::from_ref(&score))?;
        check_clearance(clearance_m)?;
        Ok(self.step_checked(score, clearance_m))
    }

    /// [`Detector::process`] with the own-link clearance beside every score (see
    /// [`MeanDetector::step_with_clearance`]).
    ///
    /// # Errors
    /// [`DetectError::LengthMismatch`](crate::DetectError::LengthMismatch) when the
    /// slices differ in length, and as [`MeanDetector::step_with_clearance`]; nothing
    /// is consumed then.
    pub fn process_with_clearance(
        &mut self,
        scores: &[f32],
        clearance_m: &[f64],
        events: &mut dyn EventSink,
    ) -> Result<()> {
        if clearance_m.len() != scores.len() {
            return Err(DetectError::LengthMismatch {
                name: "clearance_m",
                expected: scores.len(),
                got: clearance_m.len(),
            });
        }
        check_probabilities(scores)?;
        for &c in clearance_m {
            check_clearance(c)?;
        }
        for (&x, &c) in scores.iter().zip(clearance_m) {
            if let Some((_, Some(e))) = self.step_checked(x, c) {
                events.event(e);
            }
        }
        Ok(())
    }

    fn check_unguarded(&self) -> Result<()> {
        if self.config.own_guard.is_some() {
            Err(DetectError::MissingClearance)
        } else {
            Ok(())
        }
    }

    /// [`MeanDetector::step`] for a score already known to be in `[0, 1]` and a
    /// clearance known to be `>= 0`.
    fn step_checked(&mut self, score: f32, clearance_m: f64) -> Option<(Decision, Option<Event>)> {
        let n = self.ring.len();
        self.ring[self.head] = score;
        if !self.clearance.is_empty() {
            self.clearance[self.head] = clearance_m;
        }
        self.head = if self.head + 1 == n { 0 } else { self.head + 1 };
        if self.filled < n {
            self.filled += 1;
        }
        self.consumed += 1;
        if self.consumed != self.next_decision {
            return None;
        }
        self.next_decision += self.config.hop_windows as u64;
        let mean = self.mean();
        let threshold = match self.config.own_guard {
            Some(g) if self.clearance.iter().any(|&c| g.applies(c)) => g.threshold,
            _ => self.config.threshold,
        };
        let k = self.consumed;
        let decision = Decision {
            index: k,
            time_s: k as f64 * self.config.window_s,
            mean,
            threshold,
            positive: mean >= threshold,
        };
        self.last_decision = Some(decision);
        let event = self.decide(&decision);
        Some((decision, event))
    }

    /// Mean of the buffer in chronological order (oldest first); the buffer is full.
    fn mean(&self) -> f64 {
        let mut sum = 0.0f64;
        for &s in self.ring[self.head..]
            .iter()
            .chain(self.ring[..self.head].iter())
        {
            sum += f64::from(s);
        }
        sum / self.ring.len() as f64
    }

    fn decide(&mut self, d: &Decision) -> Option<Event> {
        let event = |kind| Event {
            kind,
            index: d.index,
            time_s: d.time_s,
            statistic: d.mean,
        };
        match self.phase {
            Phase::Armed => {
                if d.positive {
                    self.phase = Phase::Stopped {
                        last_positive: d.index,
                        cool: 0,
                    };
                    Some(event(EventKind::Stop))
                } else {
                    None
                }
            }
            Phase::Stopped {
                last_positive,
                cool,
            } => {
                if d.positive {
                    self.phase = Phase::Stopped {
                        last_positive: d.index,
                        cool: 0,
                    };
                    return None;
                }
                let (is_cool, needed) = match self.config.rearm {
                    Rearm::BelowThreshold => (true, 1),
                    Rearm::Hysteresis { clear_threshold } => (d.mean < clear_threshold, 1),
                    Rearm::Consecutive { decisions } => (true, decisions),
                };
                let cool = if is_cool { cool.saturating_add(1) } else { 0 };
                if cool >= needed && d.index - last_positive >= self.hold_windows {
                    self.phase = Phase::Armed;
                    Some(event(EventKind::Clear))
                } else {
                    self.phase = Phase::Stopped {
                        last_positive,
                        cool,
                    };
                    None
                }
            }
        }
    }
}

impl Detector for MeanDetector {
    fn push(&mut self, x: f32) -> Result<Option<Event>> {
        Ok(self.step(x)?.and_then(|(_, e)| e))
    }

    fn check_block(&self, input: &[f32]) -> Result<()> {
        self.check_unguarded()?;
        check_probabilities(input)
    }

    fn process(&mut self, input: &[f32], events: &mut dyn EventSink) -> Result<()> {
        self.check_unguarded()?;
        check_probabilities(input)?;
        for &x in input {
            if let Some((_, Some(e))) = self.step_checked(x, f64::INFINITY) {
                events.event(e);
            }
        }
        Ok(())
    }

    fn reset(&mut self) {
        self.ring.fill(0.0);
        self.clearance.fill(f64::INFINITY);
        self.head = 0;
        self.filled = 0;
        self.consumed = 0;
        self.next_decision = self.config.n_windows as u64;
        self.phase = Phase::Armed;
        self.last_decision = None;
    }

    fn state(&self) -> DetectorState {
        match self.phase {
            Phase::Armed => DetectorState::Armed,
            Phase::Stopped { .. } => DetectorState::Stopped,
        }
    }

    fn consumed(&self) -> u64 {
        self.consumed
    }

    fn period_s(&self) -> f64 {
        self.config.window_s
    }
}

/// Runs a fresh [`MeanDetector`] over a whole score stream and returns its decisions and
/// events (a convenience for offline analysis and plots; allocates the outputs).
///
/// # Errors
/// As [`MeanDetector::new`] and [`MeanDetector::step`].
pub fn run_mean_detector(
    config: &DetectorConfig,
    scores: &[f32],
) -> Result<(Vec<Decision>, Vec<Event>)> {
    let mut det = MeanDetector::new(config)?;
    det.check_block(scores)?;
    let mut decisions = Vec::with_capacity(scores.len() / config.hop_windows + 1);
    let mut events = Vec::new();
    for &s in scores {
        if let Some((d, e)) = det.step(s)? {
            decisions.push(d);
            if let Some(e) = e {
                events.push(e);
            }
        }
    }
    Ok((decisions, events))
}
