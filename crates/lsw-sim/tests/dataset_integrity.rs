//! Simulated datasets are never half-written: a re-simulation into a folder that
//! holds a dataset, killed part-way, leaves a folder that does not open; a completed
//! one holds only the new recordings. Errors say their cause once; tracks and days
//! that the dataset format refuses never reach it.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::error::Error as _;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use lsw_hw::{validate_track, MANIFEST_FILE};
use lsw_hw::{Dataset, HwError};
use lsw_sim::{
    scenario_trials, write_dataset, write_specs, Scenario, ScenarioOptions, SimConfig, SimError,
    Simulator, TrialSpec,
};
use lsw_sim::{track_points, SIMULATION_FILE};

fn fresh_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("sim-dataset-integrity")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Three short arm-noise recordings.
fn noise_opt() -> ScenarioOptions {
    ScenarioOptions {
        trials: Some(3),
        duration_s: Some(0.1),
        ..ScenarioOptions::default()
    }
}

/// Field-study approaches (with obstacle tracks), cut to 0.3 s.
fn short_field_specs(seed: u64) -> Vec<TrialSpec> {
    let opt = ScenarioOptions {
        trials: Some(1),
        days: Some(1),
        negatives_per_day: Some(1),
        ..ScenarioOptions::default()
    };
    scenario_trials(&SimConfig::default(), Scenario::FieldStaticArm, seed, &opt)
        .unwrap()
        .into_iter()
        .take(3)
        .map(|mut s| {
            s.duration_s = 0.3;
            s
        })
        .collect()
}

fn assert_incomplete(dir: &std::path::Path) {
    let e = Dataset::open(dir).unwrap_err();
    match &e {
        HwError::Io { path, cause } => {
            assert_eq!(path, &dir.join(MANIFEST_FILE));
            assert_eq!(cause.kind(), std::io::ErrorKind::NotFound);
        }
        e => panic!("{e:?}"),
    }
    assert!(e.to_string().contains("interrupted"), "{e}");
}

fn seed_of(dir: &std::path::Path) -> u64 {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join(SIMULATION_FILE)).unwrap()).unwrap();
    v["seed"].as_u64().unwrap()
}

#[test]
fn a_killed_resimulation_never_opens_and_a_completed_one_has_only_new_recordings() {
    let dir = fresh_dir("resimulate");
    let cfg = SimConfig::default();
    let old = write_dataset(&cfg, Scenario::ArmNoise, 5, &dir, &noise_opt(), |_, _| {}).unwrap();
    assert_eq!(old.len(), 3);
    assert_eq!(seed_of(&dir), 5);
    let old_samples = old.load_samples(&old.recordings()[0]).unwrap();

    // seed 6, killed after its first recording (the progress callback "dies")
    let killed = catch_unwind(AssertUnwindSafe(|| {
        write_dataset(
            &cfg,
            Scenario::ArmNoise,
            6,
            &dir,
            &noise_opt(),
            |done, _| {
                if done == 1 {
                    panic!("simulated kill");
                }
            },
        )
    }));
    assert!(killed.is_err());
    assert_incomplete(&dir);

    // seed 6 to the end
    let ds = write_dataset(&cfg, Scenario::ArmNoise, 6, &dir, &noise_opt(), |_, _| {}).unwrap();
    let reopened = Dataset::open(&dir).unwrap();
    assert_eq!(reopened, ds);
    assert_eq!(seed_of(&dir), 6);
    let sim = Simulator::new(cfg.clone(), 6).unwrap();
    let specs = scenario_trials(&cfg, Scenario::ArmNoise, 6, &noise_opt()).unwrap();
    assert_eq!(reopened.len(), specs.len());
    for (meta, spec) in reopened.recordings().iter().zip(&specs) {
        assert_eq!(meta.id, spec.id);
        assert_eq!(
            reopened.load_samples(meta).unwrap(),
            sim.simulate_recording(spec).unwrap().samples
        );
    }
    assert_ne!(
        reopened.load_samples(&reopened.recordings()[0]).unwrap(),
        old_samples
    );
}

