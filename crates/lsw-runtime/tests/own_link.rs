//! The pipeline's second input, the arm's own-link clearance: a model with own-link
//! channels scores through the pipeline exactly as the batch path does with the same
//! clearance on the documented time base; without its clearance it is refused; a
//! failing joint source stops the robot; the recorded and live sources give the
//! closed-form clearance.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use lsw_hw::{
    ErrorType, HwError, JointStateSource, JointTrack, MemoryRecorder, SelfModel, StopKind,
};
use lsw_nn::{CnnModel, Device, Feature, FeatureSeries, Normalisation};
use lsw_runtime::{
    offline, CallbackSink, LiveOwn, Model, OwnClearance, OwnTrack, Pipeline, PipelineConfig,
    RuntimeError, StopCommand,
};

mod common;

use common::{CARRIER, FS};

/// A one-joint "arm" whose own link is `0.02 + 0.05 |q|` m away.
#[derive(Debug)]
struct Linear;

impl SelfModel for Linear {
    fn joint_count(&self) -> usize {
        1
    }
    fn clearance_m(&self, q: &[f64]) -> f64 {
        0.02 + 0.05 * q[0].abs()
    }
}

/// The joint swinging as `q(t) = sin(2 pi 0.7 t)`, logged at 100 Hz for `dur` s.
fn swing(dur: f64) -> JointTrack {
    let times: Vec<f64> = (0..=(dur * 100.0) as usize)
        .map(|i| i as f64 / 100.0)
        .collect();
    let q = times
        .iter()
        .map(|t| (std::f64::consts::TAU * 0.7 * t).sin())
        .collect();
    JointTrack::new(vec!["j1".into()], times, q).unwrap()
}

fn own_model() -> Model {
    common::tiny_model_of(
        vec![
            Feature::Envelope,
            Feature::ContextPhase,
            Feature::OwnProximity,
            Feature::OwnFringeCos,
            Feature::OwnFringeSin,
        ],
        Normalisation::CarrierRelative,
        0.5,
        5,
    )
}

#[test]
fn the_recorded_clearance_is_the_model_of_the_joints_interpolated() {
    let tr = swing(2.0);
    let mut own = OwnTrack::new(&tr, &Linear).unwrap();
    for (i, &t) in tr.times_s().iter().enumerate() {
        let q = (std::f64::consts::TAU * 0.7 * t).sin();
        assert!((own.clearance_m()[i] - (0.02 + 0.05 * q.abs())).abs() < 1e-15);
    }
    // between rows: linear; outside: held; times asked for out of order too
    for &t in &[1.234, 0.5, 0.005, 1.999, 0.3333] {
        let i = (t * 100.0_f64).floor() as usize;
        let (a, b) = (own.clearance_m()[i], own.clearance_m()[i + 1]);
        let w = (t - tr.times_s()[i]) / 0.01;
        assert!((own.at(t) - (a + w * (b - a))).abs() < 1e-12, "t {t}");
    }
    assert_eq!(own.at(-1.0), own.clearance_m()[0]);
    assert_eq!(own.at(5.0), *own.clearance_m().last().unwrap());
    let mut buf = [0.0; 4];
    own.fill(-2, 100, &mut buf).unwrap();
    assert_eq!(buf[..3], [own.clearance_m()[0]; 3]);
    assert!((buf[3] - own.clearance_m()[1]).abs() < 1e-15);
    // a model of another arm is refused
    struct Two;
    impl SelfModel for Two {
        fn joint_count(&self) -> usize {
            2
        }
        fn clearance_m(&self, _: &[f64]) -> f64 {
            0.1
        }
    }
    assert!(matches!(
        OwnTrack::new(&tr, &Two),
        Err(RuntimeError::InvalidParameter { .. })
    ));
}

