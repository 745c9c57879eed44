//! Analytic signal: block mode against scipy.signal.hilbert per block, an in-test O(N²)
//! DFT oracle, the streaming FIR form, the phase unwrapper; properties.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod common;

use common::{f64s, fixture};
use lsw_dsp::analytic::{
    hilbert_blocks, magnitude, BlockAnalytic, PhaseUnwrapper, StreamingAnalytic,
    StreamingAnalyticConfig,
};
use lsw_dsp::{Complex32, DspError};
use proptest::prelude::*;

/// Naive reference: analytic signal of one block by an O(N²) DFT in f64.
fn naive_analytic(x: &[f32]) -> Vec<(f64, f64)> {
    let n = x.len();
    let tau = std::f64::consts::TAU;
    let spec: Vec<(f64, f64)> = (0..n)
        .map(|k| {
            x.iter().enumerate().fold((0.0, 0.0), |(re, im), (t, v)| {
                let a = -tau * (k * t) as f64 / n as f64;
                (re + f64::from(*v) * a.cos(), im + f64::from(*v) * a.sin())
            })
        })
        .collect();
    let weight = |k: usize| {
        if k == 0 || (n.is_multiple_of(2) && k == n / 2) {
            1.0
        } else if k < n.div_ceil(2) {
            2.0
        } else {
            0.0
        }
    };
    (0..n)
        .map(|t| {
            spec.iter()
                .enumerate()
                .fold((0.0, 0.0), |(re, im), (k, (sr, si))| {
                    let a = tau * (k * t) as f64 / n as f64;
                    let w = weight(k) / n as f64;
                    (
                        re + w * (sr * a.cos() - si * a.sin()),
                        im + w * (sr * a.sin() + si * a.cos()),
                    )
                })
        })
        .collect()
}

#[test]
fn block_mode_matches_scipy_hilbert_per_block() {
    let fx = fixture("hilbert_blocks.json");
    let x: Vec<f32> = f64s(&fx["input"]).iter().map(|&v| v as f32).collect();
    for case in fx["blocks"].as_array().unwrap() {
        let len = case["len"].as_u64().unwrap() as usize;
        let imag = f64s(&case["imag"]);
        let z = hilbert_blocks(&x, len).unwrap();
        assert_eq!(z.len(), x.len());
        let scale = imag
            .iter()
            .chain(f64s(&fx["input"]).iter())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        for (n, (c, r)) in z.iter().zip(&imag).enumerate() {
            assert_eq!(c.re, x[n], "real part is the input");
            assert!(
                (f64::from(c.im) - r).abs() <= 1e-5 * scale,
                "L={len} n={n}: {} vs {r}",
                c.im
            );
        }
        // the streaming form of the block mode gives the same, delayed by L-1
        let mut b = BlockAnalytic::new(len).unwrap();
        let mut zs = vec![Complex32::default(); x.len()];
        b.process(&x, &mut zs).unwrap();
        let lat = b.latency_samples();
        assert_eq!(lat, len - 1);
        let full = (x.len() / len) * len;
        for n in lat..(full + lat).min(x.len()) {
            assert_eq!(zs[n], z[n - lat], "L={len} n={n}");
        }
    }
}

#[test]
fn block_mode_matches_naive_dft() {
    let x: Vec<f32> = (0..37)
        .map(|i| ((i * 31 + 7) % 17) as f32 / 8.0 - 1.0)
        .collect();
    for len in [1usize, 2, 3, 8, 9, 37] {
        let mut b = BlockAnalytic::new(len).unwrap();
        let mut z = vec![Complex32::default(); len];
        b.process_block(&x[..len], &mut z).unwrap();
        for (c, (re, im)) in z.iter().zip(naive_analytic(&x[..len])) {
            assert!((f64::from(c.re) - re).abs() < 1e-5 && (f64::from(c.im) - im).abs() < 1e-5);
        }
    }
}

#[test]
fn block_mode_scratch_reuse_is_clean() {
    // dirty scratch: a previous, unrelated block must not leak into the next one
    let mut b = BlockAnalytic::new(300).unwrap();
    let junk: Vec<f32> = (0..300).map(|i| (i as f32).sin() * 1e3).collect();
    let x: Vec<f32> = (0..300).map(|i| (i as f32 * 0.3).cos()).collect();
    let mut z1 = vec![Complex32::default(); 300];
    let mut z2 = vec![Complex32::default(); 300];
    b.process_block(&x, &mut z1).unwrap();
    b.process_block(&junk, &mut z2).unwrap();
    b.process_block(&x, &mut z2).unwrap();
    assert_eq!(z1, z2);
}

