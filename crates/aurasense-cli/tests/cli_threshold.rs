//! The detector threshold chosen on the training day's validation recordings, by rule:
//! `train --threshold-tnr T` and `aurasense threshold [--tnr T]` against an independent
//! recomputation from `eval --decisions-out` on the same recordings (the lowest
//! datapoint score at which the obstacle-free datapoints' TNR is at least `T`), and
//! every refusal with its message; and `eval --validation`, which scores exactly those
//! recordings.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod common;
use common::{run, s, TinyStudy};

/// A tiny moving-arm static-object study and a tiny network trained on its day 1, once.
fn fixture() -> &'static TinyStudy {
    static F: OnceLock<TinyStudy> = OnceLock::new();
    F.get_or_init(|| {
        common::tiny_study(
            "cli_threshold",
            "field-moving-arm-static-object",
            5,
            3,
            4,
            &[],
        )
    })
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// A copy of the fixture's model folder.
fn copy_model(name: &str) -> PathBuf {
    let f = fixture();
    let to = f.dir.join(name);
    common::copy_files(&f.model, &to, &[]);
    to
}

/// A failing command: exit code 1 and its stderr.
fn fails(args: &[&str]) -> String {
    let out = run(args);
    assert_eq!(out.status.code(), Some(1), "{args:?} should fail with 1");
    String::from_utf8(out.stderr).unwrap()
}

/// `aurasense threshold --model MODEL --data FIXTURE EXTRA... --no-progress`, which must
/// succeed: its stdout.
fn choose(model: &Path, extra: &[&str]) -> String {
    let (model, data) = (s(model), s(&fixture().data));
    let mut args = vec!["threshold", "--model", &model, "--data", &data];
    args.extend_from_slice(extra);
    args.push("--no-progress");
    common::ok(&args)
}

/// `eval --decisions-out` of `model` on the fixture's data with `days` (the days'
/// flag), into `PREFIX-MODEL.csv`: its header and rows.
fn decisions(model: &Path, prefix: &str, days: &[&str]) -> (String, Vec<Vec<String>>) {
    let f = fixture();
    let out = f.dir.join(format!(
        "{prefix}-{}.csv",
        model.file_name().unwrap().to_str().unwrap()
    ));
    let path = s(&out);
    common::eval(
        &f.data,
        model,
        &[days, &["--decisions-out", &path]].concat(),
    );
    common::csv(&out)
}

/// The validation recordings' datapoints, independently: `eval --decisions-out` on the
/// training day, kept to the recordings `report.json` lists.
fn validation_datapoints(model: &Path) -> Vec<(f64, bool)> {
    let report = json(&model.join("report.json"));
    let names: Vec<String> = report["validation_recordings"]
        .as_array()
        .unwrap()
        .iter()
        // one dataset: `0/ID`; eval names a recording of a single dataset by its id
        .map(|v| v.as_str().unwrap().trim_start_matches("0/").to_string())
        .collect();
    assert!(!names.is_empty());
    let (header, rows) = decisions(model, "decisions", &["--days", "1"]);
    assert!(header.starts_with("recording,object,motion,label,start_s,end_s,mean_score"));
    let points: Vec<(f64, bool)> = rows
        .iter()
        .filter(|r| names.contains(&r[0]))
        .map(|r| (r[6].parse().unwrap(), r[3] == "1"))
        .collect();
    let seen: std::collections::BTreeSet<&String> = rows
        .iter()
        .map(|r| &r[0])
        .filter(|n| names.contains(n))
        .collect();
    assert_eq!(seen.len(), names.len(), "every validation recording scored");
    assert!(points.iter().any(|p| p.1) && points.iter().any(|p| !p.1));
    points
}

/// The lowest datapoint score `t` with `#(negatives scoring below t) / #negatives >= target`
/// (a datapoint is positive when its score is at least the threshold).
fn lowest_for_tnr(points: &[(f64, bool)], target: f64) -> Option<f64> {
    let negatives: Vec<f64> = points.iter().filter(|p| !p.1).map(|p| p.0).collect();
    let mut candidates: Vec<f64> = points.iter().map(|p| p.0).collect();
    candidates.sort_by(f64::total_cmp);
    candidates.into_iter().find(|&t| {
        let below = negatives.iter().filter(|&&x| x < t).count();
        below as f64 / negatives.len() as f64 >= target - 1e-12
    })
}

