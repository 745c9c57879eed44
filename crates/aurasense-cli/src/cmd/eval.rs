//! `aurasense eval`: a model on datasets with the paper's protocol (Table I and II).
//!
//! Every recording of the evaluated days runs through the streaming pipeline (the same
//! code as `detect` and `run`). Datapoints are the paper's: one per approach, the 30
//! window scores of `[impact − 0.5 s, impact − 0.2 s]`, and the 0.3 s windows of the
//! obstacle-free recordings (non-overlapping); a datapoint's score is the mean of its 30
//! window scores, positive when `>= threshold`. `--validation` evaluates, in place of
//! `--days`, the recordings the model held out of its training days for validation
//! (listed in its `report.json`, found in `--data` as `aurasense threshold` finds them).
//!
//! The JSON (`--json`, one object on stdout) has: `tpr_static` (approaches of static
//! objects: every scenario but `field-moving-arm` and `field-static-arm`), `tpr_moving`
//! (hand-held moving objects of those two), `tnr` (all obstacle-free datapoints), `accuracy` (all
//! datapoints), `window_accuracy` (the 0.01 s windows of the datapoints' recordings:
//! those inside a positive datapoint labelled 1, every window of an obstacle-free
//! recording labelled 0, a window positive when its score `>= 0.5`), `auc` (ROC AUC of
//! the datapoints' mean scores), `window_auc` (of those window scores), `threshold`,
//! `threshold_source` (`model`: chosen by `train` on its validation recordings;
//! `knee`: the knee of this evaluation's ROC, the paper's way; `given`: `--threshold`),
//! `per_object` (object → `{"tpr", "n"}`), `confusion` (`tp`, `fn`, `tn`, `fp` over
//! datapoints), `n_positive`, `n_negative`, `n_static` and `n_moving` (the approaches
//! behind `tpr_static` and `tpr_moving`). A rate without data is `null`.
//!
//! An SVM model folder (`train --classifier svm`) is evaluated on the same datapoints,
//! each scored by the SVM on its 0.3 s span (see [`super::svm`]); it has no window
//! scores, so `window_accuracy` and `window_auc` are `null` and `--windows-out` is
//! refused.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use lsw_detect::{Datapoint, EvalConfig, Intermediate, OwnGuard, Roc, TrialScores};
use lsw_runtime::{Model, PipelineConfig, Precision};
use serde_json::json;

use crate::data::{self, Rec};
use crate::util;

/// Options of `aurasense eval`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A dataset folder; repeat for several (at most 64).
    #[arg(long = "data", required = true, value_name = "DIR")]
    pub data: Vec<PathBuf>,
    /// The model folder (from `aurasense train`).
    #[arg(long, value_name = "MODEL_DIR")]
    pub model: PathBuf,
    /// The CNN's forward pass: `f32` (default) or `int8` (needs the model's
    /// `int8.json`, see `aurasense quantize`).
    #[arg(long, value_name = "P", default_value = "f32", value_parser = util::parse_precision)]
    pub precision: Precision,
    /// Days to evaluate (comma-separated, each 1..=30).
    #[arg(long, default_value = "2", value_parser = data::parse_days)]
    pub days: data::Days,
    /// Evaluate the model's own validation recordings (its report.json's
    /// `validation_recordings`, held out of its training days) instead of `--days`:
    /// `--data` must then be the folders it was trained on, in the same order. A CNN
    /// model only (an SVM holds none out).
    #[arg(long, conflicts_with = "days")]
    pub validation: bool,
    /// Decision threshold on the 0.3 s mean score, 0..=1 (default: the model's).
    #[arg(long, conflicts_with = "knee")]
    pub threshold: Option<f64>,
    /// Choose the threshold at the knee of the evaluated data's ROC (the paper's way).
    #[arg(long)]
    pub knee: bool,
    /// Print the results as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Write one row per evaluation window: recording,object,label,time_s,score (a CNN
    /// model only: an SVM has no window scores).
    #[arg(long, value_name = "W.csv")]
    pub windows_out: Option<PathBuf>,
    /// Write one row per datapoint:
    /// recording,object,motion,label,start_s,end_s,mean_score,decision,clearance_m
    /// (the least own-link clearance of the datapoint's windows, m, where the model or
    /// its detector's own-link guard takes it; empty otherwise).
    #[arg(long, value_name = "D.csv")]
    pub decisions_out: Option<PathBuf>,
    /// Write ROC plots (roc.png: datapoints, window_roc.png: windows, not for an SVM)
    /// into this folder.
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// Worker threads, 0..=256 (default, or 0: all cores).
    #[arg(long, value_name = "N", value_parser = util::parse_size)]
    pub threads: Option<usize>,
    /// Hide the progress bar.
    #[arg(long)]
    pub no_progress: bool,
}

