//! The dataset format: writer/reader round trip and every validation error as a
//! typed error.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use lsw_core::ArmMotion;
use lsw_hw::{distance_at, read_track, MANIFEST_FILE};
use lsw_hw::{
    read_to_end, wav, Dataset, DatasetWriter, HwError, Manifest, RecordingMeta, TrackPoint,
};

fn fresh_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("dataset-tests")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn approach(id: &str) -> RecordingMeta {
    let mut m = RecordingMeta::new(id, 96_000, 19_000.0, "lab-static", 1, ArmMotion::Still);
    m.object = Some("hand".into());
    m.material = Some("skin".into());
    m.impact_time_s = Some(0.4);
    m.approach_angle_deg = Some(30.0);
    m.position_m = Some(0.25);
    m.speed_m_s = Some(0.1);
    m
}

fn negative(id: &str) -> RecordingMeta {
    RecordingMeta::new(
        id,
        96_000,
        19_000.0,
        "field-moving-arm",
        2,
        ArmMotion::Random,
    )
}

fn samples(n: usize, k: f32) -> Vec<f32> {
    (0..n).map(|i| (i as f32 * k).sin() * 0.5).collect()
}

fn track() -> Vec<TrackPoint> {
    (0..=40)
        .map(|i| TrackPoint {
            time_s: i as f64 * 0.01,
            distance_m: 0.2 - 0.005 * i as f64,
        })
        .collect()
}

/// Writes a small valid dataset: one approach with a track, one negative.
fn write_valid(dir: &Path) -> Dataset {
    let mut w = DatasetWriter::create(dir).unwrap();
    w.add(approach("a1"), &samples(48_000, 0.1), Some(&track()))
        .unwrap();
    w.add(negative("n1"), &samples(9_600, 0.3), None).unwrap();
    w.finish().unwrap()
}

fn edit_manifest(dir: &Path, f: impl FnOnce(&mut Manifest)) {
    let p = dir.join(MANIFEST_FILE);
    let mut m: Manifest = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    f(&mut m);
    std::fs::write(&p, serde_json::to_string_pretty(&m).unwrap()).unwrap();
}

#[test]
fn writer_and_reader_round_trip() {
    let dir = fresh_dir("round_trip");
    let ds = write_valid(&dir);
    assert_eq!(ds.len(), 2);
    let a = ds.get("a1").unwrap().clone();
    assert_eq!(a.file, "a1.wav");
    assert_eq!(a.track_file.as_deref(), Some("a1_track.csv"));
    assert!(a.is_positive());
    assert_eq!(ds.load_samples(&a).unwrap(), samples(48_000, 0.1));
    assert_eq!(ds.load_track(&a).unwrap().unwrap(), track()); // exact decimal round trip
    assert_eq!(ds.sample_count(&a), Some(48_000));
    let n = ds.get("n1").unwrap();
    assert!(!n.is_positive());
    assert_eq!(ds.load_track(n).unwrap(), None);
    assert_eq!(
        read_to_end(ds.recorder(n).unwrap(), 960).unwrap(),
        samples(9_600, 0.3)
    );
    // reopening gives the same
    assert_eq!(Dataset::open(&dir).unwrap(), ds);
    // the manifest on disk is the documented shape
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join(MANIFEST_FILE)).unwrap()).unwrap();
    let rec = &v["recordings"][1];
    assert_eq!(rec["arm_motion"], "random");
    assert!(rec["impact_time_s"].is_null());
    assert_eq!(v["recordings"][0]["carrier_hz"], 19_000.0);
}

#[test]
fn user_manifest_with_integer_wavs_and_absent_optionals_opens() {
    // what a user drops in from a field recorder: 24-bit WAVs, minimal entries
    let dir = fresh_dir("user");
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: 96_000,
        bits_per_sample: 24,
        sample_format: hound::SampleFormat::Int,
    };
    std::fs::create_dir_all(dir.join("audio")).unwrap();
    let mut w = hound::WavWriter::create(dir.join("audio/take1.wav"), spec).unwrap();
    for i in 0..96_000 {
        w.write_sample((i % 1000) * 1000).unwrap();
    }
    w.finalize().unwrap();
    std::fs::write(
        dir.join(MANIFEST_FILE),
        r#"{"recordings": [{
            "id": "take1", "file": "audio/take1.wav", "sample_rate": 96000,
            "carrier_hz": 19000, "scenario": "field", "day": 3,
            "arm_motion": "trajectory", "impact_time_s": 0.75
        }]}"#,
    )
    .unwrap();
    let ds = Dataset::open(&dir).unwrap();
    let m = &ds.recordings()[0];
    assert_eq!(
        (m.object.as_ref(), m.position_m, m.track_file.as_ref()),
        (None, None, None)
    );
    assert_eq!(ds.load_samples(m).unwrap().len(), 96_000);
}

