//! The command line end to end on a tiny simulated dataset: simulate → train (a tiny
//! network) → eval → score → detect → run with the UDP heartbeat, every output format
//! parsed and cross-checked (the datapoint means recomputed from the window CSV, the
//! score CSV against the window CSV, the event times against the documented time
//! base), and bad input giving a one-line message and a non-zero exit.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

use lsw_runtime::{HeartbeatMonitor, HeartbeatState, MonitorConfig};

mod common;
use common::{bin, csv, ok, run, s};

/// A failing command: exit code and its one-line message.
fn fails(args: &[&str]) -> (i32, String) {
    let out = run(args);
    assert!(!out.status.success(), "{args:?} should fail");
    let err = String::from_utf8(out.stderr).unwrap();
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    (out.status.code().unwrap_or(-1), lines.join("\n"))
}

struct Fixture {
    dir: PathBuf,
    data: PathBuf,
    model: PathBuf,
}

/// Simulates the dataset and trains the model once for all tests.
fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("aurasense-cli-e2e-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let data = dir.join("data");
        let model = dir.join("model");
        common::simulate(&data, "field-moving-arm-static-object", 3, 3, 2);
        common::train_tiny(&data, &model, &[]);
        Fixture { dir, data, model }
    })
}

fn manifest(data: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(data.join("manifest.json")).unwrap()).unwrap()
}

#[test]
fn the_model_folder_holds_checkpoint_front_end_detector_and_report() {
    let f = fixture();
    for file in [
        "model.safetensors",
        "config.json",
        "training.json",
        "detector.json",
        "watchdog.json",
        "int8.json",
        "report.json",
    ] {
        assert!(f.model.join(file).is_file(), "{file}");
    }
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(f.model.join("config.json")).unwrap())
            .unwrap();
    assert_eq!(cfg["front_end"]["sample_rate"], 96000.0);
    assert_eq!(cfg["front_end"]["mode"], "stream");
    let det: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(f.model.join("detector.json")).unwrap())
            .unwrap();
    let t = det["detector"]["threshold"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&t));
    assert!(["validation_knee", "paper"].contains(&det["threshold_source"].as_str().unwrap()));
    let model = lsw_runtime::Model::load(&f.model).unwrap();
    assert_eq!(model.config().channels, 4);
    // the watchdog calibrated from the training recordings: its carrier band holds the
    // levels those recordings showed (report.json), with the calibration's margins
    let wd = model.watchdog().expect("a calibrated watchdog");
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(f.model.join("report.json")).unwrap())
            .unwrap();
    let stats = &rep["watchdog"]["stats"];
    let lo = stats["carrier_rms_min"].as_f64().unwrap();
    let hi = stats["carrier_rms_max"].as_f64().unwrap();
    assert!(lo > 0.0 && lo <= hi, "{stats}");
    assert!((wd.carrier_min_rms - lo / 4.0).abs() < 1e-12);
    assert!((wd.carrier_max_rms - (hi * 4.0).min(1.0)).abs() < 1e-12);
    assert!(rep["watchdog"]["recordings"].as_u64().unwrap() >= 1);
}