/// A decision rule on the datapoints: a threshold on the mean score, with an own-link
/// guard (a higher threshold for datapoints whose least own-link clearance is below the
/// guard's, [`OwnGuard`]) when the model's detector has one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cut {
    /// The threshold, in `[0, 1]`.
    pub threshold: f64,
    /// The guard, if any.
    pub guard: Option<OwnGuard>,
}

impl Cut {
    /// A plain threshold, no guard.
    pub fn at(threshold: f64) -> Self {
        Self {
            threshold,
            guard: None,
        }
    }

    /// Whether the guard applies to `p` (its least clearance is below the guard's).
    pub fn is_near(&self, p: &Datapoint) -> bool {
        match (self.guard, p.clearance_m) {
            (Some(g), Some(c)) => g.applies(c),
            _ => false,
        }
    }

    /// The threshold `p` is decided at.
    pub fn threshold_of(&self, p: &Datapoint) -> f64 {
        match self.guard {
            Some(g) if self.is_near(p) => g.threshold,
            _ => self.threshold,
        }
    }

    /// Whether `p` is a positive decision.
    pub fn hit(&self, p: &Datapoint) -> bool {
        p.score >= self.threshold_of(p)
    }
}

/// A recording's scores with its metadata.
#[derive(Debug, Clone)]
pub struct Scored {
    /// The recording.
    pub rec: Rec,
    /// Its metadata and window scores, as lsw-detect evaluates them (no scores for an
    /// SVM model, which scores 0.3 s datapoints only; `start_s` is still where the
    /// CNN's window 0 would start).
    pub trial: TrialScores,
}

/// One 0.01 s window of the evaluation.
#[derive(Debug, Clone, Copy)]
struct WindowRow {
    recording: usize,
    label: bool,
    time_s: f64,
    score: f32,
}

fn rate(num: u64, den: u64) -> serde_json::Value {
    if den == 0 {
        serde_json::Value::Null
    } else {
        json!(num as f64 / den as f64)
    }
}

/// Scores every recording through the pipeline, in parallel.
fn score_all(
    model: &Model,
    recs: &[Rec],
    threads: usize,
    precision: Precision,
    hidden: bool,
) -> Result<Vec<Scored>> {
    let cfg = PipelineConfig {
        block_len: 32 * model.config().window,
        precision,
        ..PipelineConfig::default()
    };
    let bar = util::progress(recs.len() as u64, "scoring", hidden);
    let several = recs.iter().any(|r| r.dataset > 0);
    let out = data::par_map(
        recs,
        threads,
        |r| {
            model
                .check_signal(f64::from(r.meta.sample_rate), Some(r.meta.carrier_hz))
                .with_context(|| format!("recording {}", r.meta.id))?;
            let x = data::load_nonempty(r, "nothing was processed")?;
            let dur = x.len() as f64 / f64::from(r.meta.sample_rate);
            let run = data::run_recording(r, x, model, &cfg, false)?;
            Ok(Scored {
                rec: r.clone(),
                trial: TrialScores {
                    trial: r.trial(several, dur),
                    start_s: run.start_s(),
                    scores: run.scores(),
                    clearance_m: run.clearances(),
                },
            })
        },
        || bar.inc(1),
    )?;
    bar.finish_and_clear();
    Ok(out)
}

