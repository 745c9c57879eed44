//! The SVM on the command line, end to end on a tiny simulated `field-static-arm`
//! dataset: `train --classifier svm` (day 1) writes an SVM model folder, `eval` (day 2)
//! reports it with the CNN's protocol, the datapoint scores agree with an independent
//! recomputation through the libraries (front end, `svm_features`, `Svm::decision`),
//! the datapoints are the CNN's own (same spans as a tiny CNN's `--decisions-out`),
//! and whatever makes no sense for an SVM is refused with a clear message.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use lsw_dsp::frontend::{FrontEnd, FrontEndConfig};
use lsw_nn::{svm_features, Svm, SvmFeatureConfig};

mod common;
use common::{eval, ok, run, s};

/// A failing command: exit code 1 and its one-line message.
fn fails(args: &[&str]) -> String {
    let out = run(args);
    assert_eq!(out.status.code(), Some(1), "{args:?} should fail with 1");
    let err = String::from_utf8(out.stderr).unwrap();
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{args:?}: one line expected: {err}");
    lines[0].to_string()
}

struct Fixture {
    dir: PathBuf,
    data: PathBuf,
    model: PathBuf,
}

/// Simulates the dataset (24 objects × 1 approach and 3 obstacle-free recordings per
/// day) and trains the SVM on day 1, once for all tests.
fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("cli_svm");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let data = dir.join("data");
        let model = dir.join("svm-model");
        common::simulate(&data, "field-static-arm", 5, 1, 3);
        ok(&[
            "train",
            "--classifier",
            "svm",
            "--data",
            &s(&data),
            "--out",
            &s(&model),
            "--no-progress",
        ]);
        Fixture { dir, data, model }
    })
}

fn json_file(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn csv(path: &Path) -> Vec<Vec<String>> {
    let (header, rows) = common::csv(path);
    assert_eq!(
        header,
        "recording,object,motion,label,start_s,end_s,mean_score,decision,clearance_m"
    );
    rows
}

#[test]
fn the_svm_model_folder_holds_the_svm_its_config_and_a_report() {
    let f = fixture();
    let mut files: Vec<String> = std::fs::read_dir(&f.model)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert_eq!(files, ["report.json", "svm.json", "svm_config.json"]);
    let cfg = json_file(&f.model.join("svm_config.json"));
    assert_eq!(cfg["classifier"], "svm");
    let fe: FrontEndConfig = serde_json::from_value(cfg["front_end"].clone()).unwrap();
    assert_eq!(fe, FrontEndConfig::for_signal(96_000.0, 19_000.0));
    let fc: SvmFeatureConfig = serde_json::from_value(cfg["features"].clone()).unwrap();
    assert_eq!(fc, SvmFeatureConfig::default());
    let svm = Svm::load(&f.model.join("svm.json")).unwrap();
    let r = json_file(&f.model.join("report.json"));
    assert_eq!(r["classifier"], "svm");
    // day 1: 24 approaches, 3 obstacle-free recordings of several 0.3 s windows each
    assert_eq!(r["n_positive"], 24);
    let n_neg = r["n_negative"].as_u64().unwrap();
    assert!(n_neg >= 6, "{r}");
    assert_eq!(r["n_negative"], r["n_negative_available"]);
    assert_eq!(r["negative_subsample"], "none");
    assert_eq!(r["support_vectors"], svm.support().len());
    assert_eq!(r["C"].as_f64().unwrap(), svm.c());
    assert_eq!(r["gamma"].as_f64().unwrap(), svm.gamma());
    let bal = r["cv_balanced_accuracy"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&bal), "{r}");
    assert!(r["fit_seconds"].as_f64().unwrap() >= 0.0);
    assert_eq!(r["train_days"], serde_json::json!([1]));
}

#[test]
fn eval_reports_both_classes_and_no_window_metrics() {
    let f = fixture();
    let out = eval(&f.data, &f.model, &["--json"]);
    let r: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(r["n_positive"], 24, "{r}");
    assert!(r["n_negative"].as_u64().unwrap() > 0, "{r}");
    for k in ["tpr_moving", "tnr", "accuracy", "auc"] {
        let v = r[k].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&v), "{k}: {r}");
    }
    // static-arm approaches are hand-held moving objects
    assert!(r["tpr_static"].is_null());
    assert!(r["window_accuracy"].is_null(), "{r}");
    assert!(r["window_auc"].is_null(), "{r}");
    assert_eq!(r["threshold"], 0.5);
    assert_eq!(r["threshold_source"], "model");
    let c = &r["confusion"];
    let n = |k: &str| c[k].as_u64().unwrap();
    assert_eq!(n("tp") + n("fn"), 24);
    assert_eq!(n("tn") + n("fp"), r["n_negative"].as_u64().unwrap());
    // --knee and --threshold keep working
    let knee: serde_json::Value =
        serde_json::from_str(eval(&f.data, &f.model, &["--json", "--knee"]).trim()).unwrap();
    assert_eq!(knee["threshold_source"], "knee");
    let t = knee["threshold"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&t));
    // the human summary has no window line
    let text = eval(&f.data, &f.model, &["--threshold", "0.9"]);
    assert!(text.contains("threshold 0.9000 (given)"), "{text}");
    assert!(!text.contains("windows:"), "{text}");
}

