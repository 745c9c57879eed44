//! Joint-state tracks: the CSV format's exact round trip, interpolation against the
//! closed form, replay as a joint source, the dataset's `joints_file` and every
//! refusal as a typed error.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use lsw_core::ArmMotion;
use lsw_hw::{
    read_joints, Dataset, DatasetWriter, HwError, JointStateSource, JointTrack, RecordingMeta,
    MANIFEST_FILE, MAX_JOINTS,
};
use proptest::prelude::*;

fn fresh_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("joints-tests")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn names(n: usize) -> Vec<String> {
    (1..=n).map(|j| format!("j{j}")).collect()
}

/// A 7-joint track at 100 Hz for `dur` s: joint j moves linearly, `q_j(t) = j + (j + 1) t`.
fn linear_track(dur: f64) -> JointTrack {
    let rows = (dur * 100.0).round() as usize + 1;
    let times: Vec<f64> = (0..rows).map(|i| i as f64 / 100.0).collect();
    let pos = times
        .iter()
        .flat_map(|&t| (0..7).map(move |j| j as f64 + (j + 1) as f64 * t))
        .collect();
    JointTrack::new(names(7), times, pos).unwrap()
}

#[test]
fn interpolation_is_exact_on_a_linear_motion_and_held_outside() {
    let tr = linear_track(0.5);
    let mut q = [0.0; 7];
    for &t in &[0.0, 0.003, 0.125, 0.25, 0.4999, 0.5] {
        tr.positions_at(t, &mut q).unwrap();
        for (j, &x) in q.iter().enumerate() {
            let want = j as f64 + (j + 1) as f64 * t;
            assert!((x - want).abs() < 1e-12, "t {t} joint {j}: {x} vs {want}");
        }
    }
    // held constant before the first and after the last row
    tr.positions_at(-1.0, &mut q).unwrap();
    assert_eq!(q.to_vec(), tr.row(0).unwrap());
    tr.positions_at(9.0, &mut q).unwrap();
    assert_eq!(q.to_vec(), tr.row(tr.len() - 1).unwrap());
    assert!(matches!(
        tr.positions_at(f64::NAN, &mut q),
        Err(HwError::InvalidParameter { .. })
    ));
    assert!(matches!(
        tr.positions_at(0.1, &mut [0.0; 6]),
        Err(HwError::LengthMismatch { .. })
    ));
    assert_eq!(tr.end_s(), 0.5);
    assert!(!tr.is_empty());
}

#[test]
fn replay_returns_every_row_with_its_time_then_ends() {
    let tr = linear_track(0.05);
    let mut src = tr.replay();
    assert_eq!(src.joint_count(), 7);
    let mut q = [0.0; 7];
    for i in 0..tr.len() {
        let t = src.read_joints(&mut q).unwrap();
        assert!((t.as_secs_f64() - tr.times_s()[i]).abs() < 1e-9);
        assert_eq!(q.to_vec(), tr.row(i).unwrap());
    }
    assert!(matches!(
        src.read_joints(&mut q),
        Err(HwError::EndOfStream { .. })
    ));
}

#[test]
fn bad_tracks_in_memory_are_refused() {
    let bad = |names: Vec<String>, t: Vec<f64>, p: Vec<f64>| JointTrack::new(names, t, p).is_err();
    assert!(bad(vec![], vec![0.0], vec![]));
    assert!(bad(
        names(MAX_JOINTS + 1),
        vec![0.0],
        vec![0.0; MAX_JOINTS + 1]
    ));
    assert!(bad(vec!["a".into(), "a".into()], vec![0.0], vec![0.0; 2]));
    assert!(bad(vec!["time_s".into()], vec![0.0], vec![0.0]));
    assert!(bad(vec!["a b".into()], vec![0.0], vec![0.0]));
    assert!(bad(vec![String::new()], vec![0.0], vec![0.0]));
    assert!(bad(names(1), vec![], vec![]));
    assert!(bad(names(1), vec![0.0, 0.0], vec![0.0; 2]));
    assert!(bad(names(1), vec![0.1, 0.0], vec![0.0; 2]));
    assert!(bad(names(1), vec![-0.1], vec![0.0]));
    assert!(bad(names(1), vec![f64::NAN], vec![0.0]));
    assert!(bad(names(1), vec![0.0], vec![f64::INFINITY]));
    assert!(matches!(
        JointTrack::new(names(2), vec![0.0, 1.0], vec![0.0; 3]),
        Err(HwError::LengthMismatch { expected: 4, .. })
    ));
}

