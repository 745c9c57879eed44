//! The data layer's integrity guarantees, one test per class of problem: WAV headers
//! that declare more than the file holds, foreign formats, datasets that name one
//! WAV twice or day 0, tracks past the end of their WAV, non-finite samples,
//! oversized inputs, interrupted (re-)writes, and `distance_at` on any slice.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use lsw_core::{ArmMotion, ErrorKind};
use lsw_hw::wav::{read_mono, read_mono_with_rate, write_mono};
use lsw_hw::{
    distance_at, read_track, validate_track, MANIFEST_FILE, MAX_MANIFEST_BYTES, MAX_TRACK_BYTES,
};
use lsw_hw::{
    read_to_end, Dataset, DatasetWriter, HwError, Manifest, RecordingMeta, TrackPoint, WavRecorder,
};
use proptest::prelude::*;

fn fresh_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("integrity-tests")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn samples(n: usize, k: f32) -> Vec<f32> {
    (0..n).map(|i| (i as f32 * k).sin() * 0.5).collect()
}

fn meta(id: &str) -> RecordingMeta {
    RecordingMeta::new(id, 96_000, 19_000.0, "lab-static", 1, ArmMotion::Still)
}

fn track(n: usize, dt: f64) -> Vec<TrackPoint> {
    (0..n)
        .map(|i| TrackPoint {
            time_s: i as f64 * dt,
            distance_m: 0.2 / (1.0 + i as f64),
        })
        .collect()
}

/// The offset of the first sample in a WAV file's bytes (after the `data` header).
fn data_offset(bytes: &[u8]) -> usize {
    bytes.windows(4).position(|w| w == b"data").unwrap() + 8
}

fn edit_manifest(dir: &Path, f: impl FnOnce(&mut Manifest)) {
    let p = dir.join(MANIFEST_FILE);
    let mut m: Manifest = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    f(&mut m);
    std::fs::write(&p, serde_json::to_string_pretty(&m).unwrap()).unwrap();
}

/// Two recordings: `a1` (0.5 s) and `n1` (0.1 s).
fn write_two(dir: &Path, k: f32) -> Dataset {
    let mut w = DatasetWriter::create(dir).unwrap();
    w.add(meta("a1"), &samples(48_000, k), Some(&track(11, 0.04)))
        .unwrap();
    w.add(meta("n1"), &samples(9_600, k * 2.0), None).unwrap();
    w.finish().unwrap()
}

// ---------------------------------------------------------------- WAV headers

/// Every way of opening a WAV refuses one whose data chunk declares more samples
/// than the file holds, and says how many were declared and how many are there.
#[test]
fn a_wav_declaring_more_than_it_holds_is_refused_everywhere() {
    let dir = fresh_dir("truncated_wav");
    let p = dir.join("cut.wav");
    write_mono(&p, &samples(1_000, 0.1), 96_000).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    let off = data_offset(&bytes);
    // keep 100 whole samples and half of the next
    std::fs::write(&p, &bytes[..off + 400 + 2]).unwrap();
    let check = |e: HwError| {
        match &e {
            HwError::WavTruncated {
                path,
                chunk,
                declared,
                present,
                unit,
            } => {
                assert_eq!(path, &p);
                assert_eq!(
                    (*chunk, *declared, *present, *unit),
                    ("data chunk", 1_000, 100, "samples")
                );
            }
            other => panic!("{other:?}"),
        }
        let msg = e.to_string();
        assert!(
            msg.contains("cut.wav")
                && msg.contains("1000")
                && msg.contains("100")
                && msg.contains("truncated"),
            "{msg}"
        );
        assert_eq!(e.kind(), ErrorKind::InvalidInput);
    };
    check(read_mono(&p, None).unwrap_err());
    check(read_mono(&p, Some(96_000)).unwrap_err());
    check(read_mono_with_rate(&p).unwrap_err());
    check(WavRecorder::open(&p, None).unwrap_err());
}

