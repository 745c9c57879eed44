//! The streaming detectors: event semantics, chunking invariance, exact means, errors.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lsw_detect::{
    run_mean_detector, window_mean, CusumDetector, CusumDetectorConfig, DetectError, Detector,
    DetectorConfig, DetectorState, Directions, Event, EventKind, MeanDetector, OwnGuard, Rearm,
    MAX_GUARD_CLEARANCE_M,
};
use lsw_dsp::cusum::{cusum, CusumConfig};
use proptest::prelude::*;

/// An independent, slice-based statement of the detector's rules: recompute each
/// decision's mean from the score slice, then apply the stop / hold / re-arm rules.
fn naive_events(cfg: &DetectorConfig, scores: &[f32]) -> Vec<Event> {
    naive_events_at(cfg, scores, |_| cfg.threshold)
}

/// [`naive_events`] with the decision after `k` scores taken at `threshold_at(k)`.
fn naive_events_at(
    cfg: &DetectorConfig,
    scores: &[f32],
    threshold_at: impl Fn(usize) -> f64,
) -> Vec<Event> {
    let (n, hop) = (cfg.n_windows, cfg.hop_windows);
    let hold = cfg.hold_windows();
    let mut out = Vec::new();
    let mut stopped = false;
    let mut last_pos = 0u64;
    let mut cool = 0u32;
    let mut k = n;
    while k <= scores.len() {
        let mean = window_mean(&scores[k - n..k]);
        let positive = mean >= threshold_at(k);
        let ev = |kind| Event {
            kind,
            index: k as u64,
            time_s: k as f64 * cfg.window_s,
            statistic: mean,
        };
        if !stopped {
            if positive {
                stopped = true;
                last_pos = k as u64;
                cool = 0;
                out.push(ev(EventKind::Stop));
            }
        } else if positive {
            last_pos = k as u64;
            cool = 0;
        } else {
            let (is_cool, need) = match cfg.rearm {
                Rearm::BelowThreshold => (true, 1),
                Rearm::Hysteresis { clear_threshold } => (mean < clear_threshold, 1),
                Rearm::Consecutive { decisions } => (true, decisions),
            };
            cool = if is_cool { cool + 1 } else { 0 };
            if cool >= need && k as u64 - last_pos >= hold {
                stopped = false;
                out.push(ev(EventKind::Clear));
            }
        }
        k += hop;
    }
    out
}

fn config_strategy() -> impl Strategy<Value = DetectorConfig> {
    (
        1usize..40,
        1usize..15,
        (0u32..=20).prop_map(|k| f64::from(k) / 20.0),
        (0u32..60).prop_map(|k| f64::from(k) * 0.01),
        0u8..3,
        (0u32..=10).prop_map(|k| f64::from(k) / 10.0),
        1u32..4,
    )
        .prop_map(
            |(n, hop, threshold, hold_s, rule, frac, decisions)| DetectorConfig {
                n_windows: n,
                hop_windows: hop,
                threshold,
                hold_s,
                rearm: match rule {
                    0 => Rearm::BelowThreshold,
                    1 => Rearm::Hysteresis {
                        clear_threshold: threshold * frac,
                    },
                    _ => Rearm::Consecutive { decisions },
                },
                ..DetectorConfig::default()
            },
        )
}

/// Scores in runs (so that means cross thresholds), in [0, 1].
fn scores_strategy() -> impl Strategy<Value = Vec<f32>> {
    proptest::collection::vec((0u32..=100, 1usize..40), 1..15).prop_map(|runs| {
        runs.into_iter()
            .flat_map(|(v, len)| std::iter::repeat_n(v as f32 / 100.0, len))
            .collect()
    })
}