#[test]
fn threshold_chooses_on_the_validation_recordings_by_rule() {
    let f = fixture();
    let trained = json(&f.model.join("detector.json"));
    assert_eq!(trained["threshold_source"], "validation_knee");
    let knee = trained["detector"]["threshold"].as_f64().unwrap();
    let points = validation_datapoints(&f.model);
    let mut chosen = 0;
    for (i, target) in [0.5, 0.9, 1.0].into_iter().enumerate() {
        let m = copy_model(&format!("tnr-{i}"));
        let args = [
            "threshold",
            "--model",
            &s(&m),
            "--data",
            &s(&f.data),
            "--tnr",
            &target.to_string(),
            "--json",
            "--no-progress",
        ];
        match lowest_for_tnr(&points, target) {
            Some(want) => {
                let out: serde_json::Value = serde_json::from_str(&common::ok(&args)).unwrap();
                let det = json(&m.join("detector.json"));
                assert_eq!(det["threshold_source"], "validation_tnr");
                let got = det["detector"]["threshold"].as_f64().unwrap();
                assert!((got - want).abs() < 1e-9, "TNR {target}: {got} vs {want}");
                assert!(out["tnr"].as_f64().unwrap() >= target - 1e-12, "{out}");
                assert_eq!(out["previous_threshold"].as_f64().unwrap(), knee);
                let report = json(&m.join("report.json"));
                assert_eq!(report["threshold"]["tnr_target"].as_f64(), Some(target));
                assert_eq!(report["threshold"]["threshold"].as_f64(), Some(got));
                // the rest of the report and the weights are kept
                assert_eq!(
                    report["epochs"],
                    json(&f.model.join("report.json"))["epochs"]
                );
                assert_eq!(
                    std::fs::read(m.join("model.safetensors")).unwrap(),
                    std::fs::read(f.model.join("model.safetensors")).unwrap()
                );
                // and eval takes the new threshold as the model's own
                let v: serde_json::Value =
                    serde_json::from_str(&common::eval(&f.data, &m, &["--json"])).unwrap();
                assert_eq!(v["threshold"].as_f64(), Some(got));
                chosen += 1;
            }
            None => {
                let err = fails(&args);
                assert!(err.contains("no threshold reaches TNR"), "{err}");
                assert_eq!(
                    json(&m.join("detector.json")),
                    trained,
                    "a failed choice leaves the model as it was"
                );
            }
        }
    }
    // TNR 0.5 is always reachable with two obstacle-free datapoints or more
    assert!(chosen >= 1);
    // without --tnr: the knee again, exactly as train chose it
    let m = copy_model("knee");
    choose(&m, &[]);
    assert_eq!(json(&m.join("detector.json")), trained);
}

#[test]
fn train_with_a_tnr_target_chooses_as_the_threshold_command_does() {
    let f = fixture();
    let m = f.dir.join("trained-tnr");
    common::train_tiny(&f.data, &m, &["--threshold-tnr", "0.5"]);
    let det = json(&m.join("detector.json"));
    assert_eq!(det["threshold_source"], "validation_tnr");
    // training is deterministic: the same weights as the fixture's
    assert_eq!(
        std::fs::read(m.join("model.safetensors")).unwrap(),
        std::fs::read(f.model.join("model.safetensors")).unwrap()
    );
    let want = lowest_for_tnr(&validation_datapoints(&f.model), 0.5).unwrap();
    let got = det["detector"]["threshold"].as_f64().unwrap();
    assert!((got - want).abs() < 1e-9, "{got} vs {want}");
}

#[test]
fn bad_targets_and_other_data_are_refused() {
    let f = fixture();
    let m = copy_model("refused");
    let base = ["threshold", "--model", &s(&m), "--data", &s(&f.data)];
    for bad in ["0", "1.5", "NaN", "-0.2"] {
        let flag = format!("--tnr={bad}");
        let mut args = base.to_vec();
        args.push(&flag);
        let err = fails(&args);
        assert!(err.contains("--tnr") && err.contains("at most 1"), "{err}");
    }
    let err = fails(&[
        "train",
        "--data",
        &s(&f.data),
        "--out",
        &s(&f.dir.join("never")),
        "--threshold-tnr",
        "2",
    ]);
    assert!(err.contains("--threshold-tnr 2"), "{err}");
    assert!(!f.dir.join("never").exists());
    // the folders must be the ones it was trained on
    let err = fails(&[
        "threshold",
        "--model",
        &s(&m),
        "--data",
        &s(&f.data),
        "--data",
        &s(&f.data),
    ]);
    assert!(
        err.contains("2 folders given, the model was trained on 1"),
        "{err}"
    );
    // another dataset (of the same scenario: the same recording ids) is refused by folder
    let other = f.dir.join("other");
    let err = fails(&["threshold", "--model", &s(&m), "--data", &s(&other)]);
    assert!(err.contains("the model was trained on"), "{err}");
    // the same folder by another path is the same folder
    let dotted = f.dir.join(".").join("data");
    common::ok(&[
        "threshold",
        "--model",
        &s(&m),
        "--data",
        &s(&dotted),
        "--no-progress",
    ]);
    // a validation recording gone from the folder
    let report = json(&m.join("report.json"));
    let mut edited = report.clone();
    edited["validation_recordings"]
        .as_array_mut()
        .unwrap()
        .push("0/no-such-recording".into());
    std::fs::write(m.join("report.json"), edited.to_string()).unwrap();
    let err = fails(&base);
    assert!(
        err.contains("validation recording 0/no-such-recording is not in the --data folders"),
        "{err}"
    );
    std::fs::write(m.join("report.json"), report.to_string()).unwrap();
    // a folder without the training report
    std::fs::remove_file(m.join("report.json")).unwrap();
    let err = fails(&base);
    assert!(err.contains("report.json"), "{err}");
    assert_eq!(
        json(&m.join("detector.json")),
        json(&f.model.join("detector.json"))
    );
}

