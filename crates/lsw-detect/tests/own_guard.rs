//! The own-link guard in the evaluation and in the threshold choice: a datapoint's
//! clearance is the least of its windows', it is decided at the guard's threshold
//! within the guard, the streaming metrics use the guarded detector, and
//! `choose_guarded` gives the far ROC's choice and the lowest near threshold its TNR
//! target admits.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lsw_core::ArmMotion;
use lsw_detect::{
    choose_guarded, datapoints, evaluate, Datapoint, DetectError, DetectorConfig, EvalConfig,
    Intermediate, MeanDetector, OwnGuard, Roc, ThresholdMethod, Trial, TrialScores,
};
use proptest::prelude::*;

/// A 1 s trial (100 score windows) with an approach at 0.9 s or nothing near.
fn trial(id: usize, positive: bool, scores: Vec<f32>, clearance: Vec<f64>) -> TrialScores {
    TrialScores {
        trial: Trial {
            id: format!("t{id}"),
            scenario: "s".into(),
            object: positive.then(|| "hand".into()),
            day: 1,
            duration_s: 1.0,
            impact_time_s: positive.then_some(0.9),
            arm_motion: ArmMotion::Random,
        },
        start_s: 0.0,
        scores,
        clearance_m: Some(clearance),
    }
}

/// Trials of 100 windows: each a label, a score level and a clearance in two halves
/// (so that some datapoints see both).
fn trials_strategy() -> impl Strategy<Value = Vec<TrialScores>> {
    proptest::collection::vec((any::<bool>(), 0u32..=100, 0u32..=80, 0u32..=80), 2..40).prop_map(
        |ts| {
            let mut out: Vec<TrialScores> = ts
                .into_iter()
                .enumerate()
                .map(|(i, (pos, s, c0, c1))| {
                    let score = s as f32 / 100.0;
                    let mut c = vec![f64::from(c0) / 1000.0; 50];
                    c.extend(vec![f64::from(c1) / 1000.0; 50]);
                    trial(i, pos, vec![score; 100], c)
                })
                .collect();
            // both classes far from any own link, so that the far ROC exists
            let n = out.len();
            out.push(trial(n, true, vec![0.8; 100], vec![0.5; 100]));
            out.push(trial(n + 1, false, vec![0.1; 100], vec![0.5; 100]));
            out
        },
    )
}

fn guarded(threshold: f64, clearance_m: f64, guard: f64) -> DetectorConfig {
    DetectorConfig {
        threshold,
        own_guard: Some(OwnGuard {
            clearance_m,
            threshold: guard,
        }),
        ..DetectorConfig::default()
    }
}

proptest! {
    #[test]
    fn the_evaluation_decides_each_datapoint_as_the_guarded_detector_does(
        trials in trials_strategy(),
        threshold in (0u32..=10).prop_map(|k| f64::from(k) / 10.0),
        guard_mm in 1u32..=80,
        raise in (0u32..=10).prop_map(|k| f64::from(k) / 10.0),
    ) {
        let detector = guarded(threshold, f64::from(guard_mm) / 1000.0, (threshold + raise).min(1.0));
        let g = detector.own_guard.unwrap();
        let cfg = EvalConfig { detector: detector.clone(), ..EvalConfig::default() };
        let points = datapoints(&trials, &cfg).unwrap();
        let (mut tp, mut fp, mut n_pos, mut n_neg) = (0u64, 0u64, 0u64, 0u64);
        for p in &points {
            let t = &trials[p.trial];
            let span = p.window.first_window..p.window.first_window + p.window.n_windows;
            let least = t.clearance_m.as_ref().unwrap()[span]
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            prop_assert_eq!(p.clearance_m, Some(least));
            let at = if least < g.clearance_m { g.threshold } else { threshold };
            let hit = p.score >= at;
            if p.positive { n_pos += 1; tp += u64::from(hit); } else { n_neg += 1; fp += u64::from(hit); }
        }
        let r = evaluate(&trials, &cfg).unwrap();
        prop_assert_eq!(r.overall.confusion.true_positives, tp);
        prop_assert_eq!(r.overall.confusion.false_positives, fp);
        prop_assert_eq!(r.overall.confusion.false_negatives, n_pos - tp);
        prop_assert_eq!(r.overall.confusion.true_negatives, n_neg - fp);
        // the streaming metrics are the guarded detector's
        for (t, o) in trials.iter().zip(&r.trials) {
            let mut det = MeanDetector::new(&detector).unwrap();
            let mut events = Vec::new();
            det.process_with_clearance(&t.scores, t.clearance_m.as_ref().unwrap(), &mut events).unwrap();
            let stops = events.iter().filter(|e| e.kind == lsw_detect::EventKind::Stop).count();
            prop_assert_eq!(o.stops, stops as u64);
        }
    }

    #[test]
    fn choose_guarded_takes_the_far_roc_and_the_lowest_near_threshold_its_target_admits(
        trials in trials_strategy(),
        guard_mm in 1u32..=80,
        near_tnr in prop_oneof![Just(1.0), Just(0.995), Just(0.9), Just(0.5)],
        knee in any::<bool>(),
    ) {
        let clearance_m = f64::from(guard_mm) / 1000.0;
        let points = datapoints(&trials, &EvalConfig::default()).unwrap();
        let method = if knee { ThresholdMethod::Knee } else { ThresholdMethod::TnrTarget { target: 0.9 } };
        let chosen = choose_guarded(&points, clearance_m, method, near_tnr);
        // far: the rule on the ROC of the datapoints at or beyond the clearance alone
        let far: Vec<&Datapoint> = points.iter().filter(|p| p.clearance_m.unwrap() >= clearance_m).collect();
        let roc = Roc::new(
            &far.iter().map(|p| p.score).collect::<Vec<_>>(),
            &far.iter().map(|p| p.positive).collect::<Vec<_>>(),
            Intermediate::Keep,
        ).unwrap();
        let want = if knee { roc.knee() } else { roc.lowest_threshold_for_tnr(0.9) };
        // a far TNR target no threshold reaches is the far ROC's own error
        let want = match want {
            Ok(w) => w,
            Err(w) => {
                prop_assert_eq!(chosen.unwrap_err(), w);
                return Ok(());
            }
        };
        let near: Vec<f64> = points
            .iter()
            .filter(|p| !p.positive && p.clearance_m.unwrap() < clearance_m)
            .map(|p| p.score)
            .collect();
        let n = near.len();
        let allowed = (n as f64 * (1.0 - near_tnr) + 1e-9).floor() as usize;
        let fps = |t: f64| near.iter().filter(|&&s| s >= t).count();
        if fps(1.0) > allowed {
            // more near obstacle-free datapoints score 1 than the target admits
            prop_assert!(
                matches!(chosen, Err(DetectError::TargetUnreachable { target, .. }) if target == near_tnr),
                "{:?}", chosen
            );
            return Ok(());
        }
        let c = chosen.unwrap();
        prop_assert_eq!(&c.far, &want);
        // near: at most floor(n (1 - target)) false positives, and any lower threshold
        // admits more (unless the far threshold is what holds it up)
        prop_assert_eq!(c.near_negatives, n as u64);
        prop_assert!(c.near_threshold >= c.far.threshold);
        prop_assert!(fps(c.near_threshold) <= allowed);
        prop_assert_eq!(c.near_false_positives, fps(c.near_threshold) as u64);
        if c.near_threshold > c.far.threshold && c.near_threshold > 0.0 {
            prop_assert!(fps(c.near_threshold.next_down()) > allowed);
        }
        // the confusion with both thresholds applied, and the guard it gives
        let g = c.guard();
        let cfg = EvalConfig {
            detector: DetectorConfig { threshold: c.far.threshold, own_guard: Some(g), ..DetectorConfig::default() },
            ..EvalConfig::default()
        };
        let r = evaluate(&trials, &cfg).unwrap();
        prop_assert_eq!(r.overall.confusion, c.confusion);
        prop_assert_eq!((g.clearance_m, g.threshold), (clearance_m, c.near_threshold));
    }
}

