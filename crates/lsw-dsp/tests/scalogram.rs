//! The Morlet scalogram against PyWavelets' `cwt` (fixtures/dsp/cwt_*.json, from
//! fixtures/dsp/gen_analysis.py), closed-form tone amplitudes, and bad input.
//!
//! What is compared: for every row and every stored column (every `col_step`-th
//! sample, edges included), `| |W_ours| - |W_pywt| |` divided by the row's largest
//! pywt magnitude. The tolerance is 1 %; the measured figures are printed with
//! `--nocapture` and recorded in docs/dsp-analysis.md.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod common;

use common::{f32s, f64s, fixture};
use lsw_dsp::scalogram::{scalogram, Normalisation, Scalogram, ScalogramConfig};
use lsw_dsp::DspError;
use proptest::prelude::*;

/// Worst per-row error relative to the row's pywt maximum, over the rows whose
/// scale is at most `max_scale`; returns (worst, worst row's frequency).
fn compare(name: &str, smooth: bool, max_scale: f64) -> (f64, f64) {
    compare_to(name, smooth, max_scale, false)
}

/// As [`compare`]; with `global`, relative to the whole matrix's maximum instead.
fn compare_to(name: &str, smooth: bool, max_scale: f64, global: bool) -> (f64, f64) {
    let f = fixture(name);
    let x = f32s(&f["x"]);
    let freqs = f64s(&f["frequencies"]);
    let cfg = ScalogramConfig {
        sample_rate: f["sample_rate"].as_f64().unwrap(),
        f_min: freqs[0],
        f_max: *freqs.last().unwrap(),
        n_freqs: freqs.len(),
        bandwidth: f["bandwidth"].as_f64().unwrap(),
        center: f["center"].as_f64().unwrap(),
        normalisation: {
            let precision = f["precision"].as_u64().unwrap() as u32;
            if smooth {
                Normalisation::PywtSmooth { precision }
            } else {
                Normalisation::Pywt { precision }
            }
        },
    };
    let s = scalogram(&x, &cfg).unwrap();
    // our log-spaced grid is pywt's (scales C fs / f)
    for (a, b) in s.scales().iter().zip(f64s(&f["scales"])) {
        assert!((a - b).abs() < 1e-9 * b, "{name}: scale {a} vs {b}");
    }
    let (rows, cols) = (
        f["n_rows"].as_u64().unwrap() as usize,
        f["n_cols"].as_u64().unwrap() as usize,
    );
    assert_eq!(s.shape(), (rows, x.len()));
    let step = f["col_step"].as_u64().unwrap() as usize;
    let want = f64s(&f["magnitude"]);
    let mut worst = (0.0f64, 0.0f64);
    let global_max = want.iter().cloned().fold(0.0, f64::max);
    for r in 0..rows {
        if s.scales()[r] > max_scale {
            continue;
        }
        let row = &want[r * cols..(r + 1) * cols];
        let peak = if global {
            global_max
        } else {
            row.iter().cloned().fold(0.0, f64::max)
        };
        let err = (0..cols)
            .map(|c| (f64::from(s.row(r)[c * step]) - row[c]).abs())
            .fold(0.0, f64::max)
            / peak;
        println!(
            "{name}: {:8.2} Hz (scale {:7.1}): {:.2e}",
            freqs[r],
            s.scales()[r],
            err
        );
        if err > worst.0 {
            worst = (err, freqs[r]);
        }
    }
    worst
}

const FIXTURES: [&str; 3] = [
    "cwt_chirp_cmor1.5-1.0.json",
    "cwt_chirp_cmor1.5-1.0_p16.json",
    "cwt_burst_cmor2.0-1.5.json",
];