/// The evaluation windows (see the module docs).
fn window_rows(scored: &[Scored], points: &[Datapoint], window_s: f64) -> Vec<WindowRow> {
    let mut rows = Vec::new();
    for p in points.iter().filter(|p| p.positive) {
        let t = &scored[p.trial].trial;
        for k in p.window.first_window..p.window.first_window + p.window.n_windows {
            rows.push(WindowRow {
                recording: p.trial,
                label: true,
                time_s: t.start_s + (k + 1) as f64 * window_s,
                score: t.scores[k],
            });
        }
    }
    for (i, s) in scored.iter().enumerate() {
        if s.trial.trial.impact_time_s.is_none() {
            for (k, &score) in s.trial.scores.iter().enumerate() {
                rows.push(WindowRow {
                    recording: i,
                    label: false,
                    time_s: s.trial.start_s + (k + 1) as f64 * window_s,
                    score,
                });
            }
        }
    }
    rows
}

/// The ROC plots `--plots DIR` writes.
const PLOT_FILES: [&str; 2] = ["roc.png", "window_roc.png"];

/// Refuses, before any recording is read, output files that are one of the inputs (a
/// file of the model, a dataset's manifest or recording) or the same file twice.
fn check_outputs(a: &Args) -> Result<()> {
    let mut outputs: Vec<(&str, PathBuf)> = Vec::new();
    if let Some(p) = &a.windows_out {
        outputs.push(("--windows-out", p.clone()));
    }
    if let Some(p) = &a.decisions_out {
        outputs.push(("--decisions-out", p.clone()));
    }
    if let Some(dir) = &a.plots {
        outputs.extend(PLOT_FILES.iter().map(|f| ("--plots", dir.join(f))));
    }
    if outputs.is_empty() {
        return Ok(());
    }
    if let (Some(w), Some(d)) = (&a.windows_out, &a.decisions_out) {
        if w == d || util::same_file(w, d) {
            bail!(
                "--windows-out {} and --decisions-out {} are the same file",
                w.display(),
                d.display()
            );
        }
    }
    let mut inputs: Vec<(&str, PathBuf)> = util::folder_files(&a.model)
        .into_iter()
        .map(|f| ("--model", f))
        .collect();
    for d in &a.data {
        inputs.extend(util::folder_files(d).into_iter().map(|f| ("--data", f)));
    }
    // every recording of the datasets (any day: the dataset is the input)
    if let Ok(recs) = data::recordings(&a.data, &data::every_day()) {
        inputs.extend(recs.into_iter().map(|r| ("a recording of --data", r.wav)));
    }
    let inputs: Vec<(&str, &Path)> = inputs.iter().map(|(w, p)| (*w, p.as_path())).collect();
    for (flag, out) in &outputs {
        util::check_not_input(flag, out, &inputs)?;
        util::check_out_parent(flag, out)?;
    }
    Ok(())
}

/// Scored recordings and their datapoints: everything the metrics at any threshold
/// are computed from.
#[derive(Debug)]
pub struct Evaluation {
    /// Every evaluated recording with its window scores.
    pub scored: Vec<Scored>,
    /// The paper's datapoints (their scores do not depend on the threshold).
    pub points: Vec<Datapoint>,
    /// ROC of the datapoints' mean scores.
    pub roc: Roc,
    /// The model's own threshold (chosen at training).
    pub model_threshold: f64,
    /// The model's own-link guard, if its detector has one.
    pub model_guard: Option<OwnGuard>,
    /// The evaluation windows (see the module docs), computed once (none for an SVM).
    rows: Vec<WindowRow>,
    /// ROC of their scores (`None` for an SVM: it has no window scores).
    window_roc: Option<Roc>,
    sample_rate: f64,
    several: bool,
}

