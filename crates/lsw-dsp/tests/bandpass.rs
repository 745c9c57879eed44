//! Band-pass: design and filtering against scipy fixtures, closed-form specs, properties.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod common;

use common::{f64s, fixture};
use lsw_dsp::bandpass::{Bandpass, BandpassConfig};
use lsw_dsp::DspError;
use proptest::prelude::*;
use serde_json::Value;

fn cfg_of(c: &Value) -> BandpassConfig {
    BandpassConfig {
        sample_rate: c["sample_rate"].as_f64().unwrap(),
        center_hz: c["center_hz"].as_f64().unwrap(),
        bandwidth_hz: c["bandwidth_hz"].as_f64().unwrap(),
        order: c["order"].as_u64().unwrap() as usize,
    }
}

#[test]
fn design_matches_scipy_butter_sos() {
    let fx = fixture("bandpass_design.json");
    for case in fx["cases"].as_array().unwrap() {
        let cfg = cfg_of(case);
        let bp = Bandpass::new(&cfg).unwrap();
        let sos_ref: Vec<Vec<f64>> = case["sos"].as_array().unwrap().iter().map(f64s).collect();
        assert_eq!(bp.sos().len(), sos_ref.len(), "{cfg:?}");
        // sections equal to scipy's (same pairing and order) for narrow-band designs,
        // where every pole is complex; wide-band designs (real poles) only by response
        let wide = cfg.bandwidth_hz > cfg.center_hz;
        if !wide {
            for (mine, theirs) in bp.sos().iter().zip(&sos_ref) {
                for (a, b) in mine.iter().zip(theirs) {
                    assert!(
                        (a - b).abs() <= 1e-9 * b.abs().max(1e-3),
                        "{cfg:?}: {mine:?} vs {theirs:?}"
                    );
                }
            }
        }
        let freqs = f64s(&case["freqs_hz"]);
        let re = f64s(&case["response_re"]);
        let im = f64s(&case["response_im"]);
        for ((f, r), i) in freqs.iter().zip(&re).zip(&im) {
            let h = bp.response(*f);
            let mag = (r * r + i * i).sqrt();
            assert!(
                (h.re - r).abs() <= 1e-9 + 1e-7 * mag && (h.im - i).abs() <= 1e-9 + 1e-7 * mag,
                "{cfg:?} at {f} Hz: {h} vs {r}+{i}j"
            );
        }
        let gd = case["group_delay_center_samples"].as_f64().unwrap();
        let mine = bp.carrier_group_delay_samples();
        assert!(
            (mine - gd).abs() < 1e-6 * gd.abs().max(1.0),
            "{cfg:?}: {mine} vs {gd}"
        );
    }
}

#[test]
fn sosfilt_and_sosfiltfilt_match_scipy() {
    let fx = fixture("bandpass_sosfilt.json");
    let cfg = cfg_of(&fx);
    let x: Vec<f32> = f64s(&fx["input"]).iter().map(|&v| v as f32).collect();
    let y_ref = f64s(&fx["sosfilt"]);
    let yy_ref = f64s(&fx["sosfiltfilt"]);
    let scale = y_ref.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut bp = Bandpass::new(&cfg).unwrap();
    let y = bp.process_to_vec(&x).unwrap();
    for (n, (a, b)) in y.iter().zip(&y_ref).enumerate() {
        assert!(
            (f64::from(*a) - b).abs() <= 1e-6 * scale,
            "sosfilt sample {n}: {a} vs {b}"
        );
    }
    let yy = bp.filtfilt(&x).unwrap();
    assert_eq!(yy.len(), x.len());
    for (n, (a, b)) in yy.iter().zip(&yy_ref).enumerate() {
        assert!(
            (f64::from(*a) - b).abs() <= 1e-6 * scale,
            "sosfiltfilt sample {n}: {a} vs {b}"
        );
    }
    assert_eq!(bp.filtfilt_padlen(), 27);
}

