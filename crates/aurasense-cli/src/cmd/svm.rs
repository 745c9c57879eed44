//! The RBF-SVM baseline of the static-arm study (lsw-nn's [`lsw_nn::Svm`], docs/nn.md)
//! on the command line: `aurasense train --classifier svm` writes an SVM model folder,
//! `aurasense eval` evaluates it with the CNN's protocol and datapoints.
//!
//! # Training
//!
//! Every recording of the training days goes through the CNN's front end
//! ([`FrontEnd::analytic`], the [`FrontEndConfig`] `train` builds from the recordings'
//! rate and carrier and `--analytic`). Rows are the paper's 0.3 s windows: one positive
//! per approach, `[impact − 0.5 s, impact − 0.2 s]` (input samples `round((t − 0.5 s) ·
//! fs)` on, shifted by the front end's `origin_samples()` as the CNN's training does),
//! and every non-overlapping 0.3 s window of each obstacle-free recording, tiled from the
//! front end's first output sample. Each window's features are [`svm_features`] with
//! the [`SvmFeatureConfig`] defaults at the recordings' rate and carrier and a window of
//! `30 · round(0.01 · fs)` samples (28 800 at 96 kHz). [`Svm::fit_cv`] chooses `C` and
//! `gamma` by stratified 5-fold cross-validation on these rows alone (the test day is
//! never read; `--seed` seeds the folds) and refits on all of them.
//!
//! At most [`MAX_TRAIN`] rows are fitted. With more, the negatives are subsampled
//! deterministically, evenly spaced in recording order (row `floor(i · n / keep)` for
//! `i < keep`), to `MAX_TRAIN − positives`; more than `MAX_TRAIN − 5` positives is an
//! error. `report.json` says how many rows were available and used.
//!
//! # The model folder
//!
//! - `svm.json`: the model ([`Svm::save`]: standardisation, support vectors, `C`,
//!   `gamma`);
//! - `svm_config.json`: [`SvmModelConfig`], `{"classifier": "svm", "front_end": ..,
//!   "features": ..}`: what marks the folder as an SVM model, with the front end and
//!   the feature settings;
//! - `report.json`: `classifier`, `datasets`, `train_days`, `recordings`, `C`, `gamma`,
//!   `cv_balanced_accuracy`, `cv_grid`, `n_positive`, `n_negative`,
//!   `n_negative_available`, `negative_subsample`, `support_vectors`, `fit_seconds`,
//!   `total_seconds`, `threads`, `seed`.
//!
//! It is written under a temporary name and renamed, as the CNN's; it replaces an
//! existing model folder (CNN or SVM) whole.
//!
//! # Evaluation
//!
//! The datapoints are the CNN's exactly: for each recording a [`TrialScores`] with the
//! `start_s` and number of 0.01 s windows the streaming pipeline would give (window 0
//! starts at input sample `origin + C − W`, with `C = 30 W` the 0.3 s context and `W`
//! the 0.01 s window; `floor((len(z) − C) / W) + 1` windows for `len(z)` front-end
//! samples) goes through [`lsw_detect::datapoints`]. Each datapoint's 0.3 s span of the
//! analytic signal (its `start_sample .. end_sample` less `origin`) is scored by the
//! SVM, and the datapoint score is `1 / (1 + exp(−decision))`, so the model's own
//! threshold is 0.5 (decision 0). An SVM has no 0.01 s window scores: the evaluation's
//! `window_accuracy` and `window_auc` are `null`, `--windows-out` is refused, `--plots`
//! writes `roc.png` only, and the [`Scored`] recordings carry no window scores.
//!
//! `detect`, `run`, `score`, `quantize` and `bench` refuse an SVM folder ([`refuse`]).

use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use lsw_detect::{Datapoint, DetectorConfig, EvalConfig, TrialScores};
use lsw_dsp::frontend::{FrontEnd, FrontEndConfig};
use lsw_dsp::Complex32;
use lsw_nn::{svm_features, Svm, SvmConfig, SvmFeatureConfig, MAX_TRAIN};
use lsw_runtime::Precision;
use serde::{Deserialize, Serialize};

use super::eval::{self, Evaluation, Scored};
use super::train;
use crate::data::{self, Rec};
use crate::util;

