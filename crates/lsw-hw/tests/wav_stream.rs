//! Streaming WAV: the interruption-safe writers, repair, and the WAV recorder.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use lsw_hw::wav::{self, partial_path, recover_partial, repair};
use lsw_hw::{
    read_to_end, BlockInfo, BlockSink, Durability, Exciter, GapPolicy, HwError, Recorder,
    WavExciter, WavRecorder, WavSink, WavSinkConfig,
};
use proptest::prelude::*;

fn tmp(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("wav-stream-tests");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    let _ = std::fs::remove_file(&p);
    let _ = std::fs::remove_file(partial_path(&p));
    p
}

/// A deterministic test signal, distinct in every sample.
fn signal(n: usize, seed: u32) -> Vec<f32> {
    (0..n)
        .map(|i| ((i as f32 * 0.013 + seed as f32).sin() * 0.8) + i as f32 * 1e-7)
        .collect()
}

fn block(rate: u32, first: u64, len: usize, dropped: u64, seq: u64) -> BlockInfo {
    BlockInfo {
        sample_rate: rate,
        sequence: seq,
        first_sample: first,
        len,
        timestamp: BlockInfo::clock_time(first, rate),
        dropped,
    }
}

#[test]
fn sink_writes_partial_then_renames_on_finish() {
    let p = tmp("finish.wav");
    let x = signal(5_000, 1);
    let mut sink = WavSink::create(&p, 96_000).unwrap();
    for (i, c) in x.chunks(960).enumerate() {
        sink.write_block(c, &block(96_000, (i * 960) as u64, c.len(), 0, i as u64))
            .unwrap();
    }
    assert!(partial_path(&p).exists());
    assert!(!p.exists());
    assert_eq!(sink.samples_written(), 5_000);
    let done = sink.finish().unwrap();
    assert_eq!(done, p);
    assert!(!partial_path(&p).exists());
    assert_eq!(wav::read_mono(&p, Some(96_000)).unwrap(), x);
}

/// The interruption test: N blocks written, then the process "dies" (the sink is
/// leaked, so neither `finish` nor `Drop` runs). The `.partial` header is stale;
/// `recover_partial` repairs it and every sample written comes back.
#[test]
fn killed_recording_is_recovered_without_losing_a_sample() {
    let p = tmp("killed.wav");
    let cfg = WavSinkConfig {
        header_interval_s: 0.05, // patch every 4800 samples
        ..WavSinkConfig::default()
    };
    let x = signal(960 * 23 + 17, 2);
    let mut sink = WavSink::with_config(&p, 96_000, &cfg).unwrap();
    for c in x.chunks(960) {
        sink.write_samples(c).unwrap();
    }
    std::mem::forget(sink); // simulate SIGKILL: no finish, no Drop

    // before repair: a readable WAV, but only up to the last header patch
    let stale = wav::read_mono(partial_path(&p), Some(96_000)).unwrap();
    assert!(stale.len() < x.len(), "{} vs {}", stale.len(), x.len());
    assert_eq!(stale.len() % 4_800, 0);
    assert_eq!(stale[..], x[..stale.len()]);

    let report = recover_partial(&p).unwrap();
    assert!(!report.was_valid);
    assert_eq!(report.samples, x.len() as u64);
    assert_eq!(report.header_samples, stale.len() as u64);
    assert_eq!(report.truncated_bytes, 0);
    assert_eq!(report.path, p);
    assert_eq!(wav::read_mono(&p, Some(96_000)).unwrap(), x);
}

#[test]
fn torn_last_sample_is_cut_off() {
    let p = tmp("torn.wav");
    let x = signal(1_000, 3);
    let mut sink = WavSink::create(&p, 48_000).unwrap();
    sink.write_samples(&x).unwrap();
    std::mem::forget(sink);
    // a write interrupted inside a sample leaves 2 of its 4 bytes
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(partial_path(&p))
        .unwrap();
    f.write_all(&[0x12, 0x34]).unwrap();
    drop(f);
    let report = repair(partial_path(&p)).unwrap();
    assert_eq!(report.truncated_bytes, 2);
    assert_eq!(report.samples, 1_000);
    assert_eq!(wav::read_mono(partial_path(&p), Some(48_000)).unwrap(), x);
}

#[test]
fn dropped_sink_leaves_a_valid_partial() {
    let p = tmp("dropped.wav");
    let x = signal(3_333, 4);
    {
        let mut sink = WavSink::create(&p, 96_000).unwrap();
        sink.write_samples(&x).unwrap();
        // dropped here (a panic unwinding would do the same)
    }
    assert!(!p.exists());
    assert_eq!(wav::read_mono(partial_path(&p), Some(96_000)).unwrap(), x);
    let report = recover_partial(&p).unwrap();
    assert!(report.was_valid);
    assert_eq!(wav::read_mono(&p, Some(96_000)).unwrap(), x);
}