#[test]
fn streaming_fir_hilbert_gain_and_accuracy() {
    let h = StreamingAnalytic::new(&StreamingAnalyticConfig::default()).unwrap();
    assert_eq!(h.latency_samples(), 32);
    for f in (17_000..=21_000).step_by(100) {
        let g = h.hilbert_gain(f as f64 / 96_000.0);
        assert!((g - 1.0).abs() < 1e-6, "{f} Hz: {g}");
    }
    for f in (5_000..=43_000).step_by(250) {
        let g = h.hilbert_gain(f as f64 / 96_000.0);
        assert!((g - 1.0).abs() < 1e-3, "{f} Hz: {g}");
    }
    for f in (6_000..=42_000).step_by(250) {
        let g = h.hilbert_gain(f as f64 / 96_000.0);
        assert!((g - 1.0).abs() < 3e-6, "{f} Hz: {g}");
    }
    // a cosine gives exp(j·θ): envelope 1, phase advancing by ω per sample
    let mut h = h;
    let w = std::f64::consts::TAU * 19_000.0 / 96_000.0;
    let x: Vec<f32> = (0..2000).map(|n| (w * n as f64).cos() as f32).collect();
    let mut z = vec![Complex32::default(); x.len()];
    h.process(&x, &mut z).unwrap();
    for n in 100..2000 {
        assert_eq!(z[n].re, x[n - 32]);
        let expect_im = (w * (n - 32) as f64).sin();
        assert!((f64::from(z[n].im) - expect_im).abs() < 1e-5, "n={n}");
    }
}

#[test]
fn phase_unwrapper_tracks_a_tone_and_its_deviation() {
    let fs = 96_000.0;
    let f = 19_003.0; // 3 Hz above the 19 kHz reference
    let w = std::f64::consts::TAU * f / fs;
    let z: Vec<Complex32> = (0..5000)
        .map(|n| Complex32::from_polar(1.0, ((w * n as f64 + 0.5) % std::f64::consts::TAU) as f32))
        .collect();
    let mut raw = PhaseUnwrapper::new(0.0, fs).unwrap();
    let mut out = vec![0.0; z.len()];
    // in uneven pieces: state carries across calls
    let (a, b) = z.split_at(1234);
    let (oa, ob) = out.split_at_mut(1234);
    raw.process(a, oa).unwrap();
    raw.process(b, ob).unwrap();
    for (n, p) in out.iter().enumerate() {
        assert!((p - (w * n as f64 + 0.5)).abs() < 1e-4, "n={n}: {p}");
    }
    let mut dev = PhaseUnwrapper::new(19_000.0, fs).unwrap();
    dev.process(&z, &mut out).unwrap();
    for (n, p) in out.iter().enumerate() {
        let expect = std::f64::consts::TAU * 3.0 * n as f64 / fs + 0.5;
        assert!((p - expect).abs() < 1e-4, "n={n}: {p} vs {expect}");
    }
    assert!(PhaseUnwrapper::new(48_000.0, fs).is_err());
    assert!(PhaseUnwrapper::new(-1.0, fs).is_err());
}