#[test]
fn eval_on_the_validation_recordings_scores_exactly_the_held_out_ones() {
    let f = fixture();
    // independently: the training day's datapoints, kept to report.json's list
    let mut want = validation_datapoints(&f.model);
    let out = f.dir.join("validation-decisions.csv");
    let v: serde_json::Value = serde_json::from_str(&common::eval(
        &f.data,
        &f.model,
        &["--validation", "--json", "--decisions-out", &s(&out)],
    ))
    .unwrap();
    let (_, rows) = common::csv(&out);
    let mut got: Vec<(f64, bool)> = rows
        .iter()
        .map(|r| (r[6].parse().unwrap(), r[3] == "1"))
        .collect();
    for v in [&mut want, &mut got] {
        v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    }
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(&want) {
        assert!((g.0 - w.0).abs() < 1e-12 && g.1 == w.1, "{g:?} vs {w:?}");
    }
    let positives = want.iter().filter(|p| p.1).count() as u64;
    assert_eq!(v["n_positive"].as_u64(), Some(positives));
    assert_eq!(
        v["n_negative"].as_u64(),
        Some(want.len() as u64 - positives)
    );
    // not beside --days, and only with the folders the model was trained on
    let (data, model) = (s(&f.data), s(&f.model));
    let base = ["eval", "--data", &data, "--model", &model, "--validation"];
    let o = run(&[&base[..], &["--days", "1"]].concat());
    let err = String::from_utf8(o.stderr).unwrap();
    assert!(
        !o.status.success() && err.contains("cannot be used with"),
        "{err}"
    );
    let other = f.dir.join("validation-decisions.csv");
    let err = fails(&[
        "eval",
        "--data",
        &s(&other),
        "--model",
        &model,
        "--validation",
    ]);
    assert!(err.contains("the model was trained on"), "{err}");
}

/// The validation datapoints of a guarded model with their least own-link clearance:
/// `(score, positive, clearance_m, decision)` from `eval --decisions-out` on the
/// training day, kept to the recordings `report.json` lists.
fn guarded_validation_datapoints(model: &Path) -> Vec<(f64, bool, f64, bool)> {
    let (header, rows) = decisions(model, "guarded", &["--validation"]);
    assert!(header.ends_with(",decision,clearance_m"), "{header}");
    rows.iter()
        .map(|r| {
            (
                r[6].parse().unwrap(),
                r[3] == "1",
                r[8].parse().unwrap(),
                r[7] == "1",
            )
        })
        .collect()
}

/// The knee of `(score, positive)` points, independently: the score closest to
/// `(fpr, tpr) = (0, 1)` as a threshold, the highest of ties.
fn knee_of(points: &[(f64, bool)]) -> f64 {
    let pos = points.iter().filter(|p| p.1).count() as f64;
    let neg = points.iter().filter(|p| !p.1).count() as f64;
    let mut candidates: Vec<f64> = points.iter().map(|p| p.0).collect();
    candidates.sort_by(|a, b| b.total_cmp(a));
    candidates.dedup();
    let mut best = (f64::INFINITY, f64::NAN);
    for t in candidates {
        let tpr = points.iter().filter(|p| p.1 && p.0 >= t).count() as f64 / pos;
        let fpr = points.iter().filter(|p| !p.1 && p.0 >= t).count() as f64 / neg;
        let d = fpr.hypot(1.0 - tpr);
        if d < best.0 {
            best = (d, t);
        }
    }
    best.1
}

