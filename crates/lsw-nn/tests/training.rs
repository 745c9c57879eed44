//! Training behaviour on tiny configs: batch norm statistics, overfitting, a learnable
//! synthetic task, exact resume, and streaming equals batch scoring.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
use std::sync::Arc;

use candle_core::{DType, Device, Tensor};
use lsw_core::Class;
use lsw_nn::checkpoint;
use lsw_nn::{
    split_validation, CnnConfig, CnnModel, FeatureSeries, LabeledSequence, StreamScorer,
    TrainConfig, Trainer,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// 2 kHz "analytic signal" so that a 0.3 s context (600 samples) and 20 Hz ripples fit
/// tiny windows.
fn task_cfg() -> CnnConfig {
    CnnConfig {
        sample_rate_hz: 2000.0,
        carrier_hz: 0.0,
        window: 64,
        context: 600,
        layers: 3,
        channels: 8,
        ..CnnConfig::paper()
    }
}

fn quick_train() -> TrainConfig {
    TrainConfig {
        learning_rate: 3e-3,
        positives_per_batch: 8,
        negatives_per_batch: 8,
        steps_per_epoch: 40,
        max_epochs: 6,
        patience: 10,
        val_hop: 64,
        max_val_windows: 256,
        progress: false,
        seed: 9,
        ..TrainConfig::paper()
    }
}

/// Noise envelope, with or without a 20 Hz ripple of twice the noise level.
fn recording(cfg: &CnnConfig, n: usize, ripple: bool, seed: u64) -> Arc<FeatureSeries> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let f0 = 20.0 + rng.random_range(-3.0..3.0);
    let ph0 = rng.random_range(0.0..std::f64::consts::TAU);
    let env: Vec<f32> = (0..n)
        .map(|i| {
            let t = i as f64 / cfg.sample_rate_hz;
            let r = if ripple {
                0.02 * (std::f64::consts::TAU * f0 * t + ph0).sin()
            } else {
                0.0
            };
            (1.0 + 0.01 * rng.random_range(-1.7..1.7) + r) as f32
        })
        .collect();
    let phase: Vec<f32> = (0..n)
        .map(|_| 0.01 * rng.random_range(-1.0f32..1.0))
        .collect();
    Arc::new(FeatureSeries::from_analytic(cfg, &common::polar(&env, &phase)).unwrap())
}

fn dataset(cfg: &CnnConfig, per_class: usize, seed: u64) -> Vec<LabeledSequence> {
    (0..2 * per_class)
        .map(|i| {
            let pos = i % 2 == 0;
            let s = recording(cfg, 3000, pos, seed * 1000 + i as u64);
            LabeledSequence::whole(
                s,
                if pos {
                    Class::Positive
                } else {
                    Class::Negative
                },
            )
        })
        .collect()
}

#[test]
fn running_statistics_move_in_training_and_are_used_in_eval() {
    let cfg = CnnConfig {
        window: 16,
        context: 16,
        layers: 1,
        channels: 4,
        ..CnnConfig::paper()
    };
    let m = CnnModel::new(&cfg, 3, &Device::Cpu).unwrap();
    let vals: Vec<f32> = (0..6 * 2 * 16)
        .map(|i| ((i * 13 % 29) as f32) * 0.1 + 0.5)
        .collect();
    let x = Tensor::from_vec(vals, (6, 2, 16), &Device::Cpu).unwrap();
    let vars: std::collections::HashMap<_, _> = m.vars().unwrap().into_iter().collect();
    let w = vars["conv1.weight"].as_tensor().clone();
    let conv = x.conv1d(&w, cfg.padding, cfg.stride, 1, 1).unwrap(); // [6, 4, 8]
    let batch_mean = conv
        .mean_keepdim(2)
        .unwrap()
        .mean_keepdim(0)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    let before = vars["bn1.running_mean"]
        .as_tensor()
        .to_vec1::<f32>()
        .unwrap();
    assert!(before.iter().all(|&v| v == 0.0));
    let train_out = m.cnn().forward_layers(&x, true).unwrap()[0].clone();
    let after = vars["bn1.running_mean"]
        .as_tensor()
        .to_vec1::<f32>()
        .unwrap();
    for (a, b) in after.iter().zip(&batch_mean) {
        assert!((a - 0.1 * b).abs() < 1e-4, "running mean {a} vs 0.1 * {b}");
    }
    // Eval uses the running statistics: relu((conv - rm) / sqrt(rv + eps) * g + b), g = 1, b = 0.
    let rm = vars["bn1.running_mean"]
        .as_tensor()
        .reshape((1, 4, 1))
        .unwrap();
    let rv = vars["bn1.running_var"]
        .as_tensor()
        .reshape((1, 4, 1))
        .unwrap();
    let manual = conv
        .broadcast_sub(&rm)
        .unwrap()
        .broadcast_div(&(rv + cfg.bn_eps).unwrap().sqrt().unwrap())
        .unwrap()
        .relu()
        .unwrap();
    let eval_out = m.cnn().forward_layers(&x, false).unwrap()[0].clone();
    let d = common::max_abs_diff(&manual, &eval_out);
    assert!(
        d < 1e-4,
        "eval differs from the running-statistics formula by {d}"
    );
    // ... while training mode normalises with the batch: outputs differ.
    let d2 = common::max_abs_diff(&train_out, &eval_out);
    assert!(d2 > 1e-2);
    // Training mode does not depend on the running statistics.
    vars["bn1.running_mean"]
        .set(&Tensor::full(5.0f32, 4, &Device::Cpu).unwrap())
        .unwrap();
    let t1 = m.cnn().forward_layers(&x, true).unwrap()[0].clone();
    vars["bn1.running_mean"]
        .set(&Tensor::full(-5.0f32, 4, &Device::Cpu).unwrap())
        .unwrap();
    let t2 = m.cnn().forward_layers(&x, true).unwrap()[0].clone();
    assert_eq!(
        t1.to_dtype(DType::F64)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f64>()
            .unwrap(),
        t2.to_dtype(DType::F64)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f64>()
            .unwrap()
    );
}

