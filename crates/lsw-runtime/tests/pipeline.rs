//! The pipeline against independent paths: the batch front end + feature series +
//! CNN (streaming = batch), lsw-detect's offline detector (decisions), the time-base
//! arithmetic, block-split invariance (proptest), and faults and bad input.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::convert::Infallible;
use std::sync::Arc;

use lsw_core::ErrorKind;
use lsw_detect::DetectorConfig;
use lsw_hw::{BlockInfo, ErrorType, Fault as HwFault, MemoryRecorder, Recorder};
use lsw_nn::checkpoint::TrainingMeta;
use lsw_nn::{CnnModel, Device, FeatureSeries};
use lsw_runtime::{
    offline, CallbackSink, DetectorInfo, EventKind, Fault, ManualClock, Model, NullSink, Output,
    Pipeline, PipelineConfig, Precision, Reason, RuntimeError, State, StopCommand,
};
use proptest::prelude::*;

mod common;

use common::{tiny_model, CARRIER, FS};

/// The shared test signal at the tests' rate and carrier.
fn signal(n: usize, seed: u64) -> Vec<f32> {
    common::signal::wobbling_carrier(n, seed, FS, CARRIER)
}

fn config(block_len: usize) -> PipelineConfig {
    PipelineConfig {
        block_len,
        ..PipelineConfig::default()
    }
}

#[test]
fn scores_equal_the_batch_path_on_the_documented_time_base() {
    let model = tiny_model(0.5, 3);
    let x = signal(FS as usize * 2, 1);
    let run = offline::run_samples(x.clone(), FS, &model, &config(500)).unwrap();
    // Independent path: the whole-recording front end, the feature series, batch scoring.
    let z = lsw_dsp::frontend::FrontEnd::analytic(model.front_end(), &x).unwrap();
    let cfg = model.config();
    let series = FeatureSeries::from_analytic(cfg, &z).unwrap();
    let ends = series.window_ends(cfg, cfg.window);
    let cnn = CnnModel::from_weights(model.weights(), &Device::Cpu).unwrap();
    let want = cnn.score_series(&series, &ends, 16).unwrap();
    assert_eq!(run.windows.len(), want.len());
    let warmup = (0.005 * f64::from(FS)).round() as u64;
    for (j, (w, p)) in run.windows.iter().zip(&want).enumerate() {
        assert!((w.score - p).abs() < 1e-5, "window {j}: {} vs {p}", w.score);
        assert_eq!(w.index, j as u64);
        // output k of the aligned front end is input sample k + warmup
        assert_eq!(w.end.sample, warmup + ends[j] as u64);
        assert_eq!(w.start_sample, w.end.sample - 96);
        assert!((w.end.seconds() - w.end.sample as f64 / f64::from(FS)).abs() < 1e-12);
    }
    assert_eq!(run.first_window_start, (warmup + 960 - 96) as i64);
    assert_eq!(run.stats.samples, x.len() as u64);
}

#[test]
fn decisions_equal_the_offline_detector() {
    let model = tiny_model(0.5, 4);
    let run = offline::run_samples(signal(FS as usize * 3, 2), FS, &model, &config(960)).unwrap();
    let (decisions, _) =
        lsw_detect::run_mean_detector(&model.detector().detector, &run.scores()).unwrap();
    assert_eq!(run.decisions.len(), decisions.len());
    assert!(!decisions.is_empty());
    for (got, want) in run.decisions.iter().zip(&decisions) {
        assert_eq!(got.mean, want.mean, "bit-identical means");
        assert_eq!(got.positive, want.positive);
        assert_eq!(got.window + 1, want.index);
        let w = &run.windows[got.window as usize];
        assert_eq!(got.end, w.end);
        assert_eq!(got.start_sample, w.end.sample - 30 * 96);
    }
}

