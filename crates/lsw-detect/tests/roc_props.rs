//! Properties of the ROC, AUC and threshold selection, against brute-force oracles.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lsw_detect::{Confusion, DetectError, Intermediate, Roc};
use proptest::prelude::*;

/// Mann-Whitney AUC: P(score_pos > score_neg) + 0.5 P(equal), by brute force.
fn mann_whitney(scores: &[f64], labels: &[bool]) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for (i, &si) in scores.iter().enumerate() {
        for (j, &sj) in scores.iter().enumerate() {
            if labels[i] && !labels[j] {
                den += 1.0;
                if si > sj {
                    num += 1.0;
                } else if si == sj {
                    num += 0.5;
                }
            }
        }
    }
    num / den
}

/// Scores on a coarse grid (many ties) with both classes present.
fn case() -> impl Strategy<Value = (Vec<f64>, Vec<bool>)> {
    (2usize..80).prop_flat_map(|n| {
        (
            proptest::collection::vec((0u32..12).prop_map(|k| f64::from(k) / 11.0), n),
            proptest::collection::vec(any::<bool>(), n),
        )
            .prop_map(|(s, mut l)| {
                l[0] = true;
                l[1] = false;
                (s, l)
            })
    })
}

proptest! {
    #[test]
    fn roc_is_monotone_and_spans_the_unit_square((s, l) in case()) {
        for mode in [Intermediate::Keep, Intermediate::Drop] {
            let roc = Roc::new(&s, &l, mode).unwrap();
            prop_assert_eq!(roc.thresholds()[0], f64::INFINITY);
            prop_assert_eq!((roc.fpr()[0], roc.tpr()[0]), (0.0, 0.0));
            prop_assert_eq!((roc.fpr()[roc.len() - 1], roc.tpr()[roc.len() - 1]), (1.0, 1.0));
            for k in 1..roc.len() {
                prop_assert!(roc.thresholds()[k] < roc.thresholds()[k - 1]);
                prop_assert!(roc.fpr()[k] >= roc.fpr()[k - 1]);
                prop_assert!(roc.tpr()[k] >= roc.tpr()[k - 1]);
            }
            let auc = roc.auc();
            prop_assert!((0.0..=1.0).contains(&auc));
        }
    }

    #[test]
    fn auc_is_the_mann_whitney_statistic_with_ties_half((s, l) in case()) {
        let keep = Roc::new(&s, &l, Intermediate::Keep).unwrap();
        let drop = Roc::new(&s, &l, Intermediate::Drop).unwrap();
        let mw = mann_whitney(&s, &l);
        prop_assert!((keep.auc() - mw).abs() < 1e-12);
        prop_assert!((drop.auc() - mw).abs() < 1e-12);
        // Dropped points are a subset of the kept ones, same ends.
        prop_assert!(drop.len() <= keep.len());
        for k in 0..drop.len() {
            let j = keep.thresholds().iter().position(|&t| t == drop.thresholds()[k]).unwrap();
            prop_assert_eq!((keep.fp()[j], keep.tp()[j]), (drop.fp()[k], drop.tp()[k]));
        }
    }

    #[test]
    fn points_are_the_confusion_counts_at_their_thresholds((s, l) in case()) {
        let roc = Roc::new(&s, &l, Intermediate::Keep).unwrap();
        for k in 1..roc.len() {
            let t = roc.thresholds()[k];
            let c = Confusion::at_threshold(&s, &l, t).unwrap();
            prop_assert_eq!(c, roc.confusion(k));
        }
        // Every distinct score is a threshold.
        let mut distinct = s.clone();
        distinct.sort_by(|a, b| b.total_cmp(a));
        distinct.dedup();
        prop_assert_eq!(&roc.thresholds()[1..], &distinct[..]);
    }

    #[test]
    fn choices_equal_brute_force((s, l) in case(), target in 0.0f64..1.0) {
        let roc = Roc::new(&s, &l, Intermediate::Keep).unwrap();
        let mut distinct = s.clone();
        distinct.sort_by(|a, b| b.total_cmp(a));
        distinct.dedup();
        let rates = |t: f64| {
            let c = Confusion::at_threshold(&s, &l, t).unwrap();
            let fpr = c.false_positives as f64 / c.negatives() as f64;
            (c.tpr().unwrap(), fpr, c.tnr().unwrap())
        };
        // Youden: the highest threshold among the maxima of tpr - fpr.
        let mut best = (f64::NEG_INFINITY, f64::NAN);
        for &t in &distinct {
            let (tpr, fpr, _) = rates(t);
            if tpr - fpr > best.0 { best = (tpr - fpr, t); }
        }
        prop_assert_eq!(roc.youden().unwrap().threshold, best.1);
        // TNR target: the lowest threshold whose TNR reaches it.
        let lowest = distinct.iter().copied().rfind(|&t| rates(t).2 >= target - 1e-12);
        match (roc.lowest_threshold_for_tnr(target), lowest) {
            (Ok(c), Some(t)) => prop_assert_eq!(c.threshold, t),
            (Err(DetectError::TargetUnreachable { .. }), None) => {}
            (a, b) => prop_assert!(false, "{:?} vs {:?}", a, b),
        }
    }
}

