//! The watchdog against closed-form signals: each fault stops within two check chunks
//! of its first sample with its own reason, stays stopped while it lasts, clears only
//! after the hold and a clean decision; calibration against a sine's known levels;
//! block-split invariance; the capture ring's overruns and stalls.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::convert::Infallible;
use std::time::Duration;

use lsw_dsp::frontend::FrontEndConfig;
use lsw_hw::{BlockInfo, ErrorType, MemoryRecorder, Recorder};
use lsw_runtime::inject::{FaultInjector, InjectedFault, Injection};
use lsw_runtime::{
    offline, spawn_capture, CaptureConfig, Event, EventKind, Fault, ManualClock, Model, NullSink,
    Output, Pipeline, PipelineConfig, Reason, WatchdogCalibrator, WatchdogConfig, ALL_FAULTS,
};
use proptest::prelude::*;

mod common;

use common::{CARRIER, FS};

/// 5 ms check chunks at 9.6 kHz.
const CHUNK: u64 = 48;

/// The tiny CNN with a detector that never fires (threshold 1.0): every stop is a
/// fault's.
fn tiny_model() -> Model {
    common::tiny_model(1.0, 1)
}

/// A 0.3-amplitude carrier with a slow wobble and noise of 0.005 RMS.
fn signal(n: usize, seed: u64) -> Vec<f32> {
    let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
    (0..n)
        .map(|i| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let noise = ((state >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.017;
            let t = i as f64 / f64::from(FS);
            let a = 0.3 * (1.0 + 0.1 * (std::f64::consts::TAU * 3.0 * t).sin());
            (a * (std::f64::consts::TAU * CARRIER * t).cos() + noise) as f32
        })
        .collect()
}

fn calibrated() -> WatchdogConfig {
    let fe = tiny_model().front_end().clone();
    let mut cal = WatchdogCalibrator::new(&fe, 0.005).unwrap();
    cal.add(&signal(FS as usize * 2, 99)).unwrap();
    cal.finish().unwrap().1
}

/// Runs a recording with one injected fault; returns every event.
fn run_injected(injection: Injection, block: usize, seed: u64) -> Vec<Event> {
    let model = tiny_model();
    let clock = ManualClock::new();
    let rec = MemoryRecorder::new(signal(FS as usize * 4, seed), FS, block).unwrap();
    let inj = FaultInjector::new(rec, injection, clock.clone(), seed);
    let sink = inj.sink(NullSink);
    let config = PipelineConfig {
        block_len: block,
        watchdog: Some(calibrated()),
        ..PipelineConfig::default()
    };
    let mut p = Pipeline::new(inj, &model, &config, sink)
        .unwrap()
        .with_clock(clock);
    let mut events = Vec::new();
    p.run(&mut |o| {
        if let Output::Event(e) = o {
            events.push(*e);
        }
    })
    .unwrap();
    events
}

fn all_kinds() -> Vec<InjectedFault> {
    vec![
        InjectedFault::CarrierLoss {
            factor: 60.0,
            noise_rms: 2e-4,
        },
        InjectedFault::Disconnect,
        InjectedFault::Clipping { gain: 8.0 },
        InjectedFault::NonFinite,
        InjectedFault::DcDrift { offset: 0.2 },
        InjectedFault::DroppedBlocks,
        InjectedFault::RepeatedBlock,
        InjectedFault::Stall {
            delay: Duration::from_millis(100),
        },
        InjectedFault::Deadline {
            delay: Duration::from_millis(80),
        },
    ]
}

#[test]
fn a_healthy_signal_raises_no_fault() {
    let events = run_injected(
        Injection {
            fault: InjectedFault::Disconnect,
            start: u64::MAX,
            len: 0,
        },
        96,
        3,
    );
    assert!(
        events.iter().all(|e| !matches!(e.reason, Reason::Fault(_))),
        "{events:?}"
    );
    assert_eq!(events.len(), 1, "one clear after the first decision");
}

#[test]
fn every_fault_stops_in_time_stays_stopped_and_clears_after_the_hold() {
    for (k, fault) in all_kinds().into_iter().enumerate() {
        for start in [10_000u64, 13_337, 20_001] {
            let len = 2_400; // 0.25 s
            let inj = Injection { fault, start, len };
            let events = run_injected(inj, 96, k as u64 + start);
            let want = Reason::Fault(fault.expected());
            let stop = events
                .iter()
                .find(|e| e.kind == EventKind::Stop && matches!(e.reason, Reason::Fault(_)))
                .unwrap_or_else(|| panic!("{fault:?} at {start}: no fault stop in {events:?}"));
            assert_eq!(stop.reason, want, "{fault:?} at {start}");
            // within two chunks (plus a block for the block-level faults) of the first
            // faulty sample; lost blocks are known when the first block after them comes
            let first = if fault == InjectedFault::DroppedBlocks {
                inj.end().div_ceil(96) * 96
            } else {
                start
            };
            let bound = first + 2 * CHUNK + 96;
            assert!(
                stop.at.sample >= start && stop.at.sample <= bound,
                "{fault:?} at {start}: stop at {}",
                stop.at.sample
            );
            assert!(stop.at.sample <= first + (0.05 * f64::from(FS)) as u64);
            // no clear while it lasts, nor within the hold after it
            let hold = (0.5 * f64::from(FS)) as u64;
            let clear = events
                .iter()
                .find(|e| e.kind == EventKind::Clear && e.at > stop.at)
                .unwrap_or_else(|| panic!("{fault:?}: never cleared: {events:?}"));
            assert!(
                clear.at.sample >= inj.end().min(stop.at.sample + len) + hold
                    || clear.at.sample >= stop.at.sample + hold,
                "{fault:?} at {start}: cleared at {} (stop {})",
                clear.at.sample,
                stop.at.sample
            );
            assert!(clear.at.sample >= stop.at.sample + hold);
            assert_eq!(clear.reason, want);
        }
    }
}

#[test]
fn the_calibration_matches_a_sines_known_levels() {
    // A sine of amplitude A: |z| = A exactly (after the warm-up), the raw standard
    // deviation is A/sqrt(2), the mean 0.
    let fe = FrontEndConfig::for_signal(f64::from(FS), CARRIER);
    let a = 0.2;
    let x: Vec<f32> = (0..FS as usize)
        .map(|i| (a * (std::f64::consts::TAU * CARRIER * i as f64 / f64::from(FS)).sin()) as f32)
        .collect();
    let mut cal = WatchdogCalibrator::new(&fe, 0.005).unwrap();
    cal.add(&x).unwrap();
    let (stats, cfg) = cal.finish().unwrap();
    assert!((stats.carrier_rms_min - a).abs() < 0.01 * a, "{stats:?}");
    assert!((stats.carrier_rms_max - a).abs() < 0.01 * a, "{stats:?}");
    assert!(
        (stats.raw_std_min - a / 2f64.sqrt()).abs() < 0.01 * a,
        "{stats:?}"
    );
    assert!(stats.dc_mean.abs() < 1e-3);
    assert!((cfg.carrier_min_rms - stats.carrier_rms_min / 4.0).abs() < 1e-12);
    assert!((cfg.carrier_max_rms - stats.carrier_rms_max * 4.0).abs() < 1e-12);
    assert!((cfg.disconnect_rms - stats.raw_std_min / 1000.0).abs() < 1e-12);
    // the mean of N samples of a sine is at most A / (N sin(w/2)) in magnitude
    let w = std::f64::consts::TAU * CARRIER / f64::from(FS);
    let bound = a / (CHUNK as f64 * (w / 2.0).sin());
    assert!(stats.dc_dev_max <= 2.0 * bound, "{stats:?}");
    assert_eq!(cfg.dc_max, (stats.dc_dev_max * 3.0).max(0.01));
    assert_eq!(cfg.clear_after_s, 0.5);
    // silence has no carrier: no usable thresholds
    let mut cal = WatchdogCalibrator::new(&fe, 0.005).unwrap();
    cal.add(&vec![0.0; FS as usize]).unwrap();
    assert!(cal.finish().is_err());
    assert!(WatchdogCalibrator::new(&fe, 0.005)
        .unwrap()
        .finish()
        .is_err());
}

#[test]
fn reasons_round_trip_and_configs_reject_bad_fields() {
    for f in ALL_FAULTS {
        let r = Reason::Fault(f);
        let s = serde_json::to_string(&r).unwrap();
        assert_eq!(s, format!("\"fault:{}\"", f.as_str()));
        assert_eq!(serde_json::from_str::<Reason>(&s).unwrap(), r);
    }
    assert!(serde_json::from_str::<Reason>("\"fault:gremlins\"").is_err());
    let good = WatchdogConfig::default();
    good.validate().unwrap();
    for bad in [
        WatchdogConfig {
            check_s: 0.0,
            ..good.clone()
        },
        WatchdogConfig {
            carrier_min_rms: f64::NAN,
            ..good.clone()
        },
        WatchdogConfig {
            carrier_max_rms: 1e-4,
            ..good.clone()
        },
        WatchdogConfig {
            clip_samples: 0,
            ..good.clone()
        },
        WatchdogConfig {
            stall_s: Some(-1.0),
            ..good.clone()
        },
        WatchdogConfig {
            clear_after_s: f64::INFINITY,
            ..good.clone()
        },
    ] {
        assert!(bad.validate().is_err(), "{bad:?}");
    }
    // unknown fields are refused, missing ones take the defaults
    assert!(serde_json::from_str::<WatchdogConfig>(r#"{"carrier_min": 1}"#).is_err());
    let c: WatchdogConfig = serde_json::from_str(r#"{"dc_max": 0.1}"#).unwrap();
    assert_eq!(c.dc_max, 0.1);
    assert_eq!(c.clear_after_s, 0.5);
}

#[test]
fn a_model_folder_keeps_its_calibrated_watchdog() {
    let dir = std::env::temp_dir().join(format!("lsw-watchdog-model-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = calibrated();
    let model = tiny_model().with_watchdog(cfg.clone()).unwrap();
    let meta = lsw_nn::checkpoint::TrainingMeta::default();
    model.save(&dir, &meta, None).unwrap();
    let back = Model::load(&dir).unwrap();
    assert_eq!(back.watchdog(), Some(&cfg));
    // a corrupt watchdog.json is refused, naming the file
    std::fs::write(dir.join(lsw_runtime::WATCHDOG_FILE), "{\"check_s\": -1}").unwrap();
    let err = Model::load(&dir).unwrap_err().to_string();
    assert!(err.contains("watchdog.json"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, .. ProptestConfig::default() })]

    /// The faults (and every other event) do not depend on how the stream is split.
    #[test]
    fn fault_events_do_not_depend_on_the_block_split(block in 1usize..1500, k in 0usize..5, start in 9_000u64..20_000) {
        let fault = all_kinds()[k];
        let inj = Injection { fault, start, len: 3_000 };
        let reference = run_injected(inj, 96, 5);
        let got = run_injected(inj, block, 5);
        let key = |v: &[Event]| v.iter().map(|e| (e.kind, e.reason, e.at)).collect::<Vec<_>>();
        prop_assert_eq!(key(&got), key(&reference));
    }
}

/// A recorder that pauses (really sleeps) before one block.
struct Sleepy {
    inner: MemoryRecorder,
    reads: u64,
    pause_at: u64,
    pause: Duration,
}
impl ErrorType for Sleepy {
    type Error = lsw_hw::HwError;
}
impl Recorder for Sleepy {
    fn sample_rate(&self) -> u32 {
        self.inner.sample_rate()
    }
    fn read(&mut self, buf: &mut [f32]) -> Result<BlockInfo, lsw_hw::HwError> {
        self.reads += 1;
        if self.reads == self.pause_at {
            std::thread::sleep(self.pause);
        }
        self.inner.read(buf)
    }
}

#[test]
fn the_capture_ring_turns_a_stalled_source_into_a_stall_stop() {
    let model = tiny_model();
    let inner = MemoryRecorder::new(signal(FS as usize * 2, 4), FS, 96).unwrap();
    let src = lsw_runtime::Paced::new(Sleepy {
        inner,
        reads: 0,
        pause_at: 120,
        pause: Duration::from_millis(500),
    });
    let cap = CaptureConfig {
        block_len: 96,
        ring_blocks: 200,
        read_timeout: Duration::from_millis(100),
    };
    let (ring, thread) = spawn_capture(src, &cap).unwrap();
    let config = PipelineConfig {
        block_len: 96,
        watchdog: Some(WatchdogConfig {
            deadline_s: None,
            stall_s: Some(0.1),
            ..calibrated()
        }),
        ..PipelineConfig::default()
    };
    let mut p = Pipeline::new(ring, &model, &config, NullSink).unwrap();
    let mut events = Vec::new();
    let mut missed = 0;
    loop {
        let step = p
            .step(&mut |o| {
                if let Output::Event(e) = o {
                    events.push(*e);
                }
            })
            .unwrap();
        match step {
            lsw_runtime::Step::End => break,
            lsw_runtime::Step::Missed => missed += 1,
            lsw_runtime::Step::Block(_) => {}
        }
    }
    let stats = thread.stop();
    assert_eq!(stats.overrun_blocks, 0);
    assert!(
        missed >= 1,
        "the 500 ms pause gives at least one 100 ms time-out"
    );
    // the stall stops at the stream position where the samples stopped coming
    assert!(
        events
            .iter()
            .any(|e| e.reason == Reason::Fault(Fault::Stall) && e.at.sample == 119 * 96),
        "no stall stop at the pause: {events:?}"
    );
    assert_eq!(p.stats().samples, u64::from(FS) * 2, "no sample lost");
}

/// A recorder as fast as memory, with blocks of 96.
struct Burst(MemoryRecorder);
impl ErrorType for Burst {
    type Error = Infallible;
}
impl Recorder for Burst {
    fn sample_rate(&self) -> u32 {
        FS
    }
    fn read(&mut self, buf: &mut [f32]) -> Result<BlockInfo, Infallible> {
        Ok(self.0.read(buf).unwrap())
    }
}

#[test]
fn ring_overruns_are_counted_and_become_dropped_block_faults() {
    let model = tiny_model();
    let src = Burst(MemoryRecorder::new(signal(FS as usize * 2, 6), FS, 96).unwrap());
    let cap = CaptureConfig {
        block_len: 96,
        ring_blocks: 50,
        read_timeout: Duration::from_secs(5),
    };
    let (ring, thread) = spawn_capture(src, &cap).unwrap();
    // the capture thread fills the ring (50 blocks) and overruns it with the other 150
    // before the pipeline reads a block
    std::thread::sleep(Duration::from_millis(300));
    let config = PipelineConfig {
        block_len: 96,
        watchdog: Some(calibrated().without_wall_clock()),
        ..PipelineConfig::default()
    };
    let mut p = Pipeline::new(ring, &model, &config, NullSink).unwrap();
    let mut events = Vec::new();
    let stats = p
        .run(&mut |o| {
            if let Output::Event(e) = o {
                events.push(*e);
            }
        })
        .unwrap();
    let cap = thread.stop();
    assert_eq!(cap.blocks, 50);
    assert_eq!(cap.overrun_blocks, 150);
    assert_eq!(cap.overrun_samples, 150 * 96);
    assert_eq!(stats.samples, 50 * 96);
    let stop = events
        .iter()
        .find(|e| matches!(e.reason, Reason::Fault(_)))
        .expect("a fault stop");
    assert_eq!(stop.reason, Reason::Fault(Fault::DroppedBlocks));
    assert_eq!(stop.at.sample, 50 * 96, "where the samples were lost");
    assert_eq!(p.fault_counts().dropped_blocks, 1);
}

#[test]
fn offline_runs_ignore_the_wall_clock() {
    // the same recording twice gives the same events, whatever the machine's load
    let model = tiny_model();
    let x = signal(FS as usize * 2, 8);
    let a = offline::run_samples(x.clone(), FS, &model, &PipelineConfig::default()).unwrap();
    let b = offline::run_samples(x, FS, &model, &PipelineConfig::default()).unwrap();
    assert_eq!(a.events, b.events);
    assert_eq!(a.stats.fault_stops, 0);
}

#[test]
fn the_heartbeat_carries_the_fault_reason_to_the_robot() {
    use lsw_runtime::{HeartbeatConfig, HeartbeatDatagram, HeartbeatState, UdpHeartbeat};
    // the robot side, raw: every datagram it receives
    let robot = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    robot
        .set_read_timeout(Some(Duration::from_millis(300)))
        .unwrap();
    let hb = UdpHeartbeat::new(&HeartbeatConfig {
        target: robot.local_addr().unwrap(),
        ..HeartbeatConfig::default()
    })
    .unwrap();
    let model = tiny_model();
    let clock = ManualClock::new();
    let rec = MemoryRecorder::new(signal(FS as usize * 3, 11), FS, 96).unwrap();
    let inj = Injection {
        fault: InjectedFault::Clipping { gain: 8.0 },
        start: 15_000,
        len: 2_000,
    };
    let injector = FaultInjector::new(rec, inj, clock.clone(), 11);
    let config = PipelineConfig {
        block_len: 96,
        watchdog: Some(calibrated()),
        ..PipelineConfig::default()
    };
    let sink = injector.sink(hb);
    let mut p = Pipeline::new(injector, &model, &config, sink)
        .unwrap()
        .with_clock(clock);
    let mut events = Vec::new();
    p.run(&mut |o| {
        if let Output::Event(e) = o {
            events.push((e.kind, e.reason.as_str().to_string()));
        }
    })
    .unwrap();
    let mut got = Vec::new();
    let mut buf = [0u8; 1024];
    while let Ok(n) = robot.recv(&mut buf) {
        got.push(HeartbeatDatagram::parse(&buf[..n]).unwrap());
    }
    // every change is sent at once: the robot hears the same stops and clears, with
    // the same reasons, in the same order
    let mut changes: Vec<(HeartbeatState, Option<String>)> = Vec::new();
    for d in &got {
        let c = (d.state, d.reason.clone());
        if changes.last() != Some(&c) {
            changes.push(c);
        }
    }
    let want: Vec<(HeartbeatState, Option<String>)> =
        std::iter::once((HeartbeatState::Stop, Some("starting".to_string())))
            .chain(events.iter().map(|(k, r)| match k {
                EventKind::Stop => (HeartbeatState::Stop, Some(r.clone())),
                EventKind::Clear => (HeartbeatState::Clear, None),
            }))
            .collect();
    assert_eq!(changes, want, "{events:?}");
    assert!(want.contains(&(HeartbeatState::Stop, Some("fault:clipping".into()))));
}
