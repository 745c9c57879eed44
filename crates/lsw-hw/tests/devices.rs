//! Memory devices, drivers, stop sinks, joint sources and error kinds.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::convert::Infallible;
use std::time::Duration;

use lsw_hw::{
    play, read_to_end, record, BlockInfo, BlockSink, DriverError, Error, ErrorType, Exciter, Fault,
    GapPolicy, HwError, JointReplay, JointStateSource, LineStopSink, MemoryExciter, MemoryRecorder,
    MemorySink, RecordEnd, RecordOptions, Recorder, StaticJoints, StopEvent, StopFlag, StopKind,
    StopLatch, StopLog, StopReason, StopSink, ToneConfig, ToneSource,
};

use lsw_core::ErrorKind;
use proptest::prelude::*;

fn ramp(n: usize) -> Vec<f32> {
    (0..n).map(|i| i as f32 / n as f32).collect()
}

#[test]
fn retry_semantics_by_kind() {
    use ErrorKind::*;
    for (k, retry) in [
        (Overrun, true),
        (Dropout, true),
        (Timeout, true),
        (Disconnected, false),
        (InvalidInput, false),
        (Io, false),
        (Unsupported, false),
        (Other, false),
    ] {
        assert_eq!(k.is_retryable(), retry, "{k}");
    }
    let e = HwError::Overrun { dropped: 5 };
    assert_eq!(e.kind(), Overrun);
    assert!(Error::is_retryable(&e));
    let e = HwError::Disconnected {
        detail: "unplugged".into(),
    };
    assert_eq!((e.kind(), e.is_retryable()), (Disconnected, false));
    assert_eq!(
        HwError::Timeout {
            after: Duration::from_millis(5)
        }
        .kind(),
        Timeout
    );
    assert_eq!(HwError::EndOfStream { what: "x" }.kind(), Disconnected);
    // Infallible is an Error: StopLog uses it
    fn kind_of<T: ErrorType>(_: &T) -> &'static str {
        std::any::type_name::<T::Error>()
    }
    assert!(kind_of(&StopLog::new()).contains("Infallible"));
    let d: DriverError<HwError, Infallible> = DriverError::Source(HwError::Timeout {
        after: Duration::ZERO,
    });
    assert_eq!(d.kind(), Timeout);
    assert!(d.to_string().contains("timeout"));
}

#[test]
fn memory_recorder_blocks_and_end() {
    let x = ramp(1_000);
    let mut rec = MemoryRecorder::new(x.clone(), 96_000, 256).unwrap();
    assert_eq!(rec.sample_rate(), 96_000);
    let mut buf = [0.0f32; 300];
    let a = rec.read(&mut buf).unwrap();
    assert_eq!(
        (a.len, a.first_sample, a.sequence, a.dropped),
        (256, 0, 0, 0)
    );
    assert_eq!(buf[..256], x[..256]);
    let b = rec.read(&mut buf[..100]).unwrap();
    assert_eq!((b.len, b.first_sample, b.sequence), (100, 256, 1));
    assert_eq!(b.timestamp, BlockInfo::clock_time(256, 96_000));
    assert_eq!(read_to_end(&mut rec, 77).unwrap(), x[356..]);
    assert!(rec.read(&mut buf).unwrap().is_end());
    rec.reset();
    assert_eq!(read_to_end(rec, 999).unwrap(), x);
    assert!(matches!(
        MemoryRecorder::new(vec![0.0, f32::NAN], 96_000, 4),
        Err(HwError::NonFinite { index: 1, .. })
    ));
    assert!(MemoryRecorder::new(vec![], 96_000, 0).is_err());
    assert!(MemoryRecorder::new(vec![], 0, 1).is_err());
    assert!(MemoryRecorder::new(vec![], 96_000, 1)
        .unwrap()
        .with_fault(0, Fault::Fail(ErrorKind::Io))
        .is_err());
}

#[test]
fn clock_time_is_exact_in_nanoseconds() {
    assert_eq!(
        BlockInfo::clock_time(96_000 * 3 + 48_000, 96_000),
        Duration::from_millis(3_500)
    );
    assert_eq!(BlockInfo::clock_time(1, 1_000), Duration::from_millis(1));
    assert_eq!(
        BlockInfo::clock_time(u64::MAX, u32::MAX).as_secs(),
        u64::MAX / u64::from(u32::MAX)
    );
}

