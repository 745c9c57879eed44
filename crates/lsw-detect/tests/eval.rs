//! The evaluation protocol: the paper's window arithmetic, metrics on hand-built trials,
//! splits, errors, and the speed limit.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lsw_detect::{
    datapoints, evaluate, negative_windows, positive_window, required_detection_distance,
    run_mean_detector, speed_limit, window_mean, DetectError, DetectorConfig, EvalConfig,
    SpeedLimitConfig, Split, Trial, TrialScores, PAPER_DETECTION_DISTANCE_M, PAPER_RESPONSE_TIME_S,
    PAPER_WORST_DETECTION_DISTANCE_M,
};

use lsw_core::ArmMotion;

fn trial(
    id: &str,
    scenario: &str,
    object: Option<&str>,
    day: u32,
    impact: Option<f64>,
    scores: Vec<f32>,
) -> TrialScores {
    TrialScores {
        trial: Trial {
            id: id.into(),
            scenario: scenario.into(),
            object: object.map(Into::into),
            day,
            duration_s: scores.len() as f64 * 0.01,
            impact_time_s: impact,
            arm_motion: ArmMotion::Trajectory,
        },
        start_s: 0.0,
        scores,
        clearance_m: None,
    }
}

#[test]
fn positive_window_is_the_papers_sample_exact_at_96_khz() {
    let cfg = EvalConfig::default();
    assert_eq!(cfg.window_samples(), 960);
    let t = trial("a", "s", Some("hand"), 1, Some(5.0), vec![0.0; 600]);
    let w = positive_window(&t, &cfg).unwrap();
    // 0.5 s .. 0.2 s before an impact at 5 s = 480 000 samples.
    assert_eq!(w.segment_start_sample, 480_000 - 48_000);
    assert_eq!(w.segment_end_sample, 480_000 - 19_200);
    assert_eq!((w.start_sample, w.end_sample), (432_000, 460_800));
    assert_eq!(w.end_sample - w.start_sample, 28_800); // 0.3 s
    assert_eq!((w.first_window, w.n_windows), (450, 30)); // windows 450 ..= 479
    assert_eq!(w.misalignment_samples(), 0);
    assert!((w.start_s(96_000.0) - 4.5).abs() < 1e-12);
    assert!((w.end_s(96_000.0) - 4.8).abs() < 1e-12);

    // A stream that starts 0.25 s into the recording: same samples, other indices.
    let mut shifted = trial("b", "s", Some("hand"), 1, Some(5.0), vec![0.0; 600]);
    shifted.start_s = 0.25;
    let w = positive_window(&shifted, &cfg).unwrap();
    assert_eq!(
        (w.first_window, w.start_sample, w.end_sample),
        (425, 432_000, 460_800)
    );

    // Impacts off the window grid: the nearest grid-aligned 30 windows.
    let off = trial("c", "s", Some("hand"), 1, Some(5.0033), vec![0.0; 600]);
    let w = positive_window(&off, &cfg).unwrap();
    assert_eq!(w.segment_start_sample, 480_317 - 48_000);
    assert_eq!((w.first_window, w.misalignment_samples()), (450, -317));
    let off = trial("d", "s", Some("hand"), 1, Some(5.0052), vec![0.0; 600]);
    let w = positive_window(&off, &cfg).unwrap();
    assert_eq!((w.first_window, w.misalignment_samples()), (451, 461));
    assert!(w.misalignment_samples().abs() <= 480);
}

#[test]
fn positive_window_outside_the_scores_is_an_error() {
    let cfg = EvalConfig::default();
    let early = trial("early", "s", Some("hand"), 1, Some(0.4), vec![0.0; 100]);
    assert!(matches!(
        positive_window(&early, &cfg),
        Err(DetectError::WindowOutOfRange { ref trial, .. }) if trial == "early"
    ));
    // Needs windows 450 .. 480: 479 scores are one short, 480 are enough.
    let short = trial("short", "s", Some("hand"), 1, Some(5.0), vec![0.0; 479]);
    assert!(matches!(
        positive_window(&short, &cfg),
        Err(DetectError::WindowOutOfRange { .. })
    ));
    let exact = trial("exact", "s", Some("hand"), 1, Some(5.0), vec![0.0; 480]);
    assert_eq!(positive_window(&exact, &cfg).unwrap().first_window, 450);
    let none = trial("none", "s", None, 1, None, vec![0.0; 480]);
    assert!(matches!(
        positive_window(&none, &cfg),
        Err(DetectError::InvalidTrial { .. })
    ));
}