#[test]
fn missing_manifest_and_missing_wav_name_the_path() {
    let dir = fresh_dir("missing");
    match Dataset::open(&dir).unwrap_err() {
        HwError::Io { path, cause } => {
            assert_eq!(path, dir.join(MANIFEST_FILE));
            assert_eq!(cause.kind(), std::io::ErrorKind::NotFound);
        }
        e => panic!("{e:?}"),
    }
    write_valid(&dir);
    std::fs::remove_file(dir.join("n1.wav")).unwrap();
    match Dataset::open(&dir).unwrap_err() {
        HwError::Io { path, .. } => assert_eq!(path, dir.join("n1.wav")),
        e => panic!("{e:?}"),
    }
}

#[test]
fn rate_mismatch_between_manifest_and_header() {
    let dir = fresh_dir("rate");
    write_valid(&dir);
    wav::write_mono(dir.join("n1.wav"), &samples(4_800, 0.3), 48_000).unwrap();
    match Dataset::open(&dir).unwrap_err() {
        HwError::RateMismatch {
            id,
            manifest_rate,
            file_rate,
            ..
        } => assert_eq!(
            (id.as_str(), manifest_rate, file_rate),
            ("n1", 96_000, 48_000)
        ),
        e => panic!("{e:?}"),
    }
}

