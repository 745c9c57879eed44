//! The sliding-window detector's configuration, with the paper's values as defaults.
//!
//! Units: seconds for times, a dimensionless probability in `[0, 1]` for thresholds,
//! counts of 0.01 s score windows for `n_windows` and `hop_windows`.

use serde::{Deserialize, Serialize};

use crate::error::{check_clearance, check_guard_clearance, check_threshold, DetectError, Result};

/// The paper's classifier window, 0.01 s (960 samples at 96 kHz).
pub const PAPER_WINDOW_S: f64 = 0.01;
/// The paper's detector length, N = 30 windows (0.3 s).
pub const PAPER_N_WINDOWS: usize = 30;
/// The paper's detector hop, 0.1 s = 10 windows.
pub const PAPER_HOP_WINDOWS: usize = 10;
/// The paper's decision threshold on the mean score, 0.717 ("the inflection point of
/// the combined ROC curve").
pub const PAPER_THRESHOLD: f64 = 0.717;
/// The paper's measured system response time t_d, about 150 ms.
pub const PAPER_RESPONSE_TIME_S: f64 = 0.150;
/// Most windows a detector averages or hops over (1000 s at 0.01 s windows).
pub const MAX_DETECTOR_WINDOWS: usize = 100_000;
/// The largest own-link guard clearance, m ([`OwnGuard::clearance_m`]): a guard wider
/// than the whole arm's reach guards everything.
pub const MAX_GUARD_CLEARANCE_M: f64 = 1.0;

/// A higher threshold while the arm's own links are near the sensorised link, against
/// self-detection.
///
/// The arm's own wrist or hand, folded close to the sensorised link, forms the same
/// standing wave as an obstacle, so the sound alone can hardly tell the two apart.
/// The robot knows its joint angles and, through its geometry, how near its own links
/// are (the clearance; `lsw-hw`'s `SelfModel`). With a guard, a decision whose 0.3 s
/// window saw a clearance below [`OwnGuard::clearance_m`] at any of its score windows
/// is taken at [`OwnGuard::threshold`] instead of [`DetectorConfig::threshold`].
///
/// The price is sensitivity: an obstacle that approaches while the own links are that
/// near must score higher to stop the arm. The paper has no guard; the default is none.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OwnGuard {
    /// The clearance below which the guard applies, m, in `(0, MAX_GUARD_CLEARANCE_M]`.
    pub clearance_m: f64,
    /// The threshold on the mean score while it applies, in
    /// `[DetectorConfig::threshold, 1]`.
    pub threshold: f64,
}

impl OwnGuard {
    /// Checks a guard clearance, m: finite, above 0 and at most
    /// [`MAX_GUARD_CLEARANCE_M`] (the rule [`DetectorConfig::validate`] applies to
    /// [`OwnGuard::clearance_m`]).
    ///
    /// # Errors
    /// [`DetectError::InvalidParameter`] naming `clearance_m` otherwise.
    pub fn check_clearance(clearance_m: f64) -> Result<()> {
        check_guard_clearance("clearance_m", clearance_m)
    }

    /// Whether the guard applies at a clearance of `clearance_m` (below its own).
    pub fn applies(&self, clearance_m: f64) -> bool {
        clearance_m < self.clearance_m
    }
}

/// When a stopped detector may clear (re-arm) again.
///
/// Whatever the rule, a Clear also waits until [`DetectorConfig::hold_s`] has passed
/// since the last decision whose mean reached the threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Rearm {
    /// Clear at the first decision whose mean is below the threshold (the paper's
    /// memory-less detector: each 0.1 s decision stands on its own).
    #[default]
    BelowThreshold,
    /// Hysteresis: clear at the first decision whose mean is below `clear_threshold`
    /// (which must not exceed the stop threshold). Decisions between the two levels
    /// keep the detector stopped but do not extend the hold.
    Hysteresis {
        /// The mean below which the detector clears, in `[0, threshold]`.
        clear_threshold: f64,
    },
    /// Clear after `decisions` consecutive decisions below the threshold.
    Consecutive {
        /// How many consecutive decisions below the threshold are needed (>= 1).
        decisions: u32,
    },
}