#[test]
fn eval_json_and_csvs_agree_with_each_other_and_the_protocol() {
    let f = fixture();
    let w = f.dir.join("w.csv");
    let d = f.dir.join("d.csv");
    let plots = f.dir.join("plots");
    let out = ok(&[
        "eval",
        "--data",
        &s(&f.data),
        "--model",
        &s(&f.model),
        "--json",
        "--windows-out",
        &s(&w),
        "--decisions-out",
        &s(&d),
        "--plots",
        &s(&plots),
        "--no-progress",
    ]);
    let j: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    for key in [
        "tpr_static",
        "tpr_moving",
        "tnr",
        "accuracy",
        "window_accuracy",
        "auc",
        "window_auc",
        "threshold",
        "threshold_source",
        "per_object",
        "confusion",
        "n_positive",
        "n_negative",
        "n_static",
        "n_moving",
    ] {
        assert!(j.get(key).is_some(), "missing {key}");
    }
    assert_eq!(j["threshold_source"], "model");
    assert!(
        j["tpr_moving"].is_null(),
        "no moving objects in this scenario"
    );
    let c = &j["confusion"];
    let (tp, fn_, tn, fp) = (
        c["tp"].as_u64().unwrap(),
        c["fn"].as_u64().unwrap(),
        c["tn"].as_u64().unwrap(),
        c["fp"].as_u64().unwrap(),
    );
    assert_eq!(tp + fn_, j["n_positive"].as_u64().unwrap());
    assert_eq!(tn + fp, j["n_negative"].as_u64().unwrap());
    let man = manifest(&f.data);
    let day2: Vec<&serde_json::Value> = man["recordings"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["day"] == 2)
        .collect();
    let approaches = day2
        .iter()
        .filter(|r| !r["impact_time_s"].is_null())
        .count() as u64;
    assert_eq!(tp + fn_, approaches, "one datapoint per approach");
    // every approach of this scenario is of the static object
    assert_eq!(j["n_static"].as_u64(), Some(approaches));
    assert_eq!(j["n_moving"].as_u64(), Some(0));
    let tpr = j["tpr_static"].as_f64().unwrap();
    assert!((tpr - tp as f64 / approaches as f64).abs() < 1e-12);
    assert!((j["tnr"].as_f64().unwrap() - tn as f64 / (tn + fp) as f64).abs() < 1e-12);
    let threshold = j["threshold"].as_f64().unwrap();

    let (wh, wrows) = csv(&w);
    assert_eq!(wh, "recording,object,label,time_s,score");
    let (dh, drows) = csv(&d);
    assert_eq!(
        dh,
        "recording,object,motion,label,start_s,end_s,mean_score,decision,clearance_m"
    );
    assert_eq!(drows.len() as u64, tp + fn_ + tn + fp);
    assert_eq!(
        wrows.iter().filter(|r| r[2] == "1").count() as u64,
        30 * approaches,
        "30 windows per positive datapoint"
    );
    // every datapoint's mean is the mean of the window scores with start < time <= end
    let mut by_rec: BTreeMap<&str, Vec<(f64, f64)>> = BTreeMap::new();
    for r in &wrows {
        by_rec
            .entry(r[0].as_str())
            .or_default()
            .push((r[3].parse().unwrap(), r[4].parse().unwrap()));
    }
    let (mut tp2, mut tn2) = (0, 0);
    for r in &drows {
        let (start, end): (f64, f64) = (r[4].parse().unwrap(), r[5].parse().unwrap());
        let mean: f64 = r[6].parse().unwrap();
        let ws: Vec<f64> = by_rec[r[0].as_str()]
            .iter()
            .filter(|(t, _)| *t > start + 1e-7 && *t <= end + 1e-7)
            .map(|(_, s)| *s)
            .collect();
        assert_eq!(ws.len(), 30, "{r:?}");
        let m = ws.iter().sum::<f64>() / 30.0;
        assert!((m - mean).abs() < 1e-6, "{r:?}: {m}");
        assert_eq!(r[7] == "1", mean >= threshold);
        assert!((end - start - 0.3).abs() < 1e-6);
        match r[3].as_str() {
            "1" => {
                assert_eq!(r[2], "static");
                tp2 += u64::from(r[7] == "1");
            }
            _ => {
                assert_eq!(r[2], "");
                tn2 += u64::from(r[7] == "0");
            }
        }
    }
    assert_eq!((tp2, tn2), (tp, tn));
    for p in ["roc.png", "window_roc.png"] {
        let bytes = std::fs::read(plots.join(p)).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    }
    // --knee picks the threshold on the evaluated data, and says so
    let out = ok(&[
        "eval",
        "--data",
        &s(&f.data),
        "--model",
        &s(&f.model),
        "--json",
        "--knee",
        "--no-progress",
    ]);
    let k: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(k["threshold_source"], "knee");
    assert_eq!(
        k["auc"], j["auc"],
        "the ROC does not depend on the threshold"
    );
}

/// The first obstacle-free WAV of day 2 and its manifest entry.
fn negative_wav(f: &Fixture) -> (PathBuf, serde_json::Value) {
    let man = manifest(&f.data);
    let r = man["recordings"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["day"] == 2 && r["impact_time_s"].is_null())
        .unwrap()
        .clone();
    (f.data.join(r["file"].as_str().unwrap()), r)
}