#[test]
fn errors_are_typed() {
    assert!(matches!(
        BlockAnalytic::new(0),
        Err(DspError::InvalidParameter { name: "len", .. })
    ));
    assert!(hilbert_blocks(&[1.0], 0).is_err());
    let bad = StreamingAnalyticConfig {
        half_len: 0,
        ..Default::default()
    };
    assert!(matches!(
        StreamingAnalytic::new(&bad),
        Err(DspError::InvalidParameter { .. })
    ));
    let bad = StreamingAnalyticConfig {
        kaiser_beta: f64::NAN,
        ..Default::default()
    };
    assert!(StreamingAnalytic::new(&bad).is_err());
    let mut b = BlockAnalytic::new(4).unwrap();
    let mut z = vec![Complex32::default(); 4];
    assert_eq!(
        b.process_block(&[0.0; 3], &mut z),
        Err(DspError::LengthMismatch {
            name: "input",
            expected: 4,
            got: 3
        })
    );
    assert!(matches!(
        b.process(&[0.0, f32::NAN, 0.0, 0.0], &mut z),
        Err(DspError::NonFinite { index: 1, .. })
    ));
    let mut s = StreamingAnalytic::new(&StreamingAnalyticConfig::default()).unwrap();
    assert!(matches!(
        s.process(&[0.0; 5], &mut z),
        Err(DspError::LengthMismatch {
            expected: 5,
            got: 4,
            ..
        })
    ));
    assert!(matches!(
        s.process(&[f32::NEG_INFINITY; 4], &mut z),
        Err(DspError::NonFinite { index: 0, .. })
    ));
    assert!(hilbert_blocks(&[0.0, f32::NAN], 2).is_err());
    let mut e = [0.0; 3];
    assert!(magnitude(&z, &mut e).is_err());
}

fn split_run<T: Clone + Default>(
    x: &[f32],
    cuts: &[usize],
    mut f: impl FnMut(&[f32], &mut [T]),
) -> Vec<T> {
    let mut cuts: Vec<usize> = cuts.iter().map(|c| (*c).min(x.len())).collect();
    cuts.sort_unstable();
    let mut out = vec![T::default(); x.len()];
    let mut start = 0;
    for c in cuts.into_iter().chain(std::iter::once(x.len())) {
        f(&x[start..c], &mut out[start..c]);
        start = c;
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn streaming_is_block_split_invariant(x in prop::collection::vec(-100.0f32..100.0, 0..900), cuts in prop::collection::vec(0usize..900, 0..6), len in 1usize..320) {
        let mut s = StreamingAnalytic::new(&StreamingAnalyticConfig::default()).unwrap();
        let whole = split_run(&x, &[], |a, b| s.process(a, b).unwrap());
        s.reset();
        let parts = split_run(&x, &cuts, |a, b| s.process(a, b).unwrap());
        prop_assert_eq!(&whole, &parts);
        // real part = input delayed by M, exactly
        for (n, c) in whole.iter().enumerate() {
            let expect = if n >= 32 { x[n - 32] } else { 0.0 };
            prop_assert_eq!(c.re, expect);
        }
        let mut b = BlockAnalytic::new(len).unwrap();
        let whole = split_run(&x, &[], |a, o| b.process(a, o).unwrap());
        b.reset();
        let parts = split_run(&x, &cuts, |a, o| b.process(a, o).unwrap());
        prop_assert_eq!(whole, parts);
    }

    #[test]
    fn block_real_part_is_input_and_envelope_non_negative(x in prop::collection::vec(-1e4f32..1e4, 1..700), len in 1usize..400) {
        let z = hilbert_blocks(&x, len).unwrap();
        let mut env = vec![0.0; z.len()];
        magnitude(&z, &mut env).unwrap();
        for ((c, v), e) in z.iter().zip(&x).zip(&env) {
            prop_assert_eq!(c.re, *v);
            prop_assert!(*e >= 0.0 && e.is_finite());
        }
    }

    #[test]
    fn linear(x in prop::collection::vec(-1.0f32..1.0, 300), y in prop::collection::vec(-1.0f32..1.0, 300), a in -3.0f32..3.0) {
        let combo: Vec<f32> = x.iter().zip(&y).map(|(p, q)| a * p + q).collect();
        let zx = hilbert_blocks(&x, 300).unwrap();
        let zy = hilbert_blocks(&y, 300).unwrap();
        let zc = hilbert_blocks(&combo, 300).unwrap();
        for i in 0..300 {
            prop_assert!((zc[i] - (zx[i] * a + zy[i])).norm() < 1e-4 * (1.0 + a.abs()));
        }
        let cfg = StreamingAnalyticConfig::default();
        let run = |s: &[f32]| { let mut h = StreamingAnalytic::new(&cfg).unwrap(); let mut o = vec![Complex32::default(); s.len()]; h.process(s, &mut o).unwrap(); o };
        let (sx, sy, sc) = (run(&x), run(&y), run(&combo));
        for i in 0..300 {
            prop_assert!((sc[i] - (sx[i] * a + sy[i])).norm() < 1e-5 * (1.0 + a.abs()));
        }
    }
}
