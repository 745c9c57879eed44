//! The whole system on a reduced field study, through the `aurasense` command line.
//!
//! ```text
//! cargo run --release --example quickstart -- [--out DIR] [--seed N] [--trials K]
//!     [--static-trials K] [--tiny]
//! ```
//!
//! It runs these steps:
//!
//! 1. Simulates the moving-arm study with hand-held moving objects (`field-moving-arm`,
//!    24 objects x K trials x 2 days, default K = 2) and the moving-arm study with a
//!    static object (`field-moving-arm-static-object`, default 12 trials per day).
//! 2. Trains the `fast` CNN on day 1 (`aurasense train`).
//! 3. Evaluates on the held-out day 2 through the streaming pipeline
//!    (`aurasense eval`).
//! 4. Prints Table I (TPR for static and moving objects, TNR) and Table II (TPR per
//!    object) beside the paper's. Each is given at the threshold the model chose on
//!    day 1, at the knee of the day-2 ROC (the paper's way) and at the paper's 0.717.
//!    Then the moving objects' approaches binned by their standing wave's amplitude at
//!    the end of the datapoint (`impact - 0.2 s`, % of the carrier, from the
//!    simulator's catalogue and the obstacle track) and by the fringes they cross in
//!    the datapoint (their closing speed), with the TPR and the misses per bin.
//! 5. Writes ROC plots and score traces of one approach and one obstacle-free
//!    recording to `DIR/plots/`.
//!
//! `--tiny` shrinks everything (network, trials, epochs) to check that the steps run.
//! The figures it prints then mean nothing.

mod study;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use study::{quickstart, QuickstartOpts};

fn parse() -> Result<Option<QuickstartOpts>> {
    let mut o = QuickstartOpts {
        out: PathBuf::from("target/quickstart"),
        seed: 1,
        trials: 2,
        static_trials: 12,
        tiny: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut v = || it.next().with_context(|| format!("{a} needs a value"));
        match a.as_str() {
            "--out" => o.out = PathBuf::from(v()?),
            "--seed" => o.seed = v()?.parse().context("--seed")?,
            "--trials" => o.trials = v()?.parse().context("--trials")?,
            "--static-trials" => o.static_trials = v()?.parse().context("--static-trials")?,
            "--tiny" => o.tiny = true,
            "-h" | "--help" => {
                println!(
                    "quickstart [--out DIR] [--seed N] [--trials K] [--static-trials K] [--tiny]"
                );
                return Ok(None);
            }
            other => bail!("unknown argument {other} (see --help)"),
        }
    }
    if !(1..=24).contains(&o.trials) || !(1..=60).contains(&o.static_trials) {
        bail!("--trials must lie in 1..=24 and --static-trials in 1..=60");
    }
    Ok(Some(o))
}

fn main() -> ExitCode {
    let res = parse().and_then(|o| match o {
        Some(o) => quickstart(&o).map(|_| ()),
        None => Ok(()),
    });
    study::exit_code(res)
}
