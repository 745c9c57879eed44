//! The paper's evaluation protocol on per-trial score streams.
//!
//! # Input
//!
//! A [`TrialScores`] is one recording: its metadata ([`Trial`]) and the classifier's
//! score for each consecutive `window_s` window, window `k` covering recording time
//! `[start_s + k * window_s, start_s + (k + 1) * window_s)`. A trial with an
//! `impact_time_s` is an approach (it contributes one positive); one without is a
//! recording with nothing near (it contributes negatives). A higher layer maps dataset
//! manifests into these types; this crate knows no file formats.
//!
//! # Datapoints (exactly the paper's)
//!
//! - **Positive**: the 0.3 s window from 0.5 s to 0.2 s before impact, one per approach.
//!   In samples at `fs` (96 kHz): with `I = round(impact_time_s * fs)`, the segment is
//!   `[I - round(0.5 fs), I - round(0.2 fs))` = `[I - 48000, I - 19200)`, 28 800
//!   samples = 30 windows of 960. In window units it is the 30 consecutive score windows
//!   starting at `round((I - 48000 - round(start_s * fs)) / 960)`; when the impact lies
//!   on the window grid (the usual case for simulated and segmented data) the windows
//!   are sample-exact, otherwise they are the grid-aligned 30 windows nearest to the
//!   segment (off by at most half a window, reported in [`WindowBounds`]).
//! - **Negative**: 0.3 s windows of the no-obstacle recordings, tiled from the first
//!   score window every `negative_stride_windows` (default 30: non-overlapping, the
//!   paper's "0.3 second windows"; 10 gives every 0.1 s decision of the detector).
//!
//! A datapoint's score is [`window_mean`] of its 30 window scores, and it is positive
//! when the score is `>= threshold`: the same arithmetic as the streaming
//! [`MeanDetector`], so an evaluation window that falls on the detector's 0.1 s grid
//! gets the detector's decision bit for bit. With an own-link guard
//! ([`crate::OwnGuard`]) a datapoint whose least own-link clearance
//! ([`TrialScores::clearance_m`]) is below the guard's is decided at the guard's
//! threshold, as the detector decides; the ROC, AUC and threshold choices stay those
//! of the scores alone.
//!
//! # Streaming metrics
//!
//! Each trial is also run through a fresh [`MeanDetector`] (with hold and re-arm).
//! **Lead time** is `impact_time_s - t_stop` for the first Stop of an approach at or
//! before impact (a Stop after impact, or none, counts as not detected in time; an early
//! false alarm counts as a long lead). **False stops per minute** are the Stop events
//! on the negative recordings divided by their scored duration in minutes.

use std::collections::BTreeMap;

use lsw_core::ArmMotion;
use serde::{Deserialize, Serialize};

use crate::config::{DetectorConfig, PAPER_RESPONSE_TIME_S};
use crate::detector::{window_mean, Detector, EventKind, MeanDetector};
use crate::error::{check_clearance, check_probabilities, DetectError, Result};
use crate::roc::{Confusion, Intermediate, Roc};
use crate::threshold::ThresholdChoice;

/// The metadata of one recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trial {
    /// A unique name.
    pub id: String,
    /// The experiment it belongs to (e.g. "moving-arm-moving-object").
    pub scenario: String,
    /// The approaching object, if any.
    pub object: Option<String>,
    /// The recording day (the paper splits train and test by day).
    pub day: u32,
    /// The recording's duration in seconds.
    pub duration_s: f64,
    /// Impact time in seconds of recording time; `None` for a recording with nothing
    /// near (a source of negatives).
    pub impact_time_s: Option<f64>,
    /// Whether the arm moved.
    pub arm_motion: ArmMotion,
}

/// One recording's per-window scores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialScores {
    /// The recording's metadata.
    pub trial: Trial,
    /// Recording time in seconds at which score window 0 starts (usually 0).
    pub start_s: f64,
    /// One probability in `[0, 1]` per consecutive `window_s` window.
    pub scores: Vec<f32>,
    /// The arm's own-link clearance during each score window (m, its least value over
    /// the window; `+inf` for none near), one per score: what a detector with an
    /// [`OwnGuard`](crate::OwnGuard) decides by. `None` when unknown (a guarded
    /// detector then cannot be evaluated).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clearance_m: Option<Vec<f64>>,
}

