//! Helpers shared by the lsw-nn integration tests.
#![allow(clippy::unwrap_used, clippy::expect_used, dead_code)]

use candle_core::Tensor;

/// `max |a - b|` over all elements (same shapes).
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