#[test]
fn negative_windows_tile_the_recording() {
    let t = trial("n", "s", None, 1, None, vec![0.0; 100]);
    let w = negative_windows(&t, &EvalConfig::default()).unwrap();
    let firsts: Vec<usize> = w.iter().map(|w| w.first_window).collect();
    assert_eq!(firsts, [0, 30, 60]);
    assert_eq!((w[1].start_sample, w[1].end_sample), (28_800, 57_600));
    let every_hop = EvalConfig {
        negative_stride_windows: 10,
        ..EvalConfig::default()
    };
    assert_eq!(negative_windows(&t, &every_hop).unwrap().len(), 8);
}

#[test]
fn eval_config_rejects_inconsistent_windows() {
    let bad = EvalConfig {
        positive_start_before_impact_s: 0.55,
        ..EvalConfig::default()
    };
    assert!(matches!(
        bad.validate(),
        Err(DetectError::InvalidParameter {
            name: "positive_start_before_impact_s",
            ..
        })
    ));
    let bad = EvalConfig {
        detector: DetectorConfig {
            window_s: 0.010_01,
            ..DetectorConfig::default()
        },
        ..EvalConfig::default()
    };
    assert!(matches!(
        bad.validate(),
        Err(DetectError::InvalidParameter {
            name: "detector.window_s",
            ..
        })
    ));
    let bad = EvalConfig {
        detector: DetectorConfig {
            threshold: 1.5,
            ..DetectorConfig::default()
        },
        ..EvalConfig::default()
    };
    assert_eq!(
        bad.validate(),
        Err(DetectError::ThresholdOutOfRange { value: 1.5 })
    );
    assert!(EvalConfig {
        tnr_target: 2.0,
        ..EvalConfig::default()
    }
    .validate()
    .is_err());
}

/// Two approaches (one caught 0.3 s before impact, one missed) and two recordings with
/// nothing near (one with a 0.4 s burst of high scores).
fn dataset() -> Vec<TrialScores> {
    let mut caught = vec![0.1f32; 600];
    caught[440..500].fill(0.9);
    let missed = vec![0.1f32; 600];
    let mut noisy = vec![0.1f32; 1000];
    noisy[300..340].fill(0.9);
    let quiet = vec![0.05f32; 500];
    vec![
        trial(
            "caught",
            "moving-object",
            Some("hand"),
            1,
            Some(5.0),
            caught,
        ),
        trial(
            "missed",
            "moving-object",
            Some("stick"),
            2,
            Some(5.0),
            missed,
        ),
        trial("noisy", "negatives", None, 1, None, noisy),
        trial("quiet", "negatives", None, 2, None, quiet),
    ]
}

