//! The plots render to PNG and SVG headlessly, with the bundled font.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use lsw_detect::plot::{plot_roc, plot_trace, ImageFormat, PlotSize, Trace};
use lsw_detect::{run_mean_detector, DetectError, DetectorConfig, Intermediate, Roc};

fn out_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("lsw-detect-plots");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn roc() -> Roc {
    // A deterministic, imperfect scorer.
    let s: Vec<f64> = (0..200)
        .map(|i| ((i * 7919) % 200) as f64 / 200.0)
        .collect();
    let l: Vec<bool> = s
        .iter()
        .enumerate()
        .map(|(i, &v)| v + 0.3 * ((i % 5) as f64 / 4.0) > 0.6)
        .collect();
    Roc::new(&s, &l, Intermediate::Keep).unwrap()
}

#[test]
fn roc_plot_writes_png_and_svg() {
    let roc = roc();
    let marks = [roc.knee().unwrap(), roc.youden().unwrap()];
    for name in ["roc.png", "roc.svg"] {
        let path = out_dir().join(name);
        plot_roc(&roc, &marks, &path, PlotSize::default()).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        match ImageFormat::from_path(&path).unwrap() {
            ImageFormat::Png => {
                assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
                // Width and height from the IHDR chunk.
                let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
                let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
                assert_eq!((w, h), (900, 700));
            }
            ImageFormat::Svg => {
                let text = String::from_utf8(bytes).unwrap();
                assert!(text.contains("<svg"));
                assert!(text.contains("false positive rate"));
                assert!(text.contains("AUC"));
            }
        }
    }
}

#[test]
fn trace_plot_writes_png_and_svg_with_events() {
    let mut scores = vec![0.1f32; 200];
    scores[100..160].fill(0.92);
    let cfg = DetectorConfig::default();
    let (decisions, events) = run_mean_detector(&cfg, &scores).unwrap();
    assert_eq!(events.len(), 2);
    let envelope: Vec<f32> = (0..2000)
        .map(|i| {
            1.0 + if (950..1600).contains(&i) { 0.2 } else { 0.0 } + 0.01 * ((i % 17) as f32 / 17.0)
        })
        .collect();
    let trace = Trace {
        title: "score trace",
        scores: &scores,
        start_s: 0.0,
        window_s: cfg.window_s,
        decisions: &decisions,
        events: &events,
        threshold: cfg.threshold,
        envelope: Some((&envelope, 1000.0)),
        impact_s: Some(1.8),
    };
    for name in ["trace.png", "trace.svg"] {
        let path = out_dir().join(name);
        plot_trace(
            &trace,
            &path,
            PlotSize {
                width: 1000,
                height: 700,
            },
        )
        .unwrap();
        assert!(std::fs::metadata(&path).unwrap().len() > 1000);
    }
}

#[test]
fn plot_errors_are_typed() {
    let roc = roc();
    let err = plot_roc(&roc, &[], &out_dir().join("roc.jpg"), PlotSize::default()).unwrap_err();
    assert!(matches!(err, DetectError::Plot { .. }));
    let err = plot_roc(
        &roc,
        &[],
        &out_dir().join("tiny.png"),
        PlotSize {
            width: 10,
            height: 10,
        },
    )
    .unwrap_err();
    assert!(matches!(err, DetectError::Plot { .. }));
    let err = plot_roc(
        &roc,
        &[],
        &out_dir().join("no/such/dir/roc.png"),
        PlotSize::default(),
    )
    .unwrap_err();
    assert!(matches!(err, DetectError::Plot { .. }));
}

#[test]
fn plots_are_written_atomically() {
    let dir = out_dir().join("atomic");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let roc = roc();
    // a successful write replaces an old file completely
    let path = dir.join("roc.png");
    std::fs::write(&path, b"old contents").unwrap();
    plot_roc(&roc, &[], &path, PlotSize::default()).unwrap();
    assert_eq!(&std::fs::read(&path).unwrap()[..8], b"\x89PNG\r\n\x1a\n");
    // a failed write (the destination is a non-empty folder: the rename fails) leaves
    // it as it was and no temporary file beside it
    let blocked = dir.join("blocked.png");
    std::fs::create_dir_all(blocked.join("inside")).unwrap();
    assert!(plot_roc(&roc, &[], &blocked, PlotSize::default()).is_err());
    assert!(blocked.join("inside").is_dir());
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        names.iter().all(|n| !n.contains(".tmp-")),
        "a temporary file was left: {names:?}"
    );
}