#[test]
fn tiny_model_overfits_a_tiny_set() {
    let cfg = common::small_cfg(32, 32, 2, 8);
    let train = TrainConfig {
        learning_rate: 1e-2,
        ..quick_train()
    };
    let mut t = Trainer::new(&cfg, &train, &Device::Cpu).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let wl = t.model().window_len();
    let windows: Vec<f32> = (0..8 * wl).map(|_| rng.random_range(-1.0..1.0)).collect();
    let labels: Vec<u32> = (0..8).map(|i| i % 2).collect();
    let (first, _) = t.step_on(&windows, &labels).unwrap();
    let mut last = (0.0, 0.0);
    for _ in 0..300 {
        last = t.step_on(&windows, &labels).unwrap();
    }
    assert!(last.0 < 0.05 * first, "loss {first} -> {}", last.0);
    assert_eq!(last.1, 1.0);
    // Also in eval mode (running statistics of this one batch).
    let p = t.model().score_windows(&windows).unwrap();
    for (p, l) in p.iter().zip(&labels) {
        assert_eq!(*p > 0.5, *l == 1, "p {p} label {l}");
    }
}

#[test]
fn loss_falls_on_a_ripple_task_and_validation_generalises() {
    let cfg = task_cfg();
    let data = dataset(&cfg, 5, 1);
    let (train, val) = split_validation(&data, 0.4, 2);
    assert_eq!(val.len(), 4);
    let mut t = Trainer::new(&cfg, &quick_train(), &Device::Cpu).unwrap();
    let rep = t.fit(&train, &val, None).unwrap();
    let first = &rep.epochs[0];
    let best = &rep.epochs[rep.best_epoch.unwrap() - 1];
    assert!(
        best.val_loss.unwrap() < 0.5 * first.train_loss,
        "{:?}",
        rep.epochs
    );
    assert!(best.val_accuracy.unwrap() >= 0.9, "{:?}", rep.epochs);
    // The returned model is the best epoch's.
    let (l, a) = t.evaluate(&val).unwrap();
    assert!(
        (l - best.val_loss.unwrap()).abs() < 1e-5 && (a - best.val_accuracy.unwrap()).abs() < 1e-9
    );
    // Fresh recordings.
    let test = dataset(&cfg, 3, 77);
    let (_, acc) = t.evaluate(&test).unwrap();
    assert!(acc >= 0.85, "test accuracy {acc}");
}

