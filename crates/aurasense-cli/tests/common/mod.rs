//! Helpers the command-line tests share: running the binary, its output, CSVs.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `aurasense` binary of this build.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_aurasense"))
}

/// Runs `aurasense ARGS`; a panic in its stderr fails the test.
pub fn run(args: &[&str]) -> Output {
    let out = bin().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{args:?}: panic: {err}");
    out
}

/// Runs `aurasense ARGS`, which must succeed, and returns its stdout.
pub fn ok(args: &[&str]) -> String {
    let out = run(args);
    assert!(
        out.status.success(),
        "{args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// A path as an argument.
pub fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

/// A CSV file: its header line and its rows split at commas.
pub fn csv(path: &Path) -> (String, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_string();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    (header, rows)
}

/// `aurasense simulate --scenario SCENARIO --seed SEED --out OUT --trials K
/// --negatives N --no-progress`, which must succeed.
pub fn simulate(out: &Path, scenario: &str, seed: u64, trials: u32, negatives: u32) {
    ok(&[
        "simulate",
        "--scenario",
        scenario,
        "--seed",
        &seed.to_string(),
        "--out",
        &s(out),
        "--trials",
        &trials.to_string(),
        "--negatives",
        &negatives.to_string(),
        "--no-progress",
    ]);
}

/// The tiny network and schedule the command-line tests train (4 channels, 3 layers,
/// 2 epochs of 4 steps of 4 windows per class, a third held out for validation).
pub const TINY_CNN: &[&str] = &[
    "--channels",
    "4",
    "--layers",
    "3",
    "--steps",
    "4",
    "--epochs",
    "2",
    "--batch",
    "4",
    "--val-fraction",
    "0.34",
    "--no-progress",
];

/// `aurasense train --data DATA --out OUT EXTRA... TINY_CNN...`, which must succeed.
pub fn train_tiny(data: &Path, out: &Path, extra: &[&str]) -> String {
    let (data, out) = (s(data), s(out));
    let mut args = vec!["train", "--data", &data, "--out", &out];
    args.extend_from_slice(extra);
    args.extend_from_slice(TINY_CNN);
    ok(&args)
}

/// `aurasense eval --data DATA --model MODEL EXTRA... --no-progress`, which must succeed:
/// its stdout.
pub fn eval(data: &Path, model: &Path, extra: &[&str]) -> String {
    let (data, model) = (s(data), s(model));
    let mut args = vec!["eval", "--data", &data, "--model", &model];
    args.extend_from_slice(extra);
    args.push("--no-progress");
    ok(&args)
}

/// A tiny simulated study and a tiny network trained on its day 1, in a fresh folder.
pub struct TinyStudy {
    /// The folder holding both.
    pub dir: PathBuf,
    /// The dataset.
    pub data: PathBuf,
    /// The model folder.
    pub model: PathBuf,
}

/// Simulates `scenario` (`seed`, `trials`, `negatives`) into `CARGO_TARGET_TMPDIR/NAME/data`
/// and trains [`TINY_CNN`] (with `extra` flags) on it into `.../model`.
pub fn tiny_study(
    name: &str,
    scenario: &str,
    seed: u64,
    trials: u32,
    negatives: u32,
    extra: &[&str],
) -> TinyStudy {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let data = dir.join("data");
    let model = dir.join("model");
    simulate(&data, scenario, seed, trials, negatives);
    train_tiny(&data, &model, extra);
    TinyStudy { dir, data, model }
}

/// A fresh folder `to` with a copy of every file of `from` but those named in `except`.
pub fn copy_files(from: &Path, to: &Path, except: &[&str]) {
    let _ = std::fs::remove_dir_all(to);
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap();
        if !except.iter().any(|x| name == *x) {
            std::fs::copy(&p, to.join(name)).unwrap();
        }
    }
}