#[test]
fn evaluate_counts_rates_lead_times_and_false_stops() {
    let data = dataset();
    let cfg = EvalConfig::default();
    let r = evaluate(&data, &cfg).unwrap();
    let c = r.overall.confusion;
    // Negatives: 33 tiles of the noisy recording (one at 0.9), 16 of the quiet one.
    assert_eq!(
        (
            c.true_positives,
            c.false_negatives,
            c.true_negatives,
            c.false_positives
        ),
        (1, 1, 48, 1)
    );
    assert_eq!(r.overall.tpr, Some(0.5));
    assert_eq!(r.overall.tnr, Some(48.0 / 49.0));
    assert_eq!(r.overall.accuracy, Some(49.0 / 51.0));
    assert_eq!(r.threshold, 0.717);

    let objects: Vec<(&str, Option<f64>, Option<f64>)> = r
        .per_object
        .iter()
        .map(|g| (g.key.as_str(), g.rates.tpr, g.rates.tnr))
        .collect();
    assert_eq!(
        objects,
        [("hand", Some(1.0), None), ("stick", Some(0.0), None)]
    );
    let days: Vec<(&str, u64, u64)> = r
        .per_day
        .iter()
        .map(|g| {
            (
                g.key.as_str(),
                g.rates.confusion.positives(),
                g.rates.confusion.negatives(),
            )
        })
        .collect();
    assert_eq!(days, [("1", 1, 33), ("2", 1, 16)]);
    let scen: Vec<&str> = r.per_scenario.iter().map(|g| g.key.as_str()).collect();
    assert_eq!(scen, ["moving-object", "negatives"]);
    assert_eq!(r.per_arm_motion.len(), 1);

    // The caught approach: the decision at 4.6 s averages 10 x 0.1 + 20 x 0.9 = 0.633,
    // the one at 4.7 s thirty windows of 0.9: Stop at 4.7 s, 0.3 s before impact.
    let caught = &r.trials[0];
    assert!((caught.first_stop_s.unwrap() - 4.7).abs() < 1e-12);
    assert!((caught.lead_time_s.unwrap() - 0.3).abs() < 1e-9);
    assert_eq!(r.trials[1].first_stop_s, None);
    assert_eq!(r.lead_time.trials, 2);
    assert_eq!(r.lead_time.stopped_before_impact, 1);
    assert_eq!(r.lead_time.stopped_in_time, 1);
    assert!((r.lead_time.median_s.unwrap() - 0.3).abs() < 1e-9);

    // One Stop (at 3.3 s) in 15 s of negative recording: 4 per minute.
    assert_eq!(r.false_stops.stops, 1);
    assert!((r.false_stops.duration_s - 15.0).abs() < 1e-9);
    assert!((r.false_stops.per_minute.unwrap() - 4.0).abs() < 1e-9);
    assert!((r.trials[2].first_stop_s.unwrap() - 3.3).abs() < 1e-12);

    // ROC over the 51 datapoints; the threshold choices come from the same scores.
    assert_eq!((r.roc.positives(), r.roc.negatives()), (2, 49));
    let points = datapoints(&data, &cfg).unwrap();
    let s: Vec<f64> = points.iter().map(|p| p.score).collect();
    let l: Vec<bool> = points.iter().map(|p| p.positive).collect();
    assert_eq!(r.auc, lsw_detect::roc_auc(&s, &l).unwrap());
    // Youden's J is maximal, so at least J at the configured threshold.
    assert!(r.youden.criterion >= 0.5 - 1.0 / 49.0 - 1e-12);
    // The top score (0.9) is shared by the caught approach and the noisy tile, so no
    // finite threshold reaches TNR 0.99 (one false positive is 1/49 = 2 %)...
    assert!(r.tnr_target.is_none());
    // ...but 0.95 is: the lowest such threshold is the noisy tile 330..360 (10 of 30
    // windows high, mean 0.367), admitting 2 false positives (TNR 47/49 = 0.959).
    let r95 = evaluate(
        &data,
        &EvalConfig {
            tnr_target: 0.95,
            ..EvalConfig::default()
        },
    )
    .unwrap();
    let t = r95.tnr_target.unwrap();
    assert_eq!(t.tnr, 47.0 / 49.0);
    assert_eq!(t.confusion.false_positives, 2);
    assert_eq!(t.threshold, window_mean(&data[2].scores[330..360]));

    // Serialisable for --json, with the ROC's first threshold as null.
    let json = serde_json::to_value(&r).unwrap();
    assert_eq!(json["roc"]["thresholds"][0], serde_json::Value::Null);
    assert_eq!(json["overall"]["confusion"]["false_positives"], 1);
    let back: lsw_detect::EvalReport = serde_json::from_value(json).unwrap();
    assert_eq!(back.overall, r.overall);
    assert_eq!(back.per_object, r.per_object);
}

#[test]
fn window_scores_match_the_streaming_detector_on_its_grid() {
    // With the impact on the 0.1 s grid, the positive window is one of the detector's
    // decisions, and the two means are the same f64.
    let data = dataset();
    let cfg = EvalConfig::default();
    let p = &datapoints(&data, &cfg).unwrap()[0];
    let (decisions, _) = run_mean_detector(&cfg.detector, &data[0].scores).unwrap();
    let d = decisions
        .iter()
        .find(|d| d.index as usize == p.window.first_window + 30)
        .unwrap();
    assert_eq!(d.mean.to_bits(), p.score.to_bits());
    assert_eq!(p.score, window_mean(&data[0].scores[450..480]));
}