proptest! {
    #[test]
    fn events_do_not_depend_on_chunking(
        cfg in config_strategy(),
        scores in scores_strategy(),
        cuts in proptest::collection::vec(0usize..50, 0..20),
    ) {
        let mut whole = MeanDetector::new(&cfg).unwrap();
        let mut one = Vec::new();
        whole.process(&scores, &mut one).unwrap();

        let mut chunked = MeanDetector::new(&cfg).unwrap();
        let mut many = Vec::new();
        let mut rest: &[f32] = &scores;
        for c in cuts {
            let c = c.min(rest.len());
            let (a, b) = rest.split_at(c);
            chunked.process(a, &mut many).unwrap();
            rest = b;
        }
        chunked.process(rest, &mut many).unwrap();
        prop_assert_eq!(&one, &many);
        prop_assert_eq!(whole.state(), chunked.state());
        prop_assert_eq!(whole.consumed(), scores.len() as u64);

        let mut single = MeanDetector::new(&cfg).unwrap();
        let pushed: Vec<Event> = scores.iter().filter_map(|&s| single.push(s).unwrap()).collect();
        prop_assert_eq!(&one, &pushed);

        // And the slice-based statement of the rules gives the same events, bit for bit.
        prop_assert_eq!(&one, &naive_events(&cfg, &scores));
    }

    #[test]
    fn reset_returns_to_the_fresh_state(cfg in config_strategy(), a in scores_strategy(), b in scores_strategy()) {
        let mut det = MeanDetector::new(&cfg).unwrap();
        let mut ignored = Vec::new();
        det.process(&a, &mut ignored).unwrap();
        det.reset();
        prop_assert_eq!(det.state(), DetectorState::Armed);
        prop_assert_eq!(det.consumed(), 0);
        let mut after = Vec::new();
        det.process(&b, &mut after).unwrap();
        let mut fresh = MeanDetector::new(&cfg).unwrap();
        let mut want = Vec::new();
        fresh.process(&b, &mut want).unwrap();
        prop_assert_eq!(after, want);
    }

    #[test]
    fn constant_scores_below_threshold_never_stop(v in 0u32..717, len in 0usize..500) {
        let scores = vec![v as f32 / 1000.0; len];
        let mut det = MeanDetector::new(&DetectorConfig::default()).unwrap();
        let mut events = Vec::new();
        det.process(&scores, &mut events).unwrap();
        prop_assert!(events.is_empty());
    }
}

#[test]
fn decisions_are_every_hop_once_full_and_their_means_are_exact() {
    let scores: Vec<f32> = (0..257).map(|i| ((i * 37) % 101) as f32 / 100.0).collect();
    let cfg = DetectorConfig::default();
    let (decisions, _) = run_mean_detector(&cfg, &scores).unwrap();
    let idx: Vec<u64> = decisions.iter().map(|d| d.index).collect();
    assert_eq!(
        idx,
        (30..=257).step_by(10).map(|k| k as u64).collect::<Vec<_>>()
    );
    for d in &decisions {
        let k = d.index as usize;
        assert_eq!(d.mean.to_bits(), window_mean(&scores[k - 30..k]).to_bits());
        assert_eq!(d.positive, d.mean >= 0.717);
        assert!((d.time_s - k as f64 * 0.01).abs() < 1e-12);
    }
}

#[test]
fn the_mean_does_not_drift_over_a_long_stream() {
    // Ten hours of windows alternating tiny and large scores; a naive running sum would
    // accumulate rounding error, the per-decision sum cannot.
    let cfg = DetectorConfig::default();
    let mut det = MeanDetector::new(&cfg).unwrap();
    let n = 3_600_000usize;
    let mut last = None;
    for i in 0..n {
        let s = if i % 2 == 0 { 1e-7f32 } else { 0.999_999f32 };
        if let Some((d, _)) = det.step(s).unwrap() {
            last = Some(d);
        }
    }
    let d = last.unwrap();
    let tail: Vec<f32> = ((n - 30)..n)
        .map(|i| if i % 2 == 0 { 1e-7f32 } else { 0.999_999f32 })
        .collect();
    assert_eq!(d.mean.to_bits(), window_mean(&tail).to_bits());
}