/// Parameters of the evaluation, with the paper's values as defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalConfig {
    /// The detector (window, N, hop, threshold, hold, re-arm).
    pub detector: DetectorConfig,
    /// Recorder sample rate in hertz, for the sample-exact window arithmetic
    /// (paper: 96 000).
    pub sample_rate_hz: f64,
    /// Start of the positive window before impact, seconds (paper: 0.5).
    pub positive_start_before_impact_s: f64,
    /// End of the positive window before impact, seconds (paper: 0.2).
    pub positive_end_before_impact_s: f64,
    /// Stride between negative windows, in score windows (default 30: non-overlapping
    /// 0.3 s windows).
    pub negative_stride_windows: usize,
    /// TNR target for [`Roc::lowest_threshold_for_tnr`] (default 0.99; the paper
    /// reports 99.1 % at its threshold).
    pub tnr_target: f64,
    /// System response time in seconds; a lead time at least this long stops the
    /// robot before impact (paper: about 0.150).
    pub response_time_s: f64,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            detector: DetectorConfig::default(),
            sample_rate_hz: f64::from(lsw_core::PAPER_SAMPLE_RATE_HZ),
            positive_start_before_impact_s: 0.5,
            positive_end_before_impact_s: 0.2,
            negative_stride_windows: 30,
            tnr_target: 0.99,
            response_time_s: PAPER_RESPONSE_TIME_S,
        }
    }
}

/// `round(x)` to an integer, for sample arithmetic (`x` finite and reasonable).
fn round_i64(x: f64) -> i64 {
    x.round() as i64
}

impl EvalConfig {
    /// Checks every field, including that the window is a whole number of samples and
    /// that the positive window is exactly `n_windows` windows long.
    ///
    /// # Errors
    /// [`DetectError::InvalidParameter`] naming the first bad field, or the detector
    /// config's errors.
    pub fn validate(&self) -> Result<()> {
        self.detector.validate()?;
        let fs = self.sample_rate_hz;
        if !(fs.is_finite() && fs > 0.0) {
            return Err(DetectError::invalid(
                "sample_rate_hz",
                fs,
                "must be finite and > 0",
            ));
        }
        let w = self.detector.window_s * fs;
        if (w - w.round()).abs() > 1e-6 || w.round() < 1.0 {
            return Err(DetectError::invalid(
                "detector.window_s",
                self.detector.window_s,
                format!("must be a whole number of samples at {fs} Hz (is {w})"),
            ));
        }
        let (a, b) = (
            self.positive_start_before_impact_s,
            self.positive_end_before_impact_s,
        );
        if !(a.is_finite() && b.is_finite() && b >= 0.0 && a > b) {
            return Err(DetectError::invalid(
                "positive_start_before_impact_s",
                a,
                format!("must be finite and > positive_end_before_impact_s = {b} >= 0"),
            ));
        }
        let seg = round_i64(a * fs) - round_i64(b * fs);
        let want = self.detector.n_windows as i64 * round_i64(w);
        if seg != want {
            return Err(DetectError::invalid(
                "positive_start_before_impact_s",
                a,
                format!(
                    "the positive window is {seg} samples, but the detector averages \
                     {want} (n_windows * window)"
                ),
            ));
        }
        if self.negative_stride_windows == 0 {
            return Err(DetectError::invalid(
                "negative_stride_windows",
                0.0,
                "must be >= 1",
            ));
        }
        if !(self.tnr_target.is_finite() && (0.0..=1.0).contains(&self.tnr_target)) {
            return Err(DetectError::invalid(
                "tnr_target",
                self.tnr_target,
                "must be in [0, 1]",
            ));
        }
        if !(self.response_time_s.is_finite() && self.response_time_s >= 0.0) {
            return Err(DetectError::invalid(
                "response_time_s",
                self.response_time_s,
                "must be finite and >= 0",
            ));
        }
        Ok(())
    }

