//! Pieces the study examples (`quickstart`, `field_study`, `held_out_days`) share: the
//! paper's tables, printing ours beside them, the CLI call with its echo, score-trace
//! plots, and the binomial chance of meeting a rate target.
//!
//! Each example includes this file with `mod study;`.

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use aurasense_cli::cmd::eval::{self, Cut, Evaluation};
use aurasense_cli::{run_args, Cli, Command};
use clap::Parser as _;

/// The paper's Table I: TPR for static objects, TPR for moving objects, TNR (%).
pub const PAPER_TABLE_I: [f64; 3] = [100.0, 95.3, 99.1];

/// The paper's Table II: per-object TPR (%), CNN at threshold 0.717.
pub const PAPER_TABLE_II: [(&str, f64); 24] = [
    ("book end", 93.8),
    ("keyboard box", 95.8),
    ("transformer", 91.7),
    ("notebook", 91.7),
    ("PVC pipe", 97.9),
    ("steel pipe", 95.8),
    ("plastic box", 93.8),
    ("sound absorber", 97.9),
    ("aluminium box", 97.9),
    ("acid battery", 93.8),
    ("stick", 93.8),
    ("human hand", 97.9),
    ("cellphone", 93.8),
    ("cardboard box", 97.9),
    ("paper towels", 97.9),
    ("rope bundle", 93.8),
    ("painted pipe", 91.7),
    ("foil duct", 100.0),
    ("aluminium pipe", 95.8),
    ("aluminium plate", 93.8),
    ("headphones", 100.0),
    ("box with contents", 100.0),
    ("ventilation duct", 97.9),
    ("wooden statue", 91.7),
];

/// The simulator's name of a Table II object: `"PVC pipe"` → `"pvc-pipe"`.
pub fn sim_name(paper: &str) -> String {
    paper.to_lowercase().replace(' ', "-")
}

/// `aurasense eval --data D... --model MODEL --days DAYS` (with `--no-progress` when
/// `quiet`), echoed, returning the evaluation itself (scored once, reported at any
/// threshold). With `days` `None`, `--validation` in place of `--days`: the model's
/// validation recordings of its training days (`data` the folders it was trained on).
///
/// # Errors
/// The command line's or the evaluation's.
pub fn evaluate(
    data: &[&Path],
    model: &Path,
    days: Option<&str>,
    quiet: bool,
) -> Result<Evaluation> {
    let mut args: Vec<String> = vec!["eval".into()];
    for d in data {
        args.extend(["--data".into(), s(d)]);
    }
    args.extend(["--model".into(), s(model)]);
    match days {
        Some(days) => args.extend(["--days".into(), days.into()]),
        None => args.push("--validation".into()),
    }
    if quiet {
        args.push("--no-progress".into());
    }
    eprintln!("$ aurasense {}", args.join(" "));
    let cli = Cli::try_parse_from(std::iter::once("aurasense".to_string()).chain(args))?;
    let Command::Eval(a) = cli.command else {
        bail!("not an eval command line");
    };
    eval::evaluate(&a)
}