#[test]
fn score_csv_follows_the_time_base_and_matches_eval() {
    let f = fixture();
    let (wav, meta) = negative_wav(f);
    let out = f.dir.join("scores.csv");
    ok(&[
        "score",
        &s(&wav),
        "--model",
        &s(&f.model),
        "--out",
        &s(&out),
    ]);
    let (h, rows) = csv(&out);
    assert_eq!(h, "time_s,probability");
    let n = lsw_hw::wav::read_mono(&wav, None).unwrap().len();
    // windows end at warm-up (1920) + context (28800) + k * 960 samples; the last 32
    // samples (the FIR Hilbert latency) have no aligned output yet when the file ends
    let expect = (n - 32 - 1920 - 28_800) / 960 + 1;
    assert_eq!(rows.len(), expect);
    for (k, r) in rows.iter().enumerate() {
        let t: f64 = r[0].parse().unwrap();
        assert!((t - (1920.0 + 28_800.0 + 960.0 * k as f64) / 96_000.0).abs() < 1e-6);
        let p: f64 = r[1].parse().unwrap();
        assert!((0.0..=1.0).contains(&p));
    }
    // the same windows as eval's window CSV for this recording
    let w = f.dir.join("w2.csv");
    ok(&[
        "eval",
        "--data",
        &s(&f.data),
        "--model",
        &s(&f.model),
        "--windows-out",
        &s(&w),
        "--no-progress",
    ]);
    let (_, wrows) = csv(&w);
    let id = meta["id"].as_str().unwrap();
    let mine: Vec<&Vec<String>> = wrows.iter().filter(|r| r[0] == id).collect();
    assert_eq!(mine.len(), rows.len());
    for (a, b) in mine.iter().zip(&rows) {
        assert!((a[3].parse::<f64>().unwrap() - b[0].parse::<f64>().unwrap()).abs() < 1e-6);
        assert_eq!(a[4], b[1]);
    }
}

#[test]
fn a_longer_context_starts_the_windows_later_and_keeps_the_datapoints() {
    let f = fixture();
    let model = f.dir.join("model-context-0.6");
    common::train_tiny(&f.data, &model, &["--context", "0.6"]);
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(model.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["context"], 57_600, "0.6 s at 96 kHz");
    // the window grid of score_csv_follows_the_time_base_and_matches_eval, with 0.6 s
    // of context before the first window's end instead of 0.3 s
    let (wav, _) = negative_wav(f);
    let out = f.dir.join("scores-context-0.6.csv");
    ok(&["score", &s(&wav), "--model", &s(&model), "--out", &s(&out)]);
    let (_, rows) = csv(&out);
    let n = lsw_hw::wav::read_mono(&wav, None).unwrap().len();
    assert_eq!(rows.len(), (n - 32 - 1920 - 57_600) / 960 + 1);
    for (k, r) in rows.iter().enumerate() {
        let t: f64 = r[0].parse().unwrap();
        assert!((t - (1920.0 + 57_600.0 + 960.0 * k as f64) / 96_000.0).abs() < 1e-6);
    }
    // one positive datapoint per approach whatever the context; the obstacle-free
    // recordings lose the 0.3 s datapoints that end before 0.6 s of context
    let json = |m: &Path| -> serde_json::Value {
        let out = common::eval(&f.data, m, &["--json"]);
        serde_json::from_str(&out).unwrap()
    };
    let (short, long) = (json(&f.model), json(&model));
    assert_eq!(long["n_positive"], short["n_positive"]);
    assert!(long["n_negative"].as_u64().unwrap() < short["n_negative"].as_u64().unwrap());
    // not a whole number of 0.01 s windows, or longer than 1 s
    let never = f.dir.join("never");
    for bad in ["0.305", "1.01", "0", "nan"] {
        let msg = train_refused(f, &never, &["--context", bad]);
        assert!(
            msg.contains("--context") && msg.contains("from 0.01 to 1 s"),
            "{msg}"
        );
    }
    // the paper's inputs are the paper's, over its 0.3 s
    let msg = train_refused(f, &never, &["--paper-inputs", "--context", "0.6"]);
    assert!(
        msg.contains("--paper-inputs") && msg.contains("0.3 s"),
        "{msg}"
    );
    assert!(!never.exists());
}

/// `train --data <fixture> --out OUT EXTRA...`, which must fail with exit 1: its
/// message.
fn train_refused(f: &Fixture, out: &Path, extra: &[&str]) -> String {
    let (data, out) = (s(&f.data), s(out));
    let mut args = vec!["train", "--data", &data, "--out", &out];
    args.extend_from_slice(extra);
    let (code, msg) = fails(&args);
    assert_eq!(code, 1, "{extra:?}: {msg}");
    msg
}