#[test]
fn pywt_mode_matches_pywt_on_every_row() {
    // Normalisation::Pywt reproduces pywt's discretisation: every row, every column.
    for name in FIXTURES {
        let (err, f) = compare(name, false, f64::INFINITY);
        println!("Pywt vs {name}: worst {err:.2e} at {f:.2} Hz");
        assert!(err < 1e-4, "{name}: {err} at {f} Hz");
    }
}

#[test]
fn smooth_mapping_matches_converged_pywt() {
    // PywtSmooth is the continuous Morlet with pywt's √a, sinc and alignment. pywt
    // converges to it as its precision grows: at precision 16 it is within 1 % of
    // the row maximum for scales up to 600 samples (here 3.3-500 Hz); below, the
    // fixture's rows hold little energy (its chirp starts at 5 Hz), pywt's
    // quantisation (a·Δ up to 0.5 sample) dominates and the difference reaches 3-8 %.
    let (err, f) = compare("cwt_chirp_cmor1.5-1.0_p16.json", true, 600.0);
    println!("PywtSmooth vs pywt precision 16 (a <= 600): worst {err:.2e} at {f:.2} Hz");
    assert!(err < 0.01, "{err} at {f} Hz");
    // At pywt's default precision 12 its quantised kernel (Δ = 16/4095) differs from
    // the continuous wavelet by up to 2 % at scales 40-200.
    let (err, f) = compare("cwt_chirp_cmor1.5-1.0.json", true, 256.0);
    println!("PywtSmooth vs pywt precision 12 (a <= 256): worst {err:.2e} at {f:.2} Hz");
    assert!(err < 0.02, "{err} at {f} Hz");
    // The burst fixture's rows between its 60 Hz and 700 Hz components hold almost
    // nothing, and pywt's quantised kernel leaks the strong components into them
    // (up to 50 % of those rows' tiny maxima): compare against the matrix maximum.
    let (err, f) = compare_to("cwt_burst_cmor2.0-1.5.json", true, 256.0, true);
    println!(
        "PywtSmooth vs pywt precision 12, cmor2.0-1.5 (global max): worst {err:.2e} at {f:.2} Hz"
    );
    assert!(err < 0.02, "{err} at {f} Hz");
}

fn tone(fs: f64, f0: f64, amp: f64, n: usize) -> Vec<f32> {
    (0..n)
        .map(|i| (amp * (2.0 * std::f64::consts::PI * f0 * i as f64 / fs).cos()) as f32)
        .collect()
}

#[test]
fn amplitude_normalisation_reads_tone_amplitude() {
    let cfg = ScalogramConfig {
        sample_rate: 2000.0,
        f_min: 2.0,
        f_max: 500.0,
        n_freqs: 40,
        normalisation: Normalisation::Amplitude,
        ..Default::default()
    };
    let freqs = cfg.frequencies_hz();
    for &r in &[5usize, 20, 39] {
        let x = tone(2000.0, freqs[r], 0.8, 8000);
        let s = scalogram(&x, &cfg).unwrap();
        let e = s.edge_samples(r);
        assert!(2 * e < 8000);
        for c in e..8000 - e {
            let v = f64::from(s.row(r)[c]);
            assert!(
                (v - 0.8).abs() < 2e-3,
                "row {r} ({} Hz) col {c}: {v}",
                freqs[r]
            );
        }
        // a row an octave away sees the Gaussian ψ̂(a ν) = exp(-π² B (C a_r/a - C)²)
        if r >= 8 {
            let q = r - 8;
            let ratio = freqs[r] / freqs[q];
            let expect =
                0.8 * (-(std::f64::consts::PI.powi(2)) * 1.5 * (ratio - 1.0).powi(2)).exp();
            let v = f64::from(s.row(q)[4000]);
            assert!((v - expect).abs() < 1e-3, "row {q}: {v} vs {expect}");
        }
    }
}

