//! Envelope extractor and decimator: the AM-tone accuracy requirement, closed-form phase,
//! agreement with the building blocks, properties and errors.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

use lsw_dsp::analytic::hilbert_blocks;
use lsw_dsp::bandpass::{Bandpass, BandpassConfig};
use lsw_dsp::envelope::{
    decimate, extract, AnalyticMode, Decimator, EnvelopeConfig, EnvelopeExtractor,
};
use lsw_dsp::DspError;
use proptest::prelude::*;
use std::f64::consts::TAU;

const FS: f64 = 96_000.0;
const FC: f64 = 19_000.0;

/// `A (1 + m cos(2π fm t + φm)) cos(2π fc t + φc)` and its true envelope as a function.
fn am_tone(n: usize, a: f64, m: f64, fm: f64) -> (Vec<f32>, impl Fn(f64) -> f64) {
    let x = (0..n)
        .map(|i| {
            let t = i as f64 / FS;
            (a * (1.0 + m * (TAU * fm * t + 0.7).cos()) * (TAU * FC * t + 0.2).cos()) as f32
        })
        .collect();
    (x, move |t: f64| a * (1.0 + m * (TAU * fm * t + 0.7).cos()))
}

fn run_split(ex: &mut EnvelopeExtractor, x: &[f32], block: usize) -> (Vec<f32>, Vec<f32>) {
    let mut env = vec![0.0; x.len()];
    let mut ph = vec![0.0; x.len()];
    for ((xi, ei), pi) in x
        .chunks(block)
        .zip(env.chunks_mut(block))
        .zip(ph.chunks_mut(block))
    {
        ex.process(xi, ei, pi).unwrap();
    }
    (env, ph)
}

/// Worst relative envelope error after `warmup` samples, against the true envelope
/// delayed by the analytic latency plus the band-pass group delay.
fn worst_error(env: &[f32], truth: &impl Fn(f64) -> f64, delay: f64, warmup: usize) -> f64 {
    env.iter()
        .enumerate()
        .skip(warmup)
        .map(|(n, e)| {
            let t = (n as f64 - delay) / FS;
            let tr = truth(t);
            (f64::from(*e) - tr).abs() / tr
        })
        .fold(0.0, f64::max)
}

#[test]
fn streaming_envelope_within_0_1_percent_of_am_truth_for_any_block_size() {
    let cfg = EnvelopeConfig {
        mode: AnalyticMode::Stream,
        ..Default::default()
    };
    let mut ex = EnvelopeExtractor::new(&cfg).unwrap();
    let delay = ex.latency_samples() as f64 + ex.group_delay_samples();
    assert_eq!(ex.latency_samples(), 32);
    let mut overall = 0.0f64;
    for fm in [0.5, 5.0, 50.0] {
        let (x, truth) = am_tone(96_000, 0.5, 0.01, fm);
        let mut reference: Option<(Vec<f32>, Vec<f32>)> = None;
        for block in [1usize, 7, 300, 960, 4096] {
            ex.reset();
            let (env, ph) = run_split(&mut ex, &x, block);
            let worst = worst_error(&env, &truth, delay, 2_000);
            overall = overall.max(worst);
            assert!(
                worst < 1e-3,
                "fm={fm} block={block}: worst relative error {worst}"
            );
            match &reference {
                None => reference = Some((env, ph)),
                Some((e0, p0)) => {
                    assert_eq!(e0, &env, "block split changed the envelope");
                    assert_eq!(p0, &ph, "block split changed the phase");
                }
            }
        }
    }
    eprintln!("streaming AM envelope worst relative error: {overall:.3e}");
}

#[test]
fn block_mode_has_edge_artefacts_that_stream_mode_avoids() {
    // The paper's per-block Hilbert treats each 300-sample block as periodic: at block
    // edges the envelope error exceeds the 0.1 % requirement.
    let (x, truth) = am_tone(48_000, 0.5, 0.01, 5.0);
    let cfg = EnvelopeConfig::default();
    assert_eq!(cfg.mode, AnalyticMode::Block { len: 300 });
    let out = extract(&x, &cfg).unwrap();
    assert_eq!(out.latency_samples, 299);
    let delay = out.latency_samples as f64 + out.group_delay_samples;
    let worst = worst_error(&out.envelope, &truth, delay, 2_000);
    eprintln!("block-mode (L=300) AM envelope worst relative error: {worst:.3e}");
    assert!(worst > 1e-3, "{worst}");
    // and away from the edges (middle third of each block) it is accurate to ~1 %
    let mid: f64 = out
        .envelope
        .iter()
        .enumerate()
        .skip(2_100)
        .filter(|(n, _)| ((n - 299) % 300) > 100 && ((n - 299) % 300) < 200)
        .map(|(n, e)| {
            (f64::from(*e) - truth((n as f64 - delay) / FS)).abs() / truth((n as f64 - delay) / FS)
        })
        .fold(0.0, f64::max);
    eprintln!("block-mode (L=300) error in the middle third of blocks: {mid:.3e}");
    assert!(mid < 2e-2, "{mid}");
}