/// Loads the model, scores every recording of `a.days` through the pipeline, and
/// builds the datapoints.
///
/// # Errors
/// A bad model folder or dataset, a recording the model does not fit, or datapoints of
/// only one class.
pub fn evaluate(a: &Args) -> Result<Evaluation> {
    let threads = util::threads(a.threads)?;
    if super::svm::is_svm_model(&a.model) {
        return super::svm::evaluate(a, threads);
    }
    lsw_nn::set_cpu_threads(threads);
    let model = Model::load(&a.model)?;
    let recs = if a.validation {
        let report = super::threshold::read_report(&a.model)?;
        super::threshold::validation_recordings(&a.data, &report)?
    } else {
        data::recordings(&a.data, &a.days.0)?
    };
    let scored = score_all(&model, &recs, threads, a.precision, a.no_progress)?;
    let fs = model.front_end().sample_rate;
    let ecfg = EvalConfig {
        detector: model.detector().detector.clone(),
        sample_rate_hz: fs,
        ..EvalConfig::default()
    };
    let points = lsw_detect::datapoints(scored.iter().map(|s| &s.trial), &ecfg)?;
    let model_guard = ecfg.detector.own_guard;
    if model_guard.is_some() && points.iter().any(|p| p.clearance_m.is_none()) {
        bail!("the model's detector has an own-link guard, but a recording was scored without its own-link clearance");
    }
    let roc = datapoint_roc(&points)?;
    let rows = window_rows(&scored, &points, ecfg.detector.window_s);
    let w_scores: Vec<f64> = rows.iter().map(|r| f64::from(r.score)).collect();
    let w_labels: Vec<bool> = rows.iter().map(|r| r.label).collect();
    let window_roc = Roc::new(&w_scores, &w_labels, Intermediate::Keep)?;
    Ok(Evaluation {
        scored,
        points,
        roc,
        rows,
        window_roc: Some(window_roc),
        model_threshold: ecfg.detector.threshold,
        model_guard,
        sample_rate: fs,
        several: a.data.len() > 1,
    })
}

/// The ROC of the datapoints' scores.
///
/// # Errors
/// Datapoints of only one class.
fn datapoint_roc(points: &[Datapoint]) -> Result<Roc> {
    let n_pos = points.iter().filter(|p| p.positive).count();
    if n_pos == 0 || n_pos == points.len() {
        bail!(
            "the evaluated recordings give {n_pos} positive and {} negative datapoints: both are needed",
            points.len() - n_pos
        );
    }
    let scores: Vec<f64> = points.iter().map(|p| p.score).collect();
    let labels: Vec<bool> = points.iter().map(|p| p.positive).collect();
    Ok(Roc::new(&scores, &labels, Intermediate::Keep)?)
}

impl Evaluation {
    /// An evaluation of scored datapoints without window scores (an SVM's), at the
    /// model's `model_threshold`.
    ///
    /// # Errors
    /// Datapoints of only one class.
    pub(crate) fn without_windows(
        scored: Vec<Scored>,
        points: Vec<Datapoint>,
        model_threshold: f64,
        sample_rate: f64,
        several: bool,
    ) -> Result<Self> {
        let roc = datapoint_roc(&points)?;
        Ok(Self {
            scored,
            points,
            roc,
            model_threshold,
            model_guard: None,
            rows: Vec::new(),
            window_roc: None,
            sample_rate,
            several,
        })
    }

    /// The model's own decision rule: its threshold, with its own-link guard if any.
    pub fn model_cut(&self) -> Cut {
        Cut {
            threshold: self.model_threshold,
            guard: self.model_guard,
        }
    }

    /// Whether the model scored 0.01 s windows (a CNN; an SVM scores datapoints only).
    pub fn has_window_scores(&self) -> bool {
        self.window_roc.is_some()
    }

    /// The knee of the datapoint ROC (the paper's threshold choice), in `[0, 1]`.
    ///
    /// # Errors
    /// An empty curve (impossible after [`evaluate`]).
    pub fn knee(&self) -> Result<f64> {
        Ok(self.roc.knee()?.threshold.clamp(0.0, 1.0))
    }