#[test]
fn training_is_repeatable_and_resume_is_exact() {
    let cfg = task_cfg();
    let data = dataset(&cfg, 2, 5);
    let (train, val) = split_validation(&data, 0.5, 1);
    let base = std::env::temp_dir().join(format!("lsw-nn-resume-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let tc = TrainConfig {
        steps_per_epoch: 10,
        max_epochs: 3,
        ..quick_train()
    };
    let mut a = Trainer::new(&cfg, &tc, &Device::Cpu).unwrap();
    a.fit(&train, &val, Some(&base.join("a"))).unwrap();
    let mut b = Trainer::new(
        &cfg,
        &TrainConfig {
            max_epochs: 1,
            ..tc.clone()
        },
        &Device::Cpu,
    )
    .unwrap();
    b.fit(&train, &val, Some(&base.join("b"))).unwrap();
    let mut b = Trainer::resume(&base.join("b").join("last"), &Device::Cpu).unwrap();
    assert_eq!(b.meta().epochs.len(), 1);
    b.set_max_epochs(3);
    b.fit(&train, &val, Some(&base.join("b"))).unwrap();
    let la = checkpoint::load(&base.join("a").join("last"), &Device::Cpu).unwrap();
    let lb = checkpoint::load(&base.join("b").join("last"), &Device::Cpu).unwrap();
    assert_eq!(la.meta.epochs, lb.meta.epochs);
    assert_eq!(la.meta.steps, 30);
    let (sa, sb) = (la.model.snapshot().unwrap(), lb.model.snapshot().unwrap());
    for (k, t) in &sa {
        let d = common::max_abs_diff(t, &sb[k]);
        assert_eq!(d, 0.0, "{k} differs after resume");
    }
    // Without the optimiser state a resume is refused.
    assert!(Trainer::resume(&base.join("a").join("best"), &Device::Cpu).is_err());
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn training_needs_both_classes() {
    let cfg = task_cfg();
    let data: Vec<_> = dataset(&cfg, 2, 3)
        .into_iter()
        .filter(|s| s.class == Class::Negative)
        .collect();
    let mut t = Trainer::new(&cfg, &quick_train(), &Device::Cpu).unwrap();
    assert!(t.fit(&data, &[], None).is_err());
    // A range too short for one window has no windows.
    let s = LabeledSequence {
        range: 0..10,
        ..data[0].clone()
    };
    assert!(s.starts(&cfg).is_empty());
}

#[test]
fn streaming_equals_batch_scoring_for_any_block_split() {
    let cfg = CnnConfig {
        sample_rate_hz: 9600.0,
        carrier_hz: 1900.0,
        window: 32,
        context: 128,
        layers: 3,
        channels: 8,
        ..CnnConfig::paper()
    };
    check_stream_vs_batch(&cfg);
    // The carrier-relative normalisation with every feature, context channels included.
    check_stream_vs_batch(&CnnConfig {
        features: vec![
            lsw_nn::Feature::Envelope,
            lsw_nn::Feature::PhaseDeviation,
            lsw_nn::Feature::ContextEnvelope,
            lsw_nn::Feature::ContextPhase,
        ],
        normalisation: lsw_nn::Normalisation::CarrierRelative,
        ..cfg.clone()
    });
    // the other reading of the paper's input: the analytic signal's own parts
    check_stream_vs_batch(&CnnConfig {
        features: vec![lsw_nn::Feature::AnalyticReal, lsw_nn::Feature::AnalyticImag],
        ..cfg.clone()
    });
    // the sound with the own-link clearance beside it, and with the own link's
    // standing wave cancelled
    let own = CnnConfig {
        features: vec![
            lsw_nn::Feature::Envelope,
            lsw_nn::Feature::ContextPhase,
            lsw_nn::Feature::OwnProximity,
            lsw_nn::Feature::OwnFringeCos,
            lsw_nn::Feature::OwnFringeSin,
        ],
        normalisation: lsw_nn::Normalisation::CarrierRelative,
        ..cfg
    };
    check_stream_vs_batch(&own);
    check_stream_vs_batch(&CnnConfig {
        own_cancel: true,
        ..own
    });
}

fn check_stream_vs_batch(cfg: &CnnConfig) {
    let cfg = cfg.clone();
    let m = CnnModel::new(&cfg, 21, &Device::Cpu).unwrap();
    let n = 1500;
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let env: Vec<f32> = (0..n)
        .map(|i| 1.0 + 0.1 * ((i as f32) * 0.05).sin() + 0.01 * rng.random_range(-1.0f32..1.0))
        .collect();
    let phase: Vec<f32> = (0..n)
        .map(|i| {
            (std::f64::consts::TAU * 1900.0 / 9600.0 * i as f64 + 0.2 * (i as f64 * 0.01).sin())
                .rem_euclid(std::f64::consts::TAU) as f32
        })
        .collect();
    let z = common::polar(&env, &phase);
    // an own link swinging between 2 and 6 cm
    let own: Vec<f64> = (0..n)
        .map(|i| 0.04 + 0.02 * (i as f64 * 0.004).sin())
        .collect();
    let series = if cfg.needs_own() {
        assert!(FeatureSeries::from_analytic(&cfg, &z).is_err());
        FeatureSeries::from_analytic_and_own(&cfg, &z, &own).unwrap()
    } else {
        FeatureSeries::from_analytic(&cfg, &z).unwrap()
    };
    let ends = series.window_ends(&cfg, cfg.window);
    let want = m.score_series(&series, &ends, 7).unwrap();
    let push = |s: &mut StreamScorer, lo: usize, hi: usize, out: &mut [f32]| {
        if cfg.needs_own() {
            s.process_with_own(&z[lo..hi], &own[lo..hi], out)
        } else {
            s.process(&z[lo..hi], out)
        }
    };
    for max_batch in [1, 3, 32] {
        let mut s = StreamScorer::with_max_batch(&m.weights().unwrap(), max_batch).unwrap();
        let mut got = Vec::new();
        let mut i = 0;
        while i < n {
            let len = rng.random_range(1..200).min(n - i);
            let mut out = vec![0.0; s.max_outputs(len)];
            let k = push(&mut s, i, i + len, &mut out).unwrap();
            got.extend_from_slice(&out[..k]);
            i += len;
        }
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() < 1e-5, "stream {g} vs batch {w}");
        }
        // reset: the same stream again gives the same answer
        s.reset();
        let mut out = vec![0.0; s.max_outputs(n)];
        let k = push(&mut s, 0, n, &mut out).unwrap();
        assert_eq!(k, want.len());
        assert!(out[..k]
            .iter()
            .zip(&want)
            .all(|(g, w)| (g - w).abs() < 1e-5));
    }
    let mut s = StreamScorer::new(&m.weights().unwrap()).unwrap();
    let mut small = [0.0f32; 0];
    assert!(push(&mut s, 0, 200, &mut small).is_err());
    let nan = [lsw_dsp::Complex32::new(f32::NAN, 0.0)];
    assert!(s.process_with_own(&nan, &[0.05], &mut [0.0; 4]).is_err());
    if cfg.needs_own() {
        // without its clearance, or with a bad one, nothing is consumed
        assert!(s.process(&z[..200], &mut [0.0; 16]).is_err());
        assert!(s
            .process_with_own(&z[..200], &own[..199], &mut [0.0; 16])
            .is_err());
        let mut bad = own[..200].to_vec();
        bad[7] = -0.01;
        assert!(s.process_with_own(&z[..200], &bad, &mut [0.0; 16]).is_err());
        bad[7] = f64::NAN;
        assert!(s.process_with_own(&z[..200], &bad, &mut [0.0; 16]).is_err());
        assert_eq!(s.samples_seen(), 0);
    }
}