#[test]
fn block_mode_equals_bandpass_then_hilbert_per_block() {
    let (x, _) = am_tone(3_000, 0.3, 0.2, 40.0);
    let cfg = EnvelopeConfig {
        mode: AnalyticMode::Block { len: 256 },
        ..Default::default()
    };
    let out = extract(&x, &cfg).unwrap();
    let y = Bandpass::new(&BandpassConfig::default())
        .unwrap()
        .process_to_vec(&x)
        .unwrap();
    let z = hilbert_blocks(&y, 256).unwrap();
    let lat = out.latency_samples;
    for n in lat..(x.len() / 256) * 256 {
        assert_eq!(out.envelope[n], z[n - lat].norm(), "n={n}");
    }
    assert!(out.envelope[..lat].iter().all(|e| *e == 0.0));
}

#[test]
fn phase_of_a_steady_carrier_is_the_filter_phase() {
    // cos(ωc n + θ) → deviation θ + arg H(fc) (mod 2π), constant after warm-up
    let theta = 0.9f64;
    let x: Vec<f32> = (0..20_000)
        .map(|n| (0.2 * (TAU * FC * n as f64 / FS + theta).cos()) as f32)
        .collect();
    let cfg = EnvelopeConfig {
        mode: AnalyticMode::Stream,
        ..Default::default()
    };
    let out = extract(&x, &cfg).unwrap();
    let h = Bandpass::new(&cfg.bandpass_config()).unwrap().response(FC);
    let expect = theta + h.arg();
    for (n, p) in out.phase.iter().enumerate().skip(3_000) {
        let d = f64::from(*p) - expect;
        let d = d - TAU * (d / TAU).round();
        assert!(d.abs() < 1e-4, "n={n}: {p} vs {expect}");
        assert!((out.envelope[n] - 0.2).abs() < 2e-4 * 0.2 + 1e-6);
    }
    // a 2 Hz offset shows as a phase ramp of 2π·2 rad/s
    let x: Vec<f32> = (0..48_000)
        .map(|n| (0.2 * (TAU * (FC + 2.0) * n as f64 / FS).cos()) as f32)
        .collect();
    let out = extract(&x, &cfg).unwrap();
    let slope = f64::from(out.phase[40_000] - out.phase[10_000]) / (30_000.0 / FS);
    assert!((slope - TAU * 2.0).abs() < 1e-2, "{slope}");
}

#[test]
fn without_bandpass_the_stream_envelope_of_a_tone_is_its_amplitude() {
    let cfg = EnvelopeConfig {
        mode: AnalyticMode::Stream,
        bandpass: false,
        ..Default::default()
    };
    let x: Vec<f32> = (0..2_000)
        .map(|n| (1.5 * (TAU * 12_345.0 * n as f64 / FS).sin()) as f32)
        .collect();
    let out = extract(&x, &cfg).unwrap();
    assert_eq!(out.group_delay_samples, 0.0);
    for e in &out.envelope[100..] {
        assert!((e - 1.5).abs() < 1e-4 * 1.5 + 1e-5, "{e}");
    }
}

#[test]
fn decimator_is_a_boxcar_mean() {
    let x: Vec<f32> = (0..25).map(|i| i as f32).collect();
    let y = decimate(&x, 4).unwrap();
    assert_eq!(y, vec![1.5, 5.5, 9.5, 13.5, 17.5, 21.5]);
    let mut d = Decimator::new(10).unwrap();
    assert_eq!(d.output_len(9), 0);
    d.process(&x[..9], &mut []).unwrap();
    assert_eq!(d.output_len(1), 1);
    let mut o = [0.0];
    assert_eq!(
        d.process(&x[9..10], &mut []),
        Err(DspError::LengthMismatch {
            name: "output",
            expected: 1,
            got: 0
        })
    );
    d.process(&x[9..10], &mut o).unwrap();
    assert_eq!(o[0], 4.5);
    assert!(Decimator::new(0).is_err());
    assert!(matches!(
        d.process(&[f32::NAN], &mut []),
        Err(DspError::NonFinite { .. })
    ));
}