#[test]
fn default_design_gain_and_rejection() {
    let bp = Bandpass::new(&BandpassConfig::default()).unwrap();
    let g = bp.gain_db(19_000.0);
    assert!(g.abs() < 0.1, "carrier gain {g} dB");
    assert!(
        g.abs() < 1e-6,
        "carrier gain {g} dB (centre of a Butterworth band)"
    );
    for f in [100.0, 5_000.0, 10_000.0, 15_000.0] {
        assert!(bp.gain_db(f) <= -40.0, "{f} Hz: {} dB", bp.gain_db(f));
    }
    for f in [30_000.0, 35_000.0, 47_000.0] {
        assert!(bp.gain_db(f) <= -40.0, "{f} Hz: {} dB", bp.gain_db(f));
    }
    // the -3 dB edges
    assert!((bp.gain_db(18_000.0) + 3.0103).abs() < 1e-3);
    assert!((bp.gain_db(20_000.0) + 3.0103).abs() < 1e-3);
    let gd = bp.carrier_group_delay_samples();
    eprintln!(
        "default band-pass: {:.6} dB at 19 kHz, {:.2} dB at 15 kHz, {:.2} dB at 30 kHz, \
         group delay {gd:.3} samples = {:.4} ms, gd at 18.95/19.05 kHz {:.3}/{:.3}",
        bp.gain_db(19_000.0),
        bp.gain_db(15_000.0),
        bp.gain_db(30_000.0),
        bp.carrier_group_delay_seconds() * 1e3,
        bp.group_delay_samples(18_950.0),
        bp.group_delay_samples(19_050.0),
    );
    assert!((gd / 96_000.0 - bp.carrier_group_delay_seconds()).abs() < 1e-15);
    assert!(gd > 30.0 && gd < 50.0, "{gd}");
}

#[test]
fn steady_state_sine_has_the_designed_gain_and_delay() {
    // closed form: a sine through an LTI filter leaves with |H| and arg H
    let bp0 = Bandpass::new(&BandpassConfig::default()).unwrap();
    for f in [15_000.0f64, 18_500.0, 19_000.0, 19_700.0, 30_000.0] {
        let mut bp = bp0.clone();
        let n = 20_000;
        let w = 2.0 * std::f64::consts::PI * f / 96_000.0;
        let x: Vec<f32> = (0..n).map(|i| (w * i as f64).cos() as f32).collect();
        let y = bp.process_to_vec(&x).unwrap();
        let h = bp.response(f);
        for i in (n - 500)..n {
            let expect = h.norm() * (w * i as f64 + h.arg()).cos();
            assert!((f64::from(y[i]) - expect).abs() < 2e-6, "{f} Hz sample {i}");
        }
    }
}

#[test]
fn reset_restores_fresh_state() {
    let mut bp = Bandpass::new(&BandpassConfig::default()).unwrap();
    let x: Vec<f32> = (0..500)
        .map(|i| ((i * 7919) % 113) as f32 / 113.0 - 0.5)
        .collect();
    let a = bp.process_to_vec(&x).unwrap();
    bp.reset();
    let b = bp.process_to_vec(&x).unwrap();
    assert_eq!(a, b);
}

#[test]
fn invalid_configs_are_typed_errors() {
    let ok = BandpassConfig::default();
    let bad = [
        BandpassConfig {
            center_hz: 48_000.0,
            ..ok.clone()
        },
        BandpassConfig {
            center_hz: 50_000.0,
            ..ok.clone()
        },
        BandpassConfig {
            center_hz: f64::NAN,
            ..ok.clone()
        },
        BandpassConfig {
            bandwidth_hz: 0.0,
            ..ok.clone()
        },
        BandpassConfig {
            bandwidth_hz: -10.0,
            ..ok.clone()
        },
        BandpassConfig {
            bandwidth_hz: 40_000.0,
            ..ok.clone()
        },
        BandpassConfig {
            center_hz: 47_000.0,
            bandwidth_hz: 4_000.0,
            ..ok.clone()
        },
        BandpassConfig {
            order: 0,
            ..ok.clone()
        },
        BandpassConfig {
            order: 100,
            ..ok.clone()
        },
        BandpassConfig {
            sample_rate: 0.0,
            ..ok.clone()
        },
    ];
    for c in bad {
        match Bandpass::new(&c) {
            Err(DspError::InvalidParameter { .. }) => {}
            other => panic!("{c:?}: {other:?}"),
        }
    }
}

