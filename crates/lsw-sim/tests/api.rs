//! Errors, determinism, streaming and dataset output.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lsw_hw::{Dataset, Recorder};
use lsw_sim::Excitation;
use lsw_sim::{human_approach, stick_approach};
use lsw_sim::{
    scenario_trials, write_dataset, Scenario, ScenarioOptions, SimConfig, SimError, SimRecorder,
    Simulator, TrialSpec,
};
use proptest::prelude::*;

fn short(scenario: Scenario, seed: u64) -> TrialSpec {
    let cfg = SimConfig::default();
    let opt = ScenarioOptions {
        trials: Some(1),
        days: Some(1),
        negatives_per_day: Some(1),
        duration_s: Some(0.05),
        ..ScenarioOptions::default()
    };
    let mut s = scenario_trials(&cfg, scenario, seed, &opt)
        .unwrap()
        .remove(0);
    s.duration_s = s.duration_s.min(0.3);
    s
}

#[test]
fn scenario_names_round_trip_and_unknown_names_list_the_valid_ones() {
    for (name, s) in Scenario::NAMES.iter().zip(Scenario::ALL) {
        assert_eq!(name.parse::<Scenario>().unwrap(), s);
        assert_eq!(s.to_string(), *name);
    }
    match "rod-retreet".parse::<Scenario>() {
        Err(SimError::UnknownScenario { name, valid }) => {
            assert_eq!(name, "rod-retreet");
            for n in Scenario::NAMES {
                assert!(valid.contains(n));
            }
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn impossible_parameters_are_errors() {
    let cfg = SimConfig::default();
    // Negative speed.
    let opt = ScenarioOptions {
        stick_speed_m_s: -0.1,
        ..ScenarioOptions::default()
    };
    assert!(matches!(
        scenario_trials(&cfg, Scenario::AngleSweep, 1, &opt),
        Err(SimError::InvalidParameter {
            name: "stick_speed_m_s",
            ..
        })
    ));
    assert!(matches!(
        stick_approach(0.3, -1.0, 0.0, 0.1),
        Err(SimError::InvalidParameter { .. })
    ));
    // An impact that would need the approach to start before the recording.
    assert!(matches!(
        human_approach(0.5, 0.1, 0.5, 0.1, 0.1),
        Err(SimError::InvalidTrack { .. })
    ));
    // A carrier above Nyquist, a sample rate below twice the carrier.
    let opt = ScenarioOptions {
        carrier_hz: Some(50_000.0),
        ..ScenarioOptions::default()
    };
    assert!(matches!(
        scenario_trials(&cfg, Scenario::RodRetreat, 1, &opt),
        Err(SimError::AboveNyquist { .. })
    ));
    let low = SimConfig {
        sample_rate: 32_000,
        ..SimConfig::default()
    };
    assert!(matches!(
        Simulator::new(low, 1),
        Err(SimError::AboveNyquist { .. })
    ));
    // Unknown object and material, NaN and zero counts.
    let sim = Simulator::new(cfg.clone(), 1).unwrap();
    let mut spec = short(Scenario::FieldStaticArm, 1);
    spec.obstacle.as_mut().unwrap().object = "teapot".into();
    assert!(matches!(
        sim.simulate_recording(&spec),
        Err(SimError::UnknownObject { .. })
    ));
    let mut spec = short(Scenario::FieldStaticArm, 1);
    spec.material = "unobtainium".into();
    assert!(matches!(
        sim.simulate_recording(&spec),
        Err(SimError::UnknownMaterial { .. })
    ));
    let mut spec = short(Scenario::FieldStaticArm, 1);
    spec.excitation = Excitation::Tone { freq_hz: f64::NAN };
    assert!(sim.simulate_recording(&spec).is_err());
    let opt = ScenarioOptions {
        trials: Some(0),
        ..ScenarioOptions::default()
    };
    assert!(scenario_trials(&cfg, Scenario::AngleSweep, 1, &opt).is_err());
    let bad = SimConfig {
        control_rate_hz: f64::INFINITY,
        ..SimConfig::default()
    };
    assert!(bad.validate().is_err());
}

#[test]
fn a_session_records_new_trials_of_the_same_rig_and_days() {
    let cfg = SimConfig::default();
    let base = ScenarioOptions {
        trials: Some(1),
        days: Some(2),
        negatives_per_day: Some(3),
        ..ScenarioOptions::default()
    };
    let s0 = scenario_trials(&cfg, Scenario::FieldMovingArm, 5, &base).unwrap();
    // Session 0 is the default dataset of the seed.
    let explicit0 = ScenarioOptions {
        session: 0,
        ..base.clone()
    };
    assert_eq!(
        scenario_trials(&cfg, Scenario::FieldMovingArm, 5, &explicit0).unwrap(),
        s0
    );
    let one = ScenarioOptions {
        session: 1,
        ..base.clone()
    };
    let s1 = scenario_trials(&cfg, Scenario::FieldMovingArm, 5, &one).unwrap();
    assert_eq!(s1.len(), s0.len());
    // Same days and scenario, new ids, trial indices and specs.
    for (a, b) in s0.iter().zip(&s1) {
        assert_eq!(a.day, b.day);
        assert_eq!(a.scenario, b.scenario);
        assert_eq!(
            b.id,
            a.id.replace("field-moving-arm-", "field-moving-arm-s1-")
        );
        assert_eq!(b.trial_index, a.trial_index + (1u64 << 32));
        assert_ne!(a.arm, b.arm);
    }
    // Zero trials in a field study: the negatives alone, on every day.
    let negatives_only = ScenarioOptions {
        trials: Some(0),
        session: 1,
        ..base.clone()
    };
    let n = scenario_trials(&cfg, Scenario::FieldMovingArm, 5, &negatives_only).unwrap();
    assert_eq!(n.len(), 2 * 3);
    assert!(n.iter().all(|t| t.obstacle.is_none()));
    assert_eq!(
        n.iter().map(|t| t.day).collect::<Vec<_>>(),
        [1, 1, 1, 2, 2, 2]
    );
    let first = 1u64 << 32;
    assert_eq!(
        n.iter().map(|t| t.trial_index).collect::<Vec<_>>(),
        (first..first + 6).collect::<Vec<_>>()
    );
    // ... and nothing at all is an error.
    let nothing = ScenarioOptions {
        trials: Some(0),
        negatives_per_day: Some(0),
        ..base
    };
    assert!(scenario_trials(&cfg, Scenario::FieldMovingArm, 5, &nothing).is_err());
    // The two sessions' recordings differ sample by sample (their own noise).
    let sim = Simulator::new(cfg, 5).unwrap();
    let mut a = s0[0].clone();
    let mut b = s1[0].clone();
    a.duration_s = 0.05;
    b.duration_s = 0.05;
    b.arm = a.arm.clone();
    b.obstacle = a.obstacle.clone();
    let (ra, rb) = (
        sim.simulate_recording(&a).unwrap(),
        sim.simulate_recording(&b).unwrap(),
    );
    assert_ne!(ra.samples, rb.samples);
}

#[test]
fn a_seed_determines_everything_and_trials_are_independent() {
    let cfg = SimConfig::default();
    let opt = ScenarioOptions {
        trials: Some(1),
        days: Some(2),
        negatives_per_day: Some(1),
        ..ScenarioOptions::default()
    };
    let a = scenario_trials(&cfg, Scenario::FieldMovingArm, 8, &opt).unwrap();
    let b = scenario_trials(&cfg, Scenario::FieldMovingArm, 8, &opt).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.len(), 2 * (24 + 1));
    let c = scenario_trials(&cfg, Scenario::FieldMovingArm, 9, &opt).unwrap();
    assert_ne!(a, c);
    let mut spec = a[30].clone();
    spec.duration_s = 0.2;
    let s1 = Simulator::new(cfg.clone(), 8).unwrap();
    let r1 = s1.simulate_recording(&spec).unwrap();
    // A fresh simulator, after simulating another trial first: the same samples.
    let s2 = Simulator::new(cfg.clone(), 8).unwrap();
    let mut other = a[3].clone();
    other.duration_s = 0.1;
    s2.simulate_recording(&other).unwrap();
    let r2 = s2.simulate_recording(&spec).unwrap();
    assert_eq!(r1, r2);
    let r3 = Simulator::new(cfg, 99)
        .unwrap()
        .simulate_recording(&spec)
        .unwrap();
    assert_ne!(r1.samples, r3.samples);
    assert!(r1.samples.iter().all(|v| v.is_finite() && v.abs() <= 1.0));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    /// Streaming through the Recorder gives the same samples for any block sizes.
    #[test]
    fn recorder_blocks_match_the_whole_recording(sizes in proptest::collection::vec(1usize..3000, 1..8), seed in 0u64..1000) {
        let spec = short(Scenario::FieldMovingArm, seed);
        let sim = Simulator::new(SimConfig::default(), seed).unwrap();
        let whole = sim.simulate_recording(&spec).unwrap().samples;
        let mut rec = SimRecorder::new(&sim, &spec).unwrap();
        let mut got = Vec::new();
        let mut buf = vec![0.0_f32; 3000];
        let mut next = 0u64;
        for (seq, n) in sizes.iter().cycle().enumerate() {
            let info = rec.read(&mut buf[..*n]).unwrap();
            prop_assert_eq!(info.sequence, seq as u64);
            prop_assert_eq!(info.first_sample, next);
            prop_assert_eq!(info.dropped, 0);
            if info.is_end() {
                break;
            }
            next += info.len as u64;
            got.extend_from_slice(&buf[..info.len]);
        }
        prop_assert_eq!(got, whole);
    }

    /// The obstacle's ground truth agrees with its track: contact at the impact time.
    #[test]
    fn impact_time_is_where_the_track_reaches_the_surface(seed in 0u64..500) {
        let cfg = SimConfig::default();
        let opt = ScenarioOptions { trials: Some(1), days: Some(1), negatives_per_day: Some(1), ..ScenarioOptions::default() };
        let specs = scenario_trials(&cfg, Scenario::FieldStaticArm, seed, &opt).unwrap();
        let sim = Simulator::new(cfg, seed).unwrap();
        for spec in specs.iter().take(3) {
            let g = sim.ground_truth(spec).unwrap();
            let t = g.impact_time_s.unwrap();
            let track = &spec.obstacle.as_ref().unwrap().track;
            prop_assert!(track.distance(t - 1e-3) > 0.0);
            prop_assert!(track.distance(t + 1e-6) <= 1e-9);
            prop_assert!(t > 0.5 && t < g.duration_s);
            prop_assert!(g.speed_m_s.unwrap() > 0.0);
        }
    }
}

#[test]
fn datasets_open_with_lsw_hw_and_keep_their_ground_truth() {
    let dir = std::env::temp_dir().join(format!("lsw-sim-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = SimConfig::default();
    let opt = ScenarioOptions {
        trials: Some(1),
        days: Some(1),
        negatives_per_day: Some(2),
        ..ScenarioOptions::default()
    };
    let mut calls = 0;
    let ds = write_dataset(
        &cfg,
        Scenario::FieldMovingArmStaticObject,
        5,
        &dir,
        &opt,
        |_, _| calls += 1,
    )
    .unwrap();
    assert_eq!(ds.len(), 3);
    assert_eq!(calls, 3);
    let reopened = Dataset::open(&dir).unwrap();
    let pos: Vec<_> = reopened
        .recordings()
        .iter()
        .filter(|m| m.is_positive())
        .collect();
    assert_eq!(pos.len(), 1);
    let m = pos[0];
    assert_eq!(m.object.as_deref(), Some("cardboard-box"));
    assert_eq!(m.day, 1);
    let track = reopened.load_track(m).unwrap().unwrap();
    let at_impact = track
        .iter()
        .find(|p| p.time_s >= m.impact_time_s.unwrap())
        .unwrap();
    assert!(at_impact.distance_m < 0.01);
    assert_eq!(reopened.load_samples(m).unwrap().len(), 3 * 96_000);
    assert!(dir.join("simulation.json").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn configs_round_trip_through_json_and_reject_unknown_fields() {
    let cfg = SimConfig::default();
    let text = serde_json::to_string(&cfg).unwrap();
    let back: SimConfig = serde_json::from_str(&text).unwrap();
    assert_eq!(back, cfg);
    let partial: SimConfig = serde_json::from_str(r#"{"carrier_hz": 18500.0}"#).unwrap();
    assert_eq!(partial.carrier_hz, 18_500.0);
    assert_eq!(partial.noise, cfg.noise);
    assert!(serde_json::from_str::<SimConfig>(r#"{"carrier": 1}"#).is_err());
    let opt: ScenarioOptions = serde_json::from_str(r#"{"trials": 3}"#).unwrap();
    assert_eq!(opt.trials, Some(3));
    assert!(serde_json::from_str::<ScenarioOptions>(r#"{"trial": 3}"#).is_err());
}

#[test]
fn default_scenarios_have_the_papers_counts_and_valid_ground_truth() {
    let cfg = SimConfig::default();
    let sim = Simulator::new(cfg.clone(), 3).unwrap();
    for scenario in Scenario::ALL {
        let specs = scenario_trials(&cfg, scenario, 3, &ScenarioOptions::default()).unwrap();
        let mut positives = 0;
        for spec in &specs {
            let g = sim.ground_truth(spec).unwrap();
            assert_eq!(g.scenario, scenario.name());
            if let Some(t) = g.impact_time_s {
                positives += 1;
                assert!(t >= 0.0 && t <= g.duration_s, "{}: impact {t}", g.id);
                assert!(g.object.is_some());
            }
        }
        let expected = match scenario {
            Scenario::AngleSweep => Some((6 * 13, 6 * 13)),
            Scenario::LocationSweep => Some((5 * 13, 5 * 13)),
            Scenario::MaterialSweep => Some((17 * 13, 17 * 13)),
            Scenario::FieldStaticArm | Scenario::FieldMovingArm => Some((1152, 1152 + 2 * 72)),
            Scenario::FieldMovingArmStaticObject => Some((120, 120 + 2 * 15)),
            _ => None,
        };
        if let Some((pos, total)) = expected {
            assert_eq!((positives, specs.len()), (pos, total), "{scenario}");
        }
        let ids: std::collections::HashSet<_> = specs.iter().map(|s| s.id.as_str()).collect();
        assert_eq!(ids.len(), specs.len(), "{scenario}: ids unique");
    }
}

#[test]
fn a_playlist_streams_its_recordings_back_to_back() {
    let cfg = SimConfig::default();
    let sim = Simulator::new(cfg, 2).unwrap();
    let a = short(Scenario::FieldStaticArm, 2);
    let mut b = short(Scenario::FieldMovingArm, 2);
    b.duration_s = 0.07;
    let mut expected = sim.simulate_recording(&a).unwrap().samples;
    expected.extend(sim.simulate_recording(&b).unwrap().samples);
    let mut rec = SimRecorder::playlist(&sim, &[a, b]).unwrap();
    let mut got = Vec::new();
    let mut buf = vec![0.0_f32; 1000];
    loop {
        let info = rec.read(&mut buf).unwrap();
        if info.is_end() {
            break;
        }
        assert_eq!(info.first_sample, got.len() as u64);
        got.extend_from_slice(&buf[..info.len]);
    }
    assert_eq!(got, expected);
    assert_eq!(rec.current(), 1);
    assert!(SimRecorder::playlist(&sim, &[]).is_err());
}

/// The fastest the obstacle closes in a trial, m/s: the largest drop of its distance
/// over 1 ms steps, a finite difference of the track (not the profile's formula).
fn peak_closing_speed(spec: &TrialSpec) -> f64 {
    let track = &spec.obstacle.as_ref().unwrap().track;
    let dt = 1e-3;
    (0..(spec.duration_s / dt) as usize)
        .map(|i| {
            let t = i as f64 * dt;
            (track.distance(t) - track.distance(t + dt)) / dt
        })
        .fold(0.0, f64::max)
}

/// When the approach starts, s: the first 1 ms step at which the distance drops.
fn approach_start(spec: &TrialSpec) -> f64 {
    let track = &spec.obstacle.as_ref().unwrap().track;
    let d0 = track.distance(0.0);
    (0..3000)
        .map(|i| i as f64 * 1e-3)
        .find(|t| track.distance(*t) < d0 - 1e-9)
        .unwrap()
}

fn field_approaches(hand_peak_m_s: Option<[f64; 2]>) -> Vec<TrialSpec> {
    let opt = ScenarioOptions {
        trials: Some(2),
        days: Some(1),
        negatives_per_day: Some(0),
        hand_peak_m_s,
        ..ScenarioOptions::default()
    };
    scenario_trials(&SimConfig::default(), Scenario::FieldMovingArm, 3, &opt).unwrap()
}

#[test]
fn the_default_hand_speed_range_is_the_documented_one() {
    // Naming the default range changes nothing: the same draws, the same trials.
    assert_eq!(
        field_approaches(None),
        field_approaches(Some(lsw_sim::HAND_PEAK_M_S))
    );
}

#[test]
fn approaches_peak_within_the_hand_speed_range_or_start_as_early_as_allowed() {
    for range in [[0.1, 0.2], [0.3, 0.45], [1.0, 1.0]] {
        let trials = field_approaches(Some(range));
        assert_eq!(trials.len(), 48);
        for t in &trials {
            let peak = peak_closing_speed(t);
            let start = approach_start(t);
            assert!(
                peak >= range[0] * 0.999,
                "{}: peak {peak} below {range:?}",
                t.id
            );
            // Above the range only where a slower approach would start before 0.15 s.
            if peak > range[1] * 1.001 {
                assert!(
                    (start - 0.15).abs() < 2e-3,
                    "{}: peak {peak} above {range:?}, starting at {start} s",
                    t.id
                );
            } else {
                assert!(start >= 0.15 - 2e-3, "{}: starts at {start} s", t.id);
            }
        }
    }
    // A fixed peak above what any approach needs to fit is every approach's peak.
    for t in field_approaches(Some([1.0, 1.0])) {
        let peak = peak_closing_speed(&t);
        assert!((peak - 1.0).abs() < 1e-3, "{}: peak {peak}", t.id);
    }
    // A low range makes the approaches slower than the default's.
    let mean = |v: &[TrialSpec]| v.iter().map(peak_closing_speed).sum::<f64>() / v.len() as f64;
    assert!(mean(&field_approaches(Some([0.1, 0.2]))) < mean(&field_approaches(None)));
}

#[test]
fn a_bad_hand_speed_range_is_an_error() {
    for bad in [[0.2, 0.1], [0.0, 0.2], [0.1, f64::NAN], [0.1, 9.0]] {
        let opt = ScenarioOptions {
            hand_peak_m_s: Some(bad),
            ..ScenarioOptions::default()
        };
        let r = scenario_trials(&SimConfig::default(), Scenario::FieldStaticArm, 1, &opt);
        assert!(
            matches!(r, Err(SimError::InvalidParameter { .. })),
            "{bad:?}: {r:?}"
        );
    }
}

fn field_objects_session(objects: Option<Vec<String>>) -> lsw_sim::Result<Vec<TrialSpec>> {
    let opt = ScenarioOptions {
        trials: Some(3),
        days: Some(2),
        negatives_per_day: Some(1),
        objects,
        ..ScenarioOptions::default()
    };
    scenario_trials(&SimConfig::default(), Scenario::FieldStaticArm, 5, &opt)
}

fn names(v: &[&str]) -> Option<Vec<String>> {
    Some(v.iter().map(|s| s.to_string()).collect())
}

#[test]
fn naming_all_objects_in_any_order_changes_nothing() {
    let all: Vec<&str> = lsw_sim::catalogue::field_objects()
        .map(|o| o.name)
        .collect();
    let mut reversed = all.clone();
    reversed.reverse();
    let default = field_objects_session(None).unwrap();
    assert_eq!(default.len(), 2 * (24 * 3 + 1));
    assert_eq!(field_objects_session(names(&reversed)).unwrap(), default);
}

#[test]
fn named_objects_alone_are_approached_in_the_papers_order() {
    let got = field_objects_session(names(&["rope-bundle", "stick"])).unwrap();
    let objects: Vec<Option<&str>> = got
        .iter()
        .map(|t| t.obstacle.as_ref().map(|o| o.object.as_str()))
        .collect();
    let per_day = [
        [Some("stick"); 3].as_slice(),
        &[Some("rope-bundle"); 3],
        &[None],
    ]
    .concat();
    assert_eq!(objects, [per_day.clone(), per_day].concat());
    assert_eq!(got.iter().filter(|t| t.day == 2).count(), 7);
}

#[test]
fn bad_object_lists_are_errors() {
    let r = field_objects_session(names(&["stick", "wooden-rod"]));
    assert!(
        matches!(&r, Err(SimError::UnknownObject { name, .. }) if name == "wooden-rod"),
        "{r:?}"
    );
    for bad in [names(&[]), names(&["stick", "paper-towels", "stick"])] {
        let r = field_objects_session(bad.clone());
        assert!(
            matches!(
                r,
                Err(SimError::InvalidParameter {
                    name: "objects",
                    ..
                })
            ),
            "{bad:?}: {r:?}"
        );
    }
    let opt = ScenarioOptions {
        objects: names(&["stick"]),
        ..ScenarioOptions::default()
    };
    let r = scenario_trials(
        &SimConfig::default(),
        Scenario::FieldMovingArmStaticObject,
        1,
        &opt,
    );
    assert!(
        matches!(
            r,
            Err(SimError::InvalidParameter {
                name: "objects",
                ..
            })
        ),
        "{r:?}"
    );
}