    /// The JSON report at `cut` (see the module docs), `source` naming where the
    /// threshold came from.
    ///
    /// # Errors
    /// None today; kept fallible for reports that need more computation.
    pub fn report(&self, cut: Cut, source: &str) -> Result<serde_json::Value> {
        let rows = &self.rows;
        let (mut tp, mut fn_, mut tn, mut fp) = (0u64, 0u64, 0u64, 0u64);
        let (mut sp, mut sn, mut mp, mut mn) = (0u64, 0u64, 0u64, 0u64);
        let mut per_object: BTreeMap<String, (u64, u64)> = BTreeMap::new();
        let (mut guarded, mut guarded_fp, mut guarded_pos, mut guarded_tp) =
            (0u64, 0u64, 0u64, 0u64);
        for p in &self.points {
            let hit = cut.hit(p);
            if cut.is_near(p) {
                if p.positive {
                    guarded_pos += 1;
                    guarded_tp += u64::from(hit);
                } else {
                    guarded += 1;
                    guarded_fp += u64::from(hit);
                }
            }
            let rec = &self.scored[p.trial].rec;
            if p.positive {
                if hit {
                    tp += 1;
                } else {
                    fn_ += 1;
                }
                let (h, n) = if rec.moving_object() {
                    (&mut mp, &mut mn)
                } else {
                    (&mut sp, &mut sn)
                };
                *n += 1;
                *h += u64::from(hit);
                let e = per_object
                    .entry(rec.meta.object.clone().unwrap_or_default())
                    .or_default();
                e.0 += u64::from(hit);
                e.1 += 1;
            } else if hit {
                fp += 1;
            } else {
                tn += 1;
            }
        }
        let w_correct = rows.iter().filter(|r| (r.score >= 0.5) == r.label).count() as u64;
        let (window_accuracy, window_auc) = match &self.window_roc {
            Some(roc) => (rate(w_correct, rows.len() as u64), json!(roc.auc())),
            None => (serde_json::Value::Null, serde_json::Value::Null),
        };
        let objects: serde_json::Map<String, serde_json::Value> = per_object
            .iter()
            .map(|(k, (h, n))| (k.clone(), json!({"tpr": rate(*h, *n), "n": n})))
            .collect();
        let guard = match cut.guard {
            Some(g) => json!({
                "clearance_m": g.clearance_m,
                "threshold": g.threshold,
                "near_negatives": guarded,
                "near_false_positives": guarded_fp,
                "near_positives": guarded_pos,
                "near_true_positives": guarded_tp,
            }),
            None => serde_json::Value::Null,
        };
        Ok(json!({
            "own_guard": guard,
            "tpr_static": rate(sp, sn),
            "tpr_moving": rate(mp, mn),
            "tnr": rate(tn, tn + fp),
            "accuracy": rate(tp + tn, self.points.len() as u64),
            "window_accuracy": window_accuracy,
            "auc": self.roc.auc(),
            "window_auc": window_auc,
            "threshold": cut.threshold,
            "threshold_source": source,
            "per_object": objects,
            "confusion": {"tp": tp, "fn": fn_, "tn": tn, "fp": fp},
            "n_positive": tp + fn_,
            "n_negative": tn + fp,
            "n_static": sn,
            "n_moving": mn,
        }))
    }

    /// Writes the window CSV (see [`Args::windows_out`]).
    ///
    /// # Errors
    /// I/O errors (nothing is left at `path` then).
    pub fn write_windows(&self, path: &Path) -> Result<()> {
        if self.window_roc.is_none() {
            bail!(
                "--windows-out {}: the model has no 0.01 s window scores (an SVM)",
                path.display()
            );
        }
        let rows = &self.rows;
        util::ensure_parent(path)?;
        util::write_atomic(path, |w| {
            writeln!(w, "recording,object,label,time_s,score")?;
            for r in rows {
                let rec = &self.scored[r.recording].rec;
                writeln!(
                    w,
                    "{},{},{},{:.6},{}",
                    rec.name(self.several),
                    rec.meta.object.as_deref().unwrap_or(""),
                    u8::from(r.label),
                    r.time_s,
                    r.score
                )?;
            }
            Ok(())
        })
    }

