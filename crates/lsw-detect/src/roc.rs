//! ROC curves, AUC and confusion counts, with scikit-learn's conventions.
//!
//! A sample is predicted positive when `score >= threshold`. [`Roc::new`] reproduces
//! `sklearn.metrics.roc_curve` (scikit-learn 1.9): scores are sorted in decreasing order,
//! every *distinct* score is one threshold (tied scores enter the curve together, so a
//! tie between a positive and a negative is one diagonal step), and a first point
//! `(0, 0)` with threshold `+inf` is prepended. With [`Intermediate::Drop`]
//! (`drop_intermediate=True`, scikit-learn's default) a point is removed when both its
//! false- and true-positive counts have a zero second difference, i.e. it lies on a
//! straight segment between its neighbours; the first and last points are always kept.
//! [`Roc::auc`] is the trapezoidal area under the points, which is what
//! `roc_auc_score` computes (on the dropped curve; dropping collinear points does not
//! change the area). Ties therefore count one half, as in the Mann-Whitney U statistic.
//!
//! Unlike scikit-learn, which warns and returns NaN, a class with no examples is an
//! error ([`DetectError::MissingClass`]).

use serde::{Deserialize, Serialize};

use crate::error::{check_threshold, DetectError, Result};
use lsw_core::Class;

/// Whether [`Roc::new`] keeps points that lie on a straight segment between their
/// neighbours (scikit-learn's `drop_intermediate`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Intermediate {
    /// Keep every distinct threshold (`drop_intermediate=False`).
    Keep,
    /// Drop collinear intermediate points (`drop_intermediate=True`, the default of
    /// scikit-learn).
    #[default]
    Drop,
}

/// A receiver operating characteristic curve.
///
/// Its columns are read through accessors, so they stay parallel and sorted as built.
///
/// The columns are parallel; index 0 is the point `(0, 0)` at threshold `+inf`
/// (serialised as `null`), the last is `(1, 1)` at the lowest score. Thresholds
/// decrease, `fpr` and `tpr` never decrease.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Roc {
    /// Decision thresholds, decreasing; `thresholds[0] = +inf`.
    #[serde(with = "inf_as_null")]
    thresholds: Vec<f64>,
    /// False positive rate `fp / negatives` at each threshold.
    fpr: Vec<f64>,
    /// True positive rate `tp / positives` at each threshold.
    tpr: Vec<f64>,
    /// False positives (negatives with `score >= threshold`).
    fp: Vec<u64>,
    /// True positives (positives with `score >= threshold`).
    tp: Vec<u64>,
    /// Number of positive samples.
    positives: u64,
    /// Number of negative samples.
    negatives: u64,
    /// Whether collinear points were dropped.
    intermediate: Intermediate,
}

/// Checks that `scores` and `labels` pair up, are not empty and the scores are finite.
fn check_scores(scores: &[f64], labels: &[bool]) -> Result<()> {
    if labels.len() != scores.len() {
        return Err(DetectError::LengthMismatch {
            name: "labels",
            expected: scores.len(),
            got: labels.len(),
        });
    }
    if scores.is_empty() {
        return Err(DetectError::Empty { what: "scores" });
    }
    Ok(lsw_core::check_finite_f64("scores", scores)?)
}

/// Checks a score/label pair of slices for the ROC functions ([`check_scores`], and both
/// classes present); returns the (positive, negative) counts.
fn check_inputs(scores: &[f64], labels: &[bool]) -> Result<(u64, u64)> {
    check_scores(scores, labels)?;
    let positives = labels.iter().filter(|&&l| l).count() as u64;
    let negatives = labels.len() as u64 - positives;
    if positives == 0 {
        return Err(DetectError::MissingClass {
            class: Class::Positive,
            what: "the true positive rate",
        });
    }
    if negatives == 0 {
        return Err(DetectError::MissingClass {
            class: Class::Negative,
            what: "the false positive rate",
        });
    }
    Ok((positives, negatives))
}