#[test]
fn perfect_scorer_has_auc_one_and_the_knee_at_the_corner() {
    let s: Vec<f64> = (0..50).map(|i| f64::from(i) / 49.0).collect();
    let l: Vec<bool> = (0..50).map(|i| i >= 30).collect();
    let roc = Roc::new(&s, &l, Intermediate::Drop).unwrap();
    assert_eq!(roc.auc(), 1.0);
    let knee = roc.knee().unwrap();
    assert_eq!((knee.fpr, knee.tpr), (0.0, 1.0));
    assert_eq!(knee.threshold, s[30]);
    assert_eq!(roc.youden().unwrap().threshold, s[30]);
    // Reversed scores: AUC 0.
    let r: Vec<f64> = s.iter().map(|v| 1.0 - v).collect();
    assert_eq!(Roc::new(&r, &l, Intermediate::Drop).unwrap().auc(), 0.0);
}

#[test]
fn random_scorer_has_auc_about_one_half() {
    // Seeded LCG; for 2000 + 2000 samples the AUC's standard deviation is about 0.0065.
    let mut state = 12345u64;
    let mut next = || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let s: Vec<f64> = (0..4000).map(|_| next()).collect();
    let l: Vec<bool> = (0..4000).map(|i| i % 2 == 0).collect();
    let auc = Roc::new(&s, &l, Intermediate::Drop).unwrap().auc();
    assert!((auc - 0.5).abs() < 0.03, "AUC {auc}");
}

#[test]
fn bad_input_is_a_typed_error() {
    assert_eq!(
        Roc::new(&[], &[], Intermediate::Drop),
        Err(DetectError::Empty { what: "scores" })
    );
    assert!(matches!(
        Roc::new(&[0.1, 0.2], &[true, true], Intermediate::Drop),
        Err(DetectError::MissingClass {
            class: lsw_core::Class::Negative,
            ..
        })
    ));
    assert!(matches!(
        Roc::new(&[0.1, 0.2], &[false, false], Intermediate::Drop),
        Err(DetectError::MissingClass {
            class: lsw_core::Class::Positive,
            ..
        })
    ));
    assert!(matches!(
        Roc::new(&[0.1, f64::NAN], &[true, false], Intermediate::Drop),
        Err(DetectError::NonFiniteScore { index: 1, .. })
    ));
    assert!(matches!(
        Roc::new(&[0.1, 0.2], &[true], Intermediate::Drop),
        Err(DetectError::LengthMismatch {
            expected: 2,
            got: 1,
            ..
        })
    ));
    assert_eq!(
        Confusion::at_threshold(&[0.5], &[true], 1.5),
        Err(DetectError::ThresholdOutOfRange { value: 1.5 })
    );
    assert_eq!(
        Confusion::at_threshold(&[0.5], &[true], -0.1),
        Err(DetectError::ThresholdOutOfRange { value: -0.1 })
    );
    assert!(matches!(
        Confusion::at_threshold(&[0.5], &[true], f64::NAN),
        Err(DetectError::ThresholdOutOfRange { .. })
    ));
    let roc = Roc::new(&[0.1, 0.2], &[true, false], Intermediate::Keep).unwrap();
    assert!(matches!(
        roc.lowest_threshold_for_tnr(1.2),
        Err(DetectError::InvalidParameter {
            name: "tnr_target",
            ..
        })
    ));
    // The top score is a negative: TNR 1 is only reached by never stopping.
    assert!(matches!(
        roc.lowest_threshold_for_tnr(1.0),
        Err(DetectError::TargetUnreachable { .. })
    ));
}

#[test]
fn roc_serialises_the_infinite_threshold_as_null_and_reads_it_back() {
    let roc = Roc::new(
        &[0.1, 0.4, 0.35, 0.8],
        &[false, false, true, true],
        Intermediate::Drop,
    )
    .unwrap();
    let json = serde_json::to_string(&roc).unwrap();
    assert!(json.contains("\"thresholds\":[null,0.8"), "{json}");
    let back: Roc = serde_json::from_str(&json).unwrap();
    assert_eq!(back, roc);
}
