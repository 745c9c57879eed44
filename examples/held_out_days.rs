//! One model on more held-out days than the field study's one: the same simulated arm
//! and objects (`field-moving-arm`, `field-moving-arm-static-object`, the study's seed
//! and trials) recorded on further days, each a new [`lsw_sim::synth::DayProfile`] (coupling,
//! noise levels, pose-channel phases) and new draws of every approach. Each day is
//! scored at the model's own threshold (chosen on its training day), as the field
//! study scores day 2. `docs/results.md` quotes it.
//!
//! ```text
//! cargo run --release --example held_out_days -- --model MODEL_DIR [--days 2,3,4,5,6]
//!     [--out DIR] [--seed N] [--trials K] [--static-trials K] [--reuse]
//! ```
//!
//! It simulates both datasets through `aurasense simulate` with `--days` the largest
//! day asked for, into `--out` (default `target/held_out_days`; `--reuse` keeps
//! folders that hold a `manifest.json`, if they are of `--seed`). `--seed` is the
//! simulated arm, and must be the one the model was trained on: it is checked against
//! the `simulation.json` of the model's training datasets where they can be read (a
//! warning where none can), and the model's training day must not be among `--days`. A day's recordings do not depend on how many
//! days are simulated, so day 2 is the field study's test day itself. Per day it
//! prints the field study's tables (`aurasense eval` through the command line), and
//! then one summary row a day: the three rates of Table I, the false positives, the
//! objects at 95 % or more and those below, the moving objects' misses and how many
//! of them are slow approaches (under 5 fringes crossed in the datapoint, with how
//! many such approaches were found), the approaches whose standing wave is under 0.2 %
//! of the carrier at the end of their datapoint and how many were found (both from
//! [`study::detection_by_wave`]), and the day's conditions beside the training day's (the coupling's level, and the
//! RMS difference of the pose-channel phase offsets, rad). Last: how many days meet
//! each target; the rates pooled over the days, and the chance that one day of the
//! same size meets each target at those rates if misses fall independently (binomial:
//! for the every-object target, the product over the objects at each one's pooled
//! rate); and every object pooled over the days (its TPR over all its approaches). It
//! writes the summary to `DIR/summary-<model folder name>.json`.

mod study;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use study::{at_least, least_count, s};

/// The command line.
const USAGE: &str = "usage: held_out_days --model MODEL_DIR [--days 2,3,4,5,6] [--out DIR] [--seed N] [--trials K] [--static-trials K] [--reuse]";

/// The targets of the field study (issue 13): moving-object TPR, static-object TPR,
/// TNR, every object's TPR.
const TARGETS: [f64; 4] = [0.97, 0.995, 0.995, 0.95];

/// The bin edge of "weak" waves, % of the carrier (an edge of
/// [`study::WAVE_BINS_PCT`]).
const WEAK_PCT: f64 = 0.2;

/// The bin edge of "slow" approaches, fringes crossed in the datapoint (an edge of
/// [`study::FRINGE_BINS`]: under 5 in 0.3 s is a mean fringe rate under 17 Hz).
const SLOW_FRINGES: f64 = 5.0;

struct Opts {
    model: PathBuf,
    days: Vec<u32>,
    out: PathBuf,
    seed: u64,
    trials: u32,
    static_trials: u32,
    reuse: bool,
}

fn parse() -> Result<Option<Opts>> {
    let mut o = Opts {
        model: PathBuf::new(),
        days: vec![2, 3, 4, 5, 6],
        out: PathBuf::from("target/held_out_days"),
        seed: 1,
        trials: 24,
        static_trials: 60,
        reuse: false,
    };
    let mut model = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut v = || args.next().with_context(|| format!("{a} needs a value"));
        match a.as_str() {
            "--help" | "-h" => {
                println!("{USAGE}");
                return Ok(None);
            }
            "--model" => model = Some(PathBuf::from(v()?)),
            "--days" => {
                let d = aurasense_cli::data::parse_days(&v()?).map_err(anyhow::Error::msg)?;
                o.days = d.0;
            }
            "--out" => o.out = PathBuf::from(v()?),
            "--seed" => o.seed = v()?.parse().context("--seed")?,
            "--trials" => o.trials = v()?.parse().context("--trials")?,
            "--static-trials" => o.static_trials = v()?.parse().context("--static-trials")?,
            "--reuse" => o.reuse = true,
            _ => bail!("{USAGE}"),
        }
    }
    o.model = model.with_context(|| USAGE.to_string())?;
    Ok(Some(o))
}