/// The datapoint scores of `--decisions-out`, recomputed through the libraries: the
/// recording's front end, `svm_features` of its 0.3 s span, `Svm::decision`, logistic.
#[test]
fn datapoint_scores_agree_with_an_independent_recomputation() {
    let f = fixture();
    let d = f.dir.join("svm-decisions.csv");
    eval(&f.data, &f.model, &["--decisions-out", &s(&d)]);
    let rows = csv(&d);
    let cfg = json_file(&f.model.join("svm_config.json"));
    let fe: FrontEndConfig = serde_json::from_value(cfg["front_end"].clone()).unwrap();
    let fc: SvmFeatureConfig = serde_json::from_value(cfg["features"].clone()).unwrap();
    let svm = Svm::load(&f.model.join("svm.json")).unwrap();
    let origin = FrontEnd::new(&fe).unwrap().origin_samples();
    let fs = 96_000.0;
    let manifest = json_file(&f.data.join("manifest.json"));
    let recs = manifest["recordings"].as_array().unwrap();
    let (mut n_pos, mut n_neg) = (0, 0);
    let mut last: Option<(String, Vec<lsw_dsp::Complex32>)> = None;
    for row in &rows {
        let m = recs.iter().find(|r| r["id"] == row[0].as_str()).unwrap();
        assert_eq!(m["day"], 2, "only the test day is evaluated");
        let start: f64 = row[4].parse().unwrap();
        let end: f64 = row[5].parse().unwrap();
        assert!((end - start - 0.3).abs() < 1e-6);
        if row[3] == "1" {
            n_pos += 1;
            // the 30 grid windows nearest to [impact - 0.5 s, impact - 0.2 s)
            let impact = m["impact_time_s"].as_f64().unwrap();
            assert!((start - (impact - 0.5)).abs() <= 0.005 + 1e-6, "{row:?}");
        } else {
            n_neg += 1;
        }
        if last.as_ref().map(|l| l.0 != row[0]).unwrap_or(true) {
            let wav = f.data.join(m["file"].as_str().unwrap());
            let x = lsw_hw::wav::read_mono(&wav, Some(96_000)).unwrap();
            last = Some((row[0].clone(), FrontEnd::analytic(&fe, &x).unwrap()));
        }
        let z = &last.as_ref().unwrap().1;
        let a = ((start * fs).round() as i64 - origin) as usize;
        let x = svm_features(&fc, &z[a..a + 28_800]).unwrap();
        let want = 1.0 / (1.0 + (-svm.decision(&x).unwrap()).exp());
        let got: f64 = row[6].parse().unwrap();
        assert!((got - want).abs() < 1e-9, "{row:?}: recomputed {want}");
        assert_eq!(row[7], if got >= 0.5 { "1" } else { "0" });
    }
    assert_eq!(n_pos, 24);
    assert!(n_neg > 0);
}

/// The SVM's datapoints are the CNN's: a tiny CNN's `--decisions-out` has the same
/// recordings, labels and spans.
#[test]
fn the_datapoints_are_the_cnns() {
    let f = fixture();
    let cnn = f.dir.join("cnn-model");
    ok(&[
        "train",
        "--data",
        &s(&f.data),
        "--out",
        &s(&cnn),
        "--channels",
        "2",
        "--layers",
        "2",
        "--steps",
        "1",
        "--epochs",
        "1",
        "--batch",
        "2",
        "--no-progress",
    ]);
    let (dc, ds) = (f.dir.join("cnn-d.csv"), f.dir.join("svm-d.csv"));
    for (model, out) in [(&cnn, &dc), (&f.model, &ds)] {
        eval(&f.data, model, &["--decisions-out", &s(out)]);
    }
    let geometry =
        |p: &Path| -> Vec<Vec<String>> { csv(p).into_iter().map(|r| r[..6].to_vec()).collect() };
    assert_eq!(geometry(&dc), geometry(&ds));
    // a CNN does not replace an SVM folder
    let msg = fails(&[
        "train",
        "--data",
        &s(&f.data),
        "--out",
        &s(&f.model),
        "--epochs",
        "1",
        "--no-progress",
    ]);
    assert!(msg.contains("an SVM model folder"), "{msg}");
    // an SVM replaces a CNN folder whole
    ok(&[
        "train",
        "--classifier",
        "svm",
        "--data",
        &s(&f.data),
        "--out",
        &s(&cnn),
        "--no-progress",
    ]);
    assert!(cnn.join("svm.json").is_file());
    assert!(!cnn.join("config.json").exists());
}