#[test]
fn record_retries_transient_errors_and_zero_fills_drops() {
    let x = ramp(5_000);
    let rec = MemoryRecorder::new(x.clone(), 96_000, 500)
        .unwrap()
        .with_fault(2, Fault::Fail(ErrorKind::Overrun))
        .unwrap()
        .with_fault(3, Fault::Drop(120))
        .unwrap()
        .with_fault(5, Fault::Fail(ErrorKind::Timeout))
        .unwrap();
    let mut sink = MemorySink::new(96_000, GapPolicy::ZeroFill).unwrap();
    let stats = record(rec, &mut sink, &mut [0.0; 500], &RecordOptions::default()).unwrap();
    assert_eq!(stats.end, RecordEnd::EndOfStream);
    assert_eq!(stats.retried, 2);
    assert_eq!(stats.dropped, 120);
    assert_eq!(stats.samples, 5_000 - 120);
    // the time axis is intact: lost samples are zeros, the rest is in place
    let got = sink.samples();
    assert_eq!(got.len(), 5_000);
    assert_eq!(got[..1_000], x[..1_000]);
    assert!(got[1_000..1_120].iter().all(|&v| v == 0.0));
    assert_eq!(got[1_120..], x[1_120..]);
    // block infos chain: first_sample(b) = end(a) + dropped(b)
    for w in sink.blocks().windows(2) {
        assert_eq!(w[1].first_sample, w[0].end_sample() + w[1].dropped);
        assert_eq!(w[1].sequence, w[0].sequence + 1);
    }
}

#[test]
fn record_stops_on_disconnect_and_on_too_many_retries() {
    let rec = MemoryRecorder::new(ramp(5_000), 96_000, 500)
        .unwrap()
        .with_fault(3, Fault::Fail(ErrorKind::Disconnected))
        .unwrap();
    let mut sink = MemorySink::new(96_000, GapPolicy::Skip).unwrap();
    let err = record(rec, &mut sink, &mut [0.0; 500], &RecordOptions::default()).unwrap_err();
    assert!(
        matches!(err, DriverError::Source(HwError::Disconnected { .. })),
        "{err:?}"
    );
    assert_eq!(err.kind(), ErrorKind::Disconnected);
    assert_eq!(sink.samples().len(), 1_500);

    let mut rec = MemoryRecorder::new(ramp(5_000), 96_000, 500).unwrap();
    for call in 0..4 {
        rec = rec
            .with_fault(call, Fault::Fail(ErrorKind::Timeout))
            .unwrap();
    }
    let opts = RecordOptions {
        max_consecutive_retries: 3,
        ..RecordOptions::default()
    };
    let err = record(
        rec,
        MemorySink::new(96_000, GapPolicy::Skip).unwrap(),
        &mut [0.0; 64],
        &opts,
    )
    .unwrap_err();
    assert!(matches!(err, DriverError::Source(HwError::Timeout { .. })));
}

#[test]
fn record_cuts_at_the_duration() {
    let x = ramp(9_600);
    let rec = MemoryRecorder::new(x.clone(), 96_000, 700).unwrap();
    let mut sink = MemorySink::new(96_000, GapPolicy::ZeroFill).unwrap();
    let opts = RecordOptions {
        duration: Some(Duration::from_millis(25)),
        ..RecordOptions::default()
    };
    let stats = record(rec, &mut sink, &mut [0.0; 1_000], &opts).unwrap();
    assert_eq!(stats.end, RecordEnd::Duration);
    assert_eq!(sink.samples(), &x[..2_400]);
    assert!(matches!(
        record(
            MemoryRecorder::new(x, 96_000, 7).unwrap(),
            MemorySink::new(48_000, GapPolicy::Skip).unwrap(),
            &mut [0.0; 10],
            &RecordOptions::default()
        ),
        Err(DriverError::Sink(HwError::SampleRateMismatch {
            expected: 48_000,
            got: 96_000
        }))
    ));
    assert!(matches!(
        record(
            MemoryRecorder::new(vec![], 96_000, 7).unwrap(),
            MemorySink::new(96_000, GapPolicy::Skip).unwrap(),
            &mut [],
            &RecordOptions::default()
        ),
        Err(DriverError::EmptyBuffer)
    ));
}