    /// Writes the datapoint CSV at `cut` (see [`Args::decisions_out`]).
    ///
    /// # Errors
    /// I/O errors (nothing is left at `path` then).
    pub fn write_decisions(&self, path: &Path, cut: Cut) -> Result<()> {
        let fs = self.sample_rate;
        util::ensure_parent(path)?;
        util::write_atomic(path, |w| {
            writeln!(
                w,
                "recording,object,motion,label,start_s,end_s,mean_score,decision,clearance_m"
            )?;
            for d in &self.points {
                let rec = &self.scored[d.trial].rec;
                let clearance = d.clearance_m.map_or(String::new(), |c| c.to_string());
                writeln!(
                    w,
                    "{},{},{},{},{:.6},{:.6},{},{},{clearance}",
                    rec.name(self.several),
                    rec.meta.object.as_deref().unwrap_or(""),
                    rec.motion(),
                    u8::from(d.positive),
                    d.window.start_s(fs),
                    d.window.end_s(fs),
                    d.score,
                    u8::from(cut.hit(d))
                )?;
            }
            Ok(())
        })
    }

    /// Writes `roc.png` (datapoints) and `window_roc.png` (windows; not for an SVM) into
    /// `dir`, the knee marked.
    ///
    /// # Errors
    /// I/O or drawing errors.
    pub fn write_plots(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let rocs = [Some(&self.roc), self.window_roc.as_ref()];
        for (name, roc) in PLOT_FILES.iter().zip(rocs) {
            let Some(roc) = roc else { continue };
            let marks = [roc.knee()?];
            util::write_file_atomic(&dir.join(name), |p| {
                lsw_detect::plot::plot_roc(roc, &marks, p, lsw_detect::plot::PlotSize::default())
                    .with_context(|| format!("plot {name}"))
            })?;
        }
        Ok(())
    }
}

/// Prints the human-readable summary of a report.
fn print_summary(report: &serde_json::Value) {
    let pct = |v: &serde_json::Value| {
        v.as_f64()
            .map_or("-".to_string(), |x| format!("{:.1} %", 100.0 * x))
    };
    println!(
        "threshold {:.4} ({}); {} positive / {} negative datapoints",
        report["threshold"].as_f64().unwrap_or(f64::NAN),
        report["threshold_source"].as_str().unwrap_or(""),
        report["n_positive"],
        report["n_negative"]
    );
    println!(
        "TPR static {}  TPR moving {}  TNR {}  accuracy {}  AUC {:.4}",
        pct(&report["tpr_static"]),
        pct(&report["tpr_moving"]),
        pct(&report["tnr"]),
        pct(&report["accuracy"]),
        report["auc"].as_f64().unwrap_or(f64::NAN)
    );
    if let Some(auc) = report["window_auc"].as_f64() {
        println!(
            "windows: accuracy {}  AUC {auc:.4}",
            pct(&report["window_accuracy"])
        );
    }
    if let Some(objects) = report["per_object"].as_object() {
        for (k, v) in objects {
            println!("  {k:<20} TPR {}  (n {})", pct(&v["tpr"]), v["n"]);
        }
    }
}

/// Runs `aurasense eval`.
pub fn run(a: Args) -> Result<()> {
    util::threads(a.threads)?;
    if let Some(t) = a.threshold {
        util::check_number("--threshold", t, 0.0, 1.0, "")?;
    }
    if a.data.len() > data::MAX_DATASETS {
        bail!(
            "--data: {} folders given, at most {}",
            a.data.len(),
            data::MAX_DATASETS
        );
    }
    check_outputs(&a)?;
    let ev = evaluate(&a)?;
    let (cut, source) = match (a.threshold, a.knee) {
        (Some(t), _) => (Cut::at(t), "given"),
        (None, true) => (Cut::at(ev.knee()?), "knee"),
        (None, false) => (ev.model_cut(), "model"),
    };
    let report = ev.report(cut, source)?;
    if let Some(p) = &a.windows_out {
        ev.write_windows(p)?;
    }
    if let Some(p) = &a.decisions_out {
        ev.write_decisions(p, cut)?;
    }
    if let Some(dir) = &a.plots {
        ev.write_plots(dir)?;
    }
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_summary(&report);
    }
    Ok(())
}
