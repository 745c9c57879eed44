//! Choosing the detector threshold from a ROC curve.
//!
//! Three rules, all evaluated over the curve's points with a *finite* threshold (the
//! first point, threshold `+inf`, means "never stop" and is no candidate):
//!
//! - **Knee** ([`ThresholdMethod::Knee`]): the point closest to the perfect corner
//!   `(fpr, tpr) = (0, 1)`, minimising `fpr^2 + (1 - tpr)^2`. The paper chose 0.717 "by
//!   estimating the inflection point of the combined ROC curve", by eye; this is the
//!   reproducible version of that bend. (The Kneedle algorithm's difference curve on a
//!   ROC, already normalised to the unit square, is `tpr - fpr`, i.e. Youden's J, which
//!   is offered separately.)
//! - **Youden** ([`ThresholdMethod::Youden`]): the point maximising `J = tpr - fpr`.
//! - **TNR target** ([`ThresholdMethod::TnrTarget`]): the *lowest* threshold whose TNR
//!   is at least the target: the most sensitive detector that keeps false stops at or
//!   below `1 - target`. TNR is computed from the counts and compared with a tolerance
//!   of 1e-12, so a target of 0.99 on 100 negatives admits exactly 1 false positive.
//!
//! Ties in the criterion go to the earliest point, i.e. the highest threshold (the
//! fewer-stops choice). Candidates are the curve's points, so build it with
//! [`Intermediate::Keep`] (as [`crate::evaluate`] does): on a dropped curve a collinear
//! run is represented by its ends only, which is harmless for Youden's J (linear along a
//! segment, so maximal at an end) but not for the knee (the distance to `(0, 1)` can be
//! smallest inside a run) nor for the TNR target (the lowest admissible threshold can be
//! inside a run of false positives).

use serde::{Deserialize, Serialize};

use crate::error::{DetectError, Result};
use crate::roc::{Confusion, Roc};

#[cfg(doc)]
use crate::roc::Intermediate;

/// Which rule picked a threshold.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ThresholdMethod {
    /// Closest point to `(0, 1)`.
    Knee,
    /// Maximum of Youden's J = TPR - FPR.
    Youden,
    /// The lowest threshold with TNR >= the target.
    TnrTarget {
        /// The TNR required, in `[0, 1]`.
        target: f64,
    },
}

/// A threshold chosen from a ROC curve, with its operating point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThresholdChoice {
    /// The rule that chose it.
    pub method: ThresholdMethod,
    /// The threshold (a sample's score; `score >= threshold` is positive).
    pub threshold: f64,
    /// Index of the point in the curve.
    pub index: usize,
    /// True positive rate at the threshold.
    pub tpr: f64,
    /// False positive rate at the threshold.
    pub fpr: f64,
    /// True negative rate at the threshold.
    pub tnr: f64,
    /// The rule's criterion at the point: distance to `(0, 1)` for the knee, J for
    /// Youden, the TNR for the TNR target.
    pub criterion: f64,
    /// The confusion counts at the threshold.
    pub confusion: Confusion,
}

impl Roc {
    fn choice(&self, method: ThresholdMethod, k: usize, criterion: f64) -> ThresholdChoice {
        ThresholdChoice {
            method,
            threshold: self.thresholds()[k],
            index: k,
            tpr: self.tpr()[k],
            fpr: self.fpr()[k],
            tnr: self.tnr(k),
            criterion,
            confusion: self.confusion(k),
        }
    }