/// A 2 KB file whose header declares 4 G samples is refused from its header, without
/// trying to allocate for them.
#[test]
fn a_huge_declared_length_is_refused_before_allocating() {
    let dir = fresh_dir("huge_wav");
    let p = dir.join("huge.wav");
    write_mono(&p, &samples(500, 0.1), 96_000).unwrap();
    let mut bytes = std::fs::read(&p).unwrap();
    let off = data_offset(&bytes);
    bytes[off - 4..off].copy_from_slice(&0xFFFF_FFFCu32.to_le_bytes());
    bytes[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
    std::fs::write(&p, &bytes).unwrap();
    for e in [
        read_mono(&p, None).unwrap_err(),
        WavRecorder::open(&p, None).unwrap_err(),
    ] {
        assert!(
            matches!(
                e,
                HwError::WavTruncated {
                    declared: 1_073_741_823,
                    present: 500,
                    ..
                }
            ),
            "{e:?}"
        );
    }
}

/// A RIFF size larger than the file (a file cut inside a chunk after the data) is
/// truncation too; a header that declares less than the file holds (a recording
/// whose writer was killed between header patches) reads what the header declares.
#[test]
fn riff_size_past_the_end_is_refused_and_a_stale_header_is_not() {
    let dir = fresh_dir("riff");
    let p = dir.join("riff.wav");
    write_mono(&p, &samples(100, 0.1), 48_000).unwrap();
    let good = std::fs::read(&p).unwrap();
    let mut bytes = good.clone();
    let riff = u32::from_le_bytes(bytes[4..8].try_into().unwrap());
    bytes[4..8].copy_from_slice(&(riff + 1_000).to_le_bytes());
    std::fs::write(&p, &bytes).unwrap();
    let e = read_mono(&p, None).unwrap_err();
    assert!(
        matches!(
            e,
            HwError::WavTruncated {
                chunk: "RIFF header",
                unit: "bytes",
                ..
            }
        ),
        "{e:?}"
    );
    // stale: the header says 60 samples, the file holds 100
    let mut bytes = good;
    let off = data_offset(&bytes);
    bytes[off - 4..off].copy_from_slice(&240u32.to_le_bytes());
    std::fs::write(&p, &bytes).unwrap();
    assert_eq!(read_mono(&p, None).unwrap(), samples(60, 0.1));
}

/// Foreign formats are refused with what was expected and what was found.
#[test]
fn foreign_formats_say_what_was_expected_and_found() {
    let dir = fresh_dir("formats");
    // 64-bit float
    let p = dir.join("f64.wav");
    write_mono(&p, &[0.0; 4], 96_000).unwrap();
    let mut bytes = std::fs::read(&p).unwrap();
    let fmt = bytes.windows(4).position(|w| w == b"fmt ").unwrap() + 8;
    bytes[fmt + 12] = 8; // block align
    bytes[fmt + 14] = 64; // bits
    bytes[fmt + 8..fmt + 12].copy_from_slice(&(96_000u32 * 8).to_le_bytes());
    std::fs::write(&p, &bytes).unwrap();
    let e = read_mono(&p, None).unwrap_err();
    assert!(
        matches!(
            e,
            HwError::WavSampleFormat {
                bits: 64,
                format: "float",
                ..
            }
        ),
        "{e:?}"
    );
    let msg = e.to_string();
    assert!(
        msg.contains("64-bit float") && msg.contains("expected"),
        "{msg}"
    );
    // another rate, stereo
    let p = dir.join("stereo48.wav");
    let spec = hound::WavSpec {
        channels: 2,
        sample_rate: 48_000,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(&p, spec).unwrap();
    for _ in 0..8 {
        w.write_sample(0i16).unwrap();
    }
    w.finalize().unwrap();
    let msg = WavRecorder::open(&p, Some(96_000)).unwrap_err().to_string();
    for part in [
        "expected 1 channel(s) at 96000 Hz",
        "got 2 channel(s) at 48000 Hz",
    ] {
        assert!(msg.contains(part), "{msg}");
    }
    // a rate of 0 Hz
    let p = dir.join("zero.wav");
    write_mono(&p, &[0.0; 4], 96_000).unwrap();
    let mut bytes = std::fs::read(&p).unwrap();
    bytes[fmt + 4..fmt + 12].fill(0);
    std::fs::write(&p, &bytes).unwrap();
    assert!(matches!(
        read_mono(&p, None).unwrap_err(),
        HwError::Wav { .. }
    ));
}

// ---------------------------------------------------------------- Dataset::open

#[test]
fn day_zero_is_refused() {
    let mut m = meta("d0");
    m.day = 0;
    match m.validate().unwrap_err() {
        HwError::InvalidMeta { field, .. } => assert_eq!(field, "day"),
        e => panic!("{e:?}"),
    }
    let dir = fresh_dir("day0");
    write_two(&dir, 0.1);
    edit_manifest(&dir, |m| m.recordings[1].day = 0);
    assert!(matches!(
        Dataset::open(&dir).unwrap_err(),
        HwError::InvalidMeta { id, field: "day", .. } if id == "n1"
    ));
    let mut w = DatasetWriter::create(fresh_dir("day0_w")).unwrap();
    let mut m = meta("x");
    m.day = 0;
    assert!(w.add(m, &[0.0; 10], None).is_err());
}

#[test]
fn one_wav_under_two_recordings_is_refused() {
    let dir = fresh_dir("shared_wav");
    write_two(&dir, 0.1);
    for name in ["a1.wav", "./a1.wav"] {
        edit_manifest(&dir, |m| m.recordings[1].file = name.into());
        let e = Dataset::open(&dir).unwrap_err();
        match &e {
            HwError::InvalidMeta { id, field, reason } => {
                assert_eq!((id.as_str(), *field), ("n1", "file"));
                assert!(
                    reason.contains("a1.wav") && reason.contains("`a1`"),
                    "{reason}"
                );
            }
            e => panic!("{e:?}"),
        }
    }
    // the writer refuses it up front
    let mut w = DatasetWriter::create(fresh_dir("shared_wav_w")).unwrap();
    w.add(meta("p"), &[0.0; 10], None).unwrap();
    let mut m = meta("q");
    m.file = "./p.wav".into();
    assert!(matches!(
        w.add(m, &[0.0; 10], None).unwrap_err(),
        HwError::InvalidMeta { field: "file", .. }
    ));
    assert_eq!(w.recordings().len(), 1);
}

#[test]
fn a_track_far_past_the_end_of_its_wav_is_refused() {
    let dir = fresh_dir("long_track");
    write_two(&dir, 0.1); // a1: 0.5 s of WAV, a track of 0.4 s at 25 Hz
    let tp = dir.join("a1_track.csv");
    let refused = |text: &str| {
        std::fs::write(&tp, text).unwrap();
        match Dataset::open(&dir) {
            Ok(_) => false,
            Err(HwError::InvalidMeta { id, field, reason }) => {
                assert_eq!((id.as_str(), field), ("a1", "track_file"));
                assert!(
                    reason.contains("a1_track.csv") && reason.contains("a1.wav"),
                    "{reason}"
                );
                true
            }
            Err(e) => panic!("{e:?}"),
        }
    };
    // a 20 Hz track: 0.1 s of slack (more than its period)
    assert!(!refused("time_s,distance_m\n0.5,0.2\n0.55,0.1\n0.6,0\n"));
    assert!(refused(
        "time_s,distance_m\n0.5,0.2\n0.55,0.1\n0.6,0\n0.65,0\n"
    ));
    // a 2 Hz track: one period (0.5 s) of slack
    assert!(!refused("time_s,distance_m\n0,0.2\n0.5,0.1\n1.0,0\n"));
    assert!(refused("time_s,distance_m\n0,0.2\n0.5,0.1\n1.0,0\n1.5,0\n"));
    // a single row: 0.1 s
    assert!(!refused("time_s,distance_m\n0.6,0\n"));
    assert!(refused("time_s,distance_m\n0.65,0\n"));
    // a 25 Hz track running to 2 s
    let long: String = (0..=50)
        .map(|i| format!("{},0.1\n", i as f64 * 0.04))
        .collect();
    assert!(refused(&format!("time_s,distance_m\n{long}")));
    // the writer refuses it too
    let mut w = DatasetWriter::create(fresh_dir("long_track_w")).unwrap();
    assert!(matches!(
        w.add(meta("t"), &samples(9_600, 0.1), Some(&track(100, 0.01)))
            .unwrap_err(),
        HwError::InvalidMeta {
            field: "track_file",
            ..
        }
    ));
}

#[test]
fn truncated_or_non_finite_wavs_do_not_open() {
    let dir = fresh_dir("bad_wavs");
    write_two(&dir, 0.1);
    let p = dir.join("n1.wav");
    let good = std::fs::read(&p).unwrap();
    std::fs::write(&p, &good[..good.len() - 4_000]).unwrap();
    let e = Dataset::open(&dir).unwrap_err();
    assert!(
        matches!(&e, HwError::WavTruncated { path, .. } if path == &p),
        "{e:?}"
    );
    // an infinity deep inside a float file
    let mut bad = good.clone();
    let at = data_offset(&bad) + 4 * 7_777;
    bad[at..at + 4].copy_from_slice(&f32::INFINITY.to_le_bytes());
    std::fs::write(&p, &bad).unwrap();
    let e = Dataset::open(&dir).unwrap_err();
    match &e {
        HwError::NonFinite { index, path, .. } => {
            assert_eq!((*index, path.as_deref()), (7_777, Some(p.as_path())));
        }
        e => panic!("{e:?}"),
    }
    assert!(e.to_string().contains("n1.wav"), "{e}");
    // integer WAVs are accepted without a scan; a truncated one is still refused
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: 96_000,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(&p, spec).unwrap();
    for i in 0..9_600 {
        w.write_sample((i % 100) as i16).unwrap();
    }
    w.finalize().unwrap();
    Dataset::open(&dir).unwrap();
    let good = std::fs::read(&p).unwrap();
    std::fs::write(&p, &good[..good.len() - 1]).unwrap();
    assert!(matches!(
        Dataset::open(&dir).unwrap_err(),
        HwError::WavTruncated { .. }
    ));
}

/// Oversized manifests and tracks are refused from their size, before being read
/// (sparse files: nothing is really written).
#[test]
fn oversized_manifests_and_tracks_are_refused_unread() {
    let dir = fresh_dir("oversized");
    write_two(&dir, 0.1);
    let tp = dir.join("a1_track.csv");
    std::fs::File::options()
        .write(true)
        .open(&tp)
        .unwrap()
        .set_len(MAX_TRACK_BYTES + 1)
        .unwrap();
    for e in [
        read_track(&tp).unwrap_err(),
        Dataset::open(&dir).unwrap_err(),
    ] {
        match e {
            HwError::TooLarge { path, got, max, .. } => {
                assert_eq!(
                    (path, got, max),
                    (tp.clone(), MAX_TRACK_BYTES + 1, MAX_TRACK_BYTES)
                );
            }
            e => panic!("{e:?}"),
        }
    }
    let mp = dir.join(MANIFEST_FILE);
    std::fs::File::options()
        .write(true)
        .open(&mp)
        .unwrap()
        .set_len(MAX_MANIFEST_BYTES + 1)
        .unwrap();
    let e = Dataset::open(&dir).unwrap_err();
    assert!(
        matches!(&e, HwError::TooLarge { path, .. } if path == &mp),
        "{e:?}"
    );
    assert!(e.to_string().contains("manifest.json"), "{e}");
}

// ---------------------------------------------------------------- interrupted writes

/// A re-write into a folder that holds a dataset, killed after some WAVs, leaves a
/// folder that does not open (and says why); a writer that wrote nothing leaves the
/// old dataset; a completed re-write opens with the new content only.
#[test]
fn an_interrupted_rewrite_never_opens_and_a_completed_one_has_only_new_content() {
    let dir = fresh_dir("rewrite");
    let old = write_two(&dir, 0.1);

    // nothing written yet (and a refused first recording writes nothing)
    let mut w = DatasetWriter::create(&dir).unwrap();
    let mut bad = meta("a1");
    bad.carrier_hz = -1.0;
    assert!(w.add(bad, &samples(100, 0.3), None).is_err());
    assert_eq!(Dataset::open(&dir).unwrap(), old);

    // killed after the first WAV of the new content (same file name as the old one)
    w.add(meta("a1"), &samples(48_000, 0.3), Some(&track(11, 0.04)))
        .unwrap();
    drop(w);
    let e = Dataset::open(&dir).unwrap_err();
    match &e {
        HwError::Io { path, cause } => {
            assert_eq!(path, &dir.join(MANIFEST_FILE));
            assert_eq!(cause.kind(), std::io::ErrorKind::NotFound);
        }
        e => panic!("{e:?}"),
    }
    assert!(
        e.to_string()
            .contains("not a dataset, or writing it was interrupted"),
        "{e}"
    );

    // killed as by SIGKILL (no destructor) in the middle of the next rewrite
    let mut w = DatasetWriter::create(&dir).unwrap();
    w.add(meta("a1"), &samples(48_000, 0.5), None).unwrap();
    std::mem::forget(w);
    assert!(Dataset::open(&dir).is_err());

    // a completed rewrite: only the new recordings, with the new samples
    let mut w = DatasetWriter::create(&dir).unwrap();
    w.add(meta("b1"), &samples(4_800, 0.7), None).unwrap();
    w.add_file("notes.txt", b"second take\n").unwrap();
    let ds = w.finish().unwrap();
    let reopened = Dataset::open(&dir).unwrap();
    assert_eq!(reopened, ds);
    let ids: Vec<_> = reopened
        .recordings()
        .iter()
        .map(|m| m.id.as_str())
        .collect();
    assert_eq!(ids, ["b1"]);
    assert_eq!(
        reopened.load_samples(&reopened.recordings()[0]).unwrap(),
        samples(4_800, 0.7)
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("notes.txt")).unwrap(),
        "second take\n"
    );
    // no temporary file is left next to the manifest
    assert!(!dir.join(format!("{MANIFEST_FILE}.partial")).exists());
}

#[test]
fn extra_files_stay_inside_the_folder_and_off_the_manifest() {
    let dir = fresh_dir("extra");
    let mut w = DatasetWriter::create(&dir).unwrap();
    for name in [
        "../out.txt",
        "/abs.txt",
        "",
        MANIFEST_FILE,
        "./manifest.json",
        "x.wav.partial",
    ] {
        assert!(
            matches!(w.add_file(name, b"x"), Err(HwError::Unsupported { .. })),
            "{name}"
        );
    }
    w.add_file("sub/readme.txt", b"hello").unwrap();
    assert!(w.add_file("sub/readme.txt", b"again").is_err());
    let mut m = meta("p");
    m.file = "p.wav.partial".into();
    assert!(matches!(
        w.add(m, &[0.0; 10], None).unwrap_err(),
        HwError::InvalidMeta { field: "file", .. }
    ));
    let mut m = meta("t");
    m.track_file = Some("sub/readme.txt".into());
    assert!(matches!(
        w.add(m, &[0.0; 10], Some(&track(1, 0.0))).unwrap_err(),
        HwError::InvalidMeta {
            field: "track_file",
            ..
        }
    ));
    w.add(meta("r"), &[0.0; 10], None).unwrap();
    w.finish().unwrap();
    assert_eq!(std::fs::read(dir.join("sub/readme.txt")).unwrap(), b"hello");
}

// ---------------------------------------------------------------- tracks

#[test]
fn tracks_in_memory_are_checked_by_the_file_rules() {
    let p = Path::new("t.csv");
    validate_track(p, &track(5, 0.1)).unwrap();
    let cases: [(&[(f64, f64)], usize); 6] = [
        (&[], 1),
        (&[(0.0, 0.1), (f64::NAN, 0.1)], 3),
        (&[(0.0, f64::INFINITY)], 2),
        (&[(0.0, 0.1), (0.2, -0.1)], 3),
        (&[(-0.5, 0.1)], 2),
        (&[(0.0, 0.1), (0.2, 0.1), (0.1, 0.1)], 4),
    ];
    for (rows, line) in cases {
        let pts: Vec<_> = rows
            .iter()
            .map(|&(time_s, distance_m)| TrackPoint { time_s, distance_m })
            .collect();
        match validate_track(p, &pts).unwrap_err() {
            HwError::Track { line: l, path, .. } => {
                assert_eq!((l, path.as_path()), (line, p), "{rows:?}");
            }
            e => panic!("{e:?}"),
        }
    }
}

/// The reference: linear interpolation by a scan (valid tracks only).
fn reference(track: &[TrackPoint], t: f64) -> f64 {
    let first = track[0];
    let last = track[track.len() - 1];
    if t <= first.time_s {
        return first.distance_m;
    }
    if t >= last.time_s {
        return last.distance_m;
    }
    let w = track.windows(2).find(|w| w[1].time_s > t).unwrap();
    let (a, b) = (w[0], w[1]);
    a.distance_m + (t - a.time_s) / (b.time_s - a.time_s) * (b.distance_m - a.distance_m)
}

/// Any f64 at all, special values often.
fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => -10.0f64..10.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(0.0),
        1 => Just(f64::MAX),
        1 => Just(f64::MIN_POSITIVE),
        1 => any::<f64>(),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// `distance_at` never panics, on any slice and any time, and answers a finite
    /// distance or `None`.
    #[test]
    fn distance_at_never_panics(
        rows in prop::collection::vec((any_f64(), any_f64()), 0..12),
        t in any_f64(),
    ) {
        let track: Vec<_> = rows
            .iter()
            .map(|&(time_s, distance_m)| TrackPoint { time_s, distance_m })
            .collect();
        if let Some(d) = distance_at(&track, t) {
            prop_assert!(d.is_finite());
        }
        if track.is_empty() || !t.is_finite() {
            prop_assert_eq!(distance_at(&track, t), None);
        }
    }

    /// On a valid track it interpolates as the reference does, within its range.
    #[test]
    fn distance_at_interpolates_valid_tracks(
        steps in prop::collection::vec((1e-3f64..1.0, 0.0f64..2.0), 1..20),
        t in -1.0f64..25.0,
    ) {
        let mut time = 0.0;
        let track: Vec<_> = steps
            .iter()
            .map(|&(dt, distance_m)| {
                time += dt;
                TrackPoint { time_s: time, distance_m }
            })
            .collect();
        validate_track("t.csv", &track).unwrap();
        let d = distance_at(&track, t).unwrap();
        prop_assert!((d - reference(&track, t)).abs() <= 1e-12);
        let lo = track.iter().map(|p| p.distance_m).fold(f64::INFINITY, f64::min);
        let hi = track.iter().map(|p| p.distance_m).fold(0.0, f64::max);
        prop_assert!(d >= lo - 1e-12 && d <= hi + 1e-12);
    }
}

/// Streaming a WAV reads what `read_mono` reads (the recorder shares the checks).
#[test]
fn the_recorder_reads_what_read_mono_reads() {
    let dir = fresh_dir("recorder");
    let p = dir.join("r.wav");
    write_mono(&p, &samples(3_000, 0.2), 44_100).unwrap();
    let rec = WavRecorder::open(&p, Some(44_100)).unwrap();
    assert_eq!(rec.len(), 3_000);
    assert_eq!(read_to_end(rec, 512).unwrap(), read_mono(&p, None).unwrap());
}