fn events(stdout: &str) -> Vec<serde_json::Value> {
    stdout
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            let keys: Vec<&String> = v.as_object().unwrap().keys().collect();
            assert_eq!(keys.len(), 4, "{l}");
            for k in ["event", "time_s", "reason", "score"] {
                assert!(v.get(k).is_some(), "{l}");
            }
            v
        })
        .collect()
}

#[test]
fn detect_prints_events_on_the_decision_grid() {
    let f = fixture();
    let (wav, _) = negative_wav(f);
    // threshold 0: the first decision stops, for an obstacle, and nothing clears it
    let ev = events(&ok(&[
        "detect",
        &s(&wav),
        "--model",
        &s(&f.model),
        "--threshold",
        "0",
    ]));
    assert_eq!(ev.len(), 1);
    assert_eq!(ev[0]["event"], "stop");
    assert_eq!(ev[0]["reason"], "obstacle");
    // the first decision: 30 windows after the context, (1920 + 28800 + 29 * 960) / 96 kHz
    let t0 = (1920.0 + 28_800.0 + 29.0 * 960.0) / 96_000.0;
    assert!((ev[0]["time_s"].as_f64().unwrap() - t0).abs() < 1e-9);
    // threshold 1: it clears at the first decision
    let ev = events(&ok(&[
        "detect",
        &s(&wav),
        "--model",
        &s(&f.model),
        "--threshold",
        "1",
    ]));
    assert_eq!(ev.len(), 1);
    assert_eq!(ev[0]["event"], "clear");
    // the model's threshold: events alternate, on the 0.1 s grid after the first
    let ev = events(&ok(&["detect", &s(&wav), "--model", &s(&f.model)]));
    for (i, e) in ev.iter().enumerate() {
        let t = e["time_s"].as_f64().unwrap();
        let hops = (t - t0) / 0.1;
        assert!((hops - hops.round()).abs() < 1e-6, "{e}");
        if i > 0 {
            assert_ne!(e["event"], ev[i - 1]["event"]);
        }
    }
}