impl Roc {
    /// Builds the ROC curve of `scores` (any finite reals; higher means "positive")
    /// against `labels` (`true` = positive), like `sklearn.metrics.roc_curve`.
    ///
    /// ```
    /// use lsw_detect::{Intermediate, Roc};
    /// let roc = Roc::new(&[0.1, 0.4, 0.35, 0.8], &[false, false, true, true], Intermediate::Drop)?;
    /// assert_eq!(roc.fpr(), [0.0, 0.0, 0.5, 0.5, 1.0]);
    /// assert_eq!(roc.tpr(), [0.0, 0.5, 0.5, 1.0, 1.0]);
    /// assert_eq!(roc.auc(), 0.75);
    /// # Ok::<(), lsw_detect::DetectError>(())
    /// ```
    ///
    /// # Errors
    /// [`DetectError::LengthMismatch`], [`DetectError::Empty`],
    /// [`DetectError::NonFiniteScore`] for NaN or infinite scores, and
    /// [`DetectError::MissingClass`] when either class has no samples.
    pub fn new(scores: &[f64], labels: &[bool], intermediate: Intermediate) -> Result<Self> {
        let (positives, negatives) = check_inputs(scores, labels)?;
        let mut order: Vec<usize> = (0..scores.len()).collect();
        // Decreasing score; all finite, so total_cmp is a plain numeric order except
        // that it separates -0.0 from 0.0, which stay adjacent and are grouped below.
        order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));

        // One point per distinct score: counts after the last sample of each group.
        let mut thr = Vec::new();
        let mut tps = Vec::new();
        let mut fps = Vec::new();
        let (mut tp, mut fp) = (0u64, 0u64);
        for (rank, &i) in order.iter().enumerate() {
            if labels[i] {
                tp += 1;
            } else {
                fp += 1;
            }
            let last_of_group = match order.get(rank + 1) {
                Some(&j) => scores[j] != scores[i],
                None => true,
            };
            if last_of_group {
                thr.push(scores[i]);
                tps.push(tp);
                fps.push(fp);
            }
        }

        if intermediate == Intermediate::Drop && fps.len() > 2 {
            let m = fps.len();
            let second_diff_nonzero = |x: &[u64], k: usize| {
                // x[k+1] - 2 x[k] + x[k-1] != 0, in exact integer arithmetic.
                x[k + 1] + x[k - 1] != 2 * x[k]
            };
            let keep: Vec<bool> = (0..m)
                .map(|k| {
                    k == 0
                        || k == m - 1
                        || second_diff_nonzero(&fps, k)
                        || second_diff_nonzero(&tps, k)
                })
                .collect();
            let mut w = 0;
            for k in 0..m {
                if keep[k] {
                    thr[w] = thr[k];
                    tps[w] = tps[k];
                    fps[w] = fps[k];
                    w += 1;
                }
            }
            thr.truncate(w);
            tps.truncate(w);
            fps.truncate(w);
        }

        let mut thresholds = Vec::with_capacity(thr.len() + 1);
        thresholds.push(f64::INFINITY);
        thresholds.extend_from_slice(&thr);
        let mut tp_col = Vec::with_capacity(tps.len() + 1);
        tp_col.push(0);
        tp_col.extend_from_slice(&tps);
        let mut fp_col = Vec::with_capacity(fps.len() + 1);
        fp_col.push(0);
        fp_col.extend_from_slice(&fps);
        let fpr = fp_col
            .iter()
            .map(|&f| f as f64 / negatives as f64)
            .collect();
        let tpr = tp_col
            .iter()
            .map(|&t| t as f64 / positives as f64)
            .collect();
        Ok(Self {
            thresholds,
            fpr,
            tpr,
            fp: fp_col,
            tp: tp_col,
            positives,
            negatives,
            intermediate,
        })
    }

    /// Decision thresholds, decreasing; `thresholds()[0] = +inf`.
    pub fn thresholds(&self) -> &[f64] {
        &self.thresholds
    }

    /// False positive rate `fp / negatives` at each threshold (never decreasing).
    pub fn fpr(&self) -> &[f64] {
        &self.fpr
    }

    /// True positive rate `tp / positives` at each threshold (never decreasing).
    pub fn tpr(&self) -> &[f64] {
        &self.tpr
    }

    /// False positives (negatives with `score >= threshold`) at each threshold.
    pub fn fp(&self) -> &[u64] {
        &self.fp
    }

    /// True positives (positives with `score >= threshold`) at each threshold.
    pub fn tp(&self) -> &[u64] {
        &self.tp
    }

    /// Number of positive samples.
    pub fn positives(&self) -> u64 {
        self.positives
    }

    /// Number of negative samples.
    pub fn negatives(&self) -> u64 {
        self.negatives
    }

    /// Whether collinear points were dropped.
    pub fn intermediate(&self) -> Intermediate {
        self.intermediate
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.thresholds.len()
    }

    /// Whether there are no points (never true for a curve built by [`Roc::new`]).
    pub fn is_empty(&self) -> bool {
        self.thresholds.is_empty()
    }

    /// Area under the curve by the trapezoidal rule, in `[0, 1]` (numpy's `trapezoid`,
    /// as in `sklearn.metrics.auc`).
    pub fn auc(&self) -> f64 {
        let mut area = 0.0;
        for k in 1..self.len() {
            area += (self.fpr[k] - self.fpr[k - 1]) * (self.tpr[k] + self.tpr[k - 1]) / 2.0;
        }
        area
    }

    /// True negative rate `1 - fpr` at point `k`, computed from the counts.
    pub fn tnr(&self, k: usize) -> f64 {
        (self.negatives - self.fp[k]) as f64 / self.negatives as f64
    }

    /// The confusion counts at point `k`.
    pub fn confusion(&self, k: usize) -> Confusion {
        Confusion {
            true_positives: self.tp[k],
            false_negatives: self.positives - self.tp[k],
            true_negatives: self.negatives - self.fp[k],
            false_positives: self.fp[k],
        }
    }
}