#[test]
fn a_guarded_evaluation_needs_every_trials_clearance() {
    let mut plain = trial(0, false, vec![0.2; 100], vec![0.1; 100]);
    plain.clearance_m = None;
    let trials = [trial(1, true, vec![0.9; 100], vec![0.1; 100]), plain];
    let cfg = EvalConfig {
        detector: guarded(0.5, 0.03, 0.8),
        ..EvalConfig::default()
    };
    match evaluate(&trials, &cfg) {
        Err(DetectError::InTrial { trial, cause }) => {
            assert_eq!(trial, "t0");
            assert_eq!(*cause, DetectError::MissingClearance);
        }
        other => panic!("{other:?}"),
    }
    // without a guard the same trials evaluate, the clearance unused
    let r = evaluate(&trials, &EvalConfig::default()).unwrap();
    assert_eq!(r.overall.confusion.true_positives, 1);
    // one clearance per score, each >= 0
    for bad in [
        vec![0.1; 99],
        {
            let mut c = vec![0.1; 100];
            c[7] = -0.01;
            c
        },
        {
            let mut c = vec![0.1; 100];
            c[7] = f64::NAN;
            c
        },
    ] {
        let t = [
            trial(1, true, vec![0.9; 100], bad),
            trial(0, false, vec![0.2; 100], vec![0.1; 100]),
        ];
        assert!(matches!(
            evaluate(&t, &EvalConfig::default()),
            Err(DetectError::InvalidTrial { .. })
        ));
    }
    // choose_guarded refuses datapoints without a clearance and bad parameters
    let mut pts = datapoints(&trials, &EvalConfig::default()).unwrap();
    assert!(matches!(
        choose_guarded(&pts, 0.03, ThresholdMethod::Knee, 0.995),
        Err(DetectError::MissingClearance)
    ));
    pts.retain(|p| p.clearance_m.is_some());
    for (c, t) in [
        (0.0, 0.995),
        (f64::NAN, 0.995),
        (1.5, 0.995),
        (0.03, 1.5),
        (0.03, f64::NAN),
    ] {
        assert!(matches!(
            choose_guarded(&pts, c, ThresholdMethod::Knee, t),
            Err(DetectError::InvalidParameter { .. })
        ));
    }
}

#[test]
fn a_near_obstacle_free_score_of_one_leaves_no_near_threshold() {
    let trials = [
        trial(0, true, vec![0.9; 100], vec![0.5; 100]),
        trial(1, false, vec![0.1; 100], vec![0.5; 100]),
        trial(2, false, vec![1.0; 100], vec![0.01; 100]),
    ];
    let pts = datapoints(&trials, &EvalConfig::default()).unwrap();
    match choose_guarded(&pts, 0.03, ThresholdMethod::Knee, 1.0) {
        Err(DetectError::TargetUnreachable { target, best_tnr }) => {
            assert_eq!((target, best_tnr), (1.0, 0.0));
        }
        other => panic!("{other:?}"),
    }
    // with a budget that admits them, the guard's threshold is the far one
    let c = choose_guarded(&pts, 0.03, ThresholdMethod::Knee, 0.0).unwrap();
    assert_eq!(c.near_threshold, c.far.threshold);
    assert_eq!((c.near_negatives, c.near_false_positives), (3, 3));
}
