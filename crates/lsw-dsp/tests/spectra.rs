//! Welch PSD, cross spectra and H1 against scipy (fixtures/dsp/welch_cases.json,
//! tf_sweep.json from fixtures/dsp/gen_analysis.py), closed-form checks and carrier
//! selection on a synthetic case with a known answer.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{f32s, f64s, fixture};
use lsw_dsp::spectra::{
    select_carrier, transfer_function, welch, Spectrum, Welch, WelchConfig, DEFAULT_CARRIER_BAND,
};
use lsw_dsp::DspError;
use proptest::prelude::*;
use serde_json::Value;

/// Max |got - want| relative to max |want|.
fn rel_err(got: &[f64], want: &[f64]) -> f64 {
    assert_eq!(got.len(), want.len());
    let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    got.iter()
        .zip(want)
        .fold(0.0f64, |m, (g, w)| m.max((g - w).abs()))
        / scale
}

/// The Welch configuration stored at the top level of a fixture.
fn welch_config_of(f: &Value) -> WelchConfig {
    WelchConfig {
        sample_rate: f["sample_rate"].as_f64().unwrap(),
        segment_len: f["segment_len"].as_u64().unwrap() as usize,
        overlap: f["overlap"].as_u64().unwrap() as usize,
    }
}

#[test]
fn welch_matches_scipy() {
    let f = fixture("welch_cases.json");
    let x = f32s(&f["x"]);
    let fs = f["sample_rate"].as_f64().unwrap();
    for case in f["cases"].as_array().unwrap() {
        let cfg = WelchConfig {
            sample_rate: fs,
            segment_len: case["segment_len"].as_u64().unwrap() as usize,
            overlap: case["overlap"].as_u64().unwrap() as usize,
        };
        let p = welch(&x, &cfg).unwrap();
        let want_f = f64s(&case["frequencies"]);
        assert!(rel_err(&p.frequencies_hz, &want_f) < 1e-14);
        let want = f64s(&case["psd"]);
        let err = rel_err(&p.values, &want);
        // pointwise too: every bin within 1e-9 of its own value or of the peak
        let peak = want.iter().cloned().fold(0.0, f64::max);
        for (k, (g, w)) in p.values.iter().zip(&want).enumerate() {
            assert!(
                (g - w).abs() <= 1e-9 * w.abs() + 1e-12 * peak,
                "n={} bin {k}: {g} vs {w}",
                cfg.segment_len
            );
        }
        println!(
            "welch n={} overlap={}: max rel err {err:e}",
            cfg.segment_len, cfg.overlap
        );
        assert!(err < 1e-10);
    }
}

#[test]
fn transfer_function_matches_scipy() {
    let f = fixture("tf_sweep.json");
    let cfg = welch_config_of(&f);
    let (x, y) = (f32s(&f["x"]), f32s(&f["y"]));
    let mut w = Welch::new(&cfg).unwrap();
    let (pxx, pyy, pxy) = w.cross(&x, &y).unwrap();
    let e_pxx = rel_err(&pxx.values, &f64s(&f["pxx"]));
    let e_pyy = rel_err(&pyy.values, &f64s(&f["pyy"]));
    let re: Vec<f64> = pxy.values.iter().map(|c| c.re).collect();
    let im: Vec<f64> = pxy.values.iter().map(|c| c.im).collect();
    let e_pxy = rel_err(&re, &f64s(&f["pxy_re"])).max(rel_err(&im, &f64s(&f["pxy_im"])));
    let tf = w.transfer_function(&x, &y).unwrap();
    let (want_re, want_im) = (f64s(&f["h_re"]), f64s(&f["h_im"]));
    let mut e_h = 0.0f64;
    for k in 0..tf.h.len() {
        let want = num_complex::Complex::new(want_re[k], want_im[k]);
        e_h = e_h.max((tf.h[k] - want).norm() / want.norm().max(1e-3));
    }
    let coh = f64s(&f["coherence"]);
    let e_coh = tf
        .coherence
        .iter()
        .zip(&coh)
        .fold(0.0f64, |m, (g, w)| m.max((g - w).abs()));
    println!(
        "pxx {e_pxx:e} pyy {e_pyy:e} pxy {e_pxy:e} H1 (relative per bin) {e_h:e} coherence (abs) {e_coh:e}"
    );
    assert!(e_pxx < 1e-10 && e_pyy < 1e-10 && e_pxy < 1e-10);
    assert!(e_h < 1e-8, "H1 {e_h}");
    assert!(e_coh < 1e-8, "coherence {e_coh}");
    // The generator's link is a peak filter at 19 kHz plus a broadband path: the
    // estimate's magnitude at 19 kHz must equal |b(z)/a(z)| there (closed form).
    let (b, a) = (f64s(&f["b"]), f64s(&f["a"]));
    let k = tf.gain().nearest_bin(19_000.0).unwrap();
    let fk = tf.frequencies_hz[k];
    let z =
        num_complex::Complex::from_polar(1.0, -2.0 * std::f64::consts::PI * fk / cfg.sample_rate);
    let poly = |c: &[f64]| c[0] + c[1] * z + c[2] * z * z;
    let exact = (poly(&b) / poly(&a)).norm();
    assert!(
        (tf.magnitude()[k] - exact).abs() < 0.05 * exact,
        "|H({fk})| = {} vs {exact}",
        tf.magnitude()[k]
    );
}