/// Records every progress report.
#[derive(Default)]
struct Recorder {
    starts: Vec<(usize, usize)>,
    steps: Vec<(usize, f64, f64)>,
    finished: Vec<lsw_nn::checkpoint::EpochMetrics>,
}

impl lsw_nn::Progress for Recorder {
    fn start_epoch(&mut self, epoch: usize, steps: usize) {
        self.starts.push((epoch, steps));
    }
    fn step(&mut self, step: usize, mean_loss: f64, mean_accuracy: f64) {
        self.steps.push((step, mean_loss, mean_accuracy));
    }
    fn finish_epoch(&mut self, metrics: &lsw_nn::checkpoint::EpochMetrics) {
        self.finished.push(metrics.clone());
    }
}

#[test]
fn progress_reports_change_nothing() {
    let cfg = task_cfg();
    let data = dataset(&cfg, 2, 5);
    let (train, val) = split_validation(&data, 0.5, 1);
    let tc = TrainConfig {
        steps_per_epoch: 10,
        max_epochs: 3,
        ..quick_train()
    };
    let mut a = Trainer::new(&cfg, &tc, &Device::Cpu).unwrap();
    let ra = a.fit(&train, &val, None).unwrap();
    let shown = TrainConfig {
        progress: true,
        ..tc.clone()
    };
    let mut b = Trainer::new(&cfg, &shown, &Device::Cpu).unwrap();
    let mut rec = Recorder::default();
    let rb = b.fit_with_progress(&train, &val, None, &mut rec).unwrap();
    assert_eq!(ra, rb);
    let (sa, sb) = (a.model().snapshot().unwrap(), b.model().snapshot().unwrap());
    for (k, t) in &sa {
        assert_eq!(common::max_abs_diff(t, &sb[k]), 0.0, "{k} differs");
    }
    assert_eq!(rec.starts, vec![(1, 10), (2, 10), (3, 10)]);
    assert_eq!(rec.steps.len(), 30);
    assert_eq!(rec.finished, rb.epochs);
    // The last step's running means are the epoch's training metrics.
    for (e, m) in rb.epochs.iter().enumerate() {
        let (step, l, acc) = rec.steps[e * 10 + 9];
        assert_eq!(step, 10);
        assert!((l - m.train_loss).abs() < 1e-12 && (acc - m.train_accuracy).abs() < 1e-12);
    }
    // With `progress: false` the reporter receives nothing.
    let mut c = Trainer::new(&cfg, &tc, &Device::Cpu).unwrap();
    let mut silent = Recorder::default();
    let rc = c
        .fit_with_progress(&train, &val, None, &mut silent)
        .unwrap();
    assert_eq!(rc, ra);
    assert!(silent.starts.is_empty() && silent.steps.is_empty() && silent.finished.is_empty());
}