#[test]
fn repair_leaves_a_good_file_alone() {
    let p = tmp("good.wav");
    let x = signal(777, 5);
    wav::write_mono(&p, &x, 96_000).unwrap(); // written by hound
    let before = std::fs::read(&p).unwrap();
    let report = repair(&p).unwrap();
    assert!(report.was_valid);
    assert_eq!(report.samples, 777);
    assert_eq!(std::fs::read(&p).unwrap(), before);
}

#[test]
fn repair_fixes_a_hound_file_with_a_zeroed_header() {
    // hound writes its own header layout; repair must find the data chunk by parsing
    let p = tmp("hound_zeroed.wav");
    let x = signal(500, 6);
    wav::write_mono(&p, &x, 44_100).unwrap();
    let mut bytes = std::fs::read(&p).unwrap();
    let data = bytes.windows(4).position(|w| w == b"data").unwrap();
    bytes[data + 4..data + 8].copy_from_slice(&0u32.to_le_bytes());
    bytes[4..8].copy_from_slice(&0u32.to_le_bytes());
    std::fs::write(&p, &bytes).unwrap();
    let report = repair(&p).unwrap();
    assert!(!report.was_valid);
    assert_eq!(report.samples, 500);
    assert_eq!(wav::read_mono(&p, Some(44_100)).unwrap(), x);
}

#[test]
fn repair_errors_are_typed() {
    let p = tmp("not_riff.wav");
    std::fs::write(&p, b"hello world, not a wave file").unwrap();
    assert!(matches!(repair(&p).unwrap_err(), HwError::Wav { .. }));
    let missing = tmp("nothing-here.wav");
    match recover_partial(&missing).unwrap_err() {
        HwError::Io { path, cause } => {
            assert_eq!(path, partial_path(&missing));
            assert_eq!(cause.kind(), std::io::ErrorKind::NotFound);
        }
        e => panic!("{e:?}"),
    }
}

#[test]
fn power_loss_durability_round_trips() {
    let p = tmp("fsync.wav");
    let cfg = WavSinkConfig {
        header_interval_s: 0.01,
        durability: Durability::PowerLoss,
        ..WavSinkConfig::default()
    };
    let x = signal(4_000, 7);
    let mut sink = WavSink::with_config(&p, 96_000, &cfg).unwrap();
    for c in x.chunks(500) {
        sink.write_samples(c).unwrap();
    }
    sink.finish().unwrap();
    assert_eq!(wav::read_mono(&p, None).unwrap(), x);
}

#[test]
fn gaps_are_zero_filled_or_skipped() {
    for policy in [GapPolicy::ZeroFill, GapPolicy::Skip] {
        let p = tmp(&format!("gap_{policy:?}.wav"));
        let cfg = WavSinkConfig {
            gap_policy: policy,
            ..WavSinkConfig::default()
        };
        let mut sink = WavSink::with_config(&p, 96_000, &cfg).unwrap();
        sink.write_block(&[0.5; 10], &block(96_000, 0, 10, 0, 0))
            .unwrap();
        sink.write_block(&[0.25; 5], &block(96_000, 13, 5, 3, 1))
            .unwrap();
        let got = wav::read_mono(sink.finish().unwrap(), None).unwrap();
        let mut want = vec![0.5f32; 10];
        if policy == GapPolicy::ZeroFill {
            want.extend([0.0; 3]);
        }
        want.extend([0.25; 5]);
        assert_eq!(got, want, "{policy:?}");
    }
}

#[test]
fn sink_rejects_bad_blocks() {
    let p = tmp("bad_blocks.wav");
    let mut sink = WavSink::create(&p, 96_000).unwrap();
    let e = sink
        .write_block(&[0.0; 4], &block(48_000, 0, 4, 0, 0))
        .unwrap_err();
    assert!(
        matches!(
            e,
            HwError::SampleRateMismatch {
                expected: 96_000,
                got: 48_000
            }
        ),
        "{e:?}"
    );
    let e = sink
        .write_block(&[0.0; 4], &block(96_000, 0, 5, 0, 0))
        .unwrap_err();
    assert!(
        matches!(
            e,
            HwError::LengthMismatch {
                expected: 5,
                got: 4,
                ..
            }
        ),
        "{e:?}"
    );
    let e = sink.write_samples(&[0.0, f32::NEG_INFINITY]).unwrap_err();
    assert!(matches!(e, HwError::NonFinite { index: 1, .. }), "{e:?}");
    assert_eq!(sink.samples_written(), 0);
    let e = WavSink::with_config(
        tmp("bad_cfg.wav"),
        96_000,
        &WavSinkConfig {
            header_interval_s: -1.0,
            ..WavSinkConfig::default()
        },
    )
    .unwrap_err();
    assert!(matches!(
        e,
        HwError::InvalidParameter {
            name: "header_interval_s",
            ..
        }
    ));
    let e = WavSink::create(tmp("zero_rate.wav"), 0).unwrap_err();
    assert!(matches!(
        e,
        HwError::InvalidParameter {
            name: "sample_rate",
            ..
        }
    ));
}