#[test]
fn the_first_decision_leaves_the_starting_state() {
    // threshold 0: every decision is positive, so the first one stops for an obstacle
    let run = offline::run_samples(
        signal(FS as usize, 3),
        FS,
        &tiny_model(0.0, 5),
        &config(960),
    )
    .unwrap();
    assert_eq!(run.events.len(), 1);
    assert_eq!(run.events[0].kind, EventKind::Stop);
    assert_eq!(run.events[0].reason, Reason::Obstacle);
    assert_eq!(run.events[0].decision.unwrap().index, 0);
    // threshold 1: no score reaches it, so the first decision clears
    let run = offline::run_samples(
        signal(FS as usize, 3),
        FS,
        &tiny_model(1.0, 5),
        &config(960),
    )
    .unwrap();
    assert_eq!(run.events.len(), 1);
    assert_eq!(run.events[0].kind, EventKind::Clear);
    let d = run.events[0].decision.unwrap();
    // the first decision: 30 windows after the first window's end
    assert_eq!(d.window, 29);
    assert_eq!(run.events[0].at, run.windows[29].end);
}

#[test]
fn the_sink_hears_the_state_after_every_block() {
    let model = tiny_model(1.0, 6);
    let x = signal(FS as usize, 4);
    let rec = MemoryRecorder::new(x, FS, 480).unwrap();
    let mut heard: Vec<(bool, String, std::time::Duration)> = Vec::new();
    let sink = CallbackSink(|c: StopCommand<'_>| match c {
        StopCommand::Stop { reason, at } => heard.push((true, reason.message.to_string(), at)),
        StopCommand::Clear { at } => heard.push((false, String::new(), at)),
    });
    let mut p = Pipeline::new(rec, &model, &config(480), sink)
        .unwrap()
        .with_clock(ManualClock::new());
    let mut clear_at = None;
    let stats = p
        .run(&mut |o| {
            if let Output::Event(e) = o {
                clear_at = Some(e.at);
            }
        })
        .unwrap();
    drop(p);
    assert_eq!(heard.len() as u64, stats.blocks);
    let clear_at = clear_at.unwrap().duration();
    for (i, (stop, reason, at)) in heard.iter().enumerate() {
        assert_eq!(*at, BlockInfo::clock_time(480 * (i as u64 + 1), FS));
        if *at < clear_at {
            assert!(*stop && reason == "starting", "block {i}");
        } else {
            assert!(!stop, "block {i} after the clear");
        }
    }
}

#[test]
fn a_lost_device_stops_the_sink_and_returns_the_error() {
    let model = tiny_model(1.0, 7);
    let rec = MemoryRecorder::new(signal(FS as usize, 5), FS, 960)
        .unwrap()
        .with_fault(3, HwFault::Fail(ErrorKind::Disconnected))
        .unwrap();
    let mut last: Option<String> = None;
    let sink = CallbackSink(|c: StopCommand<'_>| {
        last = match c {
            StopCommand::Stop { reason, .. } => Some(reason.message.to_string()),
            StopCommand::Clear { .. } => None,
        }
    });
    let mut p = Pipeline::new(rec, &model, &config(960), sink)
        .unwrap()
        .with_clock(ManualClock::new());
    let mut events = Vec::new();
    let err = p
        .run(&mut |o| {
            if let Output::Event(e) = o {
                events.push(*e);
            }
        })
        .unwrap_err();
    assert_eq!(p.state(), State::Stop(Reason::Fault(Fault::Disconnect)));
    drop(p);
    assert_eq!(last.as_deref(), Some("fault:disconnect"));
    assert_eq!(events.last().unwrap().reason.as_str(), "fault:disconnect");
    assert!(matches!(err, RuntimeError::Recorder { .. }));
}