#[test]
fn a_model_with_own_link_inputs_scores_as_the_batch_path_does() {
    let model = own_model();
    let n = FS as usize * 2;
    let x = common::signal::wobbling_carrier(n, 3, FS, CARRIER);
    let tr = swing(2.0);
    // without its clearance the pipeline refuses the model
    let rec = MemoryRecorder::new(x.clone(), FS, 500).unwrap();
    assert!(matches!(
        Pipeline::new(
            rec,
            &model,
            &PipelineConfig::default(),
            lsw_runtime::NullSink
        ),
        Err(RuntimeError::Model { .. })
    ));
    let cfg = PipelineConfig {
        block_len: 500,
        ..PipelineConfig::default()
    };
    let own = OwnTrack::new(&tr, &Linear).unwrap();
    let run =
        offline::run_samples_with_own(x.clone(), FS, &model, &cfg, Box::new(own.clone())).unwrap();
    // the batch path: front-end output k is input sample k + warm-up, at (k + warm-up) / FS s
    let z = lsw_dsp::frontend::FrontEnd::analytic(model.front_end(), &x).unwrap();
    let warmup = (0.005 * f64::from(FS)).round() as usize;
    let mut o = own;
    let d: Vec<f64> = (0..z.len())
        .map(|k| o.at((k + warmup) as f64 / f64::from(FS)))
        .collect();
    let c = model.config();
    let series = FeatureSeries::from_analytic_and_own(c, &z, &d).unwrap();
    let ends = series.window_ends(c, c.window);
    let cnn = CnnModel::from_weights(model.weights(), &Device::Cpu).unwrap();
    let want = cnn.score_series(&series, &ends, 16).unwrap();
    assert_eq!(run.windows.len(), want.len());
    assert!(!want.is_empty());
    for (j, (w, p)) in run.windows.iter().zip(&want).enumerate() {
        assert!((w.score - p).abs() < 1e-5, "window {j}: {} vs {p}", w.score);
    }
    // the clearance matters: another arm pose gives other scores
    let far = JointTrack::new(vec!["j1".into()], vec![0.0], vec![1.0]).unwrap();
    let other = offline::run_samples_with_own(
        x,
        FS,
        &model,
        &cfg,
        Box::new(OwnTrack::new(&far, &Linear).unwrap()),
    )
    .unwrap();
    let moved = run
        .windows
        .iter()
        .zip(&other.windows)
        .filter(|(a, b)| (a.score - b.score).abs() > 1e-4)
        .count();
    assert!(moved > 0, "the own-link channels did not reach the network");
}

/// A joint source that fails after `ok` reads.
#[derive(Debug)]
struct Failing {
    ok: usize,
}

impl ErrorType for Failing {
    type Error = HwError;
}

impl JointStateSource for Failing {
    fn joint_count(&self) -> usize {
        1
    }
    fn read_joints(&mut self, out: &mut [f64]) -> Result<std::time::Duration, HwError> {
        if self.ok == 0 {
            return Err(HwError::Disconnected {
                detail: "joint states".into(),
            });
        }
        self.ok -= 1;
        out[0] = 0.5;
        Ok(std::time::Duration::ZERO)
    }
}

#[test]
fn a_live_joint_source_is_held_per_block_and_its_loss_stops_the_robot() {
    let mut live = LiveOwn::new(Failing { ok: 1 }, Linear).unwrap();
    let mut buf = [0.0; 8];
    live.fill(0, FS, &mut buf).unwrap();
    assert!(buf.iter().all(|&d| (d - 0.045).abs() < 1e-15));
    assert!(live.fill(8, FS, &mut buf).is_err());
    assert!(LiveOwn::new(Failing { ok: 1 }, {
        struct Two;
        impl SelfModel for Two {
            fn joint_count(&self) -> usize {
                2
            }
            fn clearance_m(&self, _: &[f64]) -> f64 {
                0.1
            }
        }
        Two
    })
    .is_err());

    // in the pipeline: the robot hears a processing-fault stop, then the error
    let model = own_model();
    let x = common::signal::wobbling_carrier(FS as usize * 2, 4, FS, CARRIER);
    let rec = MemoryRecorder::new(x, FS, 500).unwrap();
    let stops = std::cell::RefCell::new(Vec::new());
    let sink = CallbackSink(|cmd: StopCommand<'_>| {
        if let StopCommand::Stop { reason, .. } = cmd {
            stops
                .borrow_mut()
                .push((reason.kind, reason.message.to_string()));
        }
    });
    let live = LiveOwn::new(Failing { ok: 3 }, Linear).unwrap();
    let mut p = Pipeline::with_own(
        rec,
        &model,
        &PipelineConfig {
            block_len: 500,
            ..PipelineConfig::default()
        },
        sink,
        Box::new(live),
    )
    .unwrap();
    let err = p.run(&mut |_| {}).unwrap_err();
    assert!(err.to_string().contains("joint state"), "{err}");
    drop(p);
    assert!(
        stops
            .borrow()
            .iter()
            .any(|(k, m)| *k == StopKind::Fault && m.contains("processing")),
        "{:?}",
        stops.borrow()
    );
}

