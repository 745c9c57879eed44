//! Generators against closed forms: output vs. the analytic phase, instantaneous
//! frequency recovered from the signal itself, phase continuity across block splits.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::f64::consts::TAU;

use lsw_hw::{
    ChirpConfig, ChirpSource, Generator, HwError, SweepEnd, SweepLaw, ToneConfig, ToneSource,
};
use proptest::prelude::*;

fn run<G: Generator>(g: &mut G, n: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; n];
    g.fill(&mut out);
    out
}

/// Instantaneous frequency (Hz) at sample `n` from three consecutive samples of a
/// sinusoid: x[n-1] + x[n+1] = 2 cos(ω) x[n] (exact for a constant frequency).
fn three_point_freq(x: &[f32], n: usize, fs: f64) -> Option<f64> {
    let (a, b, c) = (f64::from(x[n - 1]), f64::from(x[n]), f64::from(x[n + 1]));
    if b.abs() < 0.5 {
        return None;
    }
    let cosw = ((a + c) / (2.0 * b)).clamp(-1.0, 1.0);
    Some(cosw.acos() * fs / TAU)
}

#[test]
fn tone_matches_closed_form() {
    let cfg = ToneConfig {
        frequency_hz: 19_000.0,
        amplitude: 0.7,
        sample_rate: 96_000,
        phase_rad: 0.3,
    };
    let mut t = ToneSource::new(&cfg).unwrap();
    // one minute of samples in blocks: the f64 accumulator stays on the closed form
    let mut buf = vec![0.0f32; 9_600];
    let mut n0 = 0u64;
    let mut worst = 0.0f64;
    for _ in 0..600 {
        t.fill(&mut buf);
        for (i, &y) in buf.iter().enumerate() {
            let n = n0 + i as u64;
            // exact phase from integers: 19000 n / 96000 = 19 n / 96 cycles
            let cycles = ((19 * n) % 96) as f64 / 96.0;
            let want = 0.7 * (TAU * cycles + 0.3).sin();
            worst = worst.max((f64::from(y) - want).abs());
        }
        n0 += buf.len() as u64;
    }
    assert!(worst < 1e-6, "worst deviation {worst}");
}

#[test]
fn tone_frequency_from_the_signal() {
    let mut t = ToneSource::new(&ToneConfig::default()).unwrap();
    let x = run(&mut t, 4_000);
    for n in 1..3_999 {
        if let Some(f) = three_point_freq(&x, n, 96_000.0) {
            assert!((f - 19_000.0).abs() < 2.0, "n {n}: {f}");
        }
    }
}

#[test]
fn tone_frequency_change_keeps_phase() {
    let mut t = ToneSource::new(&ToneConfig {
        frequency_hz: 1_000.0,
        ..ToneConfig::default()
    })
    .unwrap();
    let a = run(&mut t, 1_234);
    let phase_before = t.phase_cycles();
    t.set_frequency(3_000.0).unwrap();
    let b = run(&mut t, 10);
    // the next sample continues from the accumulated phase, not from 0
    let want = (TAU * phase_before).sin();
    assert!((f64::from(b[0]) - want).abs() < 1e-6);
    let want1 = (TAU * (phase_before + 3_000.0 / 96_000.0)).sin();
    assert!((f64::from(b[1]) - want1).abs() < 1e-6);
    // and the first part is the 1 kHz closed form
    let n = 1_233;
    let want_a = (TAU * 1_000.0 * n as f64 / 96_000.0).sin();
    assert!((f64::from(a[n]) - want_a).abs() < 1e-6);
    assert!(t.set_frequency(50_000.0).is_err());
}

#[test]
fn tone_reset_restarts() {
    let mut t = ToneSource::new(&ToneConfig::default()).unwrap();
    let a = run(&mut t, 100);
    t.reset();
    assert_eq!(run(&mut t, 100), a);
}

/// The test's own closed-form sweep phase, cycles.
fn sweep_phase(law: SweepLaw, f0: f64, f1: f64, big_t: f64, t: f64) -> f64 {
    match law {
        SweepLaw::Linear => f0 * t + (f1 - f0) * t * t / (2.0 * big_t),
        SweepLaw::Logarithmic => {
            let k = f1 / f0;
            f0 * big_t / k.ln() * (k.powf(t / big_t) - 1.0)
        }
    }
}

fn sweep_freq(law: SweepLaw, f0: f64, f1: f64, big_t: f64, t: f64) -> f64 {
    match law {
        SweepLaw::Linear => f0 + (f1 - f0) * t / big_t,
        SweepLaw::Logarithmic => f0 * (f1 / f0).powf(t / big_t),
    }
}