/// Area under the ROC curve, equal to `sklearn.metrics.roc_auc_score(labels, scores)`.
///
/// # Errors
/// As [`Roc::new`].
pub fn roc_auc(scores: &[f64], labels: &[bool]) -> Result<f64> {
    Ok(Roc::new(scores, labels, Intermediate::Drop)?.auc())
}

/// Confusion counts of a binary decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct Confusion {
    /// Positives predicted positive.
    pub true_positives: u64,
    /// Positives predicted negative (missed obstacles).
    pub false_negatives: u64,
    /// Negatives predicted negative.
    pub true_negatives: u64,
    /// Negatives predicted positive (false stops).
    pub false_positives: u64,
}

impl Confusion {
    /// Counts the decisions `score >= threshold` against `labels`.
    ///
    /// Unlike [`Roc::new`] this accepts a set with one class missing (its rate is then
    /// `None`), since per-object tables hold positives only.
    ///
    /// # Errors
    /// [`DetectError::ThresholdOutOfRange`] for a threshold outside `[0, 1]`,
    /// [`DetectError::LengthMismatch`], [`DetectError::Empty`] and
    /// [`DetectError::NonFiniteScore`].
    pub fn at_threshold(scores: &[f64], labels: &[bool], threshold: f64) -> Result<Self> {
        check_threshold(threshold)?;
        check_scores(scores, labels)?;
        let mut c = Confusion::default();
        for (&s, &l) in scores.iter().zip(labels) {
            c.add(l, s >= threshold);
        }
        Ok(c)
    }

    /// Adds one sample with true class `positive` and decision `predicted_positive`.
    pub fn add(&mut self, positive: bool, predicted_positive: bool) {
        match (positive, predicted_positive) {
            (true, true) => self.true_positives += 1,
            (true, false) => self.false_negatives += 1,
            (false, false) => self.true_negatives += 1,
            (false, true) => self.false_positives += 1,
        }
    }

    /// Number of positive samples.
    pub fn positives(&self) -> u64 {
        self.true_positives + self.false_negatives
    }

    /// Number of negative samples.
    pub fn negatives(&self) -> u64 {
        self.true_negatives + self.false_positives
    }

    /// True positive rate (sensitivity); `None` without positives.
    pub fn tpr(&self) -> Option<f64> {
        ratio(self.true_positives, self.positives())
    }

    /// True negative rate (specificity); `None` without negatives.
    pub fn tnr(&self) -> Option<f64> {
        ratio(self.true_negatives, self.negatives())
    }

    /// Accuracy `(tp + tn) / all`; `None` for an empty set.
    pub fn accuracy(&self) -> Option<f64> {
        ratio(
            self.true_positives + self.true_negatives,
            self.positives() + self.negatives(),
        )
    }
}

fn ratio(num: u64, den: u64) -> Option<f64> {
    (den > 0).then(|| num as f64 / den as f64)
}

/// Serialises `+inf` / `-inf` thresholds as JSON `null` (JSON has no infinity) and reads
/// `null` back as `+inf`.
mod inf_as_null {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        let opt: Vec<Option<f64>> = v
            .iter()
            .map(|&x| if x.is_finite() { Some(x) } else { None })
            .collect();
        opt.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        let opt: Vec<Option<f64>> = Vec::deserialize(d)?;
        Ok(opt
            .into_iter()
            .map(|x| x.unwrap_or(f64::INFINITY))
            .collect())
    }
}
