//! Helpers the command-line tests share: running the binary, its output, CSVs.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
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