/// Configuration of the paper's sliding-mean detector ([`crate::MeanDetector`]).
///
/// Per-window classifier scores (one per `window_s`) go into a ring buffer of the last
/// `n_windows`; every `hop_windows` windows (first when the buffer is full) their mean is
/// compared to `threshold`. A mean `>= threshold` is a positive decision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// Duration of one score window in seconds (paper: 0.01 s). Only used to express
    /// event times in seconds; the detector itself counts windows.
    pub window_s: f64,
    /// Number of windows averaged, N (paper: 30, i.e. 0.3 s).
    pub n_windows: usize,
    /// Windows between two decisions (paper: 10, i.e. 0.1 s).
    pub hop_windows: usize,
    /// Threshold on the mean score in `[0, 1]` (paper: 0.717).
    pub threshold: f64,
    /// Minimum time in seconds a Stop is held after the last positive decision before a
    /// Clear may fire (paper: not stated; default 0, so each decision stands alone).
    pub hold_s: f64,
    /// The re-arm rule (default: clear at the first decision below the threshold).
    pub rearm: Rearm,
    /// A higher threshold while the arm's own links are near (default: none, the
    /// paper's detector). A guarded detector needs the own-link clearance beside every
    /// score ([`crate::MeanDetector::step_with_clearance`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub own_guard: Option<OwnGuard>,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            window_s: PAPER_WINDOW_S,
            n_windows: PAPER_N_WINDOWS,
            hop_windows: PAPER_HOP_WINDOWS,
            threshold: PAPER_THRESHOLD,
            hold_s: 0.0,
            rearm: Rearm::BelowThreshold,
            own_guard: None,
        }
    }
}

impl DetectorConfig {
    /// Checks every field.
    ///
    /// # Errors
    /// [`DetectError::InvalidParameter`] naming the first bad field, or
    /// [`DetectError::ThresholdOutOfRange`] for a threshold outside `[0, 1]`.
    pub fn validate(&self) -> Result<()> {
        if !(self.window_s.is_finite() && self.window_s > 0.0) {
            return Err(DetectError::invalid(
                "window_s",
                self.window_s,
                "must be finite and > 0",
            ));
        }
        if self.n_windows == 0 {
            return Err(DetectError::invalid("n_windows", 0.0, "must be >= 1"));
        }
        if self.hop_windows == 0 {
            return Err(DetectError::invalid("hop_windows", 0.0, "must be >= 1"));
        }
        // the detector keeps the last n_windows scores: bounded before it allocates them
        for (name, v) in [
            ("n_windows", self.n_windows),
            ("hop_windows", self.hop_windows),
        ] {
            if v > MAX_DETECTOR_WINDOWS {
                return Err(DetectError::invalid(
                    name,
                    v as f64,
                    format!("must be at most {MAX_DETECTOR_WINDOWS}"),
                ));
            }
        }
        check_threshold(self.threshold)?;
        if !(self.hold_s.is_finite() && self.hold_s >= 0.0) {
            return Err(DetectError::invalid(
                "hold_s",
                self.hold_s,
                "must be finite and >= 0",
            ));
        }
        match self.rearm {
            Rearm::BelowThreshold => {}
            Rearm::Hysteresis { clear_threshold } => {
                check_threshold(clear_threshold)?;
                if clear_threshold > self.threshold {
                    return Err(DetectError::invalid(
                        "rearm.clear_threshold",
                        clear_threshold,
                        format!("must not exceed the stop threshold {}", self.threshold),
                    ));
                }
            }
            Rearm::Consecutive { decisions } => {
                if decisions == 0 {
                    return Err(DetectError::invalid("rearm.decisions", 0.0, "must be >= 1"));
                }
            }
        }
        if let Some(g) = self.own_guard {
            check_guard_clearance("own_guard.clearance_m", g.clearance_m)?;
            check_threshold(g.threshold)?;
            if g.threshold < self.threshold {
                return Err(DetectError::invalid(
                    "own_guard.threshold",
                    g.threshold,
                    format!(
                        "must not be below the threshold {} (a guard raises it)",
                        self.threshold
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The threshold a decision is taken at, given the least own-link clearance its
    /// window saw (m; `None` when none is known).
    ///
    /// # Errors
    /// [`DetectError::MissingClearance`] for a guarded detector without a clearance,
    /// [`DetectError::InvalidParameter`] for a negative or NaN clearance.
    pub fn threshold_at(&self, clearance_m: Option<f64>) -> Result<f64> {
        let Some(g) = self.own_guard else {
            return Ok(self.threshold);
        };
        let c = clearance_m.ok_or(DetectError::MissingClearance)?;
        check_clearance(c)?;
        Ok(if g.applies(c) {
            g.threshold
        } else {
            self.threshold
        })
    }

    /// The detector window N * window_s in seconds (paper: 0.3 s).
    pub fn span_s(&self) -> f64 {
        self.n_windows as f64 * self.window_s
    }

    /// The hop in seconds (paper: 0.1 s).
    pub fn hop_s(&self) -> f64 {
        self.hop_windows as f64 * self.window_s
    }

    /// The hold time in whole windows, rounded up (a hold of 0.25 s at 0.01 s windows is
    /// 25 windows; a tolerance of 1e-9 windows absorbs decimal rounding).
    pub fn hold_windows(&self) -> u64 {
        let w = self.hold_s / self.window_s;
        if w <= 0.0 {
            0
        } else {
            (w - 1e-9).ceil().max(0.0) as u64
        }
    }
}