    /// Samples per score window (960 at the paper's settings).
    pub fn window_samples(&self) -> i64 {
        round_i64(self.detector.window_s * self.sample_rate_hz)
    }
}

/// Where an evaluation window lies, in samples, seconds and score-window indices.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WindowBounds {
    /// Index of the first score window of the trial's stream.
    pub first_window: usize,
    /// Number of score windows (N).
    pub n_windows: usize,
    /// First sample of the chosen windows, in recording samples.
    pub start_sample: i64,
    /// One past the last sample of the chosen windows.
    pub end_sample: i64,
    /// The paper's segment start (`impact - 0.5 s`) in samples; equals `start_sample`
    /// for a negative window.
    pub segment_start_sample: i64,
    /// The paper's segment end (`impact - 0.2 s`) in samples.
    pub segment_end_sample: i64,
}

impl WindowBounds {
    /// `start_sample - segment_start_sample`: 0 when the impact lies on the window grid,
    /// at most half a window otherwise.
    pub fn misalignment_samples(&self) -> i64 {
        self.start_sample - self.segment_start_sample
    }

    /// Start in seconds of recording time.
    pub fn start_s(&self, sample_rate_hz: f64) -> f64 {
        self.start_sample as f64 / sample_rate_hz
    }

    /// End in seconds of recording time.
    pub fn end_s(&self, sample_rate_hz: f64) -> f64 {
        self.end_sample as f64 / sample_rate_hz
    }
}

fn check_trial(t: &TrialScores) -> Result<()> {
    let bad = |reason: String| DetectError::InvalidTrial {
        trial: t.trial.id.clone(),
        reason,
    };
    if !t.start_s.is_finite() {
        return Err(bad(format!("start_s = {} is not finite", t.start_s)));
    }
    if !(t.trial.duration_s.is_finite() && t.trial.duration_s >= 0.0) {
        return Err(bad(format!(
            "duration_s = {} must be finite and >= 0",
            t.trial.duration_s
        )));
    }
    if let Some(ti) = t.trial.impact_time_s {
        if !ti.is_finite() {
            return Err(bad(format!("impact_time_s = {ti} is not finite")));
        }
    }
    check_probabilities(&t.scores).map_err(|e| DetectError::InTrial {
        trial: t.trial.id.clone(),
        cause: Box::new(e),
    })?;
    if let Some(c) = &t.clearance_m {
        if c.len() != t.scores.len() {
            return Err(bad(format!(
                "{} clearances for {} scores (one per score window)",
                c.len(),
                t.scores.len()
            )));
        }
        if let Some(x) = c.iter().find(|&&x| check_clearance(x).is_err()) {
            return Err(bad(format!("own-link clearance {x} m is not >= 0")));
        }
    }
    Ok(())
}

/// The positive window of an approach: the 30 score windows from 0.5 s to 0.2 s before
/// impact (see the module docs for the arithmetic).
///
/// ```
/// use lsw_core::ArmMotion;
/// use lsw_detect::{positive_window, EvalConfig, Trial, TrialScores};
/// let trial = Trial {
///     id: "t".into(), scenario: "s".into(), object: Some("hand".into()), day: 1,
///     duration_s: 6.0, impact_time_s: Some(5.0), arm_motion: ArmMotion::Trajectory,
/// };
/// let t = TrialScores { trial, start_s: 0.0, scores: vec![0.0; 600], clearance_m: None };
/// let w = positive_window(&t, &EvalConfig::default())?;
/// assert_eq!((w.first_window, w.n_windows), (450, 30)); // 4.5 s .. 4.8 s
/// assert_eq!((w.start_sample, w.end_sample), (432_000, 460_800));
/// # Ok::<(), lsw_detect::DetectError>(())
/// ```
///
/// # Errors
/// [`DetectError::InvalidParameter`] for a bad config, [`DetectError::InvalidTrial`]
/// for a trial without an impact time or with non-finite times, and
/// [`DetectError::WindowOutOfRange`] when the window is not covered by the scores.
pub fn positive_window(t: &TrialScores, config: &EvalConfig) -> Result<WindowBounds> {
    config.validate()?;
    positive_window_unchecked(t, config)
}