#[test]
fn stereo_wav_is_refused() {
    let dir = fresh_dir("stereo");
    write_valid(&dir);
    let spec = hound::WavSpec {
        channels: 2,
        sample_rate: 96_000,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(dir.join("n1.wav"), spec).unwrap();
    for _ in 0..100 {
        w.write_sample(0i16).unwrap();
    }
    w.finalize().unwrap();
    assert!(matches!(
        Dataset::open(&dir).unwrap_err(),
        HwError::WavFormat {
            got_channels: 2,
            ..
        }
    ));
}

#[test]
fn impact_after_the_end_of_the_file() {
    let dir = fresh_dir("impact");
    write_valid(&dir);
    edit_manifest(&dir, |m| m.recordings[0].impact_time_s = Some(0.6)); // file is 0.5 s
    match Dataset::open(&dir).unwrap_err() {
        HwError::InvalidMeta { id, field, .. } => {
            assert_eq!((id.as_str(), field), ("a1", "impact_time_s"))
        }
        e => panic!("{e:?}"),
    }
    // and the writer refuses it up front
    let mut w = DatasetWriter::create(fresh_dir("impact_w")).unwrap();
    let mut m = approach("x");
    m.impact_time_s = Some(2.0);
    assert!(matches!(
        w.add(m, &samples(96_000, 0.1), None).unwrap_err(),
        HwError::InvalidMeta {
            field: "impact_time_s",
            ..
        }
    ));
}

#[test]
fn duplicate_ids() {
    let dir = fresh_dir("dup");
    write_valid(&dir);
    edit_manifest(&dir, |m| m.recordings[1].id = "a1".into());
    assert!(matches!(Dataset::open(&dir).unwrap_err(), HwError::DuplicateId { id } if id == "a1"));
    let mut w = DatasetWriter::create(fresh_dir("dup_w")).unwrap();
    w.add(negative("z"), &samples(100, 0.1), None).unwrap();
    assert!(matches!(
        w.add(negative("z"), &samples(100, 0.1), None).unwrap_err(),
        HwError::DuplicateId { .. }
    ));
    assert_eq!(w.recordings().len(), 1);
}

#[test]
fn bad_track_files() {
    let dir = fresh_dir("track");
    write_valid(&dir);
    let tp = dir.join("a1_track.csv");
    for (text, line) in [
        ("time,dist\n0,1\n", 1),                             // wrong header
        ("time_s,distance_m\n0,0.1\n0.1,abc\n", 3),          // not a number
        ("time_s,distance_m\n0,0.1\n0.2,0.1\n0.1,0.1\n", 4), // time goes back
        ("time_s,distance_m\n0,-0.1\n", 2),                  // negative distance
        ("time_s,distance_m\n0,0.1,7\n", 2),                 // three fields
        ("time_s,distance_m\n0,NaN\n", 2),                   // not finite
        ("time_s,distance_m\n", 1),                          // no rows
    ] {
        std::fs::write(&tp, text).unwrap();
        match Dataset::open(&dir).unwrap_err() {
            HwError::Track {
                path,
                line: l,
                reason,
            } => {
                assert_eq!(path, tp);
                assert_eq!(l, line, "{text:?}: {reason}");
            }
            e => panic!("{text:?}: {e:?}"),
        }
    }
    // comments and blank lines are fine
    std::fs::write(
        &tp,
        "# from the mocap\ntime_s, distance_m\n\n0,0.2\n0.5,0\n",
    )
    .unwrap();
    assert_eq!(read_track(&tp).unwrap().len(), 2);
    std::fs::remove_file(&tp).unwrap();
    assert!(matches!(
        Dataset::open(&dir).unwrap_err(),
        HwError::Io { .. }
    ));
}

#[test]
fn bad_json_and_unknown_fields() {
    let dir = fresh_dir("json");
    write_valid(&dir);
    let p = dir.join(MANIFEST_FILE);
    let text = std::fs::read_to_string(&p).unwrap();
    std::fs::write(&p, text.replacen("\"scenario\"", "\"scenaro\"", 1)).unwrap();
    let e = Dataset::open(&dir).unwrap_err();
    assert!(matches!(&e, HwError::Manifest { .. }), "{e:?}");
    assert!(e.to_string().contains("scenaro"), "{e}");
    std::fs::write(&p, "{\"recordings\": [").unwrap();
    assert!(matches!(
        Dataset::open(&dir).unwrap_err(),
        HwError::Manifest { .. }
    ));
    std::fs::write(
        &p,
        r#"{"recordings": [{"id": "x", "arm_motion": "dancing"}]}"#,
    )
    .unwrap();
    assert!(matches!(
        Dataset::open(&dir).unwrap_err(),
        HwError::Manifest { .. }
    ));
}

#[test]
fn field_validation() {
    type Edit = Box<dyn Fn(&mut RecordingMeta)>;
    let cases: Vec<(&'static str, Edit)> = vec![
        ("id", Box::new(|m| m.id = "a/b".into())),
        ("id", Box::new(|m| m.id.clear())),
        ("file", Box::new(|m| m.file = "../outside.wav".into())),
        ("file", Box::new(|m| m.file = "/abs.wav".into())),
        ("carrier_hz", Box::new(|m| m.carrier_hz = 50_000.0)),
        ("carrier_hz", Box::new(|m| m.carrier_hz = f64::NAN)),
        ("sample_rate", Box::new(|m| m.sample_rate = 0)),
        ("scenario", Box::new(|m| m.scenario.clear())),
        ("impact_time_s", Box::new(|m| m.impact_time_s = Some(-1.0))),
        (
            "approach_angle_deg",
            Box::new(|m| m.approach_angle_deg = Some(200.0)),
        ),
        ("position_m", Box::new(|m| m.position_m = Some(-0.1))),
        ("speed_m_s", Box::new(|m| m.speed_m_s = Some(f64::INFINITY))),
        ("track_file", Box::new(|m| m.track_file = Some("".into()))),
    ];
    for (field, f) in cases {
        let mut m = approach("ok");
        f(&mut m);
        match m.validate().unwrap_err() {
            HwError::InvalidMeta { field: got, .. } => assert_eq!(got, field),
            e => panic!("{field}: {e:?}"),
        }
    }
    assert!(approach("ok.v2_x-y").validate().is_ok());
    // a track file named without a track
    let mut w = DatasetWriter::create(fresh_dir("track_w")).unwrap();
    let mut m = negative("t");
    m.track_file = Some("t.csv".into());
    assert!(matches!(
        w.add(m, &samples(10, 0.1), None).unwrap_err(),
        HwError::InvalidMeta {
            field: "track_file",
            ..
        }
    ));
    let bad = [
        TrackPoint {
            time_s: 0.1,
            distance_m: 0.0,
        },
        TrackPoint {
            time_s: 0.1,
            distance_m: 0.0,
        },
    ];
    assert!(matches!(
        w.add(negative("u"), &samples(10, 0.1), Some(&bad))
            .unwrap_err(),
        HwError::Track { .. }
    ));
    assert!(matches!(
        w.add(negative("v"), &[0.0, f32::NAN], None).unwrap_err(),
        HwError::NonFinite { .. }
    ));
}

#[test]
fn writer_puts_files_in_subfolders_and_overwrites() {
    let dir = fresh_dir("sub");
    let mut w = DatasetWriter::create(&dir).unwrap();
    let mut m = negative("s1");
    m.file = "day2/s1.wav".into();
    w.add(m, &samples(100, 0.2), None).unwrap();
    let ds = w.finish().unwrap();
    assert!(dir.join("day2/s1.wav").exists());
    assert_eq!(ds.len(), 1);
    // a second writer replaces the manifest
    let mut w = DatasetWriter::create(&dir).unwrap();
    w.add(negative("s2"), &samples(100, 0.2), None).unwrap();
    let ds = w.finish().unwrap();
    assert_eq!(
        ds.recordings()
            .iter()
            .map(|m| m.id.as_str())
            .collect::<Vec<_>>(),
        ["s2"]
    );
}

/// The example manifest of docs/dataset-format.md (kept as a fixture) parses and its
/// entries validate; with WAVs of the right lengths next to it, it opens.
#[test]
fn documented_example_manifest_is_valid() {
    let fixture =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/hw/example_manifest.json");
    let text = std::fs::read_to_string(&fixture).unwrap();
    let m: Manifest = serde_json::from_str(&text).unwrap();
    assert_eq!(m.recordings.len(), 3);
    for r in &m.recordings {
        r.validate().unwrap();
    }
    assert_eq!(m.recordings[1].arm_motion, ArmMotion::Trajectory);
    assert_eq!(m.recordings[2].object, None);
    assert!(!m.recordings[2].is_positive());
    // the doc's copy is the same manifest
    let doc = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/dataset-format.md"),
    )
    .unwrap();
    let start = doc.find("```json\n").unwrap() + 8;
    let end = start + doc[start..].find("```").unwrap();
    let in_doc: Manifest = serde_json::from_str(&doc[start..end]).unwrap();
    assert_eq!(in_doc, m);

    // build the folder around it and open it
    let dir = fresh_dir("example");
    std::fs::write(dir.join(MANIFEST_FILE), &text).unwrap();
    for r in &m.recordings {
        let p = dir.join(&r.file);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        wav::write_mono(&p, &samples(96_000 * 5, 0.2), 96_000).unwrap();
    }
    std::fs::write(
        dir.join("day1/hand-0001_track.csv"),
        "time_s,distance_m\n0.0,0.30\n1.0,0.17\n2.0,0.04\n2.35,0.0\n",
    )
    .unwrap();
    let ds = Dataset::open(&dir).unwrap();
    let t = ds.load_track(&ds.recordings()[0]).unwrap().unwrap();
    assert_eq!(t.last().unwrap().distance_m, 0.0);
}

#[test]
fn track_interpolation() {
    let t = [
        TrackPoint {
            time_s: 1.0,
            distance_m: 0.3,
        },
        TrackPoint {
            time_s: 2.0,
            distance_m: 0.1,
        },
        TrackPoint {
            time_s: 4.0,
            distance_m: 0.0,
        },
    ];
    assert_eq!(distance_at(&t, 0.0), Some(0.3));
    assert_eq!(distance_at(&t, 1.0), Some(0.3));
    assert!((distance_at(&t, 1.5).unwrap() - 0.2).abs() < 1e-12);
    assert_eq!(distance_at(&t, 2.0), Some(0.1));
    assert!((distance_at(&t, 3.0).unwrap() - 0.05).abs() < 1e-12);
    assert_eq!(distance_at(&t, 9.0), Some(0.0));
    assert_eq!(distance_at(&t, f64::NAN), None);
    assert_eq!(distance_at(&[], 1.0), None);
}