#[test]
fn evaluate_rejects_bad_input() {
    let cfg = EvalConfig::default();
    assert_eq!(
        evaluate(&[], &cfg).unwrap_err(),
        DetectError::Empty { what: "trials" }
    );
    let data = dataset();
    assert!(matches!(
        evaluate(&data[..2], &cfg),
        Err(DetectError::MissingClass {
            class: lsw_core::Class::Negative,
            ..
        })
    ));
    assert!(matches!(
        evaluate(&data[2..], &cfg),
        Err(DetectError::MissingClass {
            class: lsw_core::Class::Positive,
            ..
        })
    ));
    let mut nan = dataset();
    nan[2].scores[17] = f32::NAN;
    match evaluate(&nan, &cfg).unwrap_err() {
        DetectError::InTrial { trial, cause } => {
            assert_eq!(trial, "noisy");
            assert!(matches!(
                *cause,
                DetectError::NonFiniteScore { index: 17, .. }
            ));
        }
        other => panic!("{other:?}"),
    }
    let mut out = dataset();
    out[0].scores[3] = 1.2;
    assert!(matches!(
        evaluate(&out, &cfg),
        Err(DetectError::InTrial { .. })
    ));
    let mut bad_time = dataset();
    bad_time[0].trial.impact_time_s = Some(f64::NAN);
    assert!(matches!(
        evaluate(&bad_time, &cfg),
        Err(DetectError::InvalidTrial { .. })
    ));
}

#[test]
fn splits_by_day_and_by_object() {
    let data = dataset();
    let by_day = Split::ByDay { test_days: vec![2] };
    let (train, test) = by_day.partition(&data);
    let ids = |v: &[&TrialScores]| v.iter().map(|t| t.trial.id.clone()).collect::<Vec<_>>();
    assert_eq!(ids(&train), ["caught", "noisy"]);
    assert_eq!(ids(&test), ["missed", "quiet"]);
    let by_object = Split::ByObject {
        test_objects: vec!["hand".into()],
        negative_test_days: vec![1],
    };
    let (train, test) = by_object.partition(&data);
    assert_eq!(ids(&train), ["missed", "quiet"]);
    assert_eq!(ids(&test), ["caught", "noisy"]);
    // Evaluating the test set of a split without copying it.
    let r = evaluate(
        data.iter().filter(|t| by_object.is_test(&t.trial)),
        &EvalConfig::default(),
    )
    .unwrap();
    assert_eq!(r.overall.tpr, Some(1.0));
    assert_eq!(r.trials.len(), 2);
}

#[test]
fn speed_limit_is_the_papers() {
    // 18.3 cm / 150 ms = 122 cm/s.
    let v = speed_limit(PAPER_DETECTION_DISTANCE_M, PAPER_RESPONSE_TIME_S).unwrap();
    assert!((v - 1.22).abs() < 1e-12);
    assert_eq!(SpeedLimitConfig::default().v_max_m_per_s().unwrap(), v);
    // 10.9 cm / 150 ms = 72.7 cm/s (the paper writes 72 cm/s).
    let worst = speed_limit(PAPER_WORST_DETECTION_DISTANCE_M, PAPER_RESPONSE_TIME_S).unwrap();
    assert!((worst - 0.109 / 0.150).abs() < 1e-15);
    assert_eq!((worst * 100.0).floor(), 72.0);
    let d = required_detection_distance(1.22, 0.150).unwrap();
    assert!((d - 0.183).abs() < 1e-12);
    assert!(matches!(
        speed_limit(0.1, 0.0),
        Err(DetectError::InvalidParameter {
            name: "response_time_s",
            ..
        })
    ));
    assert!(speed_limit(f64::NAN, 0.15).is_err());
    assert!(speed_limit(-0.1, 0.15).is_err());
    assert!(required_detection_distance(-1.0, 0.15).is_err());
}
