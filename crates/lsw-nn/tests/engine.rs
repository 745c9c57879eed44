//! The candle-free engine (`lsw_nn::engine`) against candle's eval-mode forward pass:
//! same p(obstacle) within 1e-4 on seeded random windows, for the presets and odd
//! shapes, batch 1 and > 1, 1 to 4 input channels, 1 and 2 threads; typed errors for
//! bad inputs.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::perturbed_model as model;
use lsw_nn::engine::{Engine, EngineConfig, Workspace};
use lsw_nn::{CnnConfig, Device, Feature, NnError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const TOL: f32 = 1e-4;

fn features(n: usize) -> Vec<Feature> {
    [
        Feature::Envelope,
        Feature::PhaseDeviation,
        Feature::AnalyticReal,
        Feature::AnalyticImag,
    ][..n]
        .to_vec()
}

fn windows(len: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..len).map(|_| rng.random_range(-2.0f32..2.0)).collect()
}

/// Engine vs candle on `batches` (each a fresh random input), reusing one workspace
/// sized for the largest batch; returns the largest difference.
fn compare(cfg: &CnnConfig, seed: u64, threads: usize, batches: &[usize]) -> f32 {
    let m = model(cfg, seed);
    let e = Engine::with_config(&m, EngineConfig { threads }).unwrap();
    assert_eq!(e.window_len(), m.window_len());
    let mut ws = Workspace::new(&e, batches.iter().copied().max().unwrap());
    let mut worst = 0.0f32;
    let mut spread = (1.0f32, 0.0f32);
    for (i, &b) in batches.iter().enumerate() {
        let x = windows(b * e.window_len(), seed * 100 + i as u64);
        let want = m.score_windows(&x).unwrap();
        let mut got = vec![-1.0f32; b];
        e.forward(&x, b, &mut ws, &mut got).unwrap();
        for (g, w) in got.iter().zip(&want) {
            assert!(g.is_finite() && (0.0..=1.0).contains(g), "{g}");
            worst = worst.max((g - w).abs());
            spread = (spread.0.min(*w), spread.1.max(*w));
        }
    }
    eprintln!(
        "layers {} channels {} window {} inputs {} threads {threads} batches {batches:?}: max |diff| {worst:.2e}, p in [{:.4}, {:.4}]",
        cfg.layers, cfg.channels, cfg.window, cfg.in_channels(), spread.0, spread.1
    );
    assert!(
        worst <= TOL,
        "{cfg:?}: engine differs from candle by {worst}"
    );
    // Not a trivially saturated network (when there is more than one window to compare).
    if batches.iter().sum::<usize>() > 2 {
        assert!(
            spread.1 - spread.0 > 1e-3,
            "probabilities all ~equal: {spread:?}"
        );
    }
    worst
}

#[test]
fn paper_preset_matches_candle() {
    let cfg = CnnConfig::paper();
    compare(&cfg, 1, 1, &[1, 2]);
}

#[test]
fn paper_preset_four_input_channels_two_threads() {
    let cfg = CnnConfig {
        features: features(4),
        ..CnnConfig::paper()
    };
    compare(&cfg, 2, 1, &[2, 1]);
    compare(&cfg, 3, 2, &[1, 2]);
}

#[test]
fn fast_preset_matches_candle() {
    for inputs in [1, 2, 4] {
        let cfg = CnnConfig {
            features: features(inputs),
            ..CnnConfig::fast()
        };
        compare(&cfg, 10 + inputs as u64, 1, &[1, 5, 3]);
    }
    let cfg = CnnConfig::fast();
    compare(&cfg, 20, 2, &[4, 1]);
}

#[test]
fn odd_depths_widths_and_geometries_match_candle() {
    // (layers, channels, window, kernel, stride, padding, inputs)
    let shapes = [
        (3, 5, 45, 7, 2, 3, 1),
        (3, 5, 45, 7, 2, 3, 4),
        (1, 5, 45, 7, 2, 3, 2),
        (1, 1, 7, 7, 2, 3, 1),
        (5, 3, 100, 7, 2, 3, 4),
        (2, 16, 9, 7, 2, 3, 2),
        (2, 7, 50, 5, 3, 1, 3),
        (3, 6, 40, 3, 1, 1, 2),
        (2, 4, 33, 4, 4, 0, 1),
        (2, 9, 31, 2, 3, 1, 4),
    ];
    for (i, &(layers, channels, window, kernel, stride, padding, inputs)) in
        shapes.iter().enumerate()
    {
        let cfg = CnnConfig {
            window,
            context: window,
            layers,
            channels,
            kernel,
            stride,
            padding,
            features: features(inputs),
            ..CnnConfig::paper()
        };
        cfg.validate().unwrap();
        compare(&cfg, 30 + i as u64, 1, &[1, 4, 2]);
    }
}

/// 130 channels are three column panels of the f32 kernel, the last one partial; 2
/// and 4 threads share them (with 4, one thread has none); both GEMMs (the AVX-512 f32
/// kernel where the CPU has it, and faer's) match candle.
#[test]
fn wide_odd_widths_on_threads_and_both_kernels_match_candle() {
    let cfg = CnnConfig {
        window: 40,
        context: 40,
        layers: 3,
        channels: 130,
        features: features(2),
        ..CnnConfig::paper()
    };
    cfg.validate().unwrap();
    for threads in [1, 2, 4] {
        compare(&cfg, 77, threads, &[1, 3]);
    }
    let m = model(&cfg, 78);
    let x = windows(3 * m.window_len(), 79);
    let reference = m.score_windows(&x).unwrap();
    for threads in [1, 2] {
        let e = Engine::with_config(&m, EngineConfig { threads })
            .unwrap()
            .with_faer()
            .unwrap();
        assert_eq!(e.kernel(), "faer");
        let mut ws = Workspace::new(&e, 3);
        let mut p = vec![0.0f32; 3];
        e.forward(&x, 3, &mut ws, &mut p).unwrap();
        for (a, b) in p.iter().zip(&reference) {
            assert!(
                (a - b).abs() <= TOL,
                "faer, {threads} threads: {a} vs candle {b}"
            );
        }
    }
}