#[test]
fn cnn_flags_are_refused_with_the_svm() {
    let f = fixture();
    let out = f.dir.join("refused");
    for extra in [
        &["--epochs", "2"][..],
        &["--features", "envelope"],
        &["--preset", "paper"],
        &["--val-fraction", "0.3"],
        &["--paper-inputs"],
        &["--channels", "4"],
        &["--lr", "0.01"],
        &["--context", "0.6"],
    ] {
        let mut args = vec![
            "train",
            "--classifier",
            "svm",
            "--data",
            f.data.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--no-progress",
        ];
        args.extend_from_slice(extra);
        let msg = fails(&args);
        assert!(msg.contains(extra[0]), "{extra:?}: {msg}");
        assert!(msg.contains("only for --classifier cnn"), "{msg}");
        assert!(!out.exists(), "nothing is written");
    }
    // a folder that is not a model is not replaced
    let other = f.dir.join("not-a-model");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("keep.txt"), "x").unwrap();
    let msg = fails(&[
        "train",
        "--classifier",
        "svm",
        "--data",
        &s(&f.data),
        "--out",
        &s(&other),
        "--no-progress",
    ]);
    assert!(msg.contains("not a model folder"), "{msg}");
    assert!(other.join("keep.txt").is_file());
}

#[test]
fn only_eval_takes_an_svm_folder() {
    let f = fixture();
    let m = s(&f.model);
    let wav = s(&f.data.join("field-static-arm-d2-book-end-000.wav"));
    let scores = s(&f.dir.join("scores.csv"));
    let data = s(&f.data);
    for args in [
        vec!["detect", wav.as_str(), "--model", &m],
        vec!["score", wav.as_str(), "--model", &m, "--out", &scores],
        vec!["run", "--source", "sim", "--model", &m, "--duration", "1"],
        vec!["quantize", "--model", &m, "--data", &data],
        vec!["bench", "--model", &m, "--seconds", "0.1"],
    ] {
        let msg = fails(&args);
        assert!(
            msg.contains("an SVM model: only `eval` takes it"),
            "{args:?}: {msg}"
        );
    }
    assert!(!f.dir.join("scores.csv").exists());
    // no window scores: --windows-out is refused, --plots writes roc.png only
    let w = f.dir.join("w.csv");
    let msg = fails(&[
        "eval",
        "--data",
        &data,
        "--model",
        &m,
        "--windows-out",
        &s(&w),
        "--no-progress",
    ]);
    assert!(
        msg.contains("--windows-out") && msg.contains("SVM"),
        "{msg}"
    );
    assert!(!w.exists());
    let msg = fails(&[
        "eval",
        "--data",
        &data,
        "--model",
        &m,
        "--precision",
        "int8",
        "--no-progress",
    ]);
    assert!(msg.contains("SVM"), "{msg}");
    let plots = f.dir.join("plots");
    eval(&f.data, &f.model, &["--plots", &s(&plots)]);
    assert!(plots.join("roc.png").is_file());
    assert!(!plots.join("window_roc.png").exists());
}

/// The library API the examples use works on an SVM folder.
#[test]
fn the_evaluation_api_serves_an_svm() {
    use clap::Parser;
    let f = fixture();
    let cli = aurasense_cli::Cli::try_parse_from([
        "aurasense",
        "eval",
        "--data",
        &s(&f.data),
        "--model",
        &s(&f.model),
        "--no-progress",
    ])
    .unwrap();
    let aurasense_cli::Command::Eval(a) = cli.command else {
        panic!("not eval");
    };
    let ev = aurasense_cli::cmd::eval::evaluate(&a).unwrap();
    assert!(!ev.has_window_scores());
    assert_eq!(ev.model_threshold, 0.5);
    assert!(ev.scored.iter().all(|x| x.trial.scores.is_empty()));
    assert_eq!(ev.points.iter().filter(|p| p.positive).count(), 24);
    let knee = ev.knee().unwrap();
    let r = ev
        .report(aurasense_cli::cmd::eval::Cut::at(knee), "knee")
        .unwrap();
    assert!(r["window_auc"].is_null());
    assert!(ev.write_windows(&f.dir.join("api-w.csv")).is_err());
    assert!(!f.dir.join("api-w.csv").exists());
}