#[test]
fn dropped_samples_are_a_latched_fault_and_the_gap_is_bridged() {
    let model = tiny_model(1.0, 7);
    let x = signal(FS as usize * 3, 5);
    let rec = MemoryRecorder::new(x.clone(), FS, 960)
        .unwrap()
        .with_fault(3, HwFault::Drop(100))
        .unwrap();
    let mut p = Pipeline::new(rec, &model, &config(960), NullSink)
        .unwrap()
        .with_clock(ManualClock::new());
    let mut events = Vec::new();
    let mut windows = 0u64;
    let stats = p
        .run(&mut |o| match o {
            Output::Event(e) => events.push(*e),
            Output::Window(_) => windows += 1,
            Output::Decision(_) => {}
        })
        .unwrap();
    assert_eq!(stats.dropped, 100);
    // the time base counts the lost samples: as many windows as without the loss
    let whole = offline::run_samples(x, FS, &model, &config(960)).unwrap();
    assert_eq!(windows, whole.windows.len() as u64);
    let stop = events
        .iter()
        .find(|e| e.reason == Reason::Fault(Fault::DroppedBlocks))
        .expect("a dropped-blocks stop");
    assert_eq!(stop.kind, EventKind::Stop);
    assert_eq!(
        stop.at.sample,
        3 * 960 + 100,
        "at the first sample after the gap"
    );
    // latched: the clear comes after 0.5 s of healthy signal and a clean decision
    let clear = events
        .iter()
        .find(|e| e.kind == EventKind::Clear && e.at > stop.at)
        .expect("a clear after the fault");
    assert_eq!(clear.reason, Reason::Fault(Fault::DroppedBlocks));
    let hold = (0.5 * f64::from(FS)) as u64;
    assert!(clear.at.sample >= stop.at.sample + hold, "{clear:?}");
    let d = clear.decision.unwrap();
    assert!(
        d.start_sample + 96 >= 960 + stop.at.sample,
        "its input is after the gap"
    );
    // a gap longer than the bridge ends the stream
    let rec = MemoryRecorder::new(signal(FS as usize * 3, 5), FS, 960)
        .unwrap()
        .with_fault(3, HwFault::Drop(u64::from(FS) + 1))
        .unwrap();
    let mut p = Pipeline::new(rec, &model, &config(960), NullSink)
        .unwrap()
        .with_clock(ManualClock::new());
    let err = p.run(&mut |_| {}).unwrap_err();
    assert!(matches!(err, RuntimeError::Dropped { .. }), "{err}");
    assert_eq!(p.state(), State::Stop(Reason::Fault(Fault::DroppedBlocks)));
}

/// A recorder that delivers a NaN in its third block.
struct NanRecorder(u64, Vec<f32>);
impl ErrorType for NanRecorder {
    type Error = Infallible;
}
impl Recorder for NanRecorder {
    fn sample_rate(&self) -> u32 {
        FS
    }
    fn read(&mut self, buf: &mut [f32]) -> Result<BlockInfo, Infallible> {
        let seq = self.0;
        self.0 += 1;
        let first = seq as usize * buf.len();
        if first + buf.len() > self.1.len() {
            return Ok(BlockInfo {
                sample_rate: FS,
                sequence: seq,
                first_sample: first as u64,
                ..BlockInfo::default()
            });
        }
        buf.copy_from_slice(&self.1[first..first + buf.len()]);
        if seq == 2 {
            buf[7] = f32::NAN;
        }
        Ok(BlockInfo {
            sample_rate: FS,
            sequence: seq,
            first_sample: first as u64,
            len: buf.len(),
            timestamp: BlockInfo::clock_time(first as u64, FS),
            dropped: 0,
        })
    }
}

#[test]
fn non_finite_samples_are_a_latched_fault_and_are_zeroed() {
    let model = tiny_model(1.0, 8);
    let rec = NanRecorder(0, signal(FS as usize * 2, 3));
    let mut p = Pipeline::new(rec, &model, &config(100), NullSink)
        .unwrap()
        .with_clock(ManualClock::new());
    let mut events = Vec::new();
    let stats = p
        .run(&mut |o| {
            if let Output::Event(e) = o {
                events.push(*e);
            }
        })
        .unwrap();
    assert_eq!(stats.samples, u64::from(FS) * 2, "every sample is consumed");
    let stop = events
        .iter()
        .find(|e| e.reason == Reason::Fault(Fault::NonFinite))
        .unwrap();
    // sample 207 lies in the 48-sample check chunk [192, 240)
    assert_eq!(stop.at.sample, 240);
    assert_eq!(p.fault_counts().non_finite, 1);
}