fn positive_window_unchecked(t: &TrialScores, config: &EvalConfig) -> Result<WindowBounds> {
    let fs = config.sample_rate_hz;
    let ti = t
        .trial
        .impact_time_s
        .ok_or_else(|| DetectError::InvalidTrial {
            trial: t.trial.id.clone(),
            reason: "no impact time: not an approach".into(),
        })?;
    if !(ti.is_finite() && t.start_s.is_finite()) {
        return Err(DetectError::InvalidTrial {
            trial: t.trial.id.clone(),
            reason: format!("non-finite impact_time_s {ti} or start_s {}", t.start_s),
        });
    }
    let w = config.window_samples();
    let n = config.detector.n_windows;
    let impact = round_i64(ti * fs);
    let seg_start = impact - round_i64(config.positive_start_before_impact_s * fs);
    let seg_end = impact - round_i64(config.positive_end_before_impact_s * fs);
    let s0 = round_i64(t.start_s * fs);
    // Nearest grid window to the segment start, halves rounded up.
    let first = (2 * (seg_start - s0) + w).div_euclid(2 * w);
    let covered_end = t.scores.len() as i64;
    if first < 0 || first + n as i64 > covered_end {
        return Err(DetectError::WindowOutOfRange {
            trial: t.trial.id.clone(),
            start_s: seg_start as f64 / fs,
            end_s: seg_end as f64 / fs,
            covered_start_s: s0 as f64 / fs,
            covered_end_s: (s0 + covered_end * w) as f64 / fs,
        });
    }
    Ok(WindowBounds {
        first_window: first as usize,
        n_windows: n,
        start_sample: s0 + first * w,
        end_sample: s0 + (first + n as i64) * w,
        segment_start_sample: seg_start,
        segment_end_sample: seg_end,
    })
}

/// The negative windows of a recording with nothing near: `n_windows` long, every
/// `negative_stride_windows`, from the first score window while they fit.
///
/// # Errors
/// [`DetectError::InvalidParameter`] for a bad config.
pub fn negative_windows(t: &TrialScores, config: &EvalConfig) -> Result<Vec<WindowBounds>> {
    config.validate()?;
    Ok(negative_windows_unchecked(t, config))
}

fn negative_windows_unchecked(t: &TrialScores, config: &EvalConfig) -> Vec<WindowBounds> {
    let w = config.window_samples();
    let n = config.detector.n_windows;
    let stride = config.negative_stride_windows;
    let s0 = round_i64(t.start_s * config.sample_rate_hz);
    let mut out = Vec::new();
    let mut first = 0usize;
    while first + n <= t.scores.len() {
        let start = s0 + first as i64 * w;
        let end = start + n as i64 * w;
        out.push(WindowBounds {
            first_window: first,
            n_windows: n,
            start_sample: start,
            end_sample: end,
            segment_start_sample: start,
            segment_end_sample: end,
        });
        first += stride;
    }
    out
}

/// One evaluation datapoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Datapoint {
    /// Index of the trial in the evaluation's input.
    pub trial: usize,
    /// Positive (an approach) or negative (nothing near).
    pub positive: bool,
    /// Where the window is.
    pub window: WindowBounds,
    /// The window's score: the mean of its `n_windows` scores.
    pub score: f64,
    /// The least own-link clearance of its score windows, m (`None` when the trial
    /// has none).
    pub clearance_m: Option<f64>,
}

/// Builds every datapoint of the trials, in input order (for each trial: its positive
/// window, or its negative windows in time order).
///
/// # Errors
/// As [`evaluate`].
pub fn datapoints<'a, I>(trials: I, config: &EvalConfig) -> Result<Vec<Datapoint>>
where
    I: IntoIterator<Item = &'a TrialScores>,
{
    config.validate()?;
    let mut out = Vec::new();
    for (i, t) in trials.into_iter().enumerate() {
        check_trial(t)?;
        if t.trial.impact_time_s.is_some() {
            let window = positive_window_unchecked(t, config)?;
            let span = window.first_window..window.first_window + window.n_windows;
            out.push(Datapoint {
                trial: i,
                positive: true,
                window,
                score: window_mean(&t.scores[span.clone()]),
                clearance_m: least_clearance(t, span),
            });
        } else {
            for window in negative_windows_unchecked(t, config) {
                let span = window.first_window..window.first_window + window.n_windows;
                out.push(Datapoint {
                    trial: i,
                    positive: false,
                    window,
                    score: window_mean(&t.scores[span.clone()]),
                    clearance_m: least_clearance(t, span),
                });
            }
        }
    }
    Ok(out)
}