/// The SVM itself ([`Svm::save`]).
pub const SVM_FILE: &str = "svm.json";
/// The front end and feature settings ([`SvmModelConfig`]).
pub const SVM_CONFIG_FILE: &str = "svm_config.json";
/// `train`'s summary.
pub const REPORT_FILE: &str = "report.json";
/// The `classifier` value of [`SvmModelConfig`].
pub const CLASSIFIER: &str = "svm";
/// The datapoint score at decision value 0: the SVM's own threshold.
pub const MODEL_THRESHOLD: f64 = 0.5;
/// Folds of the cross-validation.
const FOLDS: usize = 5;

/// `train --classifier`: which classifier to train.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Classifier {
    /// The paper's 1D CNN (a model folder for every subcommand).
    #[default]
    Cnn,
    /// The RBF-SVM of the static-arm study (a model folder for `eval` only).
    Svm,
}

/// `svm_config.json` of an SVM model folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SvmModelConfig {
    /// Always [`CLASSIFIER`] (`"svm"`).
    pub classifier: String,
    /// The front end the SVM was trained with.
    pub front_end: FrontEndConfig,
    /// The window features.
    pub features: SvmFeatureConfig,
}

/// A loaded SVM model folder.
#[derive(Debug, Clone)]
pub struct SvmModel {
    /// The SVM.
    pub svm: Svm,
    /// Its front end and features.
    pub config: SvmModelConfig,
}

/// Whether `dir` is an SVM model folder (it holds `svm.json` or `svm_config.json`).
pub fn is_svm_model(dir: &Path) -> bool {
    dir.join(SVM_FILE).is_file() || dir.join(SVM_CONFIG_FILE).is_file()
}

/// Refuses an SVM model folder for `command` (every subcommand but `eval`).
///
/// # Errors
/// `dir` is an SVM model folder.
pub fn refuse(dir: &Path, command: &str) -> Result<()> {
    if is_svm_model(dir) {
        bail!(
            "model {}: an SVM model: only `eval` takes it (`{command}` needs a CNN model folder from `aurasense train`)",
            dir.display()
        );
    }
    Ok(())
}

/// The SVM feature settings for signals of `fs` / `carrier`: lsw-nn's defaults with
/// this rate and carrier and a window of one datapoint (the detector's 30 windows
/// of `round(0.01 fs)` samples).
///
/// # Errors
/// Settings lsw-nn or the evaluation protocol refuse (a rate too low for the bands,
/// for example).
pub fn feature_config(fs: f64, carrier: f64) -> Result<SvmFeatureConfig> {
    let cfg = SvmFeatureConfig {
        sample_rate_hz: fs,
        carrier_hz: carrier,
        window: datapoint_len(&eval_config(fs)?),
        ..SvmFeatureConfig::default()
    };
    cfg.validate()
        .context("invalid SVM feature configuration for these recordings")?;
    Ok(cfg)
}

/// Samples of one datapoint: the detector's `n_windows` score windows.
fn datapoint_len(ecfg: &EvalConfig) -> usize {
    ecfg.detector.n_windows * ecfg.window_samples().max(1) as usize
}

impl SvmModel {
    /// Loads and checks an SVM model folder.
    ///
    /// # Errors
    /// Missing or malformed files, a config that is not an SVM's, or an SVM whose
    /// feature count does not match the config.
    pub fn load(dir: &Path) -> Result<Self> {
        let cpath = dir.join(SVM_CONFIG_FILE);
        let text = std::fs::read_to_string(&cpath)
            .with_context(|| format!("model {}: cannot read {}", dir.display(), SVM_CONFIG_FILE))?;
        let config: SvmModelConfig = serde_json::from_str(&text)
            .with_context(|| format!("model {}: malformed {}", dir.display(), SVM_CONFIG_FILE))?;
        if config.classifier != CLASSIFIER {
            bail!(
                "model {}: {} names classifier {:?}, not {CLASSIFIER:?}",
                dir.display(),
                SVM_CONFIG_FILE,
                config.classifier
            );
        }
        config
            .front_end
            .validate()
            .with_context(|| format!("model {}: invalid front end", dir.display()))?;
        config
            .features
            .validate()
            .with_context(|| format!("model {}: invalid SVM features", dir.display()))?;
        let (fe, f) = (&config.front_end, &config.features);
        if fe.sample_rate != f.sample_rate_hz || (fe.carrier_hz - f.carrier_hz).abs() > 1e-9 {
            bail!(
                "model {}: the front end ({} Hz, carrier {} Hz) and the features ({} Hz, carrier {} Hz) differ",
                dir.display(),
                fe.sample_rate,
                fe.carrier_hz,
                f.sample_rate_hz,
                f.carrier_hz
            );
        }
        let svm = Svm::load(&dir.join(SVM_FILE))
            .with_context(|| format!("model {}: cannot load {}", dir.display(), SVM_FILE))?;
        if svm.n_features() != f.n_features() {
            bail!(
                "model {}: the SVM takes {} features, its config gives {}",
                dir.display(),
                svm.n_features(),
                f.n_features()
            );
        }
        Ok(Self { svm, config })
    }