#[test]
fn bad_input_is_a_clear_error() {
    let model = tiny_model(0.5, 9);
    // another sample rate than the model's
    let rec = MemoryRecorder::new(vec![0.0; 1000], 8000, 100).unwrap();
    let err = Pipeline::new(rec, &model, &config(100), NullSink).unwrap_err();
    assert!(
        matches!(err, RuntimeError::SampleRateMismatch { expected, got } if expected == 9600.0 && got == 8000.0)
    );
    // zero samples, and too few for one score: errors, not empty successes
    assert!(matches!(
        offline::run_samples(Vec::new(), FS, &model, &config(100)),
        Err(RuntimeError::Empty(_))
    ));
    let err = offline::run_samples(signal(900, 1), FS, &model, &config(100)).unwrap_err();
    assert!(matches!(err, RuntimeError::Empty(_)), "{err}");
    // bounds on the block and batch sizes
    for c in [
        config(0),
        config(10_000_000),
        PipelineConfig {
            max_batch: 0,
            ..config(10)
        },
    ] {
        let rec = MemoryRecorder::new(vec![0.0; 10], FS, 10).unwrap();
        assert!(matches!(
            Pipeline::new(rec, &model, &c, NullSink),
            Err(RuntimeError::InvalidParameter { .. })
        ));
    }
}

#[test]
fn model_folders_round_trip_and_bad_folders_are_refused() {
    let base = std::env::temp_dir().join(format!("lsw-runtime-model-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    std::fs::create_dir_all(&base).unwrap();
    let model = tiny_model(0.42, 10);
    let dir = base.join("m");
    model
        .save(
            &dir,
            &TrainingMeta::default(),
            Some(&serde_json::json!({"a": 1})),
        )
        .unwrap();
    let back = Model::load(&dir).unwrap();
    assert_eq!(back.detector(), model.detector());
    assert_eq!(back.front_end(), model.front_end());
    let x = signal(FS as usize, 6);
    let a = offline::run_samples(x.clone(), FS, &model, &config(960)).unwrap();
    let b = offline::run_samples(x, FS, &back, &config(960)).unwrap();
    assert_eq!(a.windows, b.windows);
    // saving again replaces the folder whole, and leaves no temporary folder behind
    tiny_model(0.7, 11)
        .save(&dir, &TrainingMeta::default(), None)
        .unwrap();
    assert_eq!(
        Model::load(&dir).unwrap().detector().detector.threshold,
        0.7
    );
    assert!(!dir.join("report.json").exists());
    let names: Vec<_> = std::fs::read_dir(&base)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
    // a folder that is not a model
    let other = base.join("other");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("notes.txt"), "x").unwrap();
    assert!(matches!(
        Model::load(&other),
        Err(RuntimeError::Model { .. })
    ));
    assert!(matches!(
        model.save(&other, &TrainingMeta::default(), None),
        Err(RuntimeError::Model { .. })
    ));
    assert!(other.join("notes.txt").exists());
    assert!(matches!(
        Model::load(&base.join("missing")),
        Err(RuntimeError::Model { .. })
    ));
    // a checkpoint without a front end cannot be streamed
    let mut cfg = model.config().clone();
    cfg.front_end = None;
    let cnn = CnnModel::new(&cfg, 1, &Device::Cpu).unwrap();
    assert!(matches!(
        Model::new(cnn.weights().unwrap(), DetectorInfo::default()),
        Err(RuntimeError::Model { .. })
    ));
    // a detector window that is not the CNN's window
    let det = DetectorInfo {
        detector: DetectorConfig {
            window_s: 0.02,
            ..DetectorConfig::default()
        },
        ..DetectorInfo::default()
    };
    assert!(Model::new(model.weights().clone(), det).is_err());
    std::fs::remove_dir_all(&base).unwrap();
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, .. ProptestConfig::default() })]

    /// Any block length gives the same windows, decisions and events.
    #[test]
    fn any_block_split_gives_the_same_outputs(block in 1usize..3000, threshold in 0.3f64..0.7) {
        let model = tiny_model(threshold, 12);
        let x = signal(FS as usize * 2, 9);
        let reference = offline::run_samples(x.clone(), FS, &model, &config(960)).unwrap();
        let run = offline::run_samples(x, FS, &model, &config(block)).unwrap();
        prop_assert_eq!(run.windows.len(), reference.windows.len());
        for (a, b) in run.windows.iter().zip(&reference.windows) {
            prop_assert_eq!(a.end, b.end);
            prop_assert!((a.score - b.score).abs() < 1e-5);
        }
        prop_assert_eq!(run.decisions.len(), reference.decisions.len());
        for (a, b) in run.decisions.iter().zip(&reference.decisions) {
            prop_assert_eq!(a.end, b.end);
            prop_assert!((a.mean - b.mean).abs() < 1e-5);
        }
        let kinds = |r: &offline::RecordingRun| r.events.iter().map(|e| (e.kind, e.at)).collect::<Vec<_>>();
        prop_assert_eq!(kinds(&run), kinds(&reference));
    }
}