/// The exit code of an example's `main`: success, or the error on one line.
pub fn exit_code(res: Result<()>) -> std::process::ExitCode {
    match res {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", aurasense_cli::util::one_line(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// `aurasense ARGS...`, echoed to stderr first.
///
/// # Errors
/// The subcommand's.
pub fn aurasense(args: &[String]) -> Result<()> {
    eprintln!("$ aurasense {}", args.join(" "));
    run_args(std::iter::once("aurasense".to_string()).chain(args.iter().cloned()))
}

/// `aurasense simulate ARGS... --out DIR --no-progress`, or with `reuse` nothing
/// (echoing "reusing DIR") where `dir` holds a dataset already (a `manifest.json`).
///
/// # Errors
/// The subcommand's.
pub fn simulate(dir: &Path, reuse: bool, args: &[String]) -> Result<()> {
    if reuse && dir.join("manifest.json").is_file() {
        eprintln!("reusing {}", dir.display());
        return Ok(());
    }
    let mut all: Vec<String> = vec!["simulate".into()];
    all.extend_from_slice(args);
    all.extend(["--out".into(), s(dir), "--no-progress".into()]);
    aurasense(&all)
}

/// Copies the model folder `from` (its files) to `to`, replacing it whole: into a
/// temporary sibling first, then renamed.
pub fn copy_model(from: &Path, to: &Path) -> Result<()> {
    let tmp = aurasense_cli::util::sibling(to, "tmp");
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
    for e in std::fs::read_dir(from).with_context(|| format!("cannot read {}", from.display()))? {
        let e = e?;
        if e.file_type()?.is_file() {
            std::fs::copy(e.path(), tmp.join(e.file_name()))
                .with_context(|| format!("cannot copy {}", e.path().display()))?;
        }
    }
    aurasense_cli::util::replace_dir(&tmp, to, "model folder")
}

/// A path as an argument.
pub fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

pub fn pct(v: &serde_json::Value) -> String {
    v.as_f64()
        .map_or("-".into(), |x| format!("{:.1}", 100.0 * x))
}

/// Prints Table I and Table II of `ev` (trained on `train_day`, tested on `test_day`)
/// at the model's threshold, the test day's knee and 0.717, and returns the three
/// reports.
///
/// # Errors
/// As [`Evaluation::report`].
pub fn tables(ev: &Evaluation, train_day: &str, test_day: &str) -> Result<serde_json::Value> {
    let own = format!("day-{train_day} threshold");
    let knee = format!("day-{test_day} knee");
    let at = [
        (own.as_str(), ev.model_cut(), "model"),
        (knee.as_str(), Cut::at(ev.knee()?), "knee"),
        ("paper 0.717", Cut::at(lsw_detect::PAPER_THRESHOLD), "given"),
    ];
    let reports: Vec<serde_json::Value> = at
        .iter()
        .map(|(_, cut, src)| ev.report(*cut, src))
        .collect::<Result<_>>()?;
    println!("\nTable I: held-out day {test_day}, 0.3 s datapoints (TPR/TNR in %)\n");
    print!("| | paper |");
    for (name, cut, _) in &at {
        print!(" {name} ({}) |", cut_label(cut));
    }
    println!("\n| --- | --- |{}", " --- |".repeat(at.len()));
    for (k, (label, key)) in [
        ("TPR, static objects", "tpr_static"),
        ("TPR, moving objects", "tpr_moving"),
        ("TNR", "tnr"),
    ]
    .iter()
    .enumerate()
    {
        print!("| {label} | {:.1} |", PAPER_TABLE_I[k]);
        for r in &reports {
            print!(" {} |", pct(&r[*key]));
        }
        println!();
    }
    let r0 = &reports[0];
    // the test day's own best case for the TNR target: its lowest threshold with
    // TNR >= 99.5 % (a threshold no model may choose: it reads the test day)
    let at_995 = match ev.roc.lowest_threshold_for_tnr(0.995) {
        Ok(c) => {
            let r = ev.report(Cut::at(c.threshold.clamp(0.0, 1.0)), "given")?;
            println!(
                "\nAt the lowest threshold with TNR >= 99.5 % on day {test_day} ({:.3}): TPR static {} %, moving {} %, TNR {} %",
                c.threshold,
                pct(&r["tpr_static"]),
                pct(&r["tpr_moving"]),
                pct(&r["tnr"])
            );
            r
        }
        Err(e) => {
            println!("\nNo threshold gives TNR >= 99.5 % on day {test_day}: {e}");
            serde_json::Value::Null
        }
    };
    let windows = if ev.has_window_scores() {
        format!(
            "window AUC {:.4}, window accuracy {} %",
            r0["window_auc"].as_f64().unwrap_or(f64::NAN),
            pct(&r0["window_accuracy"])
        )
    } else {
        "no window scores (an SVM scores 0.3 s datapoints)".into()
    };
    println!(
        "\n{} positive / {} negative datapoints; datapoint ROC AUC {:.4}, {windows}",
        r0["n_positive"],
        r0["n_negative"],
        r0["auc"].as_f64().unwrap_or(f64::NAN),
    );
    println!("\nTable II: TPR per object (%), held-out day {test_day}\n");
    print!("| object | paper (0.717) | n |");
    for (name, _, _) in &at {
        print!(" {name} |");
    }
    println!("\n| --- | --- | --- |{}", " --- |".repeat(at.len()));
    for (object, paper) in PAPER_TABLE_II {
        let key = sim_name(object);
        let n = &r0["per_object"][key.as_str()]["n"];
        if n.is_null() {
            continue; // not in this study
        }
        print!("| {object} | {paper:.1} | {n} |");
        for r in &reports {
            print!(" {} |", pct(&r["per_object"][key.as_str()]["tpr"]));
        }
        println!();
    }
    Ok(serde_json::json!({
        "model_threshold": reports[0],
        "knee": reports[1],
        "paper_threshold": reports[2],
        "test_day_tnr_995": at_995,
    }))
}

/// Table II over both held-out days, as the paper counts it ("the training and test
/// split was reversed to get test performance for all objects": its figures are
/// multiples of 1/48): from the summaries of a day 1 → 2 run (`forward`, tested on day
/// 2) and a day 2 → 1 run (`reversed`, tested on day 1), each object's approaches of
/// both test days and how many were detected, at each model's own threshold
/// (`model_threshold`) and at 0.717 (`paper_threshold`).
///
/// Returns `{"per_object": {object: {"n", "detected", "tpr", "tpr_forward",
/// "tpr_reversed", "detected_at_paper_threshold", "tpr_at_paper_threshold"}},
/// "objects", "objects_at_95"}`, the last the objects whose `tpr` is at least 95 %.
///
/// # Errors
/// A report without `per_object`, an object with no approach or a `tpr` outside
/// `[0, 1]`, or an object one summary has and the other lacks.
pub fn both_days(
    forward: &serde_json::Value,
    reversed: &serde_json::Value,
) -> Result<serde_json::Value> {
    // detected and all approaches of each object in one report
    let counts = |run: &serde_json::Value, report: &str| -> Result<BTreeMap<String, (u64, u64)>> {
        let objects = run[report]["per_object"]
            .as_object()
            .with_context(|| format!("{} has no {report}.per_object", run["run"]))?;
        let mut out = BTreeMap::new();
        for (key, o) in objects {
            let n = o["n"].as_u64().filter(|&n| n > 0);
            let tpr = o["tpr"].as_f64().filter(|t| (0.0..=1.0).contains(t));
            let (Some(n), Some(tpr)) = (n, tpr) else {
                bail!(
                    "{report}.per_object.{key}: n {} and tpr {} are not a count and a rate",
                    o["n"],
                    o["tpr"]
                );
            };
            out.insert(key.clone(), ((tpr * n as f64).round() as u64, n));
        }
        Ok(out)
    };
    let (fa, ra) = (
        counts(forward, "model_threshold")?,
        counts(reversed, "model_threshold")?,
    );
    let (fp, rp) = (
        counts(forward, "paper_threshold")?,
        counts(reversed, "paper_threshold")?,
    );
    if let Some(k) = fa
        .keys()
        .find(|k| !ra.contains_key(*k))
        .or(ra.keys().find(|k| !fa.contains_key(*k)))
    {
        bail!("object {k} is tested on one day only");
    }
    let rate = |h: u64, n: u64| h as f64 / n as f64;
    let mut per_object = serde_json::Map::new();
    let mut at_95 = 0;
    for (key, &(hf, nf)) in &fa {
        let (hr, nr) = ra[key];
        let paper = fp.get(key).zip(rp.get(key)).map(|(a, b)| a.0 + b.0);
        let (n, detected) = (nf + nr, hf + hr);
        if rate(detected, n) >= 0.95 {
            at_95 += 1;
        }
        per_object.insert(
            key.clone(),
            serde_json::json!({
                "n": n,
                "detected": detected,
                "tpr": rate(detected, n),
                "tpr_forward": rate(hf, nf),
                "tpr_reversed": rate(hr, nr),
                "detected_at_paper_threshold": paper,
                "tpr_at_paper_threshold": paper.map(|h| rate(h, n)),
            }),
        );
    }
    Ok(serde_json::json!({
        "forward": forward["run"],
        "reversed": reversed["run"],
        "per_object": per_object,
        "objects": fa.len(),
        "objects_at_95": at_95,
    }))
}

/// The nearest own link of a simulated recording, m: lsw-sim's manifest note
/// `nearest own link X m` (absent from real recordings).
fn nearest_own_link(rec: &aurasense_cli::data::Rec) -> Option<f64> {
    let notes = rec.meta.notes.as_deref()?;
    let rest = notes.split("nearest own link ").nth(1)?;
    rest.split(" m").next()?.trim().parse().ok()
}

/// A decision rule for a table's title: `0.328`, or `0.328, guard 0.851 < 3.0 cm`.
pub fn cut_label(cut: &Cut) -> String {
    match cut.guard {
        None => format!("{:.3}", cut.threshold),
        Some(g) => format!(
            "{:.3}, guard {:.3} < {:.1} cm",
            cut.threshold,
            g.threshold,
            100.0 * g.clearance_m
        ),
    }
}

/// Own-link distances (m) that split the negatives in [`self_detection`].
pub const OWN_LINK_BINS_M: [f64; 3] = [0.03, 0.05, 0.08];

/// Prints and returns the obstacle-free datapoints and their false positives at
/// `threshold`, binned by how near the arm's own wrist or hand came to the sensorised
/// link in the recording (the simulator's self-detection events). `scope` follows
/// "Obstacle-free datapoints" in the title (empty for the evaluated days).
///
/// # Errors
/// None today (kept fallible like the other tables).
pub fn self_detection(ev: &Evaluation, cut: Cut, scope: &str) -> Result<serde_json::Value> {
    // per bin: recordings, recordings with a false positive, datapoints, false positives
    let mut bins = vec![[0u64; 4]; OWN_LINK_BINS_M.len() + 2];
    // per recording: its bin, whether it has a false positive
    let mut recordings: BTreeMap<usize, (usize, bool)> = BTreeMap::new();
    for p in ev.points.iter().filter(|p| !p.positive) {
        let b = match nearest_own_link(&ev.scored[p.trial].rec) {
            None => OWN_LINK_BINS_M.len() + 1,
            Some(d) => OWN_LINK_BINS_M
                .iter()
                .position(|&edge| d < edge)
                .unwrap_or(OWN_LINK_BINS_M.len()),
        };
        let fp = cut.hit(p);
        recordings.entry(p.trial).or_insert((b, false)).1 |= fp;
        bins[b][2] += 1;
        bins[b][3] += u64::from(fp);
    }
    for &(b, fp) in recordings.values() {
        bins[b][0] += 1;
        bins[b][1] += u64::from(fp);
    }
    let label = |b: usize| -> String {
        let cm = |m: f64| format!("{:.0} cm", 100.0 * m);
        match b {
            0 => format!("< {}", cm(OWN_LINK_BINS_M[0])),
            b if b < OWN_LINK_BINS_M.len() => {
                format!(
                    "{} to {}",
                    cm(OWN_LINK_BINS_M[b - 1]),
                    cm(OWN_LINK_BINS_M[b])
                )
            }
            b if b == OWN_LINK_BINS_M.len() => format!(">= {}", cm(OWN_LINK_BINS_M[b - 1])),
            _ => "not recorded".into(),
        }
    };
    println!(
        "
Obstacle-free datapoints{scope} by the nearest own link in the recording, threshold {}
",
        cut_label(&cut)
    );
    println!("| nearest own link | recordings | with a false positive | datapoints | false positives | TNR (%) |");
    println!("| --- | --- | --- | --- | --- | --- |");
    let mut out = Vec::new();
    for (b, [recs, with_fp, n, fp]) in bins.iter().enumerate() {
        if *n == 0 {
            continue;
        }
        let tnr = 100.0 * (n - fp) as f64 / *n as f64;
        println!(
            "| {} | {recs} | {with_fp} | {n} | {fp} | {tnr:.1} |",
            label(b)
        );
        out.push(serde_json::json!({
            "nearest_own_link": label(b), "recordings": recs, "recordings_with_fp": with_fp,
            "datapoints": n, "false_positives": fp,
        }));
    }
    Ok(serde_json::Value::Array(out))
}

/// Edges (% of the carrier) of the wave-amplitude bins of [`detection_by_wave`].
pub const WAVE_BINS_PCT: [f64; 5] = [0.1, 0.2, 0.3, 0.5, 1.0];

/// Edges (half wavelengths crossed in the 0.3 s datapoint) of the bins of
/// [`detection_by_wave`]'s second table.
pub const FRINGE_BINS: [f64; 4] = [5.0, 6.0, 8.0, 10.0];

/// The amplitude of an approach's standing wave at the end of its datapoint
/// (`impact - 0.2 s`), as a fraction of the carrier: `|G(d)| = a decay(d)` of
/// `docs/lsw-physics.md`, with `a` from the simulator's catalogue (link material,
/// object, approach angle, position; `lsw_sim::synth::reflector_amplitude`) and `d` the
/// recording's obstacle track at that time. The per-trial gain (log-normal, sigma 0.08
/// by default) is not in the manifest, so it is left out; the manifest's position is
/// clamped at 0. Also the distance there (m) and the fringes the obstacle crosses
/// during the datapoint (how much nearer it comes over `[impact - 0.5 s, impact - 0.2
/// s]`, in half wavelengths: the datapoint's mean fringe rate times 0.3 s). `None`
/// where a recording lacks what it takes (a real rig's).
pub fn wave_at_datapoint_end(
    rec: &aurasense_cli::data::Rec,
    cfg: &lsw_sim::SimConfig,
) -> Option<(f64, f64, f64)> {
    let m = &rec.meta;
    let object = lsw_sim::catalogue::object(m.object.as_deref()?).ok()?;
    let material = lsw_sim::catalogue::material(m.material.as_deref()?).ok()?;
    let track = lsw_hw::read_track(rec.wav.parent()?.join(m.track_file.as_deref()?)).ok()?;
    let impact = m.impact_time_s?;
    let end = lsw_hw::distance_at(&track, impact - 0.2)?;
    let start = lsw_hw::distance_at(&track, impact - 0.5)?;
    let a = lsw_sim::synth::reflector_amplitude(
        cfg,
        material,
        object.echo_factor(),
        m.approach_angle_deg?,
        m.position_m?,
    );
    let fringes = (start - end).abs() / cfg.half_wavelength_m();
    Some((a * cfg.standing_wave.decay(end), end, fringes))
}

/// One approach of [`detection_by_wave`]: its wave at the datapoint's end (fraction of
/// the carrier), distance there (m), fringes crossed in the datapoint, object, and
/// whether the detector found it.
struct Approach {
    wave: f64,
    distance_m: f64,
    fringes: f64,
    object: String,
    detected: bool,
}

/// Prints and returns the moving objects' approaches (the hand-held ones; the static
/// object's all follow one path) and their detections at `threshold` in two tables:
/// binned by the amplitude of the obstacle's standing wave at the end of the datapoint
/// (`wave_pct`) and by the fringes the obstacle crosses in the datapoint (`fringes`:
/// its closing speed; see [`wave_at_datapoint_end`]), each bin with its TPR, its upper
/// edge (`upper`, in the bin's unit; `null` for the last), its means (`mean_wave` a
/// fraction of the carrier) and its misses by object. Recordings without
/// a simulator config are left out (both lists empty for a real rig's). `scope` follows
/// "Moving-object approaches" in the tables' titles (e.g. " of the validation
/// recordings"; empty for the evaluated days).
///
/// # Errors
/// A dataset whose `simulation.json` cannot be read.
pub fn detection_by_wave(ev: &Evaluation, cut: Cut, scope: &str) -> Result<serde_json::Value> {
    let mut configs: BTreeMap<usize, Option<lsw_sim::SimConfig>> = BTreeMap::new();
    let mut approaches = Vec::new();
    for p in ev.points.iter().filter(|p| p.positive) {
        let rec = &ev.scored[p.trial].rec;
        if !rec.moving_object() {
            continue;
        }
        let cfg = match configs.entry(rec.dataset) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(e) => {
                let dir = rec.wav.parent().context("a recording without a folder")?;
                e.insert(aurasense_cli::data::sim_config(dir)?)
            }
        };
        let Some(cfg) = cfg else {
            continue;
        };
        let Some((wave, distance_m, fringes)) = wave_at_datapoint_end(rec, cfg) else {
            continue;
        };
        approaches.push(Approach {
            wave,
            distance_m,
            fringes,
            object: rec.meta.object.clone().unwrap_or_default(),
            detected: cut.hit(p),
        });
    }
    let by_wave = binned(
        &approaches,
        |a| 100.0 * a.wave,
        &WAVE_BINS_PCT,
        &format!(
            "Moving-object approaches{scope} by their standing wave at impact - 0.2 s, threshold {}",
            cut_label(&cut)
        ),
        "wave (% of carrier)",
    );
    let by_fringes = binned(
        &approaches,
        |a| a.fringes,
        &FRINGE_BINS,
        &format!(
            "Moving-object approaches{scope} by the fringes they cross in the datapoint (half wavelengths; / 0.3 s is the mean fringe rate), threshold {}",
            cut_label(&cut)
        ),
        "fringes in the datapoint",
    );
    Ok(serde_json::json!({ "wave_pct": by_wave, "fringes": by_fringes }))
}

/// Prints one table of [`detection_by_wave`] (the approaches binned by `key` at
/// `edges`) and returns its rows.
fn binned(
    approaches: &[Approach],
    key: impl Fn(&Approach) -> f64,
    edges: &[f64],
    title: &str,
    column: &str,
) -> serde_json::Value {
    let label = |b: usize| -> String {
        match b {
            0 => format!("< {}", edges[0]),
            b if b < edges.len() => format!("{} to {}", edges[b - 1], edges[b]),
            _ => format!(">= {}", edges[b - 1]),
        }
    };
    let mut bins: Vec<Vec<&Approach>> = vec![Vec::new(); edges.len() + 1];
    for a in approaches {
        let v = key(a);
        let b = edges.iter().position(|&e| v < e).unwrap_or(edges.len());
        bins[b].push(a);
    }
    println!("\n{title}\n");
    println!("| {column} | approaches | detected | TPR (%) | mean wave (% of carrier) | mean distance (cm) | mean fringes | misses by object |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    let mut out = Vec::new();
    for (b, bin) in bins.iter().enumerate() {
        if bin.is_empty() {
            continue;
        }
        let n = bin.len() as f64;
        let mean = |f: &dyn Fn(&Approach) -> f64| bin.iter().map(|a| f(a)).sum::<f64>() / n;
        let hit = bin.iter().filter(|a| a.detected).count();
        let mut misses: BTreeMap<&str, u64> = BTreeMap::new();
        for a in bin.iter().filter(|a| !a.detected) {
            *misses.entry(a.object.as_str()).or_default() += 1;
        }
        let mut by: Vec<(&str, u64)> = misses.iter().map(|(o, k)| (*o, *k)).collect();
        by.sort_by(|x, y| y.1.cmp(&x.1).then(x.0.cmp(y.0)));
        let names: Vec<String> = by.iter().map(|(o, k)| format!("{o} {k}")).collect();
        let (wave, d, fringes) = (
            mean(&|a| a.wave),
            mean(&|a| a.distance_m),
            mean(&|a| a.fringes),
        );
        println!(
            "| {} | {} | {hit} | {:.1} | {:.2} | {:.1} | {:.1} | {} |",
            label(b),
            bin.len(),
            100.0 * hit as f64 / n,
            100.0 * wave,
            100.0 * d,
            fringes,
            names.join(", ")
        );
        out.push(serde_json::json!({
            "bin": label(b), "upper": edges.get(b), "approaches": bin.len(), "detected": hit,
            "mean_wave": wave, "mean_distance_m": d, "mean_fringes": fringes,
            "misses": misses,
        }));
    }
    serde_json::Value::Array(out)
}

/// Score traces of the first approach and the first obstacle-free recording.
pub fn traces(ev: &Evaluation, dir: &Path) -> Result<()> {
    let det = lsw_detect::DetectorConfig {
        threshold: ev.model_threshold,
        ..lsw_detect::DetectorConfig::default()
    };
    for positive in [true, false] {
        let Some(sc) = ev
            .scored
            .iter()
            .find(|x| x.trial.trial.impact_time_s.is_some() == positive)
        else {
            continue;
        };
        let t = &sc.trial;
        let (mut decisions, mut events) = lsw_detect::run_mean_detector(&det, &t.scores)?;
        // the detector counts from window 0; the pipeline's window 0 starts at start_s
        for d in &mut decisions {
            d.time_s += t.start_s;
        }
        for e in &mut events {
            e.time_s += t.start_s;
        }
        let samples = aurasense_cli::data::load(&sc.rec)?;
        let env = lsw_dsp::envelope::extract(
            &samples,
            &lsw_dsp::envelope::EnvelopeConfig {
                // the streaming analytic signal (the paper's per-block one has block edges)
                mode: lsw_dsp::envelope::AnalyticMode::Stream,
                ..lsw_dsp::envelope::EnvelopeConfig::default()
            },
        )?;
        let title = format!(
            "{} ({})",
            t.trial.id,
            t.trial.object.as_deref().unwrap_or("no obstacle")
        );
        let trace = lsw_detect::plot::Trace {
            title: &title,
            scores: &t.scores,
            start_s: t.start_s,
            window_s: det.window_s,
            decisions: &decisions,
            events: &events,
            threshold: det.threshold,
            envelope: Some((&env.envelope, f64::from(sc.rec.meta.sample_rate))),
            impact_s: t.trial.impact_time_s,
        };
        let name = if positive {
            "trace_approach.png"
        } else {
            "trace_negative.png"
        };
        lsw_detect::plot::plot_trace(
            &trace,
            &dir.join(name),
            lsw_detect::plot::PlotSize::default(),
        )?;
    }
    Ok(())
}

/// What the quickstart runs.
pub struct QuickstartOpts {
    /// Output folder.
    pub out: PathBuf,
    /// Seed of simulation and training.
    pub seed: u64,
    /// Trials per object and day of `field-moving-arm`.
    pub trials: u32,
    /// Trials per day of `field-moving-arm-static-object`.
    pub static_trials: u32,
    /// Shrink everything to check the steps run.
    pub tiny: bool,
}

/// Runs the quickstart (see `examples/quickstart.rs`) into `o.out` and returns its
/// summary: the evaluation reports at the three thresholds.
///
/// # Errors
/// Any step's error.
pub fn quickstart(o: &QuickstartOpts) -> Result<serde_json::Value> {
    let t0 = std::time::Instant::now();
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create {}", o.out.display()))?;
    let moving = o.out.join("data-moving");
    let stat = o.out.join("data-static");
    let model = o.out.join("model");
    let plots = o.out.join("plots");
    let seed = o.seed.to_string();
    let (trials, static_trials) = if o.tiny {
        (1, 2)
    } else {
        (o.trials, o.static_trials)
    };
    for (scenario, dir, k) in [
        ("field-moving-arm", &moving, trials),
        ("field-moving-arm-static-object", &stat, static_trials),
    ] {
        aurasense(&[
            "simulate".into(),
            "--scenario".into(),
            scenario.into(),
            "--seed".into(),
            seed.clone(),
            "--out".into(),
            s(dir),
            "--trials".into(),
            k.to_string(),
        ])?;
    }
    let mut train: Vec<String> = vec![
        "train".into(),
        "--data".into(),
        s(&moving),
        "--data".into(),
        s(&stat),
        "--out".into(),
        s(&model),
        "--seed".into(),
        seed.clone(),
    ];
    if o.tiny {
        for a in [
            "--channels",
            "4",
            "--layers",
            "3",
            "--steps",
            "3",
            "--epochs",
            "1",
            "--batch",
            "4",
        ] {
            train.push(a.into());
        }
    }
    aurasense(&train)?;
    let ev = evaluate(&[&moving, &stat], &model, Some("2"), false)?;
    let mut summary = tables(&ev, "1", "2")?;
    summary["detection_by_wave"] = detection_by_wave(&ev, ev.model_cut(), "")?;
    ev.write_plots(&plots)?;
    traces(&ev, &plots)?;
    let path = o.out.join("quickstart.json");
    aurasense_cli::util::write_string_atomic(&path, &serde_json::to_string_pretty(&summary)?)?;
    println!(
        "\nplots in {}, figures in {}; {:.0} s in all",
        plots.display(),
        path.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(summary)
}

/// The least count `m` of `n` with `m / n >= rate` (`n + 1` if none): the fewest hits
/// that meet a rate target.
pub fn least_count(n: u64, rate: f64) -> u64 {
    (0..=n)
        .find(|&m| m as f64 / n as f64 >= rate)
        .unwrap_or(n + 1)
}

/// `P(X >= m)` for `X ~ Binomial(n, p)`, summed in log space.
pub fn at_least(n: u64, m: u64, p: f64) -> f64 {
    if m == 0 {
        return 1.0;
    }
    if m > n || p <= 0.0 {
        return 0.0;
    }
    if p >= 1.0 {
        return 1.0;
    }
    // ln k! for k = 0..=n
    let mut ln_fact = vec![0.0_f64; n as usize + 1];
    for k in 1..=n as usize {
        ln_fact[k] = ln_fact[k - 1] + (k as f64).ln();
    }
    let nu = n as usize;
    (m as usize..=nu)
        .map(|j| {
            (ln_fact[nu] - ln_fact[j] - ln_fact[nu - j]
                + j as f64 * p.ln()
                + (nu - j) as f64 * (1.0 - p).ln())
            .exp()
        })
        .sum::<f64>()
        .min(1.0)
}
