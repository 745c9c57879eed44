//! CUSUM against detecta's `detect_cusum` (fixtures/dsp/cusum_*.json, written by
//! fixtures/dsp/gen_analysis.py), batch/streaming equivalence and bad input.

#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;

use common::{f32s, f64s, usizes};
use lsw_dsp::cusum::{cusum, ChangeDirection, CusumAlarm, CusumConfig, StreamingCusum};
use lsw_dsp::DspError;
use proptest::prelude::*;
use serde_json::Value;

const CASES: [&str; 6] = ["ramp", "step", "sine", "envelope", "quiet", "walk"];

/// The detecta fixture `fixtures/dsp/cusum_{name}.json`.
fn fixture(name: &str) -> Value {
    common::fixture(&format!("cusum_{name}.json"))
}

#[test]
fn matches_detecta_on_every_fixture() {
    let mut worst_sum = 0.0f64;
    let mut worst_amp = 0.0f64;
    for name in CASES {
        let f = fixture(name);
        let x = f32s(&f["x"]);
        let threshold = f["threshold"].as_f64().unwrap();
        let drift = f["drift"].as_f64().unwrap();
        for case in f["cases"].as_array().unwrap() {
            let ending = case["ending"].as_bool().unwrap();
            let cfg = CusumConfig {
                threshold,
                drift,
                ending,
            };
            let got = cusum(&x, &cfg).unwrap();
            let alarm: Vec<usize> = got.alarms.iter().map(|a| a.alarm).collect();
            let start: Vec<usize> = got.alarms.iter().map(|a| a.start).collect();
            assert_eq!(
                alarm,
                usizes(&case["alarm"]),
                "{name} ending={ending}: alarms"
            );
            assert_eq!(
                start,
                usizes(&case["start"]),
                "{name} ending={ending}: starts"
            );
            if ending {
                let end: Vec<usize> = got.alarms.iter().map(|a| a.end.unwrap()).collect();
                assert_eq!(end, usizes(&case["end"]), "{name}: ends");
                for (a, want) in got.alarms.iter().zip(f64s(&case["amplitude"])) {
                    let err = (a.amplitude.unwrap() - want).abs();
                    worst_amp = worst_amp.max(err);
                    assert!(err <= 1e-9 * (1.0 + want.abs()), "{name}: amplitude {err}");
                }
            } else {
                assert!(got
                    .alarms
                    .iter()
                    .all(|a| a.end.is_none() && a.amplitude.is_none()));
                assert!(case["end"].as_array().unwrap().is_empty());
            }
            for (got, want) in [(&got.gp, f64s(&f["gp"])), (&got.gn, f64s(&f["gn"]))] {
                assert_eq!(got.len(), want.len());
                for (g, w) in got.iter().zip(&want) {
                    let err = (g - w).abs();
                    worst_sum = worst_sum.max(err);
                    assert!(err <= 1e-12 * (1.0 + w.abs()), "{name}: sums {g} vs {w}");
                }
            }
        }
    }
    println!("max |gp,gn - detecta| = {worst_sum:e}, max |amplitude - detecta| = {worst_amp:e}");
}

#[test]
fn f32_and_f64_inputs_agree() {
    let f = fixture("sine");
    let x32 = f32s(&f["x"]);
    let x64: Vec<f64> = x32.iter().map(|&v| f64::from(v)).collect();
    let cfg = CusumConfig {
        threshold: 1.0,
        drift: 0.05,
        ending: true,
    };
    assert_eq!(cusum(&x32, &cfg).unwrap(), cusum(&x64, &cfg).unwrap());
}

#[test]
fn closed_form_step() {
    // A step of height 3 at sample 20: gp jumps to 3 - drift = 2.5 > 2 there; it
    // last left zero at 19. Backwards the step is a decrease found at the same place,
    // so the change ends at 20 and its amplitude is 4 - 1.
    let mut x = vec![1.0f64; 40];
    for v in &mut x[20..] {
        *v = 4.0;
    }
    let cfg = CusumConfig {
        threshold: 2.0,
        drift: 0.5,
        ending: true,
    };
    let r = cusum(&x, &cfg).unwrap();
    assert_eq!(r.alarms.len(), 1);
    let a = &r.alarms[0];
    assert_eq!(a.alarm, 20);
    assert_eq!(a.start, 19);
    assert_eq!(a.direction, ChangeDirection::Increase);
    assert_eq!(a.end, Some(20));
    assert_eq!(a.amplitude, Some(3.0));
    // A step of 2 under threshold 2.5: gp = 2 - 0.5 = 1.5, then decays by the drift.
    let cfg = CusumConfig {
        threshold: 2.5,
        drift: 0.5,
        ending: false,
    };
    let mut y = x.clone();
    y[20..].iter_mut().for_each(|v| *v = 4.0 - 1.0); // step of 2: gp = 1.5
    let r = cusum(&y, &cfg).unwrap();
    assert!(r.alarms.is_empty());
    assert_eq!(r.gp[20], 1.5);
    assert_eq!(r.gp[21], 1.0);
}

#[test]
fn streaming_rejects_ending_and_bad_configs() {
    let bad = [
        CusumConfig {
            threshold: -1.0,
            ..Default::default()
        },
        CusumConfig {
            drift: -0.1,
            ..Default::default()
        },
        CusumConfig {
            threshold: f64::NAN,
            ..Default::default()
        },
        CusumConfig {
            drift: f64::INFINITY,
            ..Default::default()
        },
    ];
    for cfg in &bad {
        assert!(matches!(
            cfg.validate(),
            Err(DspError::InvalidParameter { .. })
        ));
        assert!(matches!(
            cusum(&[0.0f32; 4], cfg),
            Err(DspError::InvalidParameter { .. })
        ));
        assert!(matches!(
            StreamingCusum::new(cfg),
            Err(DspError::InvalidParameter { .. })
        ));
    }
    let cfg = CusumConfig {
        ending: true,
        ..Default::default()
    };
    assert!(matches!(
        StreamingCusum::new(&cfg),
        Err(DspError::InvalidParameter { name: "ending", .. })
    ));
}