    /// Indices of the points with a finite threshold.
    fn finite_points(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.len()).filter(|&k| self.thresholds()[k].is_finite())
    }

    /// The knee: the point closest to `(0, 1)` (see the module docs).
    ///
    /// # Errors
    /// [`DetectError::Empty`] if the curve has no finite threshold (impossible for a
    /// curve built by [`Roc::new`]).
    pub fn knee(&self) -> Result<ThresholdChoice> {
        let mut best: Option<(usize, f64)> = None;
        for k in self.finite_points() {
            let d = self.fpr()[k].hypot(1.0 - self.tpr()[k]);
            if best.is_none_or(|(_, b)| d < b) {
                best = Some((k, d));
            }
        }
        let (k, d) = best.ok_or(DetectError::Empty {
            what: "ROC points with a finite threshold",
        })?;
        Ok(self.choice(ThresholdMethod::Knee, k, d))
    }

    /// The point maximising Youden's J = TPR - FPR.
    ///
    /// # Errors
    /// As [`Roc::knee`].
    pub fn youden(&self) -> Result<ThresholdChoice> {
        let mut best: Option<(usize, f64)> = None;
        for k in self.finite_points() {
            let j = self.tpr()[k] - self.fpr()[k];
            if best.is_none_or(|(_, b)| j > b) {
                best = Some((k, j));
            }
        }
        let (k, j) = best.ok_or(DetectError::Empty {
            what: "ROC points with a finite threshold",
        })?;
        Ok(self.choice(ThresholdMethod::Youden, k, j))
    }

    /// The lowest threshold whose TNR is at least `target`.
    ///
    /// # Errors
    /// [`DetectError::InvalidParameter`] for a target outside `[0, 1]`;
    /// [`DetectError::TargetUnreachable`] when even the highest finite threshold has a
    /// lower TNR (the top-scoring sample is a negative and the target is above what
    /// admitting it allows).
    pub fn lowest_threshold_for_tnr(&self, target: f64) -> Result<ThresholdChoice> {
        if !(target.is_finite() && (0.0..=1.0).contains(&target)) {
            return Err(DetectError::invalid(
                "tnr_target",
                target,
                "must be in [0, 1]",
            ));
        }
        let mut found = None;
        let mut best_tnr = f64::NEG_INFINITY;
        for k in self.finite_points() {
            let tnr = self.tnr(k);
            best_tnr = best_tnr.max(tnr);
            // TNR never increases along the curve, so the last admissible point is the
            // lowest admissible threshold.
            if tnr >= target - 1e-12 {
                found = Some((k, tnr));
            }
        }
        match found {
            Some((k, tnr)) => Ok(self.choice(ThresholdMethod::TnrTarget { target }, k, tnr)),
            None => Err(DetectError::TargetUnreachable { target, best_tnr }),
        }
    }
}

/// The two thresholds of a detector with an own-link guard ([`crate::OwnGuard`]),
/// chosen on datapoints that carry their clearance ([`choose_guarded`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GuardedChoice {
    /// The guard's clearance, m: datapoints below it are "near".
    pub clearance_m: f64,
    /// The detector threshold, chosen on the far datapoints' ROC alone.
    pub far: ThresholdChoice,
    /// The guard's threshold: the lowest at which the near obstacle-free datapoints
    /// reach the near TNR target, and never below `far.threshold`.
    pub near_threshold: f64,
    /// The near TNR target it was chosen for.
    pub near_tnr_target: f64,
    /// Obstacle-free near datapoints.
    pub near_negatives: u64,
    /// False positives among them at `near_threshold`.
    pub near_false_positives: u64,
    /// Near approaches.
    pub near_positives: u64,
    /// True positives among them at `near_threshold`.
    pub near_true_positives: u64,
    /// The confusion counts over all datapoints with both thresholds applied.
    pub confusion: Confusion,
}

impl GuardedChoice {
    /// The guard it chose.
    pub fn guard(&self) -> crate::OwnGuard {
        crate::OwnGuard {
            clearance_m: self.clearance_m,
            threshold: self.near_threshold,
        }
    }
}