#[test]
fn carrier_from_the_sweep_fixture_is_the_link_resonance() {
    // H1 of the fixture's link (a 19 kHz peak filter plus a broadband path) against a
    // flat noise floor: the carrier is the bin where the exact |b(z)/a(z)|² peaks in
    // 15-25 kHz, within one bin.
    let f = fixture("tf_sweep.json");
    let cfg = welch_config_of(&f);
    let mut w = Welch::new(&cfg).unwrap();
    let x = f32s(&f["x"]);
    let tf = w.transfer_function(&x, &f32s(&f["y"])).unwrap();
    // dirty scratch: a PSD after the cross spectra equals the cross's Pxx
    assert_eq!(w.psd(&x).unwrap().values, tf.pxx);
    let gain = tf.gain();
    let noise = Spectrum {
        frequencies_hz: gain.frequencies_hz.clone(),
        values: vec![1e-6; gain.len()],
    };
    let c = select_carrier(&gain, &noise, DEFAULT_CARRIER_BAND).unwrap();
    let (b, a) = (f64s(&f["b"]), f64s(&f["a"]));
    let exact = |fk: f64| {
        let z = num_complex::Complex::from_polar(
            1.0,
            -2.0 * std::f64::consts::PI * fk / cfg.sample_rate,
        );
        let poly = |c: &[f64]| c[0] + c[1] * z + c[2] * z * z;
        (poly(&b) / poly(&a)).norm_sqr()
    };
    let best = gain
        .frequencies_hz
        .iter()
        .enumerate()
        .filter(|(_, f)| (15_000.0..=25_000.0).contains(*f))
        .max_by(|p, q| exact(*p.1).total_cmp(&exact(*q.1)))
        .unwrap()
        .0;
    assert!(
        c.bin.abs_diff(best) <= 1,
        "chose {} Hz, exact peak at {} Hz",
        c.frequency_hz,
        gain.frequencies_hz[best]
    );
    assert!((c.frequency_hz - 19_000.0).abs() < 2.0 * cfg.resolution_hz());
}

#[test]
fn welch_parseval_and_tone_power() {
    // A tone of amplitude A on a bin centre: the PSD integrates to A²/2.
    let cfg = WelchConfig {
        sample_rate: 96_000.0,
        segment_len: 960,
        overlap: 480,
    };
    let f0 = 100.0 * cfg.resolution_hz();
    let a = 0.7f64;
    let x: Vec<f32> = (0..9600)
        .map(|n| (a * (2.0 * std::f64::consts::PI * f0 * n as f64 / cfg.sample_rate).sin()) as f32)
        .collect();
    let p = welch(&x, &cfg).unwrap();
    let power: f64 = p.values.iter().sum::<f64>() * cfg.resolution_hz();
    assert!((power - a * a / 2.0).abs() < 1e-3 * a * a, "{power}");
    assert_eq!(p.nearest_bin(f0), Some(100));
    let peak = p
        .values
        .iter()
        .enumerate()
        .max_by(|x, y| x.1.total_cmp(y.1))
        .unwrap()
        .0;
    assert_eq!(peak, 100);
}