#[test]
fn write_specs_with_tracks_is_interruption_safe_too() {
    let dir = fresh_dir("specs");
    let cfg = SimConfig::default();
    let specs = short_field_specs(3);
    let first = write_specs(
        &Simulator::new(cfg.clone(), 3).unwrap(),
        &specs,
        &dir,
        |_, _| {},
    )
    .unwrap();
    assert!(first.recordings().iter().any(|m| m.track_file.is_some()));
    let sim = Simulator::new(cfg, 4).unwrap();
    let killed = catch_unwind(AssertUnwindSafe(|| {
        write_specs(&sim, &specs, &dir, |done, _| {
            if done == 2 {
                panic!("simulated kill");
            }
        })
    }));
    assert!(killed.is_err());
    assert_incomplete(&dir);
    let ds = write_specs(&sim, &specs, &dir, |_, _| {}).unwrap();
    for m in ds.recordings() {
        if let Some(track) = ds.load_track(m).unwrap() {
            validate_track("t", &track).unwrap();
        }
    }
    let spec0 = &specs[0];
    assert_eq!(
        ds.load_samples(&ds.recordings()[0]).unwrap(),
        sim.simulate_recording(spec0).unwrap().samples
    );
}

#[test]
fn sim_errors_say_their_cause_once() {
    let hw = || HwError::io("/d/x.wav", std::io::Error::other("disk full"));
    let e: SimError = hw().into();
    assert!(matches!(e, SimError::Hw(_)));
    assert!(e.source().is_none(), "{e:?}");
    assert_eq!(e.to_string(), "hardware / dataset I/O: /d/x.wav: disk full");
    let e = SimError::Io {
        path: "/d/simulation.json".into(),
        cause: std::io::Error::other("read-only file system"),
    };
    assert!(e.source().is_none());
    let msg = e.to_string();
    assert!(
        msg.contains("/d/simulation.json") && msg.contains("read-only file system"),
        "{msg}"
    );
    // through `?` in a real failure: a dataset folder that is a file
    let dir = fresh_dir("not_a_folder");
    let file = dir.join("file");
    std::fs::write(&file, b"x").unwrap();
    let e = write_specs(
        &Simulator::new(SimConfig::default(), 1).unwrap(),
        &short_field_specs(1),
        &file,
        |_, _| {},
    )
    .unwrap_err();
    assert!(matches!(e, SimError::Hw(HwError::Io { .. })), "{e:?}");
    assert!(e.source().is_none());
}

#[test]
fn day_zero_is_refused_by_the_simulator() {
    let sim = Simulator::new(SimConfig::default(), 1).unwrap();
    let mut spec = short_field_specs(1).remove(0);
    spec.day = 0;
    assert!(matches!(
        sim.simulate_recording(&spec),
        Err(SimError::InvalidParameter { name: "day", .. })
    ));
}

#[test]
fn track_points_keep_only_rows_the_format_accepts() {
    let sim = Simulator::new(SimConfig::default(), 2).unwrap();
    let spec = short_field_specs(2).remove(0);
    let mut rec = sim.simulate_recording(&spec).unwrap();
    let clean = track_points(&rec).unwrap();
    validate_track("t", &clean).unwrap();
    assert_eq!(clean.len(), rec.track.time_s.len());
    // corrupt a hand-edited recording: NaN, infinity, a missing distance, time backwards
    rec.track.obstacle_distance_m[3] = Some(f64::NAN);
    rec.track.obstacle_distance_m[4] = Some(f64::INFINITY);
    rec.track.obstacle_distance_m[5] = None;
    rec.track.time_s[7] = rec.track.time_s[6] - 1.0;
    rec.track.time_s[8] = f64::NAN;
    let kept = track_points(&rec).unwrap();
    validate_track("t", &kept).unwrap();
    assert_eq!(kept.len(), clean.len() - 5);
}
