//! A CNN with the arm's own-link clearance beside the sound, end to end: `simulate`
//! logs every arm recording's joint state, `train --features ...,own,own_cos,own_sin
//! --own-cancel` takes the clearance from it through the dataset's self geometry, `eval` scores
//! with it through the pipeline (and agrees with an independent recomputation
//! through the libraries), and wherever the clearance is missing the model is
//! refused with a clear message.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::OnceLock;

use lsw_hw::Dataset;
use lsw_runtime::{offline, Model, OwnTrack, PipelineConfig};
use lsw_sim::arm::SelfGeometry;

mod common;
use common::{run, s, TinyStudy};
const OWN_FEATURES: &str = "envelope,phase,context,context_phase,own,own_cos,own_sin";

/// A tiny static-object study (the repeatable trajectory folds the wrist towards the
/// link) and a tiny network with own-link inputs trained on its day 1, once.
fn fixture() -> &'static TinyStudy {
    static F: OnceLock<TinyStudy> = OnceLock::new();
    F.get_or_init(|| {
        common::tiny_study(
            "cli_own",
            "field-moving-arm-static-object",
            3,
            3,
            2,
            &["--features", OWN_FEATURES, "--own-cancel"],
        )
    })
}

/// A failing command: exit code 1 and its stderr.
fn fails(args: &[&str]) -> String {
    let out = run(args);
    assert_eq!(out.status.code(), Some(1), "{args:?} should fail with 1");
    String::from_utf8(out.stderr).unwrap()
}

#[test]
fn eval_scores_with_the_recordings_own_link_clearance() {
    let f = fixture();
    let model = Model::load(&f.model).unwrap();
    assert!(model.config().needs_own() && model.config().own_cancel);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(f.model.join("report.json")).unwrap())
            .unwrap();
    assert!(report["int8"]["skipped"].is_string(), "{report}");
    let windows = f.dir.join("windows.csv");
    let out = common::eval(
        &f.data,
        &f.model,
        &["--windows-out", &s(&windows), "--json"],
    );
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["n_positive"].as_u64().unwrap() > 0, "{v}");
    // independently: the dataset's joints through lsw-sim's geometry, the pipeline
    let (_, rows) = common::csv(&windows);
    let ds = Dataset::open(&f.data).unwrap();
    let sim: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(f.data.join(lsw_sim::SIMULATION_FILE)).unwrap(),
    )
    .unwrap();
    let cfg: lsw_sim::SimConfig = serde_json::from_value(sim["config"].clone()).unwrap();
    let geometry = SelfGeometry::new(cfg.link);
    let meta = ds
        .recordings()
        .iter()
        // an obstacle-free recording: every window of it is in windows.csv
        .find(|m| m.day == 2 && !m.is_positive())
        .unwrap();
    let joints = ds.load_joints(meta).unwrap().unwrap();
    let own = OwnTrack::new(&joints, &geometry).unwrap();
    let pc = PipelineConfig {
        block_len: 32 * model.config().window,
        ..PipelineConfig::default()
    };
    let x = ds.load_samples(meta).unwrap();
    let runr =
        offline::run_samples_with_own(x, meta.sample_rate, &model, &pc, Box::new(own)).unwrap();
    let mine: Vec<f64> = rows
        .iter()
        .filter(|r| r[0] == meta.id)
        .map(|r| r[4].parse().unwrap())
        .collect();
    assert_eq!(mine.len(), runr.windows.len());
    for (a, w) in mine.iter().zip(&runr.windows) {
        assert!((a - f64::from(w.score)).abs() < 1e-5, "{a} vs {}", w.score);
    }
    // and the clearance reaches the network: the same sound with the arm held away
    // scores otherwise
    let away = lsw_hw::JointTrack::new(
        joints.names().to_vec(),
        vec![0.0],
        lsw_sim::arm::HOME_POSE.to_vec(),
    )
    .unwrap();
    let held = offline::run_samples_with_own(
        ds.load_samples(meta).unwrap(),
        meta.sample_rate,
        &model,
        &pc,
        Box::new(OwnTrack::new(&away, &geometry).unwrap()),
    )
    .unwrap();
    assert!(held
        .windows
        .iter()
        .zip(&runr.windows)
        .any(|(a, b)| (a.score - b.score).abs() > 1e-6));
}

#[test]
fn without_joints_or_a_self_model_the_model_is_refused() {
    let f = fixture();
    // a copy of the dataset without its simulation.json: no self model
    let bare = f.dir.join("bare");
    common::copy_files(&f.data, &bare, &[lsw_sim::SIMULATION_FILE]);
    let eval_fails = || {
        fails(&[
            "eval",
            "--data",
            &s(&bare),
            "--model",
            &s(&f.model),
            "--no-progress",
        ])
    };
    let msg = eval_fails();
    assert!(msg.contains("no self model"), "{msg}");
    // a dataset whose manifest names no joint track
    let manifest = bare.join(lsw_hw::MANIFEST_FILE);
    let text = std::fs::read_to_string(&manifest).unwrap();
    let mut m: serde_json::Value = serde_json::from_str(&text).unwrap();
    for r in m["recordings"].as_array_mut().unwrap() {
        r.as_object_mut().unwrap().remove("joints_file");
    }
    std::fs::write(&manifest, m.to_string()).unwrap();
    std::fs::copy(
        f.data.join(lsw_sim::SIMULATION_FILE),
        bare.join(lsw_sim::SIMULATION_FILE),
    )
    .unwrap();
    let msg = eval_fails();
    assert!(msg.contains("no joint-state track"), "{msg}");
    // commands that stream a bare WAV have no clearance to give it
    let wav = f
        .data
        .join(&Dataset::open(&f.data).unwrap().recordings()[0].file);
    let out = s(&f.dir.join("scores.csv"));
    let msg = fails(&["score", &s(&wav), "--model", &s(&f.model), "--out", &out]);
    assert!(msg.contains("own-link"), "{msg}");
    // cancelling needs the fringe pair
    let msg = fails(&[
        "train",
        "--data",
        &s(&f.data),
        "--out",
        &s(&f.dir.join("m2")),
        "--features",
        "envelope,phase,own",
        "--own-cancel",
    ]);
    assert!(msg.contains("own_fringe_cos"), "{msg}");
}