#[test]
fn pywt_normalisation_closed_form() {
    // A tone at a row's centre: |W| = A/2 · √a · sinc(f/fs) (PywtSmooth exactly;
    // pywt's quantised kernel within a fraction of a percent).
    let cfg = ScalogramConfig {
        sample_rate: 2000.0,
        f_min: 20.0,
        f_max: 250.0,
        n_freqs: 5,
        normalisation: Normalisation::PywtSmooth { precision: 12 },
        ..Default::default()
    };
    let pywt_cfg = ScalogramConfig {
        normalisation: Normalisation::Pywt { precision: 12 },
        ..cfg.clone()
    };
    let freqs = cfg.frequencies_hz();
    let s0 = Scalogram::new(&cfg, 4000).unwrap();
    for r in 0..cfg.n_freqs {
        let x = tone(2000.0, freqs[r], 1.0, 4000);
        let mut cwt = Scalogram::new(&cfg, 4000).unwrap();
        assert_eq!(cwt.fft_len(), s0.fft_len());
        let s = cwt.compute(&x).unwrap();
        let a = s.scales()[r];
        let nu = freqs[r] / 2000.0;
        let sinc = (std::f64::consts::PI * nu).sin() / (std::f64::consts::PI * nu);
        let expect = 0.5 * a.sqrt() * sinc;
        let v = f64::from(s.row(r)[2000]);
        assert!(
            (v - expect).abs() < 1e-3 * expect,
            "row {r}: {v} vs {expect}"
        );
        let q = scalogram(&x, &pywt_cfg).unwrap();
        let v = f64::from(q.row(r)[2000]);
        assert!(
            (v - expect).abs() < 5e-3 * expect,
            "pywt row {r}: {v} vs {expect}"
        );
    }
}

#[test]
fn reuse_gives_identical_output_and_shapes() {
    let cfg = ScalogramConfig::default();
    let mut cwt = Scalogram::new(&cfg, 3000).unwrap();
    let mut out = cwt.make_output();
    assert_eq!(out.shape(), (64, 3000));
    assert_eq!(out.rows(), 64);
    assert_eq!(out.cols(), 3000);
    assert_eq!(out.as_slice().len(), 64 * 3000);
    assert_eq!(out.frequencies_hz().len(), 64);
    assert!((out.frequencies_hz()[0] - 1.0).abs() < 1e-12 && out.frequencies_hz()[63] == 500.0);
    assert!(out.frequencies_hz().windows(2).all(|w| w[1] > w[0]));
    let x = tone(2000.0, 37.0, 1.0, 3000);
    let noise: Vec<f32> = (0..3000)
        .map(|i| ((i * 7919) % 101) as f32 / 50.0 - 1.0)
        .collect();
    cwt.process(&noise, &mut out).unwrap();
    cwt.process(&x, &mut out).unwrap();
    let first = out.clone();
    cwt.process(&x, &mut out).unwrap();
    assert_eq!(first, out);
    let fresh = scalogram(&x, &cfg).unwrap();
    assert_eq!(fresh, out);
    let r = out.nearest_row(37.0);
    assert!(r > 0 && r < 63);
    let l37 = 37f64.ln();
    assert!(
        (out.frequencies_hz()[r].ln() - l37).abs()
            <= (out.frequencies_hz()[r - 1].ln() - l37).abs()
    );
    assert!(
        (out.frequencies_hz()[r].ln() - l37).abs()
            <= (out.frequencies_hz()[r + 1].ln() - l37).abs()
    );
    assert!(out.get(64, 0).is_none() && out.get(0, 3000).is_none());
    assert_eq!(out.get(3, 5), Some(out.row(3)[5]));
    assert!(out.row_max(10) > 0.0);
}