#[test]
fn shared_models_are_cheap_to_clone() {
    // One loaded model serves several pipelines (clones share the weights).
    let model = Arc::new(tiny_model(0.5, 13));
    let a = offline::run_samples(signal(FS as usize, 7), FS, &model, &config(960)).unwrap();
    let m2 = (*model).clone();
    let b = offline::run_samples(signal(FS as usize, 7), FS, &m2, &config(960)).unwrap();
    assert_eq!(a.windows, b.windows);
}

/// The int8 path: calibrated on one recording, the pipeline scores another with the same
/// windows and probabilities close to f32's; the calibration survives save and load;
/// without one, or with one of another network, int8 is refused.
#[test]
fn int8_pipeline_tracks_f32_and_its_calibration_round_trips() {
    let model = tiny_model(0.5, 3);
    let calib_rec = signal(FS as usize * 2, 7);
    let q = model
        .calibrate_int8([calib_rec.as_slice()], 1, 4096)
        .unwrap();
    assert!(q.windows() >= 1);
    let x = signal(FS as usize * 2, 1);
    let int8_cfg = PipelineConfig {
        precision: Precision::Int8,
        ..config(500)
    };
    // no calibration yet: refused with the reason
    let e = offline::run_samples(x.clone(), FS, &model, &int8_cfg).unwrap_err();
    assert!(e.to_string().contains("int8.json"), "{e}");
    let model = model.with_int8(q.clone()).unwrap();
    let f = offline::run_samples(x.clone(), FS, &model, &config(500)).unwrap();
    let i = offline::run_samples(x.clone(), FS, &model, &int8_cfg).unwrap();
    assert_eq!(f.windows.len(), i.windows.len());
    assert!(!f.windows.is_empty());
    for (a, b) in f.windows.iter().zip(&i.windows) {
        assert_eq!(a.end, b.end);
        assert!(
            (a.score - b.score).abs() < 0.05,
            "f32 {} int8 {}",
            a.score,
            b.score
        );
    }
    // saved and loaded with the model folder
    let dir = std::env::temp_dir().join(format!("lsw-rt-int8-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    model.save(&dir, &TrainingMeta::default(), None).unwrap();
    assert!(dir.join(lsw_runtime::INT8_FILE).is_file());
    let back = Model::load(&dir).unwrap();
    assert_eq!(back.int8(), Some(&q));
    let again = offline::run_samples(x.clone(), FS, &back, &int8_cfg).unwrap();
    assert_eq!(again.windows, i.windows);
    // a damaged int8.json makes the folder unreadable, with the file named
    std::fs::write(dir.join(lsw_runtime::INT8_FILE), "{\"version\": 1}").unwrap();
    let e = Model::load(&dir).unwrap_err().to_string();
    assert!(e.contains("int8.json"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
    // a calibration of another network is refused
    let other = CnnModel::new(
        &lsw_nn::CnnConfig {
            layers: 3,
            ..model.config().clone()
        },
        1,
        &Device::Cpu,
    )
    .unwrap();
    let other = Model::new(other.weights().unwrap(), model.detector().clone()).unwrap();
    assert!(other.with_int8(q).is_err());
    // nothing to calibrate on
    assert!(model.calibrate_int8([&x[..100]], 1, 16).is_err());
    assert!(model.calibrate_int8([x.as_slice()], 0, 16).is_err());
    assert!(model.calibrate_int8([x.as_slice()], 1, 0).is_err());
}