#[test]
fn a_guarded_detector_decides_by_each_windows_own_link_clearance() {
    let model = common::tiny_model(0.5, 3);
    let x = common::signal::wobbling_carrier(FS as usize * 2, 5, FS, CARRIER);
    let tr = swing(2.0); // the own link between 2 and 7 cm
    let guard = lsw_detect::OwnGuard {
        clearance_m: 0.04,
        threshold: 0.9,
    };
    let cfg = PipelineConfig {
        block_len: 500,
        detector: Some(lsw_detect::DetectorConfig {
            threshold: 0.3,
            own_guard: Some(guard),
            ..model.detector().detector.clone()
        }),
        ..PipelineConfig::default()
    };
    // without the clearance the pipeline refuses a guarded detector
    let rec = MemoryRecorder::new(x.clone(), FS, 500).unwrap();
    let refused = Pipeline::new(rec, &model, &cfg, lsw_runtime::NullSink).unwrap_err();
    assert!(refused.to_string().contains("own-link guard"), "{refused}");

    let mut own = OwnTrack::new(&tr, &Linear).unwrap();
    let run = offline::run_samples_with_own(x, FS, &model, &cfg, Box::new(own.clone())).unwrap();
    assert!(run.windows.len() > 100);
    // every window's clearance: the least of the track over the window's samples
    for w in &run.windows {
        let least = (w.start_sample..w.end.sample)
            .map(|s| own.at(s as f64 / f64::from(FS)))
            .fold(f64::INFINITY, f64::min);
        assert_eq!(w.clearance_m, Some(least), "window {}", w.index);
    }
    assert_eq!(run.clearances().unwrap().len(), run.windows.len());
    // every decision at the guard's threshold exactly when one of its 30 windows saw
    // the own link within 4 cm
    let (mut near, mut far) = (0, 0);
    for d in &run.decisions {
        let j = usize::try_from(d.window).unwrap();
        let within = run.windows[j + 1 - 30..=j]
            .iter()
            .any(|w| w.clearance_m.unwrap() < guard.clearance_m);
        let want = if within { guard.threshold } else { 0.3 };
        assert_eq!(d.threshold, want, "decision {}", d.index);
        assert_eq!(d.positive, d.mean >= d.threshold);
        if within {
            near += 1;
        } else {
            far += 1;
        }
    }
    assert!(near > 0 && far > 0, "near {near}, far {far}");
    // any block length gives the same windows, clearances and decisions
    for block_len in [97, 4096] {
        let other = offline::run_samples_with_own(
            common::signal::wobbling_carrier(FS as usize * 2, 5, FS, CARRIER),
            FS,
            &model,
            &PipelineConfig {
                block_len,
                ..cfg.clone()
            },
            Box::new(OwnTrack::new(&tr, &Linear).unwrap()),
        )
        .unwrap();
        assert_eq!(other.windows, run.windows, "block {block_len}");
        assert_eq!(other.decisions, run.decisions, "block {block_len}");
    }
    // without the own-link input a run reports no clearance
    let plain = offline::run_samples(
        common::signal::wobbling_carrier(FS as usize, 5, FS, CARRIER),
        FS,
        &model,
        &PipelineConfig {
            block_len: 500,
            ..PipelineConfig::default()
        },
    )
    .unwrap();
    assert!(plain.clearances().is_none());
    assert!(plain.windows.iter().all(|w| w.clearance_m.is_none()));
}