fn main() -> ExitCode {
    study::exit_code(parse().and_then(|o| o.map_or(Ok(()), run)))
}

/// Simulates `scenario` with `trials` on days `1..=days` into `dir` (or reuses it).
fn simulate(o: &Opts, scenario: &str, trials: u32, days: u32, dir: &Path) -> Result<()> {
    let args: Vec<String> = [
        "--scenario",
        scenario,
        "--seed",
        &o.seed.to_string(),
        "--trials",
        &trials.to_string(),
        "--days",
        &days.to_string(),
    ]
    .iter()
    .map(|x| x.to_string())
    .collect();
    study::simulate(dir, o.reuse, &args)
}

/// The number `v` as f64 (NaN when it is not one).
fn num(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// `(detected, approaches)` of the bins of the [`study::detection_by_wave`] table
/// `table` (`wave_pct` or `fringes`) whose upper edge is at most `edge`.
fn found_below(by_wave: &serde_json::Value, table: &str, edge: f64) -> (u64, u64) {
    let mut hit = (0, 0);
    for b in by_wave[table].as_array().into_iter().flatten() {
        if b["upper"].as_f64().is_some_and(|u| u <= edge) {
            hit.0 += b["detected"].as_u64().unwrap_or(0);
            hit.1 += b["approaches"].as_u64().unwrap_or(0);
        }
    }
    hit
}

fn run(o: Opts) -> Result<()> {
    let Some(&last) = o.days.iter().max() else {
        bail!("--days: no day");
    };
    let report: serde_json::Value = serde_json::from_str(
        &aurasense_cli::util::read_small(&o.model.join("report.json"))
            .with_context(|| format!("{}: no report.json", o.model.display()))?,
    )?;
    let train_day: u32 = report["train_days"]
        .as_array()
        .and_then(|d| (d.len() == 1).then(|| d[0].as_u64()).flatten())
        .and_then(|d| u32::try_from(d).ok())
        .context("the model's report.json names no single training day")?;
    // the model's arm: the simulated datasets it was trained on (their paths as given
    // to `train`, where they can still be read)
    let mut trained_on = std::collections::BTreeSet::new();
    for d in report["datasets"].as_array().into_iter().flatten() {
        if let Some(seed) = d
            .as_str()
            .map(|d| aurasense_cli::data::sim_seed(Path::new(d)))
            .transpose()?
            .flatten()
        {
            trained_on.insert(seed);
        }
    }
    if trained_on.is_empty() {
        eprintln!("held_out_days: none of the model's training datasets can be read here, so its arm's seed is not checked");
    } else if trained_on.iter().any(|&s| s != o.seed) {
        bail!(
            "the model was trained on datasets of seed(s) {trained_on:?}: another simulated arm than --seed {}",
            o.seed
        );
    }
    if o.days.contains(&train_day) {
        bail!("--days holds the model's training day {train_day}");
    }
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create {}", o.out.display()))?;
    let moving = o.out.join(format!("data-moving-{last}"));
    let fixed = o.out.join(format!("data-static-{last}"));
    simulate(&o, "field-moving-arm", o.trials, last, &moving)?;
    simulate(
        &o,
        "field-moving-arm-static-object",
        o.static_trials,
        last,
        &fixed,
    )?;
    // a reused folder must be of this seed, or its days are not the ones asked for
    for dir in [&moving, &fixed] {
        if aurasense_cli::data::sim_seed(dir)? != Some(o.seed) {
            bail!(
                "{} was not simulated with --seed {} (leave out --reuse)",
                dir.display(),
                o.seed
            );
        }
    }
    let cfg = aurasense_cli::data::sim_config(&moving)?
        .context("the simulated dataset has no simulator config")?;
    let sim = lsw_sim::Simulator::new(cfg, o.seed)?;
    let base = sim.day_profile(train_day);
    let data = [moving.as_path(), fixed.as_path()];
    let mut rows = Vec::new();
    let mut threshold = (serde_json::Value::Null, String::new());
    // object -> (detected, approaches) over the days
    let mut pooled: BTreeMap<String, (f64, f64)> = BTreeMap::new();
    // (hits, count) over the days: moving approaches, static approaches, negatives
    // (true negatives)
    let mut totals = [(0.0, 0.0); 3];
    for &day in &o.days {
        println!("\n## day {day} (model trained on day {train_day})");
        let ev = study::evaluate(&data, &o.model, Some(&day.to_string()), true)?;
        let t = study::tables(&ev, &train_day.to_string(), &day.to_string())?;
        let r = &t["model_threshold"];
        threshold = (r["threshold"].clone(), study::cut_label(&ev.model_cut()));
        let by_wave = study::detection_by_wave(&ev, ev.model_cut(), "")?;
        let (weak_hit, weak_n) = found_below(&by_wave, "wave_pct", WEAK_PCT);
        let (slow_hit, slow_n) = found_below(&by_wave, "fringes", SLOW_FRINGES);
        let mut below = Vec::new();
        let mut at_95 = 0;
        let per_object = r["per_object"]
            .as_object()
            .context("a report without per_object")?;
        for (object, v) in per_object {
            let (tpr, n) = (num(&v["tpr"]), num(&v["n"]));
            let e = pooled.entry(object.clone()).or_default();
            e.0 += (tpr * n).round();
            e.1 += n;
            if tpr >= TARGETS[3] {
                at_95 += 1;
            } else {
                below.push(format!("{object} {:.1}", 100.0 * tpr));
            }
        }
        for (acc, (rate, n)) in totals.iter_mut().zip([
            (&r["tpr_moving"], &r["n_moving"]),
            (&r["tpr_static"], &r["n_static"]),
            (&r["tnr"], &r["n_negative"]),
        ]) {
            let n = n.as_f64().context("a report without its counts")?;
            if n > 0.0 {
                acc.0 += (num(rate) * n).round();
                acc.1 += n;
            }
        }
        let p = sim.day_profile(day);
        let level_db = 20.0 * (p.coupling.norm() / base.coupling.norm()).log10();
        let pose_rms = (p
            .pose_phase
            .iter()
            .zip(&base.pose_phase)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            / p.pose_phase.len() as f64)
            .sqrt();
        rows.push(serde_json::json!({
            "day": day,
            "tpr_moving": r["tpr_moving"],
            "tpr_static": r["tpr_static"],
            "tnr": r["tnr"],
            "false_positives": r["confusion"]["fp"],
            "auc": r["auc"],
            "objects": per_object.len(),
            "objects_at_95": at_95,
            "below_95": below,
            "weak_waves": weak_n,
            "weak_waves_detected": weak_hit,
            "slow_approaches": slow_n,
            "slow_approaches_detected": slow_hit,
            "moving_misses": r["n_moving"].as_u64().zip(r["tpr_moving"].as_f64()).map(|(n, tpr)| {
                n - (tpr * n as f64).round() as u64
            }),
            "coupling_db": level_db,
            "pose_phase_rms_rad": pose_rms,
        }));
    }
    println!(
        "\nModel {}, trained on day {train_day}, at its own threshold ({}): one row a held-out day\n",
        o.model.display(),
        threshold.1
    );
    println!("| day | moving (%) | static (%) | TNR (%) (false positives) | AUC | objects at 95 % | below 95 % | moving misses | of them under {SLOW_FRINGES} fringes (found of all such) | waves < {WEAK_PCT} % found | coupling vs day {train_day} (dB) | pose phases vs day {train_day} (rad RMS) |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let mut met = [0u32; 5];
    for r in &rows {
        let rates = [num(&r["tpr_moving"]), num(&r["tpr_static"]), num(&r["tnr"])];
        let every = r["objects_at_95"] == r["objects"];
        let each = [
            rates[0] >= TARGETS[0],
            rates[1] >= TARGETS[1],
            rates[2] >= TARGETS[2],
            every,
        ];
        for (m, ok) in met.iter_mut().zip(each) {
            *m += u32::from(ok);
        }
        met[4] += u32::from(each.iter().all(|&x| x));
        let below: Vec<&str> = r["below_95"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|v| v.as_str())
            .collect();
        println!(
            "| {} | {:.1} | {:.1} | {:.1} ({}) | {:.4} | {} of {} | {} | {} | {} ({} of {}) | {} of {} | {:+.2} | {:.2} |",
            r["day"],
            100.0 * rates[0],
            100.0 * rates[1],
            100.0 * rates[2],
            r["false_positives"],
            num(&r["auc"]),
            r["objects_at_95"],
            r["objects"],
            if below.is_empty() { "-".to_string() } else { below.join(", ") },
            r["moving_misses"],
            r["slow_approaches"].as_u64().unwrap_or(0) - r["slow_approaches_detected"].as_u64().unwrap_or(0),
            r["slow_approaches_detected"],
            r["slow_approaches"],
            r["weak_waves_detected"],
            r["weak_waves"],
            num(&r["coupling_db"]),
            num(&r["pose_phase_rms_rad"]),
        );
    }
    let n_days = rows.len();
    println!(
        "\nDays meeting each target (of {n_days}): moving >= 97 % {}, static >= 99.5 % {}, TNR >= 99.5 % {}, every object >= 95 % {}; all four {}",
        met[0], met[1], met[2], met[3], met[4]
    );
    // What one day of the same size would meet at the pooled rates, misses drawn
    // independently (binomial): each rate target, and every object at once.
    let per_day = |n: f64| (n / n_days as f64).round() as u64;
    let chance: Vec<f64> = totals
        .iter()
        .zip(&TARGETS)
        .map(|((hit, n), &target)| {
            let k = per_day(*n);
            at_least(k, least_count(k, target), hit / n)
        })
        .collect();
    let every: f64 = pooled
        .values()
        .map(|(hit, n)| {
            let k = per_day(*n);
            at_least(k, least_count(k, TARGETS[3]), hit / n)
        })
        .product();
    let pct_of = |(hit, n): (f64, f64)| 100.0 * hit / n;
    println!(
        "
Pooled over the {n_days} days: moving {:.2} % of {}, static {:.2} % of {}, TNR {:.2} % of {} ({} false positives)",
        pct_of(totals[0]),
        totals[0].1,
        pct_of(totals[1]),
        totals[1].1,
        pct_of(totals[2]),
        totals[2].1,
        totals[2].1 - totals[2].0,
    );
    let sum = |key: &str| rows.iter().filter_map(|r| r[key].as_u64()).sum::<u64>();
    let (slow_n, slow_hit, misses) = (
        sum("slow_approaches"),
        sum("slow_approaches_detected"),
        sum("moving_misses"),
    );
    let (weak_n, weak_hit) = (sum("weak_waves"), sum("weak_waves_detected"));
    println!(
        "Moving misses: {misses}, of them {} under {SLOW_FRINGES} fringes ({slow_hit} of {slow_n} such approaches found); waves under {WEAK_PCT} % of the carrier: {weak_hit} of {weak_n} found",
        slow_n - slow_hit
    );
    println!(
        "Chance that one day of the same size meets each target at these rates (independent misses, binomial): moving {:.2}, static {:.2}, TNR {:.2}, every object at its pooled rate {every:.2}",
        chance[0], chance[1], chance[2]
    );
    let mut lowest: Vec<(f64, &String, f64, f64)> = pooled
        .iter()
        .map(|(k, (hit, n))| (hit / n, k, *hit, *n))
        .collect();
    lowest.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(b.1)));
    println!("\nEvery object pooled over the {n_days} days, lowest first\n");
    println!("| object | detected | approaches | TPR (%) |");
    println!("| --- | --- | --- | --- |");
    for (tpr, k, hit, n) in &lowest {
        println!("| {k} | {hit} | {n} | {:.1} |", 100.0 * tpr);
    }
    let summary = serde_json::json!({
        "model": s(&o.model),
        "train_day": train_day,
        "threshold": threshold.0,
        "rule": threshold.1,
        "days": rows,
        "days_meeting": {
            "tpr_moving": met[0], "tpr_static": met[1], "tnr": met[2],
            "every_object": met[3], "all_four": met[4],
        },
        "pooled": {
            "moving_misses": misses,
            "slow_approaches": slow_n, "slow_approaches_detected": slow_hit,
            "weak_waves": weak_n, "weak_waves_detected": weak_hit,
            "tpr_moving": totals[0].0 / totals[0].1, "n_moving": totals[0].1,
            "tpr_static": totals[1].0 / totals[1].1, "n_static": totals[1].1,
            "tnr": totals[2].0 / totals[2].1, "n_negative": totals[2].1,
        },
        "chance_one_day_meets": {
            "tpr_moving": chance[0], "tpr_static": chance[1], "tnr": chance[2],
            "every_object": every,
        },
        "pooled_per_object": pooled.iter().map(|(k, (hit, n))| {
            (k.clone(), serde_json::json!({"detected": hit, "n": n, "tpr": hit / n}))
        }).collect::<serde_json::Map<_, _>>(),
    });
    let name = o
        .model
        .file_name()
        .map_or_else(|| "model".into(), |n| n.to_string_lossy().into_owned());
    aurasense_cli::util::write_string_atomic(
        &o.out.join(format!("summary-{name}.json")),
        &serde_json::to_string_pretty(&summary)?,
    )?;
    Ok(())
}
