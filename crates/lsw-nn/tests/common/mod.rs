//! Helpers shared by the lsw-nn integration tests.
#![allow(clippy::unwrap_used, clippy::expect_used, dead_code)]

#[cfg(feature = "train")]
use candle_core::Tensor;

/// `max |a - b|` over all elements (same shapes).
#[cfg(feature = "train")]
pub fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

/// The paper's network shape with a small window, context, depth and width.
pub fn small_cfg(
    window: usize,
    context: usize,
    layers: usize,
    channels: usize,
) -> lsw_nn::CnnConfig {
    lsw_nn::CnnConfig {
        window,
        context,
        layers,
        channels,
        ..lsw_nn::CnnConfig::paper()
    }
}

/// The analytic signal `a e^{j phi}` of an envelope and an (instantaneous) phase.
pub fn polar(env: &[f32], phase: &[f32]) -> Vec<lsw_dsp::Complex32> {
    env.iter()
        .zip(phase)
        .map(|(&a, &p)| lsw_dsp::Complex32::from_polar(a, p))
        .collect()
}

/// A model whose batch norms are far from the identity (random affine parameters and
/// running statistics) and whose head has a non-zero bias, so that folding them into the
/// engines' convolutions is tested.
#[cfg(feature = "train")]
pub fn perturbed_model(cfg: &lsw_nn::CnnConfig, seed: u64) -> lsw_nn::CnnModel {
    use rand::{Rng, SeedableRng};
    let m = lsw_nn::CnnModel::new(cfg, seed, &lsw_nn::Device::Cpu).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    for (name, var) in m.vars().unwrap() {
        let n = var.elem_count();
        let (lo, hi) = if name.ends_with(".running_var") {
            (0.6, 1.6)
        } else if name.starts_with("bn") && name.ends_with(".weight") {
            (0.7, 1.3)
        } else if name.ends_with(".running_mean") || name.starts_with("bn") {
            (-0.3, 0.3)
        } else if name == "head.bias" {
            (-0.5, 0.5)
        } else {
            continue;
        };
        let v: Vec<f32> = (0..n).map(|_| rng.random_range(lo..hi)).collect();
        var.set(&Tensor::from_vec(v, var.dims(), &lsw_nn::Device::Cpu).unwrap())
            .unwrap();
    }
    m
}
