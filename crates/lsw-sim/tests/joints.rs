//! Simulated datasets log the arm's joint state as a real rig's controller would: one
//! `time_s,j1,...,j7` track per recording on the arm, at the track rate, none for a
//! bench "robot"; the joints are the ones that drove the sound (the recording's own
//! nearest-link note is reproduced from them) and obey the arm's limits.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use lsw_hw::Dataset;
use lsw_sim::arm::{self_reflector, JOINT_NAMES};
use lsw_sim::{scenario_trials, write_specs, Scenario, ScenarioOptions, SimConfig, Simulator};

fn fresh_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("sim-joints")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The nearest own link (m) of lsw-sim's manifest note, rounded to 1 mm.
fn note_distance(notes: &str) -> f64 {
    let rest = notes.split("nearest own link ").nth(1).unwrap();
    rest.split(" m").next().unwrap().parse().unwrap()
}

#[test]
fn arm_recordings_carry_the_joints_that_drove_them_and_bench_ones_none() {
    let cfg = SimConfig::default();
    let opt = ScenarioOptions {
        trials: Some(1),
        days: Some(1),
        negatives_per_day: Some(2),
        duration_s: Some(1.5),
        ..ScenarioOptions::default()
    };
    let mut specs = Vec::new();
    for (scenario, take) in [
        (Scenario::FieldMovingArm, 3),
        (Scenario::FieldStaticArm, 1),
        (Scenario::MaterialSweep, 1),
    ] {
        let s = scenario_trials(&cfg, scenario, 7, &opt).unwrap();
        // the field study's negatives come last: take an approach and a negative
        specs.extend(s.iter().take(take - 1).cloned());
        specs.push(s[s.len() - 1].clone());
    }
    let dir = fresh_dir("mixed");
    let sim = Simulator::new(cfg.clone(), 7).unwrap();
    let ds: Dataset = write_specs(&sim, &specs, &dir, |_, _| {}).unwrap();
    assert_eq!(ds.len(), specs.len());

    let (mut moving, mut bench) = (0, 0);
    for (meta, spec) in ds.recordings().iter().zip(&specs) {
        let joints = ds.load_joints(meta).unwrap();
        if !lsw_sim::catalogue::material(&spec.material)
            .unwrap()
            .is_robot
        {
            assert!(joints.is_none(), "{}: a bench robot has no joints", meta.id);
            assert!(meta.joints_file.is_none());
            bench += 1;
            continue;
        }
        let j = joints.unwrap_or_else(|| panic!("{}: no joint track", meta.id));
        assert_eq!(j.names(), JOINT_NAMES);
        // one row per track period over the whole recording
        let rows = (spec.duration_s * cfg.track_rate_hz).floor() as usize + 1;
        assert_eq!(j.len(), rows, "{}", meta.id);
        for (i, &t) in j.times_s().iter().enumerate() {
            assert!((t - i as f64 / cfg.track_rate_hz).abs() < 1e-12);
        }
        // the recording's note (from the simulator's own track) from the joints
        let nearest = (0..j.len())
            .map(|i| {
                let q: [f64; 7] = j.row(i).unwrap().try_into().unwrap();
                self_reflector(&cfg.link, &q).distance_m
            })
            .fold(f64::INFINITY, f64::min);
        let noted = note_distance(meta.notes.as_deref().unwrap());
        assert!(
            (nearest - noted).abs() <= 0.0005 + 1e-12,
            "{}: {nearest} vs note {noted}",
            meta.id
        );
        // within the joint limits; no joint faster than the speed limit
        let dt = 1.0 / cfg.track_rate_hz;
        for i in 0..j.len() {
            let q = j.row(i).unwrap();
            for (k, &x) in q.iter().enumerate() {
                assert!(
                    x >= cfg.arm.joint_min[k] - 1e-9 && x <= cfg.arm.joint_max[k] + 1e-9,
                    "{}: joint {k} at {x}",
                    meta.id
                );
            }
            if i > 0 {
                let p = j.row(i - 1).unwrap();
                for (a, b) in p.iter().zip(q) {
                    assert!((b - a).abs() / dt <= cfg.arm.max_joint_speed_rad_s * 1.0001);
                }
            }
        }
        let first = j.row(0).unwrap().to_vec();
        let still = (0..j.len()).all(|i| j.row(i).unwrap() == first.as_slice());
        match spec.arm.motion {
            lsw_core::ArmMotion::Still => {
                assert!(still, "{}: a still arm's joints move", meta.id);
                assert_eq!(first, spec.arm.keyframes()[0].pose.to_vec());
            }
            _ => {
                assert!(!still, "{}: a moving arm's joints are constant", meta.id);
                moving += 1;
            }
        }
    }
    assert!(moving >= 2, "the moving-arm recordings were not covered");
    assert!(bench >= 1, "no bench robot was covered");
}
