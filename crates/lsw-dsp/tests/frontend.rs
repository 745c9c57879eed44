//! The front end: its time base (the real part of the analytic signal is the input, so
//! aligned output `k` must reproduce input sample `k + origin`), block-split invariance,
//! and its parameter checks.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use lsw_dsp::envelope::AnalyticMode;
use lsw_dsp::frontend::{FrontEnd, FrontEndConfig};
use lsw_dsp::{Complex32, DspError};
use proptest::prelude::*;

fn noise(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 40) as f32 / (1u64 << 23) as f32 - 1.0
        })
        .collect()
}

#[test]
fn aligned_output_k_describes_input_k_plus_warmup() {
    let x = noise(20_000, 7);
    for mode in [AnalyticMode::Stream, AnalyticMode::Block { len: 300 }] {
        for align in [true, false] {
            let cfg = FrontEndConfig {
                bandpass: false,
                mode,
                align_latency: align,
                ..FrontEndConfig::default()
            };
            let mut fe = FrontEnd::new(&cfg).unwrap();
            let mut z = vec![Complex32::default(); x.len()];
            let k = fe.process(&x, &mut z).unwrap();
            let origin = fe.origin_samples();
            let lat = fe.latency_samples() as i64;
            assert_eq!(origin, 1920 - if align { 0 } else { lat });
            let skipped = 1920 + if align { lat } else { 0 };
            assert_eq!(k as i64, x.len() as i64 - skipped);
            // Re z = the input, for the FIR (a pure delay) and the per-block FFT alike.
            for (j, c) in z[..k].iter().enumerate() {
                let want = x[(j as i64 + origin) as usize];
                assert!(
                    (c.re - want).abs() < 1e-5,
                    "{mode:?} align {align} k {j}: {} vs {want}",
                    c.re
                );
            }
        }
    }
}

#[test]
fn the_tone_comes_out_at_its_amplitude_after_the_band_pass() {
    let fs = 96_000.0;
    let x: Vec<f32> = (0..19_200)
        .map(|n| (0.25 * (std::f64::consts::TAU * 19_000.0 * n as f64 / fs).cos()) as f32)
        .collect();
    let z = FrontEnd::analytic(&FrontEndConfig::default(), &x).unwrap();
    // past the band-pass transient (the 20 ms warm-up covers it), |z| is the amplitude
    for c in &z[..] {
        assert!((c.norm() - 0.25).abs() < 2.5e-3, "{}", c.norm());
    }
}

#[test]
fn bad_parameters_and_signals_are_errors() {
    let bad = [
        FrontEndConfig {
            sample_rate: 0.0,
            ..FrontEndConfig::default()
        },
        FrontEndConfig {
            carrier_hz: 48_000.0,
            ..FrontEndConfig::default()
        },
        FrontEndConfig {
            warmup_s: -0.1,
            ..FrontEndConfig::default()
        },
        FrontEndConfig {
            warmup_s: 11.0,
            ..FrontEndConfig::default()
        },
        FrontEndConfig {
            warmup_s: f64::NAN,
            ..FrontEndConfig::default()
        },
        FrontEndConfig {
            mode: AnalyticMode::Block { len: 0 },
            ..FrontEndConfig::default()
        },
        FrontEndConfig {
            bandwidth_hz: -1.0,
            ..FrontEndConfig::default()
        },
    ];
    for c in bad {
        assert!(
            matches!(FrontEnd::new(&c), Err(DspError::InvalidParameter { .. })),
            "{c:?}"
        );
    }
    let mut fe = FrontEnd::new(&FrontEndConfig::default()).unwrap();
    let mut z = vec![Complex32::default(); 3];
    assert!(matches!(
        fe.process(&[0.0; 4], &mut z),
        Err(DspError::LengthMismatch { .. })
    ));
    assert!(matches!(
        fe.process(&[0.0, f32::NAN, 0.0], &mut z),
        Err(DspError::NonFinite { .. })
    ));
    assert_eq!(fe.consumed(), 0, "nothing consumed on error");
    // shorter than latency + warm-up: no output at all is an error, not an empty success
    assert!(FrontEnd::analytic(&FrontEndConfig::default(), &[0.0; 1000]).is_err());
    // serde: unknown fields are refused
    assert!(serde_json::from_str::<FrontEndConfig>(r#"{"warmup":0.1}"#).is_err());
    let c: FrontEndConfig = serde_json::from_str(r#"{"warmup_s":0.05}"#).unwrap();
    assert_eq!(
        c,
        FrontEndConfig {
            warmup_s: 0.05,
            ..FrontEndConfig::default()
        }
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    #[test]
    fn any_block_split_gives_the_same_output(
        cuts in proptest::collection::vec(1usize..5000, 1..12),
        block in prop::bool::ANY,
    ) {
        let x = noise(12_000, 3);
        let cfg = FrontEndConfig {
            mode: if block { AnalyticMode::Block { len: 300 } } else { AnalyticMode::Stream },
            ..FrontEndConfig::default()
        };
        let whole = FrontEnd::analytic(&cfg, &x).unwrap();
        let mut fe = FrontEnd::new(&cfg).unwrap();
        let mut got = Vec::new();
        let mut z = vec![Complex32::default(); 5000];
        let mut i = 0;
        for c in cuts.iter().cycle() {
            if i >= x.len() { break; }
            let n = (*c).min(x.len() - i);
            let k = fe.process(&x[i..i + n], &mut z).unwrap();
            got.extend_from_slice(&z[..k]);
            i += n;
        }
        prop_assert_eq!(got, whole);
    }
}
