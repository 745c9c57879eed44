//! The learning-rate schedule's closed form and batch-norm recalibration. (The
//! gradients themselves, against the closed-form convolution kernel gradient and finite
//! differences, are checked inside the crate, in `src/grad_tests.rs`: the candle
//! workaround they exercise is not public.)
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use candle_core::{Device, Tensor};
use lsw_nn::{LrSchedule, TrainConfig, Trainer};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn cosine_schedule_follows_its_closed_form() {
    let s = LrSchedule::Cosine {
        final_fraction: 0.1,
    };
    let (lr, total) = (1e-3, 100);
    assert_eq!(s.rate(lr, 1, total), lr);
    assert!((s.rate(lr, total + 1, total) - 1e-4).abs() < 1e-15);
    // Halfway the cosine is 0: the mean of the two ends.
    assert!((s.rate(lr, 51, total) - 0.5 * (1e-3 + 1e-4)).abs() < 1e-15);
    // Beyond T it stays at the floor; it never rises.
    assert!((s.rate(lr, 10 * total, total) - 1e-4).abs() < 1e-15);
    let mut prev = f64::INFINITY;
    for t in 1..=total + 5 {
        let r = s.rate(lr, t, total);
        assert!(r <= prev);
        prev = r;
    }
    assert_eq!(LrSchedule::Constant.rate(lr, 77, total), lr);
    let bad = TrainConfig {
        lr_schedule: LrSchedule::Cosine {
            final_fraction: 1.5,
        },
        ..TrainConfig::fast()
    };
    assert!(bad.validate().is_err());
}

#[test]
fn recalibration_sets_running_statistics_to_the_batch_statistics() {
    let dev = Device::Cpu;
    let cfg = common::small_cfg(32, 32, 1, 4);
    let mut t = Trainer::new(&cfg, &TrainConfig::fast(), &dev).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let n = 16;
    let windows: Vec<f32> = (0..n * cfg.in_channels() * cfg.window)
        .map(|_| 3.0 + rng.random_range(-1.0f32..1.0))
        .collect();
    // 60 passes with momentum 0.1: the start value keeps 0.9^60 = 0.2 % weight.
    for _ in 0..60 {
        t.recalibrate_on(&windows).unwrap();
    }
    // Batch mean of the first convolution's output, per channel (closed form via the
    // same convolution without batch norm).
    let x = Tensor::from_slice(&windows, (n, cfg.in_channels(), cfg.window), &dev).unwrap();
    let w = t
        .model()
        .vars()
        .unwrap()
        .into_iter()
        .find(|(name, _)| name == "conv1.weight")
        .unwrap()
        .1;
    let y = x
        .conv1d(w.as_tensor(), cfg.padding, cfg.stride, 1, 1)
        .unwrap();
    let mean: Vec<f32> = y
        .transpose(0, 1)
        .unwrap()
        .flatten_from(1)
        .unwrap()
        .mean(1)
        .unwrap()
        .to_vec1()
        .unwrap();
    let running: Vec<f32> = t
        .model()
        .vars()
        .unwrap()
        .into_iter()
        .find(|(name, _)| name == "bn1.running_mean")
        .unwrap()
        .1
        .as_tensor()
        .to_vec1()
        .unwrap();
    for (m, r) in mean.iter().zip(&running) {
        assert!(
            (m - r).abs() <= 0.01 * m.abs().max(1e-3),
            "batch {m} running {r}"
        );
    }
    assert!(t.recalibrate_on(&windows[..7]).is_err());
}