/// 40 windows at 0.9, then zeros: decisions at 30, 40 positive; 50 (0.6), 60 (0.3),
/// 70 (0.0), 80 (0.0) negative.
fn step_scores() -> Vec<f32> {
    let mut s = vec![0.9f32; 40];
    s.extend(vec![0.0f32; 60]);
    s
}

fn events_for(cfg: DetectorConfig) -> Vec<(EventKind, u64)> {
    let mut det = MeanDetector::new(&cfg).unwrap();
    let mut ev = Vec::new();
    det.process(&step_scores(), &mut ev).unwrap();
    ev.iter().map(|e| (e.kind, e.index)).collect()
}

#[test]
fn hold_and_rearm_rules() {
    let base = DetectorConfig::default();
    // Paper-like: clear at the first decision below the threshold.
    assert_eq!(
        events_for(base.clone()),
        [(EventKind::Stop, 30), (EventKind::Clear, 50)]
    );
    // Hold 0.25 s = 25 windows after the last positive decision (40): first at 70.
    assert_eq!(
        events_for(DetectorConfig {
            hold_s: 0.25,
            ..base.clone()
        }),
        [(EventKind::Stop, 30), (EventKind::Clear, 70)]
    );
    // A hold of exactly 0.2 s = 20 windows allows the Clear at 60.
    assert_eq!(
        events_for(DetectorConfig {
            hold_s: 0.2,
            ..base.clone()
        }),
        [(EventKind::Stop, 30), (EventKind::Clear, 60)]
    );
    // Hysteresis: the means 0.6 and 0.3 are not below 0.2; 0.0 at 70 is.
    assert_eq!(
        events_for(DetectorConfig {
            rearm: Rearm::Hysteresis {
                clear_threshold: 0.2
            },
            ..base.clone()
        }),
        [(EventKind::Stop, 30), (EventKind::Clear, 70)]
    );
    // Two consecutive decisions below the threshold: 50 and 60.
    assert_eq!(
        events_for(DetectorConfig {
            rearm: Rearm::Consecutive { decisions: 2 },
            ..base.clone()
        }),
        [(EventKind::Stop, 30), (EventKind::Clear, 60)]
    );
    // Threshold 0.6 makes the decision at 50 (mean 0.6 in f64 of f32 0.9 values) count
    // as positive exactly when mean >= 0.6.
    let mean50 = window_mean(&step_scores()[20..50]);
    let cfg = DetectorConfig {
        threshold: mean50,
        ..base
    };
    assert_eq!(
        events_for(cfg),
        [(EventKind::Stop, 30), (EventKind::Clear, 60)]
    );
}

#[test]
fn a_block_with_a_bad_score_is_rejected_whole() {
    let mut det = MeanDetector::new(&DetectorConfig::default()).unwrap();
    let mut ev = Vec::new();
    det.process(&[0.5; 25], &mut ev).unwrap();
    let err = det
        .process(&[0.5, 0.5, f32::NAN, 0.5], &mut ev)
        .unwrap_err();
    assert!(
        matches!(err, DetectError::NonFiniteScore { index: 2, .. }),
        "{err}"
    );
    assert_eq!(det.consumed(), 25);
    let err = det.process(&[0.5, 1.5], &mut ev).unwrap_err();
    assert_eq!(
        err,
        DetectError::ScoreOutOfRange {
            index: 1,
            value: 1.5
        }
    );
    assert!(matches!(
        det.push(f32::INFINITY),
        Err(DetectError::NonFiniteScore { index: 0, .. })
    ));
    assert!(matches!(
        det.push(-0.01),
        Err(DetectError::ScoreOutOfRange { .. })
    ));
    assert_eq!(det.consumed(), 25);
}