/// The least clearance of a trial's score windows `span`, if it has clearances.
fn least_clearance(t: &TrialScores, span: std::ops::Range<usize>) -> Option<f64> {
    let c = t.clearance_m.as_ref()?;
    Some(c[span].iter().copied().fold(f64::INFINITY, f64::min))
}

/// Confusion counts with their rates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rates {
    /// The counts.
    pub confusion: Confusion,
    /// True positive rate; `None` without positives.
    pub tpr: Option<f64>,
    /// True negative rate; `None` without negatives.
    pub tnr: Option<f64>,
    /// Accuracy.
    pub accuracy: Option<f64>,
}

impl From<Confusion> for Rates {
    fn from(c: Confusion) -> Self {
        Self {
            confusion: c,
            tpr: c.tpr(),
            tnr: c.tnr(),
            accuracy: c.accuracy(),
        }
    }
}

/// The rates of one group (one object, scenario, day or arm motion).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupRates {
    /// The group's name.
    pub key: String,
    /// Its rates.
    pub rates: Rates,
}

/// Summary of lead times over the approaches.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LeadTimeSummary {
    /// Number of approaches.
    pub trials: u64,
    /// Approaches whose first Stop fired at or before impact.
    pub stopped_before_impact: u64,
    /// Approaches whose first Stop left at least the response time before impact.
    pub stopped_in_time: u64,
    /// Mean lead time in seconds over the approaches stopped before impact.
    pub mean_s: Option<f64>,
    /// Median lead time in seconds (mean of the two middle values for an even count).
    pub median_s: Option<f64>,
    /// Shortest lead time in seconds.
    pub min_s: Option<f64>,
    /// Longest lead time in seconds.
    pub max_s: Option<f64>,
}

/// False stops on the recordings with nothing near.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FalseStopSummary {
    /// Number of negative recordings.
    pub trials: u64,
    /// Their total scored duration in seconds (score windows times `window_s`).
    pub duration_s: f64,
    /// Stop events the streaming detector raised on them.
    pub stops: u64,
    /// `stops / (duration_s / 60)`; `None` for zero duration.
    pub per_minute: Option<f64>,
}

/// The streaming outcome of one trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialOutcome {
    /// The trial's id.
    pub id: String,
    /// Whether it is an approach.
    pub positive: bool,
    /// Stop events the streaming detector raised.
    pub stops: u64,
    /// Recording time in seconds of the first Stop, if any.
    pub first_stop_s: Option<f64>,
    /// `impact - first_stop` in seconds for an approach whose first Stop fired at or
    /// before impact.
    pub lead_time_s: Option<f64>,
}

/// Everything [`evaluate`] measures; serialisable for a `--json` output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// The configuration used.
    pub config: EvalConfig,
    /// The threshold the rates below are computed at (`config.detector.threshold`; with
    /// an own-link guard, datapoints whose clearance falls below the guard's are decided
    /// at `config.detector.own_guard`'s threshold instead).
    pub threshold: f64,
    /// Rates over all datapoints.
    pub overall: Rates,
    /// Rates per object (approaches only, so only TPR is defined).
    pub per_object: Vec<GroupRates>,
    /// Rates per scenario.
    pub per_scenario: Vec<GroupRates>,
    /// Rates per recording day.
    pub per_day: Vec<GroupRates>,
    /// Rates per arm motion (`still` / `moving`).
    pub per_arm_motion: Vec<GroupRates>,
    /// The ROC curve of the datapoints (collinear points dropped).
    pub roc: Roc,
    /// Its area.
    pub auc: f64,
    /// The knee (closest point to (0, 1)).
    pub knee: ThresholdChoice,
    /// The maximum of Youden's J.
    pub youden: ThresholdChoice,
    /// The lowest threshold meeting `config.tnr_target`, or `None` if none does.
    pub tnr_target: Option<ThresholdChoice>,
    /// Lead times of the streaming detector on the approaches.
    pub lead_time: LeadTimeSummary,
    /// False stops of the streaming detector on the negatives.
    pub false_stops: FalseStopSummary,
    /// One outcome per trial, in input order.
    pub trials: Vec<TrialOutcome>,
}