#[test]
fn bad_buffers_and_non_finite_input() {
    let mut bp = Bandpass::new(&BandpassConfig::default()).unwrap();
    let mut out = vec![0.0; 3];
    assert_eq!(
        bp.process(&[0.0; 4], &mut out),
        Err(DspError::LengthMismatch {
            name: "output",
            expected: 4,
            got: 3
        })
    );
    let x = [0.1, 0.2, f32::NAN, 0.3];
    let mut out = [0.0; 4];
    assert!(matches!(
        bp.process(&x, &mut out),
        Err(DspError::NonFinite { index: 2, .. })
    ));
    let mut buf = [0.0, f32::INFINITY];
    assert!(matches!(
        bp.process_in_place(&mut buf),
        Err(DspError::NonFinite { index: 1, .. })
    ));
    // state untouched: the same output as a fresh filter
    let y = bp.process_to_vec(&[1.0, 0.0, 0.0]).unwrap();
    let y0 = Bandpass::new(&BandpassConfig::default())
        .unwrap()
        .process_to_vec(&[1.0, 0.0, 0.0])
        .unwrap();
    assert_eq!(y, y0);
    assert!(matches!(
        bp.filtfilt(&[0.0; 27]),
        Err(DspError::TooShort {
            needed: 28,
            got: 27
        })
    ));
}

fn signal_strategy() -> impl Strategy<Value = Vec<f32>> {
    prop::collection::vec(-1000.0f32..1000.0, 0..700)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn any_block_split_gives_identical_output(x in signal_strategy(), cuts in prop::collection::vec(0usize..700, 0..6)) {
        let mut bp = Bandpass::new(&BandpassConfig::default()).unwrap();
        let whole = bp.process_to_vec(&x).unwrap();
        bp.reset();
        let mut cuts: Vec<usize> = cuts.into_iter().map(|c| c.min(x.len())).collect();
        cuts.sort_unstable();
        let mut pieces = Vec::new();
        let mut start = 0;
        for c in cuts.into_iter().chain(std::iter::once(x.len())) {
            let mut chunk = x[start..c].to_vec();
            bp.process_in_place(&mut chunk).unwrap();
            pieces.extend(chunk);
            start = c;
        }
        prop_assert_eq!(whole, pieces);
    }

    #[test]
    fn linear(x in prop::collection::vec(-1.0f32..1.0, 1..400), y in prop::collection::vec(-1.0f32..1.0, 400), a in -4.0f32..4.0) {
        let y = &y[..x.len()];
        let bp0 = Bandpass::new(&BandpassConfig::default()).unwrap();
        let fx = bp0.clone().process_to_vec(&x).unwrap();
        let fy = bp0.clone().process_to_vec(y).unwrap();
        let combo: Vec<f32> = x.iter().zip(y).map(|(p, q)| a * p + q).collect();
        let fc = bp0.clone().process_to_vec(&combo).unwrap();
        for i in 0..x.len() {
            let expect = a * fx[i] + fy[i];
            prop_assert!((fc[i] - expect).abs() <= 1e-5 * (1.0 + a.abs()), "{} vs {}", fc[i], expect);
        }
    }

    #[test]
    fn never_panics_on_arbitrary_configs(fs in -1e6f64..1e6, fc in -1e5f64..1e5, bw in -1e5f64..1e5, order in 0usize..40) {
        let cfg = BandpassConfig { sample_rate: fs, center_hz: fc, bandwidth_hz: bw, order };
        if let Ok(mut bp) = Bandpass::new(&cfg) {
            let y = bp.process_to_vec(&[1.0, 0.0, 0.0, 0.5]).unwrap();
            prop_assert!(y.iter().all(|v| v.is_finite()));
        }
    }
}