#[test]
fn bad_configs_and_inputs_are_typed_errors() {
    let base = ScalogramConfig::default();
    let bad = [
        ScalogramConfig {
            sample_rate: -1.0,
            ..base.clone()
        },
        ScalogramConfig {
            f_min: 0.0,
            ..base.clone()
        },
        ScalogramConfig {
            f_min: f64::NAN,
            ..base.clone()
        },
        ScalogramConfig {
            f_max: 1001.0,
            ..base.clone()
        },
        ScalogramConfig {
            f_min: 600.0,
            f_max: 500.0,
            ..base.clone()
        },
        ScalogramConfig {
            n_freqs: 0,
            ..base.clone()
        },
        ScalogramConfig {
            bandwidth: 0.0,
            ..base.clone()
        },
        ScalogramConfig {
            center: 0.5,
            bandwidth: 1.0,
            ..base.clone()
        },
        ScalogramConfig {
            normalisation: Normalisation::Pywt { precision: 40 },
            ..base.clone()
        },
        ScalogramConfig {
            f_min: 1e-6,
            ..base.clone()
        },
    ];
    for cfg in &bad {
        assert!(
            matches!(
                Scalogram::new(cfg, 100),
                Err(DspError::InvalidParameter { .. })
            ),
            "{cfg:?}"
        );
    }
    assert!(matches!(
        Scalogram::new(&base, 0),
        Err(DspError::TooShort { .. })
    ));
    let many = ScalogramConfig {
        n_freqs: 1 << 20,
        ..base.clone()
    };
    assert!(matches!(
        Scalogram::new(&many, 1 << 10),
        Err(DspError::InvalidParameter {
            name: "n_freqs",
            ..
        })
    ));
    let mut cwt = Scalogram::new(&base, 100).unwrap();
    let mut out = cwt.make_output();
    assert!(matches!(
        cwt.process(&[0.0; 99], &mut out),
        Err(DspError::LengthMismatch {
            name: "x",
            expected: 100,
            got: 99
        })
    ));
    let mut x = vec![0.0f32; 100];
    x[42] = f32::NAN;
    assert!(matches!(
        cwt.process(&x, &mut out),
        Err(DspError::NonFinite { index: 42, .. })
    ));
    let mut other = Scalogram::new(&base, 50).unwrap().make_output();
    assert!(matches!(
        cwt.process(&[0.0; 100], &mut other),
        Err(DspError::LengthMismatch { .. })
    ));
    // serde
    let text = serde_json::to_string(&base).unwrap();
    assert_eq!(
        serde_json::from_str::<ScalogramConfig>(&text).unwrap(),
        base
    );
    let amp: ScalogramConfig =
        serde_json::from_str(r#"{"normalisation":"amplitude","n_freqs":8}"#).unwrap();
    assert_eq!(amp.normalisation, Normalisation::Amplitude);
    assert!(serde_json::from_str::<ScalogramConfig>(r#"{"fmin":1}"#).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn never_panics(
        x in prop::collection::vec(prop_oneof![
            8 => -1e4f32..1e4,
            1 => Just(f32::NAN),
            1 => Just(f32::INFINITY),
        ], 0..200),
        f_min in -10.0f64..200.0,
        span in -10.0f64..900.0,
        n_freqs in 0usize..12,
        bandwidth in -1.0f64..4.0,
        center in -1.0f64..3.0,
    ) {
        let cfg = ScalogramConfig {
            sample_rate: 2000.0, f_min, f_max: f_min + span, n_freqs, bandwidth, center,
            normalisation: Normalisation::Amplitude,
        };
        match scalogram(&x, &cfg) {
            Ok(s) => {
                prop_assert!(x.iter().all(|v| v.is_finite()));
                prop_assert_eq!(s.shape(), (n_freqs, x.len()));
                prop_assert!(s.as_slice().iter().all(|v| v.is_finite() && *v >= 0.0));
            }
            Err(DspError::NonFinite { index, .. }) => prop_assert!(!x[index].is_finite()),
            Err(DspError::TooShort { .. }) => prop_assert!(x.is_empty()),
            Err(DspError::InvalidParameter { .. }) => {}
            Err(e) => prop_assert!(false, "unexpected {e}"),
        }
    }
}