#[test]
fn config_validation_names_the_bad_field() {
    let d = DetectorConfig::default();
    assert_eq!(d.n_windows, 30);
    assert_eq!(d.hop_windows, 10);
    assert_eq!(d.threshold, 0.717);
    assert_eq!(d.window_s, 0.01);
    assert!((d.span_s() - 0.3).abs() < 1e-12);
    assert!((d.hop_s() - 0.1).abs() < 1e-12);
    d.validate().unwrap();
    let bad = |cfg: DetectorConfig| MeanDetector::new(&cfg).unwrap_err();
    assert_eq!(
        bad(DetectorConfig {
            threshold: 1.2,
            ..d.clone()
        }),
        DetectError::ThresholdOutOfRange { value: 1.2 }
    );
    assert!(matches!(
        bad(DetectorConfig {
            threshold: f64::NAN,
            ..d.clone()
        }),
        DetectError::ThresholdOutOfRange { .. }
    ));
    for (cfg, name) in [
        (
            DetectorConfig {
                n_windows: 0,
                ..d.clone()
            },
            "n_windows",
        ),
        (
            DetectorConfig {
                hop_windows: 0,
                ..d.clone()
            },
            "hop_windows",
        ),
        (
            DetectorConfig {
                window_s: 0.0,
                ..d.clone()
            },
            "window_s",
        ),
        (
            DetectorConfig {
                hold_s: -1.0,
                ..d.clone()
            },
            "hold_s",
        ),
        (
            DetectorConfig {
                rearm: Rearm::Hysteresis {
                    clear_threshold: 0.8,
                },
                ..d.clone()
            },
            "rearm.clear_threshold",
        ),
        (
            DetectorConfig {
                rearm: Rearm::Consecutive { decisions: 0 },
                ..d.clone()
            },
            "rearm.decisions",
        ),
    ] {
        match bad(cfg) {
            DetectError::InvalidParameter { name: got, .. } => assert_eq!(got, name),
            other => panic!("{name}: {other:?}"),
        }
    }
}