    /// The datapoint score of one window of the analytic signal:
    /// `1 / (1 + exp(-decision))`.
    ///
    /// # Errors
    /// A window of another length than the features', or non-finite samples.
    pub fn score(&self, z: &[Complex32]) -> Result<f64> {
        let x = svm_features(&self.config.features, z)?;
        Ok(logistic(self.svm.decision(&x)?))
    }
}

/// `1 / (1 + exp(-d))`.
pub fn logistic(d: f64) -> f64 {
    1.0 / (1.0 + (-d).exp())
}

// ---------------------------------------------------------------------------------
// train --classifier svm

/// The CNN-only flags of `train` that were given (differ from their defaults).
fn cnn_only_flags(a: &train::Args) -> Result<Vec<&'static str>> {
    use clap::{Args as _, FromArgMatches as _};
    // the defaults exactly as clap gives them
    let m = train::Args::augment_args(clap::Command::new("train"))
        .try_get_matches_from(["train", "--data", "d", "--out", "o"])
        .context("the defaults of `train`")?;
    let d = train::Args::from_arg_matches(&m).context("the defaults of `train`")?;
    let mut given = Vec::new();
    let mut flag = |set: bool, name: &'static str| {
        if set {
            given.push(name);
        }
    };
    flag(a.preset != d.preset, "--preset");
    flag(a.features != d.features, "--features");
    flag(a.norm != d.norm, "--norm");
    flag(a.paper_inputs != d.paper_inputs, "--paper-inputs");
    flag(a.lr.is_some(), "--lr");
    flag(a.steps.is_some(), "--steps");
    flag(a.epochs.is_some(), "--epochs");
    flag(a.patience.is_some(), "--patience");
    flag(a.cosine.is_some(), "--cosine");
    flag(a.recal.is_some(), "--recal");
    flag(a.unit.is_some(), "--unit");
    flag(a.order.is_some(), "--order");
    flag(a.own_cancel, "--own-cancel");
    flag(a.batch.is_some(), "--batch");
    flag(a.channels.is_some(), "--channels");
    flag(a.layers.is_some(), "--layers");
    flag(a.context != d.context, "--context");
    flag(a.val_fraction != d.val_fraction, "--val-fraction");
    flag(a.threshold_tnr.is_some(), "--threshold-tnr");
    flag(a.guard.own_guard.is_some(), "--own-guard");
    Ok(given)
}

/// One recording's training rows: features and label.
fn training_rows(
    rec: &Rec,
    fe: &FrontEndConfig,
    fcfg: &SvmFeatureConfig,
    origin: i64,
) -> Result<Vec<(Vec<f64>, bool)>> {
    let (z, n_samples) = train::analytic(rec, fe)?;
    let fs = fe.sample_rate;
    let n = fcfg.window;
    let feats = |w: &[Complex32]| {
        svm_features(fcfg, w).with_context(|| format!("{}: SVM features", rec.meta.id))
    };
    match rec.meta.impact_time_s {
        Some(t) => {
            // input sample s is front-end output s - origin (as train.rs's `sequence`)
            let a = train::output_index(t - train::POS_START_S, fs, origin);
            let end = a.saturating_add(n as i64);
            if a < 0 || end > z.len() as i64 {
                bail!(
                    "{}: impact at {t} s leaves no full 0.3 s positive window in the front end's output",
                    rec.meta.id
                );
            }
            let a = a as usize;
            Ok(vec![(feats(&z[a..a + n])?, true)])
        }
        None => {
            let rows = z
                .chunks_exact(n)
                .map(|w| Ok((feats(w)?, false)))
                .collect::<Result<Vec<_>>>()?;
            if rows.is_empty() {
                bail!(
                    "{}: too short: {} samples give no 0.3 s window",
                    rec.meta.id,
                    n_samples
                );
            }
            Ok(rows)
        }
    }
}