#[test]
fn play_is_phase_continuous_across_calls() {
    let mut dac = MemoryExciter::new(96_000).unwrap();
    let mut tone = ToneSource::new(&ToneConfig::default()).unwrap();
    let mut scratch = [0.0f32; 333];
    for n in [1_000u64, 1, 0, 4_321] {
        play(&mut dac, &mut tone, n, &mut scratch).unwrap();
    }
    let got = dac.samples();
    assert_eq!(got.len(), 5_322);
    for (n, &y) in got.iter().enumerate() {
        let want = (std::f64::consts::TAU * ((19 * n as u64) % 96) as f64 / 96.0).sin();
        assert!((f64::from(y) - want).abs() < 1e-6, "sample {n}");
    }
    let mut slow = MemoryExciter::new(48_000).unwrap();
    assert!(matches!(
        play(&mut slow, &mut tone, 10, &mut scratch),
        Err(DriverError::SampleRateMismatch {
            source_rate: 96_000,
            sink_rate: 48_000
        })
    ));
    assert!(matches!(
        play(&mut dac, &mut tone, 10, &mut []),
        Err(DriverError::EmptyBuffer)
    ));
    let e = dac.write(&[0.0, f32::NAN]).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidInput);
    assert_eq!(dac.samples().len(), 5_322);
}

#[test]
fn memory_sink_checks_blocks() {
    let mut sink = MemorySink::new(96_000, GapPolicy::ZeroFill).unwrap();
    let info = BlockInfo {
        sample_rate: 96_000,
        len: 3,
        ..BlockInfo::default()
    };
    assert!(matches!(
        sink.write_block(&[0.0; 2], &info),
        Err(HwError::LengthMismatch {
            expected: 3,
            got: 2,
            ..
        })
    ));
    sink.write_block(&[1.0; 3], &BlockInfo { dropped: 2, ..info })
        .unwrap();
    assert_eq!(sink.samples(), &[0.0, 0.0, 1.0, 1.0, 1.0]);
    assert_eq!(sink.dropped(), 2);
}

const NEAR: StopReason = StopReason::new(StopKind::Obstacle, "obstacle near the link");

#[test]
fn stop_log_records_events_in_order() {
    let mut log = StopLog::with_capacity(4);
    assert!(!log.is_stopped());
    log.stop(&NEAR, Duration::from_millis(1_200)).unwrap();
    assert!(log.is_stopped());
    log.resume(Duration::from_millis(2_000)).unwrap();
    let fault = StopReason::with_message(StopKind::Fault, format!("{} timeouts", 12));
    log.stop(&fault, Duration::from_millis(2_500)).unwrap();
    assert_eq!(
        log.events(),
        &[
            StopEvent::Stop {
                at: Duration::from_millis(1_200),
                reason: NEAR
            },
            StopEvent::Resume {
                at: Duration::from_millis(2_000)
            },
            StopEvent::Stop {
                at: Duration::from_millis(2_500),
                reason: fault.clone()
            },
        ]
    );
    assert_eq!(
        log.stop_times().collect::<Vec<_>>(),
        vec![Duration::from_millis(1_200), Duration::from_millis(2_500)]
    );
    assert_eq!(log.events()[2].at(), Duration::from_millis(2_500));
    assert_eq!(fault.to_string(), "fault: 12 timeouts");
    // serde round trip of a reason
    let json = serde_json::to_string(&NEAR).unwrap();
    assert_eq!(
        json,
        r#"{"kind":"obstacle","message":"obstacle near the link"}"#
    );
    assert_eq!(serde_json::from_str::<StopReason>(&json).unwrap(), NEAR);
}

#[test]
fn stop_flag_is_shared_across_threads() {
    let mut flag = StopFlag::new();
    let watcher = flag.clone();
    let h = std::thread::spawn(move || {
        while !watcher.is_stopped() {
            std::thread::yield_now();
        }
        watcher.last_change()
    });
    flag.stop(&NEAR, Duration::from_millis(42)).unwrap();
    assert_eq!(h.join().unwrap(), Duration::from_millis(42));
    flag.resume(Duration::from_millis(50)).unwrap();
    assert!(!flag.is_stopped());
    assert_eq!(flag.stop_count(), 1);
}

#[test]
fn line_sink_writes_the_protocol() {
    let mut sink = LineStopSink::new(Vec::new());
    let r = StopReason::new(StopKind::Contact, "touch\nat link 3");
    sink.stop(&r, Duration::from_micros(1_500_250)).unwrap();
    sink.resume(Duration::from_secs(2)).unwrap();
    let text = String::from_utf8(sink.into_inner()).unwrap();
    assert_eq!(
        text,
        "stop contact 1.500250 touch at link 3\nresume 2.000000\n"
    );
}