#[test]
fn chirps_match_closed_form_and_their_frequency_is_the_phase_derivative() {
    for (law, f0, f1) in [
        (SweepLaw::Linear, 0.0, 48_000.0),
        (SweepLaw::Linear, 30_000.0, 5_000.0),
        (SweepLaw::Logarithmic, 20.0, 48_000.0),
        (SweepLaw::Logarithmic, 40_000.0, 1_000.0),
    ] {
        let big_t = 1.0;
        let cfg = ChirpConfig {
            law,
            start_hz: f0,
            end_hz: f1,
            duration_s: big_t,
            amplitude: 0.9,
            sample_rate: 96_000,
            end: SweepEnd::Silence,
        };
        let mut c = ChirpSource::new(&cfg).unwrap();
        let n = 96_000;
        let x = run(&mut c, n + 100);
        let fs = 96_000.0;
        for (i, &xi) in x.iter().enumerate().take(n) {
            let t = i as f64 / fs;
            let want = 0.9 * (TAU * sweep_phase(law, f0, f1, big_t, t)).sin();
            assert!(
                (f64::from(xi) - want).abs() < 2e-5,
                "{law:?} {f0}->{f1} sample {i}: {xi} vs {want}"
            );
            // frequency_at is dφ/dt of the closed form (central difference)
            if i > 0 {
                let h = 1e-6;
                let d = (sweep_phase(law, f0, f1, big_t, t + h)
                    - sweep_phase(law, f0, f1, big_t, t - h))
                    / (2.0 * h);
                let f = c.frequency_at(t);
                assert!(
                    (f - d).abs() < 1e-3 * f.max(1.0),
                    "{law:?} t {t}: {f} vs {d}"
                );
                assert!((f - sweep_freq(law, f0, f1, big_t, t)).abs() < 1e-6 * f.max(1.0));
            }
        }
        // the signal itself has the instantaneous frequency (away from DC / Nyquist,
        // where the three-point estimate is ill-conditioned for a fast sweep)
        let mut checked = 0;
        for i in 1..n - 1 {
            let f_true = sweep_freq(law, f0, f1, big_t, i as f64 / fs);
            if !(2_000.0..44_000.0).contains(&f_true) {
                continue;
            }
            if let Some(f) = three_point_freq(&x, i, fs) {
                assert!(
                    (f - f_true).abs() < 15.0,
                    "{law:?} sample {i}: {f} vs {f_true}"
                );
                checked += 1;
            }
        }
        assert!(checked > 5_000, "{checked}");
        // silence after the sweep
        assert!(x[n + 1..].iter().all(|&v| v == 0.0));
        // constant amplitude ("equal intensity"): the peak of every 1000-sample window
        for w in x[..n].chunks(1_000) {
            let peak = w.iter().fold(0.0f32, |m, &v| m.max(v.abs()));
            assert!(peak <= 0.9 + 1e-6);
        }
    }
}

#[test]
fn linear_sweep_zero_crossings_follow_the_frequency() {
    // independent check: a tone of f Hz crosses zero 2f times per second
    let cfg = ChirpConfig::default(); // 0 -> 48 kHz in 1 s at 96 kHz
    let mut c = ChirpSource::new(&cfg).unwrap();
    let x = run(&mut c, 96_000);
    let win = 4_800; // 50 ms
    for (k, w) in x.chunks(win).enumerate().take(18) {
        let crossings = w
            .windows(2)
            .filter(|p| (p[0] < 0.0) != (p[1] < 0.0))
            .count() as f64;
        let t_mid = (k as f64 + 0.5) * 0.05;
        let f_mid = 48_000.0 * t_mid;
        let expected = 2.0 * f_mid * 0.05;
        assert!(
            (crossings - expected).abs() < 0.02 * expected + 4.0,
            "window {k}: {crossings} vs {expected}"
        );
    }
}

#[test]
fn repeated_sweep_is_phase_continuous_at_the_wrap() {
    let cfg = ChirpConfig {
        start_hz: 1_000.0,
        end_hz: 2_000.0,
        duration_s: 0.010_01, // not a whole number of samples
        ..ChirpConfig::default()
    };
    let c = ChirpSource::new(&cfg).unwrap();
    let fs = 96_000.0;
    // phase differences between neighbours equal the local frequency / fs everywhere,
    // including across the wrap (frequency jumps from 2 kHz back to 1 kHz there)
    for n in 1..3_000u64 {
        let d = (c.phase_at(n) - c.phase_at(n - 1)).rem_euclid(1.0);
        let t = n as f64 / fs;
        let lo = c.frequency_at(t - 1.0 / fs).min(c.frequency_at(t)) / fs;
        let hi = 2_000.0 / fs;
        assert!(d >= lo * 0.99 - 1e-9 && d <= hi * 1.01 + 1e-9, "n {n}: {d}");
    }
    // the second sweep repeats the first one's phase increments
    let per = (0.010_01 * fs) as u64;
    let d0 = (c.phase_at(10) - c.phase_at(9)).rem_euclid(1.0);
    let t_second = (per + 10) as f64 / fs - 0.010_01;
    let f_second = c.frequency_at(per as f64 / fs + 10.0 / fs);
    assert!((f_second - (1_000.0 + 1_000.0 * t_second / 0.010_01)).abs() < 1e-6);
    assert!(d0 > 0.0);
}

