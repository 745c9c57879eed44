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