#[test]
fn threads_do_not_change_the_result() {
    let cfg = CnnConfig {
        features: features(4),
        ..CnnConfig::fast()
    };
    let m = model(&cfg, 5);
    let x = windows(3 * m.window_len(), 9);
    let mut outs = Vec::new();
    for threads in [1, 2, 3] {
        let e = Engine::with_config(&m, EngineConfig { threads }).unwrap();
        assert_eq!(e.threads(), threads);
        let mut ws = Workspace::new(&e, 3);
        let mut p = vec![0.0; 3];
        e.forward(&x, 3, &mut ws, &mut p).unwrap();
        outs.push(p);
    }
    for p in &outs[1..] {
        for (a, b) in p.iter().zip(&outs[0]) {
            assert!((a - b).abs() <= 1e-6, "{a} vs {b}");
        }
    }
}

#[test]
fn bad_inputs_are_typed_errors() {
    let cfg = CnnConfig {
        window: 45,
        context: 45,
        layers: 3,
        channels: 5,
        ..CnnConfig::paper()
    };
    let m = model(&cfg, 7);
    let e = Engine::from_model(&m).unwrap();
    let wl = e.window_len();
    let mut ws = Workspace::new(&e, 2);
    assert_eq!(ws.max_batch(), 2);
    let x = windows(2 * wl, 1);
    let mut out = [0.0f32; 2];
    assert!(matches!(
        e.forward(&x[..2 * wl - 1], 2, &mut ws, &mut out),
        Err(NnError::LengthMismatch { name: "input", .. })
    ));
    assert!(matches!(
        e.forward(&x, 2, &mut ws, &mut out[..1]),
        Err(NnError::LengthMismatch { name: "out", .. })
    ));
    assert!(matches!(
        e.forward(&x[..wl], 1, &mut ws, &mut out),
        Err(NnError::LengthMismatch { name: "out", .. })
    ));
    assert!(matches!(
        e.forward(&[], 0, &mut ws, &mut []),
        Err(NnError::InvalidConfig { name: "batch", .. })
    ));
    let x3 = windows(3 * wl, 2);
    assert!(matches!(
        e.forward(&x3, 3, &mut ws, &mut [0.0; 3]),
        Err(NnError::InvalidConfig { name: "batch", .. })
    ));
    let mut bad = x.clone();
    bad[wl + 3] = f32::NAN;
    assert!(matches!(
        e.forward(&bad, 2, &mut ws, &mut out),
        Err(NnError::NonFinite { index, .. }) if index == wl + 3
    ));
    // A workspace of another network.
    let other = Engine::from_model(&model(
        &CnnConfig {
            channels: 6,
            ..cfg.clone()
        },
        7,
    ))
    .unwrap();
    let mut ws_other = Workspace::new(&other, 2);
    assert!(matches!(
        e.forward(&x, 2, &mut ws_other, &mut out),
        Err(NnError::InvalidConfig {
            name: "workspace",
            ..
        })
    ));
    assert!(matches!(
        Engine::with_config(&m, EngineConfig { threads: 0 }),
        Err(NnError::InvalidConfig {
            name: "threads",
            ..
        })
    ));
    // The errors left the workspace usable.
    e.forward(&x, 2, &mut ws, &mut out).unwrap();
    let want = m.score_windows(&x).unwrap();
    for (a, b) in out.iter().zip(&want) {
        assert!((a - b).abs() <= TOL);
    }
}

/// The committed checkpoint `tests/fixtures/cnn_forward` (3 layers, 5 channels, window
/// 45, batch norm trained away from its initial values): the engine agrees with candle
/// and with the independent numpy reference of docs/checkpoint-format.md
/// (`expected.json`, from `tests/fixtures/gen_cnn_forward_reference.py`).
#[test]
fn trained_fixture_matches_candle_and_the_numpy_reference() {
    let dir =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/cnn_forward");
    let m = lsw_nn::checkpoint::load_model(&dir, &Device::Cpu).unwrap();
    let input: Vec<f32> =
        serde_json::from_str(&std::fs::read_to_string(dir.join("input.json")).unwrap()).unwrap();
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("expected.json")).unwrap()).unwrap();
    let want: Vec<f64> = expected["p_obstacle"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let candle = m.score_windows(&input).unwrap();
    for threads in [1, 2] {
        let e = Engine::with_config(&m, EngineConfig { threads }).unwrap();
        let n = input.len() / e.window_len();
        assert_eq!(n, want.len());
        let mut ws = Workspace::new(&e, n);
        let mut p = vec![0.0f32; n];
        e.forward(&input, n, &mut ws, &mut p).unwrap();
        for ((g, c), w) in p.iter().zip(&candle).zip(&want) {
            assert!((g - c).abs() <= TOL, "engine {g} vs candle {c}");
            assert!((f64::from(*g) - w).abs() <= 1e-5, "engine {g} vs numpy {w}");
        }
    }
}