#[test]
fn run_sends_the_heartbeat_over_loopback() {
    let f = fixture();
    let (wav, _) = negative_wav(f);
    let mut mon = HeartbeatMonitor::bind(&MonitorConfig {
        bind: "127.0.0.1:0".parse().unwrap(),
        timeout: Duration::from_millis(500),
        ..MonitorConfig::default()
    })
    .unwrap();
    let port = mon.local_addr().port();
    let child = bin()
        .args([
            "run",
            "--source",
            &format!("wav:{}", s(&wav)),
            "--model",
            &s(&f.model),
            "--sink",
            &format!("udp:127.0.0.1:{port}"),
            "--threshold",
            "1",
            "--realtime",
            // a debug build on a loaded CI machine: the watchdog's wall-clock limits
            // are widened so that only the heartbeat is under test here
            "--stall-ms",
            "2000",
            "--deadline-ms",
            "2000",
            "--duration",
            "1.5",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut states = Vec::new();
    let t = std::time::Instant::now();
    while t.elapsed() < Duration::from_secs(20) {
        let st = mon.wait(Duration::from_millis(50)).unwrap();
        states.push((st.state, st.reason.clone(), st.counters.valid));
        if st.counters.valid > 0
            && st.state == HeartbeatState::Stop
            && st.reason.as_deref() == Some("heartbeat-timeout")
        {
            break;
        }
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ev = events(&String::from_utf8(out.stdout).unwrap());
    assert_eq!(ev.len(), 1);
    assert_eq!(ev[0]["event"], "clear");
    // first "starting" stops, then clears (threshold 1), then silence → timeout stop
    let reasons: Vec<Option<String>> = states.iter().map(|s| s.1.clone()).collect();
    assert!(
        reasons.iter().any(|r| r.as_deref() == Some("starting")),
        "{states:?}"
    );
    assert!(
        states.iter().any(|s| s.0 == HeartbeatState::Clear),
        "{states:?}"
    );
    assert_eq!(
        states.last().unwrap().1.as_deref(),
        Some("heartbeat-timeout")
    );
    // 1.5 s in real time at one beat per 20 ms: about 75 beats, not one per block
    let valid = states.last().unwrap().2;
    assert!((30..=120).contains(&valid), "{valid} heartbeats");
}

#[test]
fn bad_input_gives_one_line_and_a_nonzero_exit() {
    let f = fixture();
    let (wav, _) = negative_wav(f);
    let m = s(&f.model);
    let missing = f.dir.join("missing.wav");
    let (code, msg) = fails(&[
        "score",
        &s(&missing),
        "--model",
        &m,
        "--out",
        &s(&f.dir.join("x.csv")),
    ]);
    assert_eq!(code, 1);
    assert!(
        msg.starts_with("error:") && msg.contains("missing.wav") && !msg.contains('\n'),
        "{msg}"
    );
    assert!(!f.dir.join("x.csv").exists(), "no output on failure");
    // a folder that is not a model
    let (code, msg) = fails(&["detect", &s(&wav), "--model", &s(&f.data)]);
    assert_eq!(code, 1);
    assert!(msg.contains("not a model folder"), "{msg}");
    // a recording of another sample rate
    let other = f.dir.join("48k.wav");
    lsw_hw::wav::write_mono(&other, &vec![0.1; 48_000], 48_000).unwrap();
    let (code, msg) = fails(&["detect", &s(&other), "--model", &m]);
    assert_eq!(code, 1);
    assert!(msg.contains("48000") && msg.contains("96000"), "{msg}");
    // a recording too short for one score is an error, not an empty success
    let short = f.dir.join("short.wav");
    lsw_hw::wav::write_mono(&short, &vec![0.1; 9_600], 96_000).unwrap();
    let (code, msg) = fails(&["detect", &s(&short), "--model", &m]);
    assert_eq!(code, 1);
    assert!(msg.contains("nothing was monitored"), "{msg}");
    // bad values and flags
    let (code, msg) = fails(&["detect", &s(&wav), "--model", &m, "--threshold", "2"]);
    assert_eq!(code, 1);
    assert!(msg.contains("--threshold"), "{msg}");
    let (code, _) = fails(&["eval", "--data", &s(&f.data), "--model", &m, "--days", "0"]);
    assert_eq!(code, 2);
    let (code, _) = fails(&["detect", &s(&wav), "--model", &m, "--bogus"]);
    assert_eq!(code, 2);
    let (code, msg) = fails(&["run", "--source", "tape:x", "--model", &m]);
    assert_eq!(code, 1);
    assert!(msg.contains("--source"), "{msg}");
    let (code, msg) = fails(&["run", "--source", "sim:nowhere", "--model", &m]);
    assert_eq!(code, 1);
    assert!(msg.contains("nowhere"), "{msg}");
    let m2 = f.dir.join("m2");
    let msg = train_refused(f, &m2, &["--features", "colour"]);
    assert!(msg.contains("colour"), "{msg}");
    let msg = train_refused(f, &m2, &["--steps", "1000000000"]);
    assert!(msg.contains("--steps"), "{msg}");
    let (code, msg) = fails(&["bench", "--preset", "fast", "--batch", "0"]);
    assert_eq!(code, 1);
    assert!(msg.contains("--batch"), "{msg}");
    // train refuses to overwrite a folder that is not a model
    let (code, msg) = fails(&[
        "train",
        "--data",
        &s(&f.data),
        "--out",
        &s(&f.data),
        "--channels",
        "2",
        "--layers",
        "2",
        "--steps",
        "1",
        "--epochs",
        "1",
    ]);
    assert_eq!(code, 1);
    assert!(msg.contains("not a model folder"), "{msg}");
    assert!(f.data.join("manifest.json").exists());
}

#[test]
fn bench_reports_its_figures_as_json() {
    let f = fixture();
    let out = ok(&[
        "bench",
        "--model",
        &s(&f.model),
        "--seconds",
        "0.3",
        "--batch",
        "2",
        "--json",
    ]);
    let j: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    let keys: Vec<&String> = j.as_object().unwrap().keys().collect();
    assert_eq!(keys.len(), 7);
    assert!(j["ms_per_window"].as_f64().unwrap() > 0.0);
    assert!(j["gflops"].as_f64().unwrap() > 0.0);
    assert_eq!(j["threads"], 1);
    assert_eq!(j["batch"], 2);
    assert_eq!(j["precision"], "f32");
    let f32_kernel = lsw_nn::engine::Engine::new(
        &lsw_nn::CnnWeights::init(&lsw_nn::CnnConfig::fast(), 1).unwrap(),
        lsw_nn::engine::EngineConfig::default(),
    )
    .unwrap()
    .kernel();
    assert_eq!(j["kernel"], f32_kernel);
    assert_eq!(j["backend"], "engine");
    // int8 on the model's calibration, on the kernel CPUID chose, then the portable one
    for kernel in [None, Some("portable")] {
        let mut args = vec![
            "bench",
            "--model",
            f.model.to_str().unwrap(),
            "--seconds",
            "0.2",
            "--precision",
            "int8",
            "--json",
        ];
        if let Some(k) = kernel {
            args.extend(["--kernel", k]);
        }
        let j: serde_json::Value = serde_json::from_str(ok(&args).trim()).unwrap();
        assert_eq!(j["precision"], "int8");
        let available: Vec<&str> = lsw_nn::engine::Kernel::available()
            .into_iter()
            .map(|k| k.name())
            .collect();
        let k = j["kernel"].as_str().unwrap();
        assert!(available.contains(&k), "{k} not in {available:?}");
        if let Some(want) = kernel {
            assert_eq!(k, want);
        } else {
            assert_eq!(k, lsw_nn::engine::Kernel::detect().name());
        }
    }
    // f32 on faer's GEMM; an int8 kernel's name is not an f32 kernel.
    let j: serde_json::Value = serde_json::from_str(
        ok(&[
            "bench",
            "--preset",
            "fast",
            "--seconds",
            "0.2",
            "--kernel",
            "faer",
            "--json",
        ])
        .trim(),
    )
    .unwrap();
    assert_eq!(j["kernel"], "faer");
    let (code, msg) = fails(&["bench", "--preset", "fast", "--kernel", "portable"]);
    assert_eq!(code, 1);
    assert!(msg.contains("expected avx512f or faer"), "{msg}");
}

/// The int8 path through the CLI: `train` calibrated it on the training day, `score
/// --precision int8` gives the same windows with probabilities close to f32's, and
/// `quantize` rewrites the calibration from the same recordings.
#[test]
fn int8_scores_track_f32_and_quantize_recalibrates() {
    let f = fixture();
    let (wav, _) = negative_wav(f);
    let score = |precision: &str, model: &Path| {
        let out = f.dir.join(format!(
            "scores-{precision}-{}.csv",
            model.file_name().unwrap().to_string_lossy()
        ));
        ok(&[
            "score",
            &s(&wav),
            "--model",
            &s(model),
            "--out",
            &s(&out),
            "--precision",
            precision,
        ]);
        csv(&out).1
    };
    let a = score("f32", &f.model);
    let b = score("int8", &f.model);
    assert_eq!(a.len(), b.len());
    let (mut worst, mut sum) = (0.0f64, 0.0f64);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x[0], y[0]);
        let d = (x[1].parse::<f64>().unwrap() - y[1].parse::<f64>().unwrap()).abs();
        worst = worst.max(d);
        sum += d;
    }
    // a 4-channel network has few weights per output to average the rounding over:
    // the bound is on the typical window, with a looser one on the worst
    let mean = sum / a.len() as f64;
    assert!(
        mean < 0.05 && worst < 0.2,
        "int8 differs from f32 by {mean} on average, up to {worst}"
    );
    // quantize on a copy of the model writes an equivalent calibration
    let copy = f.dir.join("model-q");
    common::copy_files(&f.model, &copy, &["int8.json"]);
    let (code, msg) = fails(&[
        "score",
        &s(&wav),
        "--model",
        &s(&copy),
        "--out",
        &s(&f.dir.join("never.csv")),
        "--precision",
        "int8",
    ]);
    assert_eq!(code, 1);
    assert!(msg.contains("int8.json"), "{msg}");
    let out = ok(&[
        "quantize",
        "--model",
        &s(&copy),
        "--data",
        &s(&f.data),
        "--json",
    ]);
    let j: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert!(j["windows"].as_u64().unwrap() >= 1);
    let want = lsw_runtime::Model::load(&f.model).unwrap();
    let got = lsw_runtime::Model::load(&copy).unwrap();
    assert_eq!(
        got.int8(),
        want.int8(),
        "the same recordings give the same ranges"
    );
    assert_eq!(score("int8", &copy), b);
    let (code, _) = fails(&[
        "quantize",
        "--model",
        &s(&copy),
        "--data",
        &s(&f.data),
        "--windows",
        "0",
    ]);
    assert_eq!(code, 1);
}

#[test]
fn every_subcommand_has_help() {
    for c in [
        "simulate",
        "analyze",
        "calibrate",
        "train",
        "eval",
        "score",
        "detect",
        "run",
        "bench",
    ] {
        let out = ok(&[c, "--help"]);
        assert!(out.contains("Usage"), "{c}");
    }
}
