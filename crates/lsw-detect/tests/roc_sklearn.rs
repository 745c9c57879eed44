//! ROC points, thresholds and AUC against scikit-learn.
//!
//! The reference is `fixtures/detect/roc_cases.json`, written by the seeded
//! `fixtures/detect/gen_roc.py` (scikit-learn's `roc_curve` with `drop_intermediate`
//! True and False, `roc_auc_score`, and numpy argmax/argmin choices on the full curve).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lsw_detect::{DetectError, Intermediate, Roc};
use serde::Deserialize;

const TOL: f64 = 1e-9;

#[derive(Deserialize)]
struct Curve {
    fpr: Vec<f64>,
    tpr: Vec<f64>,
    thresholds: Vec<Option<f64>>,
}

#[derive(Deserialize)]
struct Choices {
    youden_index: usize,
    youden_threshold: f64,
    knee_index: usize,
    knee_threshold: f64,
    tnr_target: f64,
    tnr_target_index: Option<usize>,
    tnr_target_threshold: Option<f64>,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    labels: Vec<bool>,
    scores: Vec<f64>,
    drop: Curve,
    keep: Curve,
    choices: Choices,
    roc_auc_score: f64,
}

#[derive(Deserialize)]
struct Doc {
    cases: Vec<Case>,
}

fn load() -> Doc {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/detect/roc_cases.json"
    );
    let text = std::fs::read_to_string(path).expect("fixture present");
    serde_json::from_str(&text).expect("fixture parses")
}

/// Largest absolute difference between our curve and scikit-learn's, after checking
/// that they have the same points.
fn compare(name: &str, ours: &Roc, theirs: &Curve) -> f64 {
    assert_eq!(ours.len(), theirs.fpr.len(), "{name}: number of points");
    let mut worst = 0.0f64;
    for k in 0..ours.len() {
        worst = worst
            .max((ours.fpr()[k] - theirs.fpr[k]).abs())
            .max((ours.tpr()[k] - theirs.tpr[k]).abs());
        match theirs.thresholds[k] {
            None => assert_eq!(ours.thresholds()[k], f64::INFINITY, "{name}: point {k}"),
            Some(t) => worst = worst.max((ours.thresholds()[k] - t).abs()),
        }
    }
    worst
}

#[test]
fn roc_points_and_auc_equal_sklearn() {
    let doc = load();
    assert!(doc.cases.len() >= 10);
    let mut worst_points = 0.0f64;
    let mut worst_auc = 0.0f64;
    for c in &doc.cases {
        let drop = Roc::new(&c.scores, &c.labels, Intermediate::Drop).expect("valid case");
        let keep = Roc::new(&c.scores, &c.labels, Intermediate::Keep).expect("valid case");
        let d = compare(&c.name, &drop, &c.drop).max(compare(&c.name, &keep, &c.keep));
        assert!(d <= TOL, "{}: points differ by {d}", c.name);
        worst_points = worst_points.max(d);
        let a = (drop.auc() - c.roc_auc_score).abs();
        assert!(
            a <= TOL,
            "{}: AUC {} vs {}",
            c.name,
            drop.auc(),
            c.roc_auc_score
        );
        // The area does not depend on dropping collinear points.
        assert!((keep.auc() - c.roc_auc_score).abs() <= TOL, "{}", c.name);
        let via_fn = lsw_detect::roc_auc(&c.scores, &c.labels).expect("valid case");
        assert_eq!(via_fn, drop.auc());
        worst_auc = worst_auc.max(a);
    }
    println!("max |ROC point/threshold difference| = {worst_points:e}, max |AUC difference| = {worst_auc:e}");
}

#[test]
fn threshold_choices_equal_numpy_on_the_full_curve() {
    for c in &load().cases {
        let keep = Roc::new(&c.scores, &c.labels, Intermediate::Keep).expect("valid case");
        let y = keep.youden().expect("finite points");
        assert_eq!(y.index, c.choices.youden_index, "{}: Youden", c.name);
        assert!((y.threshold - c.choices.youden_threshold).abs() <= TOL);
        let k = keep.knee().expect("finite points");
        assert_eq!(k.index, c.choices.knee_index, "{}: knee", c.name);
        assert!((k.threshold - c.choices.knee_threshold).abs() <= TOL);
        match (
            keep.lowest_threshold_for_tnr(c.choices.tnr_target),
            c.choices.tnr_target_index,
        ) {
            (Ok(t), Some(i)) => {
                assert_eq!(t.index, i, "{}: TNR target", c.name);
                let want = c.choices.tnr_target_threshold.expect("index has threshold");
                assert!((t.threshold - want).abs() <= TOL);
                assert!(t.tnr >= c.choices.tnr_target - 1e-12);
            }
            (Err(DetectError::TargetUnreachable { target, .. }), None) => {
                assert_eq!(target, c.choices.tnr_target);
            }
            (got, want) => panic!("{}: TNR target {got:?} vs index {want:?}", c.name),
        }
    }
}