#[test]
fn config_serde_has_defaults_and_rejects_unknown_fields() {
    let d = DetectorConfig::default();
    let json = serde_json::to_string(&d).unwrap();
    assert_eq!(serde_json::from_str::<DetectorConfig>(&json).unwrap(), d);
    let partial: DetectorConfig = serde_json::from_str(r#"{"threshold": 0.5}"#).unwrap();
    assert_eq!(
        partial,
        DetectorConfig {
            threshold: 0.5,
            ..d.clone()
        }
    );
    let hyst: DetectorConfig =
        serde_json::from_str(r#"{"rearm": {"hysteresis": {"clear_threshold": 0.4}}}"#).unwrap();
    assert_eq!(
        hyst.rearm,
        Rearm::Hysteresis {
            clear_threshold: 0.4
        }
    );
    assert!(serde_json::from_str::<DetectorConfig>(r#"{"treshold": 0.5}"#).is_err());
}

#[test]
fn detectors_are_usable_as_trait_objects() {
    let mut dets: Vec<Box<dyn Detector>> = vec![
        Box::new(MeanDetector::new(&DetectorConfig::default()).unwrap()),
        Box::new(
            CusumDetector::new(&CusumDetectorConfig {
                cusum: CusumConfig {
                    threshold: 0.5,
                    drift: 0.0,
                    ending: false,
                },
                sample_rate_hz: 100.0,
                ..CusumDetectorConfig::default()
            })
            .unwrap(),
        ),
    ];
    for d in &mut dets {
        let mut ev = Vec::new();
        let mut x = vec![0.0f32; 40];
        x.extend(vec![1.0f32; 40]);
        d.process(&x, &mut ev).unwrap();
        assert_eq!(ev.first().map(|e| e.kind), Some(EventKind::Stop));
    }
}

fn cusum_cfg(hold_s: f64, directions: Directions) -> CusumDetectorConfig {
    CusumDetectorConfig {
        cusum: CusumConfig {
            threshold: 0.3,
            drift: 0.01,
            ending: false,
        },
        sample_rate_hz: 1000.0,
        hold_s,
        directions,
    }
}

/// An envelope with a step up at 200, back down at 600.
fn envelope() -> Vec<f32> {
    (0..1000)
        .map(|i| {
            let base = if (200..600).contains(&i) { 1.5 } else { 1.0 };
            base + 0.002 * ((i * 7919 % 13) as f32 - 6.0)
        })
        .collect()
}

#[test]
fn cusum_detector_stops_at_the_cusum_alarm_and_clears_after_the_hold() {
    let x = envelope();
    let batch = cusum(&x, &cusum_cfg(0.1, Directions::Both).cusum).unwrap();
    assert_eq!(batch.alarms.len(), 2, "{:?}", batch.alarms);
    let (up, down) = (&batch.alarms[0], &batch.alarms[1]);

    let mut det = CusumDetector::new(&cusum_cfg(0.1, Directions::Both)).unwrap();
    let mut ev = Vec::new();
    det.process(&x, &mut ev).unwrap();
    let kinds: Vec<(EventKind, u64)> = ev.iter().map(|e| (e.kind, e.index)).collect();
    // Sample i consumed means index i + 1; the hold is 100 samples after the alarm.
    assert_eq!(
        kinds,
        [
            (EventKind::Stop, up.alarm as u64 + 1),
            (EventKind::Clear, up.alarm as u64 + 101),
            (EventKind::Stop, down.alarm as u64 + 1),
            (EventKind::Clear, down.alarm as u64 + 101),
        ]
    );
    assert!(ev[0].statistic > 0.3);
    assert!((ev[0].time_s - (up.alarm as f64 + 1.0) / 1000.0).abs() < 1e-12);

    // Only increases: the decrease at 600 does not stop.
    let mut inc = CusumDetector::new(&cusum_cfg(0.1, Directions::Increase)).unwrap();
    let mut ev = Vec::new();
    inc.process(&x, &mut ev).unwrap();
    assert_eq!(ev.len(), 2);
    assert_eq!(ev[0].index, up.alarm as u64 + 1);
}

proptest! {
    #[test]
    fn cusum_detector_does_not_depend_on_chunking(cuts in proptest::collection::vec(0usize..300, 0..10), hold in 0u32..300) {
        let x = envelope();
        let cfg = cusum_cfg(f64::from(hold) / 1000.0, Directions::Both);
        let mut whole = CusumDetector::new(&cfg).unwrap();
        let mut one = Vec::new();
        whole.process(&x, &mut one).unwrap();
        let mut chunked = CusumDetector::new(&cfg).unwrap();
        let mut many = Vec::new();
        let mut rest: &[f32] = &x;
        for c in cuts {
            let (a, b) = rest.split_at(c.min(rest.len()));
            chunked.process(a, &mut many).unwrap();
            rest = b;
        }
        chunked.process(rest, &mut many).unwrap();
        prop_assert_eq!(one, many);
    }
}

#[test]
fn cusum_detector_rejects_bad_input_and_config() {
    let mut det = CusumDetector::new(&cusum_cfg(0.1, Directions::Both)).unwrap();
    let mut ev = Vec::new();
    assert!(matches!(
        det.process(&[1.0, f32::NAN], &mut ev),
        Err(DetectError::NonFiniteScore { index: 1, .. })
    ));
    assert_eq!(det.consumed(), 0);
    let mut cfg = cusum_cfg(0.1, Directions::Both);
    cfg.cusum.ending = true;
    assert!(matches!(CusumDetector::new(&cfg), Err(DetectError::Dsp(_))));
    let mut cfg = cusum_cfg(0.1, Directions::Both);
    cfg.cusum.threshold = -1.0;
    assert!(matches!(CusumDetector::new(&cfg), Err(DetectError::Dsp(_))));
    let mut cfg = cusum_cfg(0.1, Directions::Both);
    cfg.sample_rate_hz = 0.0;
    assert!(matches!(
        CusumDetector::new(&cfg),
        Err(DetectError::InvalidParameter {
            name: "sample_rate_hz",
            ..
        })
    ));
}

/// A guarded config: `cfg` with a guard of `clearance_m` raising its threshold by
/// `raise` (at most to 1); a hysteresis level stays below the threshold.
fn guarded(cfg: &DetectorConfig, clearance_m: f64, raise: f64) -> DetectorConfig {
    DetectorConfig {
        own_guard: Some(OwnGuard {
            clearance_m,
            threshold: (cfg.threshold + raise).min(1.0),
        }),
        ..cfg.clone()
    }
}

/// Clearances in runs, m: 0 to 10 cm, in whole millimetres.
fn clearances_strategy(len: usize) -> impl Strategy<Value = Vec<f64>> {
    proptest::collection::vec((0u32..=100, 1usize..40), 1..15).prop_map(move |runs| {
        let mut c: Vec<f64> = runs
            .into_iter()
            .flat_map(|(v, n)| std::iter::repeat_n(f64::from(v) / 1000.0, n))
            .collect();
        c.resize(len, 0.1);
        c
    })
}

proptest! {
    /// The guard's rule, stated on slices: a decision is taken at the guard's threshold
    /// exactly when one of the scores it averages came with a clearance below the
    /// guard's; hold and re-arm stay the detector's.
    #[test]
    fn a_guarded_decision_is_taken_at_the_guards_threshold_within_its_clearance(
        cfg in config_strategy(),
        (scores, clearance) in scores_strategy()
            .prop_flat_map(|s| { let n = s.len(); (Just(s), clearances_strategy(n)) }),
        guard_mm in 1u32..=100,
        raise in (0u32..=10).prop_map(|k| f64::from(k) / 10.0),
    ) {
        let g = guarded(&cfg, f64::from(guard_mm) / 1000.0, raise);
        let guard = g.own_guard.unwrap();
        let n = g.n_windows;
        let want = naive_events_at(&g, &scores, |k| {
            let near = clearance[k - n..k].iter().any(|&c| c < guard.clearance_m);
            if near { guard.threshold } else { g.threshold }
        });
        let mut det = MeanDetector::new(&g).unwrap();
        let mut got = Vec::new();
        det.process_with_clearance(&scores, &clearance, &mut got).unwrap();
        prop_assert_eq!(&got, &want);

        // step by step: every decision names its threshold
        let mut det = MeanDetector::new(&g).unwrap();
        for (k, (&x, &c)) in scores.iter().zip(&clearance).enumerate() {
            if let Some((d, _)) = det.step_with_clearance(x, c).unwrap() {
                let near = clearance[k + 1 - n..=k].iter().any(|&c| c < guard.clearance_m);
                prop_assert_eq!(d.threshold, if near { guard.threshold } else { g.threshold });
                prop_assert_eq!(d.positive, d.mean >= d.threshold);
                prop_assert_eq!(d.mean, window_mean(&scores[k + 1 - n..=k]));
            }
        }

        // an own link always beyond the guard: the unguarded detector; always within
        // it: the unguarded detector at the guard's threshold
        let mut far = Vec::new();
        MeanDetector::new(&g)
            .unwrap()
            .process_with_clearance(&scores, &vec![f64::INFINITY; scores.len()], &mut far)
            .unwrap();
        prop_assert_eq!(&far, &naive_events(&cfg, &scores));
        let mut near = Vec::new();
        MeanDetector::new(&g)
            .unwrap()
            .process_with_clearance(&scores, &vec![0.0; scores.len()], &mut near)
            .unwrap();
        let at_guard = DetectorConfig { threshold: guard.threshold, own_guard: None, ..g.clone() };
        prop_assert_eq!(&near, &naive_events(&at_guard, &scores));
    }
}

#[test]
fn a_guarded_detector_needs_the_clearance_and_checks_it() {
    let g = guarded(&DetectorConfig::default(), 0.03, 0.2);
    let mut det = MeanDetector::new(&g).unwrap();
    assert_eq!(det.step(0.5).unwrap_err(), DetectError::MissingClearance);
    assert_eq!(det.push(0.5).unwrap_err(), DetectError::MissingClearance);
    let mut events = Vec::new();
    assert_eq!(
        det.process(&[0.5; 40], &mut events).unwrap_err(),
        DetectError::MissingClearance
    );
    assert_eq!(
        det.check_block(&[0.5]).unwrap_err(),
        DetectError::MissingClearance
    );
    for bad in [-0.01, f64::NAN, f64::NEG_INFINITY] {
        assert!(matches!(
            det.step_with_clearance(0.5, bad),
            Err(DetectError::InvalidParameter {
                name: "clearance_m",
                ..
            })
        ));
    }
    assert!(matches!(
        det.process_with_clearance(&[0.5; 3], &[0.1; 2], &mut events),
        Err(DetectError::LengthMismatch {
            name: "clearance_m",
            expected: 3,
            got: 2
        })
    ));
    // a bad clearance anywhere rejects the block whole
    assert!(det
        .process_with_clearance(&[0.5; 3], &[0.1, -1.0, 0.1], &mut events)
        .is_err());
    assert_eq!(det.consumed(), 0);
    // an unguarded detector takes the clearance and ignores it
    let mut plain = MeanDetector::new(&DetectorConfig::default()).unwrap();
    plain
        .process_with_clearance(&[0.9; 30], &[0.0; 30], &mut events)
        .unwrap();
    assert_eq!(events.len(), 1);
    assert_eq!(plain.last_decision().unwrap().threshold, 0.717);
}

#[test]
fn a_guard_is_validated() {
    let base = DetectorConfig {
        threshold: 0.4,
        ..DetectorConfig::default()
    };
    let with = |clearance_m: f64, threshold: f64| DetectorConfig {
        own_guard: Some(OwnGuard {
            clearance_m,
            threshold,
        }),
        ..base.clone()
    };
    assert!(with(0.03, 0.4).validate().is_ok());
    assert!(with(MAX_GUARD_CLEARANCE_M, 1.0).validate().is_ok());
    for c in [
        0.0,
        -0.01,
        f64::NAN,
        f64::INFINITY,
        MAX_GUARD_CLEARANCE_M + 0.01,
    ] {
        assert!(
            matches!(
                with(c, 0.9).validate(),
                Err(DetectError::InvalidParameter {
                    name: "own_guard.clearance_m",
                    ..
                })
            ),
            "clearance {c}"
        );
    }
    // a guard raises the threshold; it never lowers it
    assert!(matches!(
        with(0.03, 0.39).validate(),
        Err(DetectError::InvalidParameter {
            name: "own_guard.threshold",
            ..
        })
    ));
    assert!(matches!(
        with(0.03, 1.1).validate(),
        Err(DetectError::ThresholdOutOfRange { .. })
    ));
    assert!(MeanDetector::new(&with(0.0, 0.9)).is_err());
    // detector.json without a guard reads as before, and a guard survives the round trip
    let old: DetectorConfig = serde_json::from_str(r#"{"threshold": 0.4}"#).unwrap();
    assert_eq!(old, base);
    assert!(!serde_json::to_string(&base).unwrap().contains("own_guard"));
    let g = with(0.03, 0.9);
    let back: DetectorConfig = serde_json::from_str(&serde_json::to_string(&g).unwrap()).unwrap();
    assert_eq!(back, g);
    assert_eq!(g.threshold_at(Some(0.02)).unwrap(), 0.9);
    assert_eq!(g.threshold_at(Some(0.03)).unwrap(), 0.4);
    assert_eq!(
        g.threshold_at(None).unwrap_err(),
        DetectError::MissingClearance
    );
    assert_eq!(base.threshold_at(None).unwrap(), 0.4);
}
