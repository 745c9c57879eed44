//! The paper's moving-arm field study at the paper's scale, end to end through the
//! `aurasense` command line. This is the one command behind the field-study tables of
//! `docs/results.md`.
//!
//! ```text
//! cargo run --release --example field_study -- [--out DIR] [--seed N] [--trials K]
//!     [--static-trials K] [--reuse] [--only NAME[,NAME...]]
//! ```
//!
//! It simulates `field-moving-arm` (24 objects x K trials x 2 days, default K = 24:
//! 1 152 approaches) and `field-moving-arm-static-object` (default 60 per day), with the
//! simulator's negatives. It then trains the `fast` CNN and evaluates it on the held-out
//! day through the streaming pipeline, for each of these runs:
//!
//! | run | inputs | split |
//! | --- | --- | --- |
//! | `four-channel` | envelope, phase, context, context_phase, carrier-relative (the default) | train day 1, test day 2 |
//! | `four-channel-reversed` | the same | train day 2, test day 1 (the paper's second split for Table II) |
//! | `paper-inputs` | envelope and phase, z-scored over 0.3 s (the paper's first reading) | day 1 → day 2 |
//! | `analytic-parts` | Re z and Im z, z-scored over 0.3 s (the paper's second reading) | day 1 → day 2 |
//! | `four-channel-long` | as `four-channel`, up to 80 epochs, patience 10, cosine decay to 5 % | day 1 → day 2 |
//!
//! Each run's Table I and Table II are printed at the threshold the model chose on its
//! training day, at the knee of the test day's ROC, and at the paper's 0.717. They are
//! also written to `DIR/<run>.json`. `--reuse` keeps datasets and models that already
//! exist; `--only` picks runs.

mod study;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use study::{aurasense, s, tables};

struct Opts {
    out: PathBuf,
    seed: u64,
    trials: u32,
    static_trials: u32,
    reuse: bool,
    only: Option<Vec<String>>,
}

fn parse() -> Result<Option<Opts>> {
    let mut o = Opts {
        out: PathBuf::from("target/field_study"),
        seed: 1,
        trials: 24,
        static_trials: 60,
        reuse: false,
        only: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut v = || it.next().with_context(|| format!("{a} needs a value"));
        match a.as_str() {
            "--out" => o.out = PathBuf::from(v()?),
            "--seed" => o.seed = v()?.parse().context("--seed")?,
            "--trials" => o.trials = v()?.parse().context("--trials")?,
            "--static-trials" => o.static_trials = v()?.parse().context("--static-trials")?,
            "--reuse" => o.reuse = true,
            "--only" => o.only = Some(v()?.split(',').map(str::to_string).collect()),
            "-h" | "--help" => {
                println!("field_study [--out DIR] [--seed N] [--trials K] [--static-trials K] [--reuse] [--only RUN,...]");
                return Ok(None);
            }
            other => bail!("unknown argument {other} (see --help)"),
        }
    }
    Ok(Some(o))
}

/// The runs: name, extra `train` flags, training day, test day.
const RUNS: [(&str, &[&str], &str, &str); 5] = [
    ("four-channel", &[], "1", "2"),
    ("four-channel-reversed", &[], "2", "1"),
    ("paper-inputs", &["--paper-inputs"], "1", "2"),
    (
        "analytic-parts",
        &["--features", "real,imag", "--norm", "zscore"],
        "1",
        "2",
    ),
    (
        "four-channel-long",
        &["--epochs", "80", "--patience", "10", "--cosine", "0.05"],
        "1",
        "2",
    ),
];

fn simulate(o: &Opts, scenario: &str, dir: &Path, k: u32) -> Result<()> {
    if o.reuse && dir.join("manifest.json").is_file() {
        eprintln!("reusing {}", dir.display());
        return Ok(());
    }
    aurasense(&[
        "simulate".into(),
        "--scenario".into(),
        scenario.into(),
        "--seed".into(),
        o.seed.to_string(),
        "--out".into(),
        s(dir),
        "--trials".into(),
        k.to_string(),
        "--no-progress".into(),
    ])
}

fn run(o: Opts) -> Result<()> {
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create {}", o.out.display()))?;
    let moving = o.out.join("data-moving");
    let stat = o.out.join("data-static");
    simulate(&o, "field-moving-arm", &moving, o.trials)?;
    simulate(&o, "field-moving-arm-static-object", &stat, o.static_trials)?;
    for (name, flags, train_day, test_day) in RUNS {
        if o.only
            .as_ref()
            .is_some_and(|v| !v.iter().any(|x| x == name))
        {
            continue;
        }
        println!("\n## {name}: train day {train_day}, test day {test_day}");
        let model = o.out.join(format!("model-{name}"));
        let t0 = Instant::now();
        if !(o.reuse && model.join("detector.json").is_file()) {
            let mut args: Vec<String> = [
                "train",
                "--data",
                &s(&moving),
                "--data",
                &s(&stat),
                "--out",
                &s(&model),
                "--train-days",
                train_day,
                "--seed",
                &o.seed.to_string(),
                "--no-progress",
            ]
            .iter()
            .map(|x| x.to_string())
            .collect();
            args.extend(flags.iter().map(|x| x.to_string()));
            aurasense(&args)?;
        }
        let train_s = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let ev = study::evaluate(&[&moving, &stat], &model, test_day, true)?;
        let eval_s = t1.elapsed().as_secs_f64();
        let mut summary = tables(&ev, train_day, test_day)?;
        let report: serde_json::Value = std::fs::read_to_string(model.join("report.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or(serde_json::Value::Null);
        println!(
            "\ntraining {:.0} s (of which fitting {:.0} s, {} epochs, best {}), evaluation {eval_s:.0} s",
            train_s,
            report["train_seconds"].as_f64().unwrap_or(f64::NAN),
            report["epochs"].as_array().map_or(0, Vec::len),
            report["best_epoch"]
        );
        summary["run"] = name.into();
        summary["train_day"] = train_day.into();
        summary["test_day"] = test_day.into();
        summary["eval_seconds"] = eval_s.into();
        summary["training"] = report;
        ev.write_plots(&o.out.join(format!("plots-{name}")))?;
        aurasense_cli::util::write_string_atomic(
            &o.out.join(format!("{name}.json")),
            &serde_json::to_string_pretty(&summary)?,
        )?;
    }
    Ok(())
}

fn main() -> ExitCode {
    let res = parse().and_then(|o| match o {
        Some(o) => run(o),
        None => Ok(()),
    });
    study::exit_code(res)
}