#[test]
fn latch_forwards_only_changes_and_works_through_mut_refs() {
    let mut log = StopLog::new();
    {
        // a latch over `&mut StopLog` (blanket impl)
        let mut latch = StopLatch::new(&mut log);
        for i in 0..10u64 {
            let at = Duration::from_millis(10 * i);
            if (3..7).contains(&i) {
                latch.stop(&NEAR, at).unwrap();
            } else {
                latch.resume(at).unwrap();
            }
        }
        assert!(!latch.is_stopped());
    }
    assert_eq!(log.events().len(), 2);
    assert_eq!(log.events()[0].at(), Duration::from_millis(30));
    assert_eq!(log.events()[1].at(), Duration::from_millis(70));
}

#[test]
fn joint_sources() {
    let mut still = StaticJoints::new(vec![0.0, -1.57, 1.2]).unwrap();
    assert_eq!(still.joint_count(), 3);
    let mut out = [9.0; 3];
    let t0 = still.read_joints(&mut out).unwrap();
    assert_eq!(out, [0.0, -1.57, 1.2]);
    assert!(still.read_joints(&mut out).unwrap() >= t0);
    assert!(matches!(
        still.read_joints(&mut [0.0; 2]),
        Err(HwError::LengthMismatch {
            expected: 3,
            got: 2,
            ..
        })
    ));
    assert!(StaticJoints::new(vec![f64::NAN]).is_err());

    let rows = vec![
        (Duration::from_millis(0), vec![0.0, 0.1]),
        (Duration::from_millis(10), vec![0.01, 0.1]),
    ];
    let mut replay = JointReplay::new(rows).unwrap();
    let mut out = [0.0; 2];
    assert_eq!(replay.read_joints(&mut out).unwrap(), Duration::ZERO);
    assert_eq!(
        replay.read_joints(&mut out).unwrap(),
        Duration::from_millis(10)
    );
    assert_eq!(out, [0.01, 0.1]);
    let end = replay.read_joints(&mut out).unwrap_err();
    assert_eq!(end.kind(), ErrorKind::Disconnected);
    replay.reset();
    assert_eq!(replay.remaining(), 2);
    assert!(JointReplay::new(vec![]).is_err());
    assert!(JointReplay::new(vec![
        (Duration::from_millis(5), vec![0.0]),
        (Duration::from_millis(4), vec![0.0])
    ])
    .is_err());
    assert!(JointReplay::new(vec![(Duration::ZERO, vec![0.0]), (Duration::ZERO, vec![])]).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// A memory recorder read through any buffer sizes yields the source, and the
    /// block infos chain (first_sample, sequence, timestamps).
    #[test]
    fn memory_recorder_block_split_invariance(
        block in 1usize..600,
        sizes in prop::collection::vec(1usize..800, 1..24),
        n in 0usize..4_000,
    ) {
        let x = ramp(n);
        let mut rec = MemoryRecorder::new(x.clone(), 48_000, block).unwrap();
        let mut buf = vec![0.0f32; 800];
        let mut got = Vec::new();
        let mut next = 0u64;
        for (seq, &s) in sizes.iter().cycle().enumerate() {
            let info = rec.read(&mut buf[..s]).unwrap();
            prop_assert_eq!(info.first_sample, next);
            prop_assert_eq!(info.sequence, seq as u64);
            prop_assert_eq!(info.timestamp, BlockInfo::clock_time(next, 48_000));
            if info.is_end() { break; }
            prop_assert!(info.len <= block.min(s));
            got.extend_from_slice(&buf[..info.len]);
            next = info.end_sample();
        }
        prop_assert_eq!(got, x);
    }

    /// Drops anywhere: with zero fill, the sink's samples line up with the source
    /// wherever samples were delivered.
    #[test]
    fn zero_fill_keeps_the_time_axis(
        drops in prop::collection::vec((0u64..20, 1u64..300), 0..6),
        block in 1usize..500,
    ) {
        let x: Vec<f32> = (0..3_000).map(|i| 1.0 + i as f32).collect(); // never 0
        let mut rec = MemoryRecorder::new(x.clone(), 96_000, block).unwrap();
        for &(call, n) in &drops {
            rec = rec.with_fault(call, Fault::Drop(n)).unwrap();
        }
        let mut sink = MemorySink::new(96_000, GapPolicy::ZeroFill).unwrap();
        let stats = record(rec, &mut sink, &mut [0.0; 512], &RecordOptions::default()).unwrap();
        let got = sink.samples();
        prop_assert!(got.len() <= x.len());
        let mut zeros = 0u64;
        for (i, &v) in got.iter().enumerate() {
            if v == 0.0 { zeros += 1; } else { prop_assert_eq!(v, x[i]); }
        }
        prop_assert_eq!(zeros, sink.dropped());
        prop_assert_eq!(stats.dropped + stats.samples, got.len() as u64);
    }
}