#[test]
fn bad_csv_files_name_the_line() {
    let line_of = |text: &str| match JointTrack::parse(text) {
        Err(HwError::Track { line, .. }) => line,
        other => panic!("{text:?}: {other:?}"),
    };
    assert_eq!(line_of(""), 1);
    assert_eq!(line_of("t,j1\n0,1\n"), 1);
    assert_eq!(line_of("time_s\n0\n"), 1);
    assert_eq!(line_of("time_s,j1,j1\n0,1,2\n"), 1);
    assert_eq!(line_of("time_s,j1\n"), 1);
    assert_eq!(line_of("# joints\ntime_s,j1\n0,1\n0.01\n"), 4);
    assert_eq!(line_of("time_s,j1\n0,1\n0.01,1,2\n"), 3);
    assert_eq!(line_of("time_s,j1\n0,1\n0,1\n"), 3);
    assert_eq!(line_of("time_s,j1\n0,nan\n"), 2);
    assert_eq!(line_of("time_s,j1\n0,x\n"), 2);
    assert_eq!(line_of("time_s,j1\n-1,0\n"), 2);
    let wide = format!(
        "time_s,{}\n",
        (0..=MAX_JOINTS)
            .map(|j| format!("j{j}"))
            .collect::<Vec<_>>()
            .join(",")
    );
    assert_eq!(line_of(&wide), 1);
    // comments, blank lines and spaces are fine
    let t = JointTrack::parse("# log\ntime_s, a, b\n\n0.0, 1, 2\n 0.5 ,3,4\n").unwrap();
    assert_eq!(t.names(), ["a", "b"]);
    assert_eq!(t.row(1).unwrap(), [3.0, 4.0]);
    // a file is bounded and named
    let dir = fresh_dir("read");
    let p = dir.join("j.csv");
    std::fs::write(&p, "time_s,j1\n0,1\n1,x\n").unwrap();
    match read_joints(&p) {
        Err(HwError::Track { path, line: 3, .. }) => assert_eq!(path, p),
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        read_joints(dir.join("missing.csv")),
        Err(HwError::Io { .. })
    ));
}

proptest! {
    /// Any valid track reads back bit for bit from its CSV.
    #[test]
    fn csv_round_trip_is_exact(
        n in 1usize..9,
        steps in proptest::collection::vec(1e-6f64..10.0, 1..40),
        start in 0.0f64..100.0,
        seed in proptest::collection::vec(-1e6f64..1e6, 8 * 40),
    ) {
        let mut t = start;
        let times: Vec<f64> = steps.iter().map(|s| { let now = t; t += s; now }).collect();
        let pos: Vec<f64> = seed.iter().copied().cycle().take(times.len() * n).collect();
        let tr = JointTrack::new(names(n), times, pos).unwrap();
        prop_assert_eq!(JointTrack::parse(&tr.to_csv()).unwrap(), tr);
    }
}

fn meta(id: &str) -> RecordingMeta {
    RecordingMeta::new(
        id,
        96_000,
        19_000.0,
        "field-moving-arm",
        1,
        ArmMotion::Random,
    )
}

#[test]
fn a_dataset_stores_and_validates_joint_tracks() {
    let dir = fresh_dir("dataset");
    let tr = linear_track(0.5);
    let mut w = DatasetWriter::create(&dir).unwrap();
    w.add_recording(meta("with"), &vec![0.0; 48_000], None, Some(&tr))
        .unwrap();
    w.add(meta("without"), &vec![0.0; 48_000], None).unwrap();
    let ds = w.finish().unwrap();
    let with = ds.get("with").unwrap();
    assert_eq!(with.joints_file.as_deref(), Some("with_joints.csv"));
    assert_eq!(ds.load_joints(with).unwrap().unwrap(), tr);
    assert_eq!(ds.load_joints(ds.get("without").unwrap()).unwrap(), None);
    // a recording without joints keeps the manifest as it was (no `joints_file` key)
    let text = std::fs::read_to_string(dir.join(MANIFEST_FILE)).unwrap();
    assert_eq!(text.matches("joints_file").count(), 1);

    // a joint file that goes bad after writing is refused on open, naming it
    std::fs::write(dir.join("with_joints.csv"), "time_s,j1\n0,1\n0,2\n").unwrap();
    match Dataset::open(&dir) {
        Err(HwError::Track { path, line: 3, .. }) => {
            assert!(path.ends_with("with_joints.csv"));
        }
        other => panic!("{other:?}"),
    }
    // one that ends well after its WAV (0.5 s, and rows 0.01 s apart) is refused
    std::fs::write(dir.join("with_joints.csv"), linear_track(2.0).to_csv()).unwrap();
    assert!(matches!(
        Dataset::open(&dir),
        Err(HwError::InvalidMeta {
            field: "joints_file",
            ..
        })
    ));
    std::fs::remove_file(dir.join("with_joints.csv")).unwrap();
    assert!(matches!(Dataset::open(&dir), Err(HwError::Io { .. })));
}

#[test]
fn the_writer_refuses_bad_joint_tracks_before_writing() {
    let dir = fresh_dir("writer");
    let mut w = DatasetWriter::create(&dir).unwrap();
    // ends 1.5 s after 0.5 s of samples
    let long = linear_track(2.0);
    assert!(matches!(
        w.add_recording(meta("a"), &vec![0.0; 48_000], None, Some(&long)),
        Err(HwError::InvalidMeta {
            field: "joints_file",
            ..
        })
    ));
    // named but not given
    let mut m = meta("b");
    m.joints_file = Some("b.csv".into());
    assert!(matches!(
        w.add(m, &vec![0.0; 48_000], None),
        Err(HwError::InvalidMeta {
            field: "joints_file",
            ..
        })
    ));
    // the recording's own WAV as its joint file
    let mut m = meta("c");
    m.joints_file = Some("c.wav".into());
    let short = linear_track(0.1);
    assert!(matches!(
        w.add_recording(m, &vec![0.0; 48_000], None, Some(&short)),
        Err(HwError::InvalidMeta {
            field: "joints_file",
            ..
        })
    ));
    // outside the folder
    let mut m = meta("d");
    m.joints_file = Some("../d.csv".into());
    assert!(w
        .add_recording(m, &vec![0.0; 48_000], None, Some(&short))
        .is_err());
    // nothing was written by the refused recordings
    let written: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    assert!(written.is_empty(), "{written:?}");
}
