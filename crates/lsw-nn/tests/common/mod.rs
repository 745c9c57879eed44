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
