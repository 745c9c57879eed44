//! Checkpoint round trip and rejection of corrupted, truncated and mismatched files.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
use std::path::PathBuf;

use lsw_nn::checkpoint::{self, TrainingMeta, WEIGHTS_FILE};
use lsw_nn::{CnnConfig, CnnModel, Device, NnError};

fn tiny() -> CnnConfig {
    common::small_cfg(32, 64, 3, 8)
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lsw-nn-ck-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn input(m: &CnnModel) -> Vec<f32> {
    (0..3 * m.window_len())
        .map(|i| ((i * 37 % 101) as f32 / 50.0) - 1.0)
        .collect()
}

fn saved(name: &str) -> (PathBuf, CnnModel) {
    let dir = tmp(name);
    let m = CnnModel::new(&tiny(), 11, &Device::Cpu).unwrap();
    // Move the running statistics away from their init so the test sees them restored.
    let x = candle_core::Tensor::from_vec(input(&m), (3, 2, 32), &Device::Cpu).unwrap();
    m.cnn().forward_t(&x, true).unwrap();
    checkpoint::save(
        &dir,
        &m,
        &TrainingMeta {
            dataset: "unit".into(),
            ..Default::default()
        },
        None,
    )
    .unwrap();
    (dir, m)
}

#[test]
fn round_trip_gives_identical_outputs() {
    let (dir, m) = saved("rt");
    let ck = checkpoint::load(&dir, &Device::Cpu).unwrap();
    assert_eq!(ck.meta.dataset, "unit");
    assert_eq!(ck.model.config(), m.config());
    let x = input(&m);
    assert_eq!(
        ck.model.score_windows(&x).unwrap(),
        m.score_windows(&x).unwrap()
    );
    let a = m.snapshot().unwrap();
    let b = ck.model.snapshot().unwrap();
    for (k, t) in &a {
        let d = common::max_abs_diff(t, &b[k]);
        assert_eq!(d, 0.0, "{k}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn is_checkpoint_err(r: Result<checkpoint::Checkpoint, NnError>) -> String {
    match r {
        Err(NnError::Checkpoint { reason, .. }) => reason,
        Err(e) => panic!("expected a checkpoint error, got {e}"),
        Ok(_) => panic!("expected an error"),
    }
}

#[test]
fn corrupted_truncated_and_mismatched_files_are_errors() {
    let (dir, _) = saved("bad");
    let w = dir.join(WEIGHTS_FILE);
    let good = std::fs::read(&w).unwrap();
    // One flipped byte deep in the data.
    let mut bad = good.clone();
    let k = bad.len() - 100;
    bad[k] ^= 0x40;
    std::fs::write(&w, &bad).unwrap();
    assert!(is_checkpoint_err(checkpoint::load(&dir, &Device::Cpu)).contains("checksum"));
    // Truncated.
    std::fs::write(&w, &good[..good.len() / 2]).unwrap();
    assert!(is_checkpoint_err(checkpoint::load(&dir, &Device::Cpu)).contains("checksum"));
    // Truncated with a matching checksum: the safetensors parser must refuse it.
    let meta_path = dir.join(checkpoint::META_FILE);
    let meta_good = std::fs::read_to_string(&meta_path).unwrap();
    let mut meta: TrainingMeta = serde_json::from_str(&meta_good).unwrap();
    meta.weights_fnv1a64 = format!("{:016x}", checkpoint::fnv1a64(&good[..good.len() / 2]));
    std::fs::write(&meta_path, serde_json::to_string(&meta).unwrap()).unwrap();
    assert!(is_checkpoint_err(checkpoint::load(&dir, &Device::Cpu)).contains("safetensors"));
    std::fs::write(&w, &good).unwrap();
    std::fs::write(&meta_path, &meta_good).unwrap();
    assert!(checkpoint::load(&dir, &Device::Cpu).is_ok());
    // Config that does not match the weights (16 channels): shape error, not a new model.
    let cfg_path = dir.join(checkpoint::CONFIG_FILE);
    let cfg_good = std::fs::read_to_string(&cfg_path).unwrap();
    let wide = CnnConfig {
        channels: 16,
        ..tiny()
    };
    std::fs::write(&cfg_path, serde_json::to_string(&wide).unwrap()).unwrap();
    assert!(is_checkpoint_err(checkpoint::load(&dir, &Device::Cpu)).contains("shape"));
    // Fewer layers: the file holds extra tensors.
    let shallow = CnnConfig {
        layers: 2,
        ..tiny()
    };
    std::fs::write(&cfg_path, serde_json::to_string(&shallow).unwrap()).unwrap();
    let r = is_checkpoint_err(checkpoint::load(&dir, &Device::Cpu));
    assert!(
        r.contains("unexpected tensor") || r.contains("shape"),
        "{r}"
    );
    // More layers: missing tensors.
    let deep = CnnConfig {
        layers: 4,
        ..tiny()
    };
    std::fs::write(&cfg_path, serde_json::to_string(&deep).unwrap()).unwrap();
    assert!(is_checkpoint_err(checkpoint::load(&dir, &Device::Cpu)).contains("missing"));
    std::fs::write(&cfg_path, &cfg_good).unwrap();
    // Missing file.
    std::fs::remove_file(&w).unwrap();
    assert!(matches!(
        checkpoint::load(&dir, &Device::Cpu),
        Err(NnError::Io { .. })
    ));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn wrong_dtype_is_an_error() {
    let (dir, m) = saved("dtype");
    // Re-save every tensor as f64 with a correct checksum.
    let snap = m.snapshot().unwrap();
    let f64s: std::collections::HashMap<String, candle_core::Tensor> = snap
        .into_iter()
        .map(|(k, t)| (k, t.to_dtype(candle_core::DType::F64).unwrap()))
        .collect();
    let w = dir.join(WEIGHTS_FILE);
    candle_core::safetensors::save(&f64s, &w).unwrap();
    let bytes = std::fs::read(&w).unwrap();
    let meta_path = dir.join(checkpoint::META_FILE);
    let mut meta: TrainingMeta =
        serde_json::from_str(&std::fs::read_to_string(&meta_path).unwrap()).unwrap();
    meta.weights_fnv1a64 = format!("{:016x}", checkpoint::fnv1a64(&bytes));
    std::fs::write(&meta_path, serde_json::to_string(&meta).unwrap()).unwrap();
    assert!(is_checkpoint_err(checkpoint::load(&dir, &Device::Cpu)).contains("dtype"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The fixture network written by `examples/write_cnn_forward_fixture.rs`, with
/// `expected.json` from `tests/fixtures/gen_cnn_forward_reference.py`.
fn forward_fixture_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/cnn_forward")
}

#[test]
fn forward_matches_the_numpy_reference_of_the_documented_computation() {
    let dir = forward_fixture_dir();
    let m = checkpoint::load_model(&dir, &Device::Cpu).unwrap();
    let input: Vec<f32> =
        serde_json::from_str(&std::fs::read_to_string(dir.join("input.json")).unwrap()).unwrap();
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("expected.json")).unwrap()).unwrap();
    let logits: Vec<Vec<f32>> = m.logits(&input).unwrap().to_vec2().unwrap();
    let want = expected["logits"].as_array().unwrap();
    assert_eq!(logits.len(), want.len());
    for (got, want) in logits.iter().zip(want) {
        for (g, w) in got.iter().zip(want.as_array().unwrap()) {
            let w = w.as_f64().unwrap();
            assert!(
                (f64::from(*g) - w).abs() <= 1e-5 * w.abs().max(1.0),
                "logit {g} vs numpy {w}"
            );
        }
    }
    let p = m.score_windows(&input).unwrap();
    for (p, want) in p.iter().zip(expected["p_obstacle"].as_array().unwrap()) {
        assert!((f64::from(*p) - want.as_f64().unwrap()).abs() <= 1e-6);
    }
}

/// The candle-free side reads and writes the same folder as candle's: `load_weights`
/// gives the model's own values, and `save_weights` writes the very bytes `save` wrote.
#[test]
fn candle_free_load_and_save_match_candles() {
    let (dir, m) = saved("lean");
    let (w, meta) = checkpoint::load_weights(&dir).unwrap();
    assert_eq!(meta.dataset, "unit");
    assert_eq!(w, m.weights().unwrap());
    let again = tmp("lean-again");
    checkpoint::save_weights(&again, &w, &meta).unwrap();
    for f in [WEIGHTS_FILE, checkpoint::CONFIG_FILE, checkpoint::META_FILE] {
        assert_eq!(
            std::fs::read(dir.join(f)).unwrap(),
            std::fs::read(again.join(f)).unwrap(),
            "{f}"
        );
    }
    let back = checkpoint::load(&again, &Device::Cpu).unwrap().model;
    let x = input(&m);
    assert_eq!(
        back.score_windows(&x).unwrap(),
        m.score_windows(&x).unwrap()
    );
    // a damaged weights file is refused by the candle-free loader too
    let p = again.join(WEIGHTS_FILE);
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, &bytes[..bytes.len() - 8]).unwrap();
    assert!(matches!(
        checkpoint::load_weights(&again),
        Err(NnError::Checkpoint { .. })
    ));
    std::fs::remove_dir_all(&dir).unwrap();
    std::fs::remove_dir_all(&again).unwrap();
}