/// Evenly spaced indices `floor(i * n / keep)`, `i < keep` (all of `0..n` when
/// `keep >= n`).
fn evenly(n: usize, keep: usize) -> Vec<usize> {
    if keep >= n {
        return (0..n).collect();
    }
    (0..keep).map(|i| i * n / keep).collect()
}

/// Writes the model folder `out` atomically: a temporary sibling, moved over `out` by
/// [`util::replace_dir`].
fn write_folder(out: &Path, fill: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    util::ensure_parent(out)?;
    let tmp = util::temp_path(out);
    let res = (|| -> Result<()> {
        if std::fs::symlink_metadata(&tmp).is_ok() {
            std::fs::remove_dir_all(&tmp)
                .with_context(|| format!("cannot remove {}", tmp.display()))?;
        }
        std::fs::create_dir(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
        fill(&tmp)?;
        util::replace_dir(&tmp, out, "model")
    })();
    if res.is_err() && std::fs::symlink_metadata(&tmp).is_ok() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    res
}

fn write_json(path: &Path, v: &impl Serialize) -> Result<()> {
    let s = serde_json::to_string_pretty(v)?;
    std::fs::write(path, s).with_context(|| format!("cannot write {}", path.display()))
}

/// Runs `aurasense train --classifier svm` (see the module docs).
///
/// # Errors
/// A CNN-only flag, a bad `--out`, unreadable or unsuitable recordings, a training set
/// without both classes or over [`MAX_TRAIN`] positives, or the fit's errors.
pub fn train(a: &train::Args, threads: usize) -> Result<()> {
    let given = cnn_only_flags(a)?;
    if !given.is_empty() {
        bail!(
            "{}: only for --classifier cnn (the SVM takes --data, --out, --train-days, --analytic, --seed, --threads, --no-progress)",
            given.join(", ")
        );
    }
    if a.data.len() > data::MAX_DATASETS {
        bail!(
            "--data: {} folders given, at most {}",
            a.data.len(),
            data::MAX_DATASETS
        );
    }
    train::parse_analytic(&a.analytic)?;
    train::check_out(a)?;
    let t0 = Instant::now();
    let recs = data::recordings(&a.data, &a.train_days.0)?;
    let (fs, carrier) = train::signal_of(&recs)?;
    let fe = train::front_end_config(a, fs, carrier)?;
    let fcfg = feature_config(fs, carrier)?;
    let origin = FrontEnd::new(&fe)?.origin_samples();
    let bar = util::progress(recs.len() as u64, "SVM features", a.no_progress);
    let per_rec = data::par_map(
        &recs,
        threads,
        |r| training_rows(r, &fe, &fcfg, origin),
        || bar.inc(1),
    )?;
    bar.finish_and_clear();
    let rows: Vec<(Vec<f64>, bool)> = per_rec.into_iter().flatten().collect();
    let n_pos = rows.iter().filter(|r| r.1).count();
    let n_neg_all = rows.len() - n_pos;
    if n_pos == 0 || n_neg_all == 0 {
        bail!(
            "training needs approaches and obstacle-free recordings on day {:?}: found {n_pos} positive and {n_neg_all} negative 0.3 s windows",
            a.train_days.0
        );
    }
    if n_pos > MAX_TRAIN - FOLDS {
        bail!(
            "{n_pos} approaches: the SVM fits at most {MAX_TRAIN} windows and needs room for {FOLDS} negatives; train on fewer recordings"
        );
    }
    let keep = evenly(n_neg_all, MAX_TRAIN - n_pos);
    let subsampled = keep.len() < n_neg_all;
    if subsampled {
        eprintln!(
            "train: {n_neg_all} negative windows, {} kept (evenly spaced) to fit {MAX_TRAIN} windows",
            keep.len()
        );
    }
    let (pos, neg): (Vec<_>, Vec<_>) = rows.into_iter().partition(|r| r.1);
    let mut x: Vec<Vec<f64>> = pos.into_iter().map(|r| r.0).collect();
    let mut neg: Vec<Option<Vec<f64>>> = neg.into_iter().map(|r| Some(r.0)).collect();
    x.extend(
        keep.iter()
            .filter_map(|&i| neg.get_mut(i).and_then(Option::take)),
    );
    let n_neg = x.len() - n_pos;
    let y: Vec<bool> = (0..x.len()).map(|i| i < n_pos).collect();
    eprintln!(
        "train: SVM on {} recordings: {n_pos} positive, {n_neg} negative 0.3 s windows, {} features",
        recs.len(),
        fcfg.n_features()
    );
    let scfg = SvmConfig {
        folds: FOLDS,
        seed: a.seed,
        ..SvmConfig::default()
    };
    let t_fit = Instant::now();
    let (svm, cv) = Svm::fit_cv(&x, &y, &scfg).context("SVM fit")?;
    let fit_s = t_fit.elapsed().as_secs_f64();
    let config = SvmModelConfig {
        classifier: CLASSIFIER.into(),
        front_end: fe,
        features: fcfg,
    };
    let names: Vec<String> = a.data.iter().map(|d| data::shown(d)).collect();
    let report = serde_json::json!({
        "classifier": CLASSIFIER,
        "datasets": names,
        "train_days": a.train_days.0,
        "recordings": recs.len(),
        "C": svm.c(),
        "gamma": svm.gamma(),
        "cv_balanced_accuracy": cv.best.balanced_accuracy,
        "cv_folds": FOLDS,
        "cv_grid": cv.grid,
        "n_positive": n_pos,
        "n_negative": n_neg,
        "n_negative_available": n_neg_all,
        "negative_subsample": if subsampled { "evenly spaced" } else { "none" },
        "support_vectors": svm.support().len(),
        "fit_seconds": fit_s,
        "total_seconds": t0.elapsed().as_secs_f64(),
        "threads": threads,
        "seed": a.seed,
    });
    write_folder(&a.out, |dir| {
        svm.save(&dir.join(SVM_FILE))?;
        write_json(&dir.join(SVM_CONFIG_FILE), &config)?;
        write_json(&dir.join(REPORT_FILE), &report)
    })
    .with_context(|| format!("cannot write the model folder {}", a.out.display()))?;
    eprintln!(
        "train: SVM C {} gamma {:.4}, CV balanced accuracy {:.4}, {} support vectors, fitted in {:.1} s; model written to {}",
        svm.c(),
        svm.gamma(),
        cv.best.balanced_accuracy,
        svm.support().len(),
        fit_s,
        a.out.display()
    );
    Ok(())
}

// ---------------------------------------------------------------------------------
// eval on an SVM folder

/// The evaluation config of the SVM's datapoints: the paper's detector windows at `fs`,
/// its threshold the SVM's own ([`MODEL_THRESHOLD`]).
fn eval_config(fs: f64) -> Result<EvalConfig> {
    let ecfg = EvalConfig {
        detector: DetectorConfig {
            threshold: MODEL_THRESHOLD,
            ..DetectorConfig::default()
        },
        sample_rate_hz: fs,
        ..EvalConfig::default()
    };
    ecfg.validate()
        .context("the evaluation protocol at this sample rate")?;
    Ok(ecfg)
}

/// The window grid the streaming pipeline gives a CNN on `z_len` front-end samples
/// (score windows of `ecfg`, each after a context of one datapoint): the recording
/// time where window 0 starts and the number of windows.
pub fn window_grid(z_len: usize, origin: i64, ecfg: &EvalConfig) -> (f64, usize) {
    let w = ecfg.window_samples().max(1) as usize;
    let c = datapoint_len(ecfg);
    let start = origin + (c - w) as i64;
    let n = if z_len >= c { (z_len - c) / w + 1 } else { 0 };
    (start as f64 / ecfg.sample_rate_hz, n)
}

/// One recording's datapoints, scored by the SVM (their `trial` is 0).
fn score_recording(
    model: &SvmModel,
    r: &Rec,
    ecfg: &EvalConfig,
    origin: i64,
    several: bool,
) -> Result<(Scored, Vec<Datapoint>)> {
    let fe = &model.config.front_end;
    if f64::from(r.meta.sample_rate) != fe.sample_rate
        || (r.meta.carrier_hz - fe.carrier_hz).abs() > 1.0
    {
        bail!(
            "recording {}: {} Hz, carrier {} Hz: the SVM was trained at {} Hz, carrier {} Hz",
            r.meta.id,
            r.meta.sample_rate,
            r.meta.carrier_hz,
            fe.sample_rate,
            fe.carrier_hz
        );
    }
    let x = data::load_nonempty(r, "nothing was processed")?;
    let dur = x.len() as f64 / fe.sample_rate;
    let z = FrontEnd::analytic(fe, &x).with_context(|| format!("recording {}", r.meta.id))?;
    drop(x);
    let (start_s, n_windows) = window_grid(z.len(), origin, ecfg);
    if n_windows == 0 {
        bail!(
            "recording {}: {} samples: too short for one 0.01 s window after its 0.3 s context",
            r.meta.id,
            z.len()
        );
    }
    // the geometry of the CNN's datapoints (placeholder window scores, never reported)
    let geometry = TrialScores {
        trial: r.trial(several, dur),
        start_s,
        scores: vec![0.0; n_windows],
        clearance_m: None,
    };
    let mut points = lsw_detect::datapoints(std::iter::once(&geometry), ecfg)
        .with_context(|| format!("recording {}", r.meta.id))?;
    for p in &mut points {
        let (s, e) = (p.window.start_sample - origin, p.window.end_sample - origin);
        if s < 0 || e > z.len() as i64 {
            bail!(
                "recording {}: datapoint {}..{} lies outside the front end's output",
                r.meta.id,
                p.window.start_sample,
                p.window.end_sample
            );
        }
        p.score = model
            .score(&z[s as usize..e as usize])
            .with_context(|| format!("recording {}: SVM score", r.meta.id))?;
    }
    let scored = Scored {
        rec: r.clone(),
        trial: TrialScores {
            scores: Vec::new(),
            ..geometry
        },
    };
    Ok((scored, points))
}

/// `eval` on an SVM model folder (see the module docs).
///
/// # Errors
/// `--windows-out` or `--precision int8` (meaningless for an SVM), a bad model folder
/// or dataset, a recording the model does not fit, or datapoints of only one class.
pub fn evaluate(a: &eval::Args, threads: usize) -> Result<Evaluation> {
    if a.windows_out.is_some() {
        bail!(
            "--windows-out: model {} is an SVM: it has no 0.01 s window scores (use --decisions-out)",
            a.model.display()
        );
    }
    if a.validation {
        bail!(
            "--validation: model {} is an SVM: it holds no validation recordings out (its C and gamma come from cross-validation); use --days",
            a.model.display()
        );
    }
    if a.precision != Precision::F32 {
        bail!(
            "--precision int8: model {} is an SVM: the precision is the CNN's forward pass",
            a.model.display()
        );
    }
    let model = SvmModel::load(&a.model)?;
    let fs = model.config.front_end.sample_rate;
    let ecfg = eval_config(fs)?;
    if datapoint_len(&ecfg) != model.config.features.window {
        bail!(
            "model {}: the SVM's window is {} samples, the datapoints' {}",
            a.model.display(),
            model.config.features.window,
            datapoint_len(&ecfg)
        );
    }
    let origin = FrontEnd::new(&model.config.front_end)?.origin_samples();
    let recs = data::recordings(&a.data, &a.days.0)?;
    let several = recs.iter().any(|r| r.dataset > 0);
    let bar = util::progress(recs.len() as u64, "SVM scoring", a.no_progress);
    let out = data::par_map(
        &recs,
        threads,
        |r| score_recording(&model, r, &ecfg, origin, several),
        || bar.inc(1),
    )?;
    bar.finish_and_clear();
    let mut scored = Vec::with_capacity(out.len());
    let mut points = Vec::new();
    for (i, (s, ps)) in out.into_iter().enumerate() {
        scored.push(s);
        points.extend(ps.into_iter().map(|p| Datapoint { trial: i, ..p }));
    }
    Evaluation::without_windows(scored, points, MODEL_THRESHOLD, fs, a.data.len() > 1)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_window_grid_is_the_pipelines() {
        // 96 kHz: window 960, context 28 800; origin 1920 (20 ms warm-up)
        let e = eval_config(96_000.0).unwrap();
        let (s, n) = window_grid(28_800, 1920, &e);
        assert_eq!(n, 1);
        assert!((s - (1920.0 + 27_840.0) / 96_000.0).abs() < 1e-12);
        assert_eq!(window_grid(28_799, 1920, &e).1, 0);
        assert_eq!(window_grid(28_800 + 959, 1920, &e).1, 1);
        assert_eq!(window_grid(28_800 + 960, 1920, &e).1, 2);
    }

    #[test]
    fn evenly_spaced_subsample() {
        assert_eq!(evenly(3, 5), vec![0, 1, 2]);
        assert_eq!(evenly(10, 4), vec![0, 2, 5, 7]);
        assert!(logistic(0.0) == 0.5 && logistic(-1e6) == 0.0 && logistic(1e6) == 1.0);
    }
}
