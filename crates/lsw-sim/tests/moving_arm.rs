//! The moving arm: channel disturbance from pose dwarfs the proximity ripple, and the
//! arm's own links cause self-detection events.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::*;
use lsw_core::ArmMotion;
use lsw_sim::arm::{ArmPlan, Keyframe};
use lsw_sim::{scenario_trials, Scenario, ScenarioOptions, SimConfig, Simulator, TrialSpec};

fn rel_envelope(sim: &Simulator, spec: &TrialSpec) -> (BlockEnvelope, Vec<f64>) {
    let rec = sim.simulate_recording(spec).unwrap();
    let env = block_envelope(&rec.samples, rec.meta.sample_rate, sim.config().carrier_hz);
    let rel = relative(&env, 0.05, 0.25);
    (env, rel)
}

#[test]
fn pose_variation_is_far_larger_than_the_ripple_at_10_cm() {
    let cfg = SimConfig::default();
    let sim = Simulator::new(cfg.clone(), 21).unwrap();
    // The ripple of the reference rod at 10 cm on the still arm (0 deg, midpoint).
    let opt = ScenarioOptions {
        trials: Some(1),
        ..ScenarioOptions::default()
    };
    let rod = scenario_trials(&cfg, Scenario::AngleSweep, 21, &opt)
        .unwrap()
        .remove(0);
    let rec = sim.simulate_recording(&rod).unwrap();
    let env = block_envelope(&rec.samples, rec.meta.sample_rate, cfg.carrier_hz);
    let rel = relative(&env, 0.05, 0.25);
    let near: Vec<f64> = env
        .time_s
        .iter()
        .zip(&rel)
        .filter(|(t, _)| (0.095..0.105).contains(&distance_at(&rec, **t)))
        .map(|(_, v)| *v)
        .collect();
    let ripple = (near.iter().cloned().fold(f64::MIN, f64::max)
        - near.iter().cloned().fold(f64::MAX, f64::min))
        / 2.0;
    // Random arm motion, nothing near.
    let opt = ScenarioOptions {
        trials: Some(1),
        days: Some(1),
        negatives_per_day: Some(1),
        ..ScenarioOptions::default()
    };
    let specs = scenario_trials(&cfg, Scenario::FieldMovingArm, 21, &opt).unwrap();
    let neg = specs.iter().find(|s| s.obstacle.is_none()).unwrap();
    assert_eq!(neg.arm.motion, ArmMotion::Random);
    let (_, rel) = rel_envelope(&sim, neg);
    let pose = (rel.iter().cloned().fold(f64::MIN, f64::max)
        - rel.iter().cloned().fold(f64::MAX, f64::min))
        / 2.0;
    println!(
        "ripple at 10 cm {ripple:.2e}, pose variation {pose:.2e}, ratio {:.0}",
        pose / ripple
    );
    assert!(ripple > 0.0);
    assert!(
        pose >= 10.0 * ripple,
        "pose variation {pose} vs ripple {ripple}"
    );
}

#[test]
fn folding_the_elbow_makes_a_self_detection_event() {
    let cfg = SimConfig::default();
    let opt = ScenarioOptions {
        trials: Some(1),
        days: Some(1),
        negatives_per_day: Some(1),
        ..ScenarioOptions::default()
    };
    let mut spec = scenario_trials(&cfg, Scenario::FieldMovingArm, 4, &opt)
        .unwrap()
        .into_iter()
        .find(|s| s.obstacle.is_none())
        .unwrap();
    // Hold, fold the elbow (joint 4) until the hand nears the link, unfold, hold.
    let open = [0.0, 2.9, 0.0, 1.6, 0.0, 3.1, 0.0];
    let folded = [0.0, 2.9, 0.0, 2.7, 0.0, 4.2, 0.0];
    spec.duration_s = 2.6;
    spec.arm = ArmPlan::new(
        ArmMotion::Trajectory,
        vec![
            Keyframe { t: 0.0, pose: open },
            Keyframe { t: 0.3, pose: open },
            Keyframe {
                t: 1.3,
                pose: folded,
            },
            Keyframe { t: 2.3, pose: open },
        ],
    )
    .unwrap();
    let with = Simulator::new(cfg.clone(), 4).unwrap();
    let mut blind_cfg = cfg.clone();
    blind_cfg.link.self_reflectivity = 0.0;
    let without = Simulator::new(blind_cfg, 4).unwrap();
    let rec = with.simulate_recording(&spec).unwrap();
    let min_self = rec
        .track
        .self_distance_m
        .iter()
        .flatten()
        .cloned()
        .fold(f64::MAX, f64::min);
    let (env, a) = rel_envelope(&with, &spec);
    let (_, b) = rel_envelope(&without, &spec);
    // The own links' contribution, in the far (t < 0.3 s) and the near (0.9-1.7 s) part.
    let diff: Vec<(f64, f64)> = env
        .time_s
        .iter()
        .zip(a.iter().zip(&b))
        .map(|(t, (x, y))| (*t, x / y - 1.0))
        .collect();
    let span = |t0: f64, t1: f64| {
        let v: Vec<f64> = diff
            .iter()
            .filter(|(t, _)| (t0..t1).contains(t))
            .map(|d| d.1)
            .collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let p2p =
            v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min);
        let crossings = v
            .windows(2)
            .filter(|w| (w[0] - mean).signum() != (w[1] - mean).signum())
            .count();
        (p2p, crossings)
    };
    let (far, _) = span(0.05, 0.3);
    let (near, crossings) = span(0.9, 1.7);
    println!("nearest own link {min_self:.3} m; own-link ripple p2p far {far:.2e}, near {near:.2e}, {crossings} crossings");
    assert!(min_self < 0.06, "the hand never came near: {min_self} m");
    // A standing-wave event: several times the CUSUM threshold, oscillating.
    assert!(
        near > 3.0 * detection_cusum().threshold,
        "self-detection ripple only {near}"
    );
    assert!(near > 20.0 * far.max(1e-6));
    assert!(
        crossings >= 4,
        "no standing-wave oscillation ({crossings} crossings)"
    );
}