/// Chooses a guarded detector's thresholds ([`crate::OwnGuard`]) on datapoints with
/// their least own-link clearance ([`crate::Datapoint::clearance_m`]).
///
/// The datapoints whose clearance is at least `clearance_m` ("far") choose the
/// detector threshold by `far_method` on their own ROC, as an unguarded detector's is
/// chosen on all. The obstacle-free datapoints below it ("near") set the guard's
/// threshold: the lowest at which their TNR is at least `near_tnr` (so with `n` of
/// them, at most `floor(n (1 - near_tnr))` score at or above it), raised to the far
/// threshold if it lies below. Without near obstacle-free datapoints the guard's
/// threshold is the far one: the guard then changes nothing, which `near_negatives`
/// (0) shows.
///
/// ```
/// use lsw_core::ArmMotion;
/// use lsw_detect::{choose_guarded, datapoints, EvalConfig, ThresholdMethod, Trial, TrialScores};
///
/// let trial = |id: &str, impact: Option<f64>, score: f32, clearance: f64| TrialScores {
///     trial: Trial {
///         id: id.into(), scenario: "s".into(), object: None, day: 1, duration_s: 3.0,
///         impact_time_s: impact, arm_motion: ArmMotion::Random,
///     },
///     start_s: 0.0,
///     scores: vec![score; 300],
///     clearance_m: Some(vec![clearance; 300]),
/// };
/// let trials = [
///     trial("approach", Some(2.5), 0.9, 0.10),
///     trial("far, nothing near", None, 0.2, 0.10),
///     trial("own hand near", None, 0.95, 0.02),
/// ];
/// let points = datapoints(&trials, &EvalConfig::default())?;
/// let score_of = |trial: usize| points.iter().find(|p| p.trial == trial).map(|p| p.score);
/// let g = choose_guarded(&points, 0.03, ThresholdMethod::Knee, 0.995)?;
/// // the knee of the far datapoints: the approach's score
/// assert_eq!(Some(g.far.threshold), score_of(0));
/// // within 3 cm: just above the own hand's obstacle-free datapoints
/// assert_eq!(Some(g.near_threshold), score_of(2).map(f64::next_up));
/// assert_eq!((g.near_negatives, g.near_false_positives), (10, 0));
/// # Ok::<(), lsw_detect::DetectError>(())
/// ```
///
/// # Errors
/// [`DetectError::MissingClearance`] for a datapoint without a clearance;
/// [`DetectError::InvalidParameter`] for a clearance outside
/// `(0, MAX_GUARD_CLEARANCE_M]` or a near TNR target outside `[0, 1]`;
/// [`DetectError::MissingClass`] when the far datapoints lack a class;
/// [`DetectError::TargetUnreachable`] when the far rule's TNR target is, or when near
/// obstacle-free datapoints score 1 so that no threshold reaches `near_tnr`.
pub fn choose_guarded(
    points: &[crate::Datapoint],
    clearance_m: f64,
    far_method: ThresholdMethod,
    near_tnr: f64,
) -> Result<GuardedChoice> {
    crate::error::check_guard_clearance("clearance_m", clearance_m)?;
    if !(near_tnr.is_finite() && (0.0..=1.0).contains(&near_tnr)) {
        return Err(DetectError::invalid(
            "near_tnr",
            near_tnr,
            "must be in [0, 1]",
        ));
    }
    // the guard's rule of which datapoints are near (its threshold is set below)
    let rule = crate::OwnGuard {
        clearance_m,
        threshold: 1.0,
    };
    let mut near = Vec::new();
    let (mut far_scores, mut far_labels) = (Vec::new(), Vec::new());
    for p in points {
        let c = p.clearance_m.ok_or(DetectError::MissingClearance)?;
        if rule.applies(c) {
            near.push(p);
        } else {
            far_scores.push(p.score);
            far_labels.push(p.positive);
        }
    }
    let roc = Roc::new(&far_scores, &far_labels, crate::Intermediate::Keep)?;
    let far = match far_method {
        ThresholdMethod::Knee => roc.knee()?,
        ThresholdMethod::Youden => roc.youden()?,
        ThresholdMethod::TnrTarget { target } => roc.lowest_threshold_for_tnr(target)?,
    };
    let mut neg: Vec<f64> = near
        .iter()
        .filter(|p| !p.positive)
        .map(|p| p.score)
        .collect();
    neg.sort_by(|a, b| b.total_cmp(a));
    let n = neg.len();
    // the most false positives the target admits (with lowest_threshold_for_tnr's
    // tolerance), and the lowest threshold that admits no more: just above the next score
    let allowed = ((1.0 - near_tnr) * n as f64 + 1e-12 * n as f64).floor() as usize;
    let near_budget = match neg.get(allowed) {
        None => 0.0,
        Some(&s) if s >= 1.0 => {
            let fp = neg.iter().filter(|&&x| x >= 1.0).count();
            return Err(DetectError::TargetUnreachable {
                target: near_tnr,
                best_tnr: (n - fp) as f64 / n as f64,
            });
        }
        Some(&s) => s.next_up(),
    };
    let near_threshold = near_budget.max(far.threshold).min(1.0);
    let mut confusion = Confusion::default();
    let (mut near_fp, mut near_pos, mut near_tp) = (0, 0, 0);
    for p in points {
        let is_near = rule.applies(p.clearance_m.unwrap_or(f64::INFINITY));
        let predicted = p.score
            >= if is_near {
                near_threshold
            } else {
                far.threshold
            };
        confusion.add(p.positive, predicted);
        if is_near {
            match (p.positive, predicted) {
                (false, true) => near_fp += 1,
                (true, hit) => {
                    near_pos += 1;
                    near_tp += u64::from(hit);
                }
                (false, false) => {}
            }
        }
    }
    Ok(GuardedChoice {
        clearance_m,
        far,
        near_threshold,
        near_tnr_target: near_tnr,
        near_negatives: n as u64,
        near_false_positives: near_fp,
        near_positives: near_pos,
        near_true_positives: near_tp,
        confusion,
    })
}
