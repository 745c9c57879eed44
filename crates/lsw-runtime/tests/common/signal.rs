//! A synthetic received signal, shared by the tests (`tests/pipeline.rs`) and the live
//! pipeline benchmark (`benches/pipeline.rs`, which includes this file by path).

/// `n` samples at `fs` Hz of a 0.3-amplitude `carrier` with a slow amplitude (5 %, 7 Hz)
/// and phase (0.2 rad, 3 Hz) wobble and uniform noise of 0.01 peak to peak, seeded.
pub fn wobbling_carrier(n: usize, seed: u64, fs: u32, carrier: f64) -> Vec<f32> {
    let mut state = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
    (0..n)
        .map(|i| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            let noise = ((state >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.01;
            let t = i as f64 / f64::from(fs);
            let a = 0.3 * (1.0 + 0.05 * (std::f64::consts::TAU * 7.0 * t).sin());
            let ph =
                std::f64::consts::TAU * carrier * t + 0.2 * (std::f64::consts::TAU * 3.0 * t).sin();
            (a * ph.cos() + noise) as f32
        })
        .collect()
}