fn group_rates(map: BTreeMap<String, Confusion>) -> Vec<GroupRates> {
    map.into_iter()
        .map(|(key, c)| GroupRates {
            key,
            rates: c.into(),
        })
        .collect()
}

fn median(sorted: &[f64]) -> Option<f64> {
    let n = sorted.len();
    if n == 0 {
        None
    } else if n % 2 == 1 {
        Some(sorted[n / 2])
    } else {
        Some((sorted[n / 2 - 1] + sorted[n / 2]) / 2.0)
    }
}

/// Runs the paper's evaluation protocol over per-trial score streams.
///
/// The input order is kept in [`EvalReport::trials`]; pass a filtered iterator (for
/// example [`Split::is_test`]) to evaluate a subset without copying.
///
/// # Errors
/// - [`DetectError::Empty`] when no trials are given;
/// - [`DetectError::MissingClass`] when there is no positive or no negative datapoint;
/// - [`DetectError::InTrial`] wrapping [`DetectError::NonFiniteScore`] or
///   [`DetectError::ScoreOutOfRange`] for a bad score;
/// - [`DetectError::InvalidTrial`] for non-finite times;
/// - [`DetectError::WindowOutOfRange`] when an approach's positive window is not covered
///   by its scores;
/// - the config's errors ([`EvalConfig::validate`]).
pub fn evaluate<'a, I>(trials: I, config: &EvalConfig) -> Result<EvalReport>
where
    I: IntoIterator<Item = &'a TrialScores>,
{
    config.validate()?;
    let trials: Vec<&TrialScores> = trials.into_iter().collect();
    if trials.is_empty() {
        return Err(DetectError::Empty { what: "trials" });
    }
    let points = datapoints(trials.iter().copied(), config)?;
    let scores: Vec<f64> = points.iter().map(|p| p.score).collect();
    let labels: Vec<bool> = points.iter().map(|p| p.positive).collect();
    let roc_full = Roc::new(&scores, &labels, Intermediate::Keep)?;
    let roc = Roc::new(&scores, &labels, Intermediate::Drop)?;
    let threshold = config.detector.threshold;

    let mut overall = Confusion::default();
    let mut per_object: BTreeMap<String, Confusion> = BTreeMap::new();
    let mut per_scenario: BTreeMap<String, Confusion> = BTreeMap::new();
    let mut per_day: BTreeMap<String, Confusion> = BTreeMap::new();
    let mut per_motion: BTreeMap<String, Confusion> = BTreeMap::new();
    for p in &points {
        let t = &trials[p.trial].trial;
        let predicted = p.score
            >= config
                .detector
                .threshold_at(p.clearance_m)
                .map_err(|e| DetectError::InTrial {
                    trial: t.id.clone(),
                    cause: Box::new(e),
                })?;
        overall.add(p.positive, predicted);
        if p.positive {
            let key = t.object.clone().unwrap_or_else(|| "(none)".into());
            per_object.entry(key).or_default().add(true, predicted);
        }
        per_scenario
            .entry(t.scenario.clone())
            .or_default()
            .add(p.positive, predicted);
        per_day
            .entry(t.day.to_string())
            .or_default()
            .add(p.positive, predicted);
        let motion = if t.arm_motion.is_moving() {
            "moving"
        } else {
            "still"
        };
        per_motion
            .entry(motion.into())
            .or_default()
            .add(p.positive, predicted);
    }

    // Streaming metrics.
    let mut det = MeanDetector::new(&config.detector)?;
    let mut outcomes = Vec::with_capacity(trials.len());
    let mut leads = Vec::new();
    let mut in_time = 0u64;
    let mut approaches = 0u64;
    let mut neg = FalseStopSummary {
        trials: 0,
        duration_s: 0.0,
        stops: 0,
        per_minute: None,
    };
    let mut events = Vec::new();
    for t in &trials {
        det.reset();
        events.clear();
        match &t.clearance_m {
            Some(c) => det.process_with_clearance(&t.scores, c, &mut events),
            None => det.process(&t.scores, &mut events),
        }
        .map_err(|e| DetectError::InTrial {
            trial: t.trial.id.clone(),
            cause: Box::new(e),
        })?;
        let stops = events.iter().filter(|e| e.kind == EventKind::Stop).count() as u64;
        let first_stop = events
            .iter()
            .find(|e| e.kind == EventKind::Stop)
            .map(|e| t.start_s + e.time_s);
        let (positive, lead) = match t.trial.impact_time_s {
            Some(ti) => {
                approaches += 1;
                let lead = first_stop.filter(|&s| s <= ti).map(|s| ti - s);
                if let Some(l) = lead {
                    leads.push(l);
                    if l >= config.response_time_s {
                        in_time += 1;
                    }
                }
                (true, lead)
            }
            None => {
                neg.trials += 1;
                neg.duration_s += t.scores.len() as f64 * config.detector.window_s;
                neg.stops += stops;
                (false, None)
            }
        };
        outcomes.push(TrialOutcome {
            id: t.trial.id.clone(),
            positive,
            stops,
            first_stop_s: first_stop,
            lead_time_s: lead,
        });
    }
    neg.per_minute = (neg.duration_s > 0.0).then(|| neg.stops as f64 / (neg.duration_s / 60.0));
    leads.sort_by(f64::total_cmp);
    let lead_time = LeadTimeSummary {
        trials: approaches,
        stopped_before_impact: leads.len() as u64,
        stopped_in_time: in_time,
        mean_s: (!leads.is_empty()).then(|| leads.iter().sum::<f64>() / leads.len() as f64),
        median_s: median(&leads),
        min_s: leads.first().copied(),
        max_s: leads.last().copied(),
    };

    Ok(EvalReport {
        config: config.clone(),
        threshold,
        overall: overall.into(),
        per_object: group_rates(per_object),
        per_scenario: group_rates(per_scenario),
        per_day: group_rates(per_day),
        per_arm_motion: group_rates(per_motion),
        auc: roc.auc(),
        knee: roc_full.knee()?,
        youden: roc_full.youden()?,
        tnr_target: roc_full.lowest_threshold_for_tnr(config.tnr_target).ok(),
        roc,
        lead_time,
        false_stops: neg,
        trials: outcomes,
    })
}