#[test]
fn h1_of_a_two_tap_filter_is_closed_form() {
    // y[n] = x[n] + 0.5 x[n-1] on white noise: H(f) = 1 + 0.5 e^{-j2πf/fs}, coherence
    // 1 (up to the segment-edge leakage of a one-sample delay).
    let fs = 48_000.0;
    let mut state = 12345u64;
    let x: Vec<f32> = (0..48_000)
        .map(|_| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        })
        .collect();
    let y: Vec<f32> = (0..x.len())
        .map(|n| x[n] + if n > 0 { 0.5 * x[n - 1] } else { 0.0 })
        .collect();
    let cfg = WelchConfig {
        sample_rate: fs,
        segment_len: 512,
        overlap: 256,
    };
    let tf = transfer_function(&x, &y, &cfg).unwrap();
    for (k, f) in tf.frequencies_hz.iter().enumerate() {
        let exact = num_complex::Complex::new(1.0, 0.0)
            + 0.5 * num_complex::Complex::from_polar(1.0, -2.0 * std::f64::consts::PI * f / fs);
        assert!(
            (tf.h[k] - exact).norm() < 0.02,
            "bin {k}: {} vs {exact}",
            tf.h[k]
        );
        assert!(
            tf.coherence[k] > 0.98,
            "bin {k}: coherence {}",
            tf.coherence[k]
        );
    }
}

fn grid(df: f64, n: usize) -> Vec<f64> {
    (0..n).map(|k| k as f64 * df).collect()
}

/// The spectrum `value(f)` on the frequencies `f`.
fn on_grid(f: &[f64], value: impl Fn(f64) -> f64) -> Spectrum {
    Spectrum {
        frequencies_hz: f.to_vec(),
        values: f.iter().map(|&x| value(x)).collect(),
    }
}

#[test]
fn carrier_selection_closed_form() {
    // 48 kHz span with 100 Hz bins. The link has a Lorentzian resonance at 21 kHz
    // (inside the band) and a bigger one at 30 kHz (outside); the noise is flat except
    // a line exactly on the 21 kHz bin. The best ratio is then a neighbour of 21 kHz:
    // 21.1 kHz, because the 30 kHz resonance's tail is larger there than at 20.9 kHz.
    let f = grid(100.0, 481);
    let lorentz = |x: f64, f0: f64, w: f64, h: f64| h / (1.0 + ((x - f0) / w).powi(2));
    let link =
        |x: f64| 1.0 + lorentz(x, 21_000.0, 400.0, 50.0) + lorentz(x, 30_000.0, 400.0, 500.0);
    let response = on_grid(&f, link);
    let noise = on_grid(&f, |x| if (x - 21_000.0).abs() < 1.0 { 1e3 } else { 0.5 });
    let c = select_carrier(&response, &noise, DEFAULT_CARRIER_BAND).unwrap();
    assert!(link(21_100.0) > link(20_900.0));
    assert_eq!(c.frequency_hz, 21_100.0);
    assert_eq!(c.bin, 211);
    let expect_db = 10.0 * (link(21_100.0) / 0.5).log10();
    assert!((c.response_to_noise_db - expect_db).abs() < 1e-12);
    assert_eq!(c.bins_searched, 101);
    // Without the noise line the resonance peak itself wins.
    let flat = Spectrum {
        frequencies_hz: f.clone(),
        values: vec![0.5; f.len()],
    };
    let c = select_carrier(&response, &flat, DEFAULT_CARRIER_BAND).unwrap();
    assert_eq!(c.frequency_hz, 21_000.0);
    // A band that includes 30 kHz picks the larger resonance.
    let c = select_carrier(&response, &flat, (15_000.0, 35_000.0)).unwrap();
    assert_eq!(c.frequency_hz, 30_000.0);
    // Ties go to the lower frequency: one symmetric resonance, a line on its peak.
    let sym = on_grid(&f, |x| 1.0 + lorentz(x, 20_000.0, 300.0, 10.0));
    let line = on_grid(&f, |x| if (x - 20_000.0).abs() < 1.0 { 1e3 } else { 1.0 });
    assert_eq!(sym.values[199], sym.values[201]);
    let c = select_carrier(&sym, &line, DEFAULT_CARRIER_BAND).unwrap();
    assert_eq!(c.frequency_hz, 19_900.0);
}