#[test]
fn non_finite_input_is_reported_and_not_consumed() {
    let cfg = CusumConfig::default();
    let x = [0.0f32, 1.0, f32::NAN, 2.0];
    assert!(matches!(
        cusum(&x, &cfg),
        Err(DspError::NonFinite { index: 2, .. })
    ));
    let mut s = StreamingCusum::new(&cfg).unwrap();
    let mut alarms = Vec::new();
    s.process(&[0.5f32, 0.25], &mut alarms).unwrap();
    let before = s.clone();
    assert!(matches!(
        s.process(&x, &mut alarms),
        Err(DspError::NonFinite { index: 2, .. })
    ));
    assert!(matches!(
        s.push(f64::INFINITY),
        Err(DspError::NonFinite { index: 0, .. })
    ));
    assert_eq!(s, before);
    let (mut gp, mut gn) = (vec![0.0; 3], vec![0.0; 4]);
    assert!(matches!(
        s.process_with_sums(&[1.0f32; 4], &mut gp, &mut gn, &mut alarms),
        Err(DspError::LengthMismatch {
            name: "gp",
            expected: 4,
            got: 3
        })
    ));
    assert_eq!(s, before);
}

#[test]
fn serde_round_trip() {
    let cfg = CusumConfig {
        threshold: 0.3,
        drift: 0.01,
        ending: true,
    };
    let text = serde_json::to_string(&cfg).unwrap();
    assert_eq!(serde_json::from_str::<CusumConfig>(&text).unwrap(), cfg);
    assert_eq!(
        serde_json::from_str::<CusumConfig>("{}").unwrap(),
        CusumConfig::default()
    );
    assert!(serde_json::from_str::<CusumConfig>(r#"{"treshold":1}"#).is_err());
    let r = cusum(&[0.0f32, 3.0, 3.0, 0.0], &cfg).unwrap();
    let back: lsw_dsp::cusum::CusumResult =
        serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
    assert_eq!(back, r);
}

fn streaming_run(
    x: &[f32],
    cfg: &CusumConfig,
    cuts: &[usize],
) -> (Vec<CusumAlarm>, Vec<f64>, Vec<f64>) {
    let mut s = StreamingCusum::new(cfg).unwrap();
    let mut alarms = Vec::new();
    let (mut gp, mut gn) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    let mut at = 0;
    for &c in cuts.iter().chain(std::iter::once(&x.len())) {
        let c = c.clamp(at, x.len());
        s.process_with_sums(&x[at..c], &mut gp[at..c], &mut gn[at..c], &mut alarms)
            .unwrap();
        at = c;
    }
    assert_eq!(s.samples_seen(), x.len());
    (alarms, gp, gn)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn streaming_equals_batch_for_any_split(
        x in prop::collection::vec(-5.0f32..5.0, 0..400),
        mut cuts in prop::collection::vec(0usize..400, 0..6),
        threshold in 0.0f64..6.0,
        drift in 0.0f64..1.0,
    ) {
        cuts.sort_unstable();
        let cfg = CusumConfig { threshold, drift, ending: false };
        let batch = cusum(&x, &cfg).unwrap();
        let (alarms, gp, gn) = streaming_run(&x, &cfg, &cuts);
        prop_assert_eq!(&alarms, &batch.alarms);
        prop_assert_eq!(gp, batch.gp);
        prop_assert_eq!(gn, batch.gn);
        // push, one sample at a time, and reset
        let mut s = StreamingCusum::new(&cfg).unwrap();
        s.push(1.0).unwrap();
        s.reset();
        let pushed: Vec<CusumAlarm> = x.iter().filter_map(|&v| s.push(v.into()).unwrap()).collect();
        prop_assert_eq!(pushed, batch.alarms);
    }

    #[test]
    fn never_panics(
        x in prop::collection::vec(prop_oneof![
            8 => -1e6f32..1e6,
            1 => Just(f32::NAN),
            1 => Just(f32::INFINITY),
            1 => Just(f32::NEG_INFINITY),
            1 => Just(f32::MAX),
        ], 0..200),
        threshold in prop_oneof![Just(-1.0f64), 0.0f64..10.0, Just(f64::NAN)],
        drift in prop_oneof![Just(-1.0f64), 0.0f64..2.0],
        ending in any::<bool>(),
    ) {
        let cfg = CusumConfig { threshold, drift, ending };
        match cusum(&x, &cfg) {
            Ok(r) => {
                prop_assert!(x.iter().all(|v| v.is_finite()));
                prop_assert_eq!(r.gp.len(), x.len());
                for a in &r.alarms {
                    prop_assert!(a.start <= a.alarm && a.alarm < x.len());
                    if let Some(e) = a.end {
                        prop_assert!(e >= a.start && e < x.len());
                    }
                }
            }
            Err(DspError::NonFinite { index, .. }) => prop_assert!(!x[index].is_finite()),
            Err(DspError::InvalidParameter { .. }) => prop_assert!(cfg.validate().is_err()),
            Err(e) => prop_assert!(false, "unexpected {e}"),
        }
    }
}
