//! Writes a simulated dataset (mono WAVs, `manifest.json`, track CSVs,
//! `simulation.json`) for one of the rig simulator's scenarios.
//!
//! ```text
//! cargo run --release --example simulate -- --scenario NAME --seed N --out DIR \
//!     [--carrier HZ] [--trials K] [--days D] [--negatives N]
//! ```

mod common;

use std::process::ExitCode;

use anyhow::{anyhow, bail, Context, Result};
use common::{next_value, value_or};
use lsw_sim::{write_dataset, Scenario, ScenarioOptions, SimConfig};

const USAGE: &str = "\
simulate: write a simulated AuraSense dataset

USAGE:
    cargo run --release --example simulate -- --scenario NAME --seed N --out DIR [OPTIONS]

REQUIRED:
    --scenario NAME   one of the scenarios listed below
    --seed N          seed of the simulation (same seed, same dataset)
    --out DIR         output folder (created if missing)

OPTIONS:
    --carrier HZ      carrier frequency (default 20000 on the aluminium pipe, 19000 elsewhere)
    --trials K        trials per condition / object (scenario default otherwise)
    --days D          recording days (field studies; default 2)
    --negatives N     negative recordings per day (field studies)
    --duration S      length of arm-noise / sweep recordings, s
    -h, --help        this text
";

struct Args {
    scenario: Scenario,
    seed: u64,
    out: String,
    opt: ScenarioOptions,
}

fn parse(args: &[String]) -> Result<Option<Args>> {
    let mut scenario = None;
    let mut seed = None;
    let mut out = None;
    let mut opt = ScenarioOptions::default();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "-h" | "--help" => return Ok(None),
            "--scenario" => {
                scenario = Some(next_value(a, it.next().cloned())?.parse::<Scenario>()?)
            }
            "--seed" => {
                seed = Some(value_or::<u64>(
                    a,
                    it.next().cloned(),
                    "not a non-negative integer",
                )?)
            }
            "--out" => out = Some(next_value(a, it.next().cloned())?),
            "--carrier" => opt.carrier_hz = Some(value_or(a, it.next().cloned(), "not a number")?),
            "--trials" => opt.trials = Some(value_or(a, it.next().cloned(), "not a count")?),
            "--days" => opt.days = Some(value_or(a, it.next().cloned(), "not a count")?),
            "--negatives" => {
                opt.negatives_per_day = Some(value_or(a, it.next().cloned(), "not a count")?)
            }
            "--duration" => opt.duration_s = Some(value_or(a, it.next().cloned(), "not a number")?),
            other => bail!("unknown argument `{other}` (see --help)"),
        }
    }
    let scenario = scenario.ok_or_else(|| anyhow!("--scenario is required (see --help)"))?;
    let seed = seed.ok_or_else(|| anyhow!("--seed is required (see --help)"))?;
    let out = out.ok_or_else(|| anyhow!("--out is required (see --help)"))?;
    Ok(Some(Args {
        scenario,
        seed,
        out,
        opt,
    }))
}

fn run(args: &[String]) -> Result<()> {
    let Some(a) = parse(args)? else {
        print!(
            "{USAGE}\nSCENARIOS:\n    {}\n",
            Scenario::NAMES.join("\n    ")
        );
        return Ok(());
    };
    let cfg = SimConfig::default();
    let mut last = 0;
    let ds = write_dataset(&cfg, a.scenario, a.seed, &a.out, &a.opt, |done, total| {
        let pct = done * 100 / total.max(1);
        if pct >= last + 10 || done == total {
            last = pct;
            eprintln!("{done}/{total} recordings");
        }
    })
    .with_context(|| format!("simulating `{}` into {}", a.scenario, a.out))?;
    let positives = ds.recordings().iter().filter(|m| m.is_positive()).count();
    println!(
        "wrote {} recordings ({} with an impact, {} negatives or noise) to {}",
        ds.len(),
        positives,
        ds.len() - positives,
        a.out
    );
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