#[test]
fn config_serde_rejects_unknown_fields() {
    let cfg: WavSinkConfig = serde_json::from_str(r#"{"durability": "power_loss"}"#).unwrap();
    assert_eq!(cfg.durability, Durability::PowerLoss);
    assert_eq!(cfg.header_interval_s, 1.0);
    assert!(serde_json::from_str::<WavSinkConfig>(r#"{"interval": 2}"#).is_err());
}

#[test]
fn exciter_writes_what_would_be_played() {
    let p = tmp("exciter.wav");
    let x = signal(2_500, 8);
    let mut dac = WavExciter::create(&p, 96_000).unwrap();
    assert_eq!(dac.sample_rate(), 96_000);
    for c in x.chunks(333) {
        dac.write(c).unwrap();
    }
    assert!(dac.write(&[f32::NAN]).is_err());
    assert_eq!(dac.samples_written(), 2_500);
    dac.finish().unwrap();
    assert_eq!(wav::read_mono(&p, Some(96_000)).unwrap(), x);
}

#[test]
fn recorder_streams_a_file_with_consistent_block_info() {
    let p = tmp("rec_stream.wav");
    let x = signal(10_000, 9);
    wav::write_mono(&p, &x, 96_000).unwrap();
    let mut rec = WavRecorder::open(&p, Some(96_000))
        .unwrap()
        .with_max_block(960)
        .unwrap();
    assert_eq!(rec.len(), 10_000);
    let mut buf = vec![0.0f32; 2_000];
    let mut got = Vec::new();
    let mut expect_first = 0u64;
    let mut seq = 0;
    loop {
        let info = rec.read(&mut buf).unwrap();
        assert_eq!(info.sequence, seq);
        assert_eq!(info.first_sample, expect_first);
        assert_eq!(info.dropped, 0);
        assert_eq!(info.sample_rate, 96_000);
        assert!((info.timestamp.as_secs_f64() - expect_first as f64 / 96_000.0).abs() < 1e-9);
        if info.is_end() {
            break;
        }
        assert!(info.len <= 960);
        got.extend_from_slice(&buf[..info.len]);
        expect_first += info.len as u64;
        seq += 1;
    }
    assert_eq!(got, x);
    // end of stream is sticky
    assert!(rec.read(&mut buf).unwrap().is_end());
    // wrong rate is refused up front
    assert!(matches!(
        WavRecorder::open(&p, Some(48_000)).unwrap_err(),
        HwError::WavFormat {
            got_rate: 96_000,
            ..
        }
    ));
}

#[test]
fn recorder_reads_integer_files_like_read_mono() {
    let p = tmp("rec_int24.wav");
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: 96_000,
        bits_per_sample: 24,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(&p, spec).unwrap();
    for i in 0..3_000i32 {
        w.write_sample((i * 2_731) % (1 << 23) - (1 << 22)).unwrap();
    }
    w.finalize().unwrap();
    let whole = wav::read_mono(&p, Some(96_000)).unwrap();
    let streamed = read_to_end(WavRecorder::open(&p, Some(96_000)).unwrap(), 701).unwrap();
    assert_eq!(streamed, whole);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// Reading a file through any sequence of buffer sizes yields the file, with
    /// contiguous block infos.
    #[test]
    fn recorder_is_block_split_invariant(sizes in prop::collection::vec(1usize..700, 1..20)) {
        let p = tmp("prop_split.wav");
        let x = signal(3_000, 10);
        wav::write_mono(&p, &x, 96_000).unwrap();
        let mut rec = WavRecorder::open(&p, None).unwrap();
        let mut got = Vec::new();
        let mut next = 0u64;
        let mut buf = vec![0.0f32; 700];
        for &n in sizes.iter().cycle() {
            let info = rec.read(&mut buf[..n]).unwrap();
            prop_assert_eq!(info.first_sample, next);
            if info.is_end() { break; }
            prop_assert_eq!(info.len, n.min(3_000 - next as usize));
            got.extend_from_slice(&buf[..info.len]);
            next = info.end_sample();
        }
        prop_assert_eq!(got, x);
    }

    /// Writing through any block split and killing the writer loses nothing after
    /// repair.
    #[test]
    fn sink_survives_a_kill_after_any_split(sizes in prop::collection::vec(1usize..900, 1..12)) {
        let p = tmp("prop_kill.wav");
        let x = signal(sizes.iter().sum(), 11);
        let cfg = WavSinkConfig { header_interval_s: 0.004, ..WavSinkConfig::default() };
        let mut sink = WavSink::with_config(&p, 96_000, &cfg).unwrap();
        let mut at = 0;
        for &n in &sizes {
            sink.write_samples(&x[at..at + n]).unwrap();
            at += n;
        }
        std::mem::forget(sink);
        recover_partial(&p).unwrap();
        prop_assert_eq!(wav::read_mono(&p, None).unwrap(), x);
    }
}