#[test]
fn carrier_selection_errors() {
    let f = grid(100.0, 241); // 0-24 kHz
    let s = Spectrum {
        frequencies_hz: f.clone(),
        values: vec![1.0; f.len()],
    };
    let invalid =
        |r: Result<_, DspError>| matches!(r, Err(DspError::InvalidParameter { name: "band", .. }));
    assert!(invalid(select_carrier(&s, &s, (30_000.0, 40_000.0))));
    assert!(invalid(select_carrier(&s, &s, (20_000.0, 19_000.0))));
    assert!(invalid(select_carrier(&s, &s, (20_010.0, 20_090.0))));
    assert!(invalid(select_carrier(&s, &s, (f64::NAN, 20_000.0))));
    // partly outside is fine: the bins inside are searched
    assert_eq!(
        select_carrier(&s, &s, (20_000.0, 40_000.0))
            .unwrap()
            .bins_searched,
        41
    );
    let short = Spectrum {
        frequencies_hz: f[..10].to_vec(),
        values: vec![1.0; 10],
    };
    assert!(matches!(
        select_carrier(&s, &short, (0.0, 500.0)),
        Err(DspError::LengthMismatch { .. })
    ));
    let shifted = Spectrum {
        frequencies_hz: f.iter().map(|x| x + 50.0).collect(),
        values: vec![1.0; f.len()],
    };
    assert!(matches!(
        select_carrier(&s, &shifted, (15_000.0, 20_000.0)),
        Err(DspError::InvalidParameter { name: "noise", .. })
    ));
    let mut zero = s.clone();
    zero.values[160] = 0.0;
    assert!(matches!(
        select_carrier(&s, &zero, (15_000.0, 20_000.0)),
        Err(DspError::InvalidParameter { name: "noise", .. })
    ));
    let mut nan = s.clone();
    nan.values[170] = f64::NAN;
    assert!(matches!(
        select_carrier(&nan, &s, (15_000.0, 20_000.0)),
        Err(DspError::NonFinite { index: 170, .. })
    ));
}

#[test]
fn welch_config_and_input_errors() {
    let bad = [
        WelchConfig {
            sample_rate: 0.0,
            ..Default::default()
        },
        WelchConfig {
            sample_rate: f64::NAN,
            ..Default::default()
        },
        WelchConfig {
            segment_len: 1,
            overlap: 0,
            ..Default::default()
        },
        WelchConfig {
            segment_len: 64,
            overlap: 64,
            ..Default::default()
        },
        WelchConfig {
            segment_len: 1 << 30,
            overlap: 0,
            ..Default::default()
        },
    ];
    for cfg in &bad {
        assert!(
            matches!(Welch::new(cfg), Err(DspError::InvalidParameter { .. })),
            "{cfg:?}"
        );
    }
    let cfg = WelchConfig {
        segment_len: 64,
        overlap: 32,
        ..Default::default()
    };
    assert!(matches!(
        welch(&[0.0; 63], &cfg),
        Err(DspError::TooShort {
            needed: 64,
            got: 63
        })
    ));
    let mut x = vec![0.0f32; 100];
    x[70] = f32::INFINITY;
    assert!(matches!(
        welch(&x, &cfg),
        Err(DspError::NonFinite { index: 70, .. })
    ));
    assert!(matches!(
        transfer_function(&[0.0; 100], &[0.0; 99], &cfg),
        Err(DspError::LengthMismatch {
            name: "y",
            expected: 100,
            got: 99
        })
    ));
    // silence: PSD 0, H = 0, coherence 0 (no division by zero)
    let tf = transfer_function(&[0.0; 100], &[0.0; 100], &cfg).unwrap();
    assert!(tf.h.iter().all(|h| h.norm() == 0.0) && tf.coherence.iter().all(|&c| c == 0.0));
    let text = serde_json::to_string(&WelchConfig::default()).unwrap();
    assert_eq!(
        serde_json::from_str::<WelchConfig>(&text).unwrap(),
        WelchConfig::default()
    );
    let back: lsw_dsp::spectra::TransferEstimate =
        serde_json::from_str(&serde_json::to_string(&tf).unwrap()).unwrap();
    assert_eq!(back, tf);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn never_panics(
        x in prop::collection::vec(prop_oneof![
            8 => -1e3f32..1e3,
            1 => Just(f32::NAN),
            1 => Just(f32::NEG_INFINITY),
        ], 0..300),
        segment_len in 0usize..80,
        overlap in 0usize..80,
        lo in -1e3f64..3e4,
        width in -1e3f64..2e4,
    ) {
        let cfg = WelchConfig { sample_rate: 48_000.0, segment_len, overlap };
        match welch(&x, &cfg) {
            Ok(p) => {
                prop_assert!(p.values.iter().all(|v| v.is_finite() && *v >= 0.0));
                let _ = select_carrier(&p, &p, (lo, lo + width));
            }
            Err(DspError::NonFinite { index, .. }) => prop_assert!(!x[index].is_finite()),
            Err(DspError::TooShort { .. }) => prop_assert!(x.len() < segment_len),
            Err(DspError::InvalidParameter { .. }) => prop_assert!(cfg.validate().is_err()),
            Err(e) => prop_assert!(false, "unexpected {e}"),
        }
        let y: Vec<f32> = x.iter().rev().cloned().collect();
        let _ = transfer_function(&x, &y, &cfg);
    }
}