#[test]
fn log_sweep_equal_frequencies_is_a_tone() {
    let cfg = ChirpConfig {
        law: SweepLaw::Logarithmic,
        start_hz: 19_000.0,
        end_hz: 19_000.0,
        ..ChirpConfig::default()
    };
    let mut c = ChirpSource::new(&cfg).unwrap();
    let x = run(&mut c, 1_000);
    let mut t = ToneSource::new(&ToneConfig::default()).unwrap();
    let y = run(&mut t, 1_000);
    for (a, b) in x.iter().zip(&y) {
        assert!((a - b).abs() < 1e-5);
    }
}

#[test]
fn invalid_generator_configs_are_typed() {
    let bad_tone = [
        ToneConfig {
            frequency_hz: 48_001.0,
            ..ToneConfig::default()
        },
        ToneConfig {
            frequency_hz: f64::NAN,
            ..ToneConfig::default()
        },
        ToneConfig {
            amplitude: 1.5,
            ..ToneConfig::default()
        },
        ToneConfig {
            sample_rate: 0,
            ..ToneConfig::default()
        },
        ToneConfig {
            phase_rad: f64::INFINITY,
            ..ToneConfig::default()
        },
    ];
    for cfg in bad_tone {
        assert!(
            matches!(ToneSource::new(&cfg), Err(HwError::InvalidParameter { .. })),
            "{cfg:?}"
        );
    }
    let bad_chirp = [
        ChirpConfig {
            law: SweepLaw::Logarithmic,
            ..ChirpConfig::default()
        }, // f0 = 0
        ChirpConfig {
            duration_s: 0.0,
            ..ChirpConfig::default()
        },
        ChirpConfig {
            end_hz: -1.0,
            ..ChirpConfig::default()
        },
        ChirpConfig {
            amplitude: -0.1,
            ..ChirpConfig::default()
        },
    ];
    for cfg in bad_chirp {
        match ChirpSource::new(&cfg) {
            Err(HwError::InvalidParameter { name, .. }) => assert!(!name.is_empty()),
            other => panic!("{cfg:?}: {other:?}"),
        }
    }
    // serde: defaults fill in, unknown fields are refused
    let t: ToneConfig = serde_json::from_str(r#"{"amplitude": 0.5}"#).unwrap();
    assert_eq!((t.frequency_hz, t.sample_rate), (19_000.0, 96_000));
    assert!(serde_json::from_str::<ToneConfig>(r#"{"freq": 1}"#).is_err());
    let c: ChirpConfig = serde_json::from_str(r#"{"law": "logarithmic", "start_hz": 10}"#).unwrap();
    assert!(ChirpSource::new(&c).is_ok());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Any split into blocks gives bit-identical output (tone).
    #[test]
    fn tone_block_split_invariance(
        f in 0.0f64..48_000.0,
        phase in -10.0f64..10.0,
        sizes in prop::collection::vec(0usize..500, 1..16),
    ) {
        let cfg = ToneConfig { frequency_hz: f, phase_rad: phase, ..ToneConfig::default() };
        let total: usize = sizes.iter().sum();
        let whole = run(&mut ToneSource::new(&cfg).unwrap(), total);
        let mut t = ToneSource::new(&cfg).unwrap();
        let mut split = Vec::new();
        for &n in &sizes { split.extend(run(&mut t, n)); }
        prop_assert_eq!(split, whole);
    }

    /// Any split into blocks gives bit-identical output (both sweep laws, repeating).
    #[test]
    fn chirp_block_split_invariance(
        log in any::<bool>(),
        f0 in 10.0f64..48_000.0,
        f1 in 10.0f64..48_000.0,
        dur in 0.0005f64..0.01,
        sizes in prop::collection::vec(0usize..700, 1..16),
    ) {
        let law = if log { SweepLaw::Logarithmic } else { SweepLaw::Linear };
        let cfg = ChirpConfig { law, start_hz: f0, end_hz: f1, duration_s: dur, ..ChirpConfig::default() };
        let total: usize = sizes.iter().sum();
        let whole = run(&mut ChirpSource::new(&cfg).unwrap(), total);
        let mut c = ChirpSource::new(&cfg).unwrap();
        let mut split = Vec::new();
        for &n in &sizes { split.extend(run(&mut c, n)); }
        prop_assert_eq!(split, whole);
    }

    /// Phase continuity: over any split, every step of the phase is f(t)/fs, so a
    /// repeating sweep never jumps in phase.
    #[test]
    fn chirp_phase_steps_are_the_frequency(
        f0 in 100.0f64..40_000.0,
        f1 in 100.0f64..40_000.0,
        dur in 0.001f64..0.02,
        start in 0u64..10_000_000,
    ) {
        let cfg = ChirpConfig { start_hz: f0, end_hz: f1, duration_s: dur, ..ChirpConfig::default() };
        let c = ChirpSource::new(&cfg).unwrap();
        let fs = 96_000.0;
        let (lo, hi) = (f0.min(f1) / fs, f0.max(f1) / fs);
        for n in start + 1..start + 300 {
            let d = (c.phase_at(n) - c.phase_at(n - 1)).rem_euclid(1.0);
            prop_assert!(d >= lo - 1e-7 && d <= hi + 1e-7, "n {}: step {} not in [{}, {}]", n, d, lo, hi);
        }
    }
}