#[test]
fn config_errors_and_buffer_errors() {
    let ok = EnvelopeConfig::default();
    for bad in [
        EnvelopeConfig {
            mode: AnalyticMode::Block { len: 0 },
            ..ok.clone()
        },
        EnvelopeConfig {
            carrier_hz: 48_000.0,
            ..ok.clone()
        },
        EnvelopeConfig {
            carrier_hz: 60_000.0,
            bandpass: false,
            ..ok.clone()
        },
        EnvelopeConfig {
            bandwidth_hz: 0.0,
            ..ok.clone()
        },
        EnvelopeConfig {
            order: 0,
            ..ok.clone()
        },
        EnvelopeConfig {
            sample_rate: f64::INFINITY,
            ..ok.clone()
        },
    ] {
        assert!(
            matches!(
                EnvelopeExtractor::new(&bad),
                Err(DspError::InvalidParameter { .. })
            ),
            "{bad:?}"
        );
    }
    // zero bandwidth is only checked when there is a band-pass
    assert!(EnvelopeExtractor::new(&EnvelopeConfig {
        bandwidth_hz: 0.0,
        bandpass: false,
        ..ok.clone()
    })
    .is_ok());
    let mut ex = EnvelopeExtractor::new(&ok).unwrap();
    let (mut e, mut p) = (vec![0.0; 5], vec![0.0; 4]);
    assert_eq!(
        ex.process(&[0.0; 5], &mut e, &mut p),
        Err(DspError::LengthMismatch {
            name: "phase",
            expected: 5,
            got: 4
        })
    );
    let mut p = vec![0.0; 5];
    assert!(matches!(
        ex.process(&[0.0, 0.0, 0.0, f32::INFINITY, 0.0], &mut e, &mut p),
        Err(DspError::NonFinite { index: 3, .. })
    ));
    assert!(extract(&[f32::NAN], &ok).is_err());
    // serde: defaults and unknown fields
    let json = serde_json::to_string(&ok).unwrap();
    let back: EnvelopeConfig = serde_json::from_str(&json).unwrap();
    assert_eq!(back, ok);
    let partial: EnvelopeConfig = serde_json::from_str(r#"{"mode":"stream"}"#).unwrap();
    assert_eq!(partial.mode, AnalyticMode::Stream);
    assert!(serde_json::from_str::<EnvelopeConfig>(r#"{"carier_hz":1}"#).is_err());
}

fn mode_strategy() -> impl Strategy<Value = AnalyticMode> {
    prop_oneof![
        Just(AnalyticMode::Stream),
        (1usize..400).prop_map(|len| AnalyticMode::Block { len })
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(40))]

    #[test]
    fn extractor_is_block_split_invariant_and_envelope_non_negative(
        x in prop::collection::vec(-10.0f32..10.0, 0..1500),
        cuts in prop::collection::vec(0usize..1500, 0..6),
        mode in mode_strategy(),
        bandpass in any::<bool>(),
    ) {
        let cfg = EnvelopeConfig { mode, bandpass, ..Default::default() };
        let whole = extract(&x, &cfg).unwrap();
        let mut ex = EnvelopeExtractor::new(&cfg).unwrap();
        let mut cuts: Vec<usize> = cuts.into_iter().map(|c| c.min(x.len())).collect();
        cuts.sort_unstable();
        let (mut env, mut ph) = (vec![0.0; x.len()], vec![0.0; x.len()]);
        let mut start = 0;
        for c in cuts.into_iter().chain(std::iter::once(x.len())) {
            ex.process(&x[start..c], &mut env[start..c], &mut ph[start..c]).unwrap();
            start = c;
        }
        prop_assert_eq!(&whole.envelope, &env);
        prop_assert_eq!(&whole.phase, &ph);
        prop_assert!(env.iter().all(|e| *e >= 0.0 && e.is_finite()));
        prop_assert!(ph.iter().all(|p| p.is_finite()));
    }

    #[test]
    fn decimator_is_block_split_invariant(x in prop::collection::vec(-1e3f32..1e3, 0..500), factor in 1usize..40, cut in 0usize..500) {
        let whole = decimate(&x, factor).unwrap();
        let cut = cut.min(x.len());
        let mut d = Decimator::new(factor).unwrap();
        let mut a = vec![0.0; d.output_len(cut)];
        d.process(&x[..cut], &mut a).unwrap();
        let mut b = vec![0.0; d.output_len(x.len() - cut)];
        d.process(&x[cut..], &mut b).unwrap();
        a.extend(b);
        prop_assert_eq!(whole, a);
    }

    #[test]
    fn never_panics_on_arbitrary_input_and_config(
        x in prop::collection::vec(prop::num::f32::ANY, 0..200),
        fs in -1e5f64..2e5, fc in -1e4f64..1e5, bw in -1e4f64..5e4, order in 0usize..20,
        mode in mode_strategy(), bandpass in any::<bool>(),
    ) {
        let cfg = EnvelopeConfig { sample_rate: fs, carrier_hz: fc, bandwidth_hz: bw, order, mode, bandpass };
        if let Ok(out) = extract(&x, &cfg) {
            prop_assert!(out.envelope.iter().all(|e| *e >= 0.0));
        }
    }
}