/// A train/test split of trials, as the paper's experiments use.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Split {
    /// Test on the trials recorded on `test_days` (the static-arm experiment: train on
    /// day 1, test on day 2).
    ByDay {
        /// The test days.
        test_days: Vec<u32>,
    },
    /// Test on the approaches with the objects in `test_objects` (the moving-arm
    /// experiment: half the objects each way). Recordings with no object (negatives) go
    /// to the test set when their day is in `negative_test_days`.
    ByObject {
        /// The test objects.
        test_objects: Vec<String>,
        /// The days whose no-object recordings are test data.
        negative_test_days: Vec<u32>,
    },
}

impl Split {
    /// Whether `trial` belongs to the test set.
    pub fn is_test(&self, trial: &Trial) -> bool {
        match self {
            Split::ByDay { test_days } => test_days.contains(&trial.day),
            Split::ByObject {
                test_objects,
                negative_test_days,
            } => match &trial.object {
                Some(o) => test_objects.iter().any(|t| t == o),
                None => negative_test_days.contains(&trial.day),
            },
        }
    }

    /// Splits `trials` into (train, test), keeping their order.
    pub fn partition<'a>(
        &self,
        trials: &'a [TrialScores],
    ) -> (Vec<&'a TrialScores>, Vec<&'a TrialScores>) {
        trials.iter().partition(|t| !self.is_test(&t.trial))
    }
}