#[test]
fn an_own_link_guard_is_chosen_on_the_validation_datapoints_by_their_clearance() {
    let f = fixture();
    let guard_with = |m: &Path, clearance: &str| -> serde_json::Value {
        serde_json::from_str(&choose(m, &["--own-guard", clearance, "--json"])).unwrap()
    };
    // a guard of 1 mm reaches no datapoint: the knee as train chose it, the guard's
    // threshold the same; and it gives every datapoint's clearance
    let probe = copy_model("guard-probe");
    guard_with(&probe, "0.001");
    let trained = json(&f.model.join("detector.json"));
    let det = json(&probe.join("detector.json"));
    assert_eq!(
        det["detector"]["threshold"],
        trained["detector"]["threshold"]
    );
    assert_eq!(
        det["detector"]["own_guard"]["threshold"],
        trained["detector"]["threshold"]
    );
    let all = guarded_validation_datapoints(&probe);
    // a guard just below the approaches' least clearance: they stay beyond it, some
    // obstacle-free datapoints of the fixture's trajectory fall within
    let clearance = all
        .iter()
        .filter(|p| p.1)
        .map(|p| p.2)
        .fold(f64::INFINITY, f64::min);
    let m = copy_model("guard");
    let out = guard_with(&m, &clearance.to_string());
    let det = json(&m.join("detector.json"));
    let (far, guard) = (
        det["detector"]["threshold"].as_f64().unwrap(),
        det["detector"]["own_guard"]["threshold"].as_f64().unwrap(),
    );
    assert_eq!(
        det["detector"]["own_guard"]["clearance_m"].as_f64(),
        Some(clearance)
    );
    assert_eq!(det["threshold_source"], "validation_knee");
    // independently, on the same datapoints with their clearance
    let points = guarded_validation_datapoints(&m);
    let (near, beyond): (Vec<&(f64, bool, f64, bool)>, Vec<_>) =
        points.iter().partition(|p| p.2 < clearance);
    let near_neg: Vec<f64> = near.iter().filter(|p| !p.1).map(|p| p.0).collect();
    assert!(!near_neg.is_empty(), "the fixture's own link comes nearer");
    let want_far = knee_of(&beyond.iter().map(|p| (p.0, p.1)).collect::<Vec<_>>());
    assert_eq!(far, want_far);
    // within it: just above the highest obstacle-free score (TNR 99.5 % of fewer than
    // 200 datapoints admits none), and never below the far threshold
    let top = near_neg.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    assert!(guard >= far && guard > top, "{guard} vs {top}, far {far}");
    assert!(guard == far || guard - top < 1e-12, "{guard} vs {top}");
    assert_eq!(
        out["own_guard"]["near_negatives"].as_u64(),
        Some(near_neg.len() as u64)
    );
    assert_eq!(out["own_guard"]["near_false_positives"].as_u64(), Some(0));
    // eval decides by the guard: each datapoint against its own threshold
    for p in &points {
        let at = if p.2 < clearance { guard } else { far };
        assert_eq!(p.3, p.0 >= at, "{p:?}");
    }
    // train --own-guard makes the same choice (training is deterministic)
    let trained = f.dir.join("trained-guard");
    assert!(
        guard > far,
        "the guard raises the threshold here: {guard} vs {far}"
    );
    common::train_tiny(&f.data, &trained, &["--own-guard", &clearance.to_string()]);
    assert_eq!(json(&trained.join("detector.json")), det);
    // choosing again without the flag removes the guard
    choose(&m, &[]);
    assert_eq!(
        json(&m.join("detector.json")),
        json(&f.model.join("detector.json"))
    );
    // bad guards are refused before anything is read or written
    let base = ["threshold", "--model", &s(&m), "--data", &s(&f.data)];
    for bad in ["0", "-0.01", "1.5", "NaN"] {
        let flag = format!("--own-guard={bad}");
        let err = fails(&[&base[..], &[&flag]].concat());
        assert!(
            err.contains("--own-guard") && err.contains("at most 1 m"),
            "{err}"
        );
    }
    let err = fails(&[&base[..], &["--own-guard", "0.05", "--guard-tnr", "0"]].concat());
    assert!(err.contains("--guard-tnr 0"), "{err}");
    let o = run(&[&base[..], &["--guard-tnr", "0.9"]].concat());
    assert!(!o.status.success());
    assert!(
        String::from_utf8(o.stderr).unwrap().contains("--own-guard"),
        "--guard-tnr needs --own-guard"
    );
    assert_eq!(
        json(&m.join("detector.json")),
        json(&f.model.join("detector.json"))
    );
}
