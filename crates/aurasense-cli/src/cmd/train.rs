//! `aurasense train`: the CNN on one or more datasets, written as a model folder.
//!
//! Every recording of the training days goes through the model's front end
//! (`lsw_dsp::frontend::FrontEnd`, recorded in the checkpoint). Labels are the paper's:
//! a positive is `[impact − 0.5 s, impact − 0.2 s]` of an approach, negatives are every
//! window of an obstacle-free recording. A seeded share of each class's recordings
//! (`--val-fraction`, whole recordings) is held out for early stopping and for the
//! detector threshold: the knee of the ROC of their 0.3 s datapoints, computed through
//! the streaming pipeline, so the test day is never used to choose anything; with
//! `--threshold-tnr T`, the lowest threshold at which those datapoints' TNR is at
//! least `T` instead (`aurasense threshold` chooses again later, without training).
//!
//! The model folder holds the checkpoint (`model.safetensors`, `config.json` with the
//! front end, `training.json`), `detector.json` (threshold and its origin),
//! `watchdog.json` (the signal-health watchdog calibrated from up to 32 training
//! recordings spread over them; lsw-runtime's `WatchdogCalibrator`) and `report.json`
//! (this command's summary).
//!
//! `--classifier svm` trains the static-arm RBF-SVM instead, with this front end: see
//! [`super::svm`].

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use lsw_core::Class;
use lsw_detect::{EvalConfig, Intermediate, Roc, TrialScores};
use lsw_dsp::envelope::AnalyticMode;
use lsw_dsp::frontend::{FrontEnd, FrontEndConfig};
use lsw_dsp::Complex32;
use lsw_nn::{
    split_validation, CnnConfig, Device, Feature, FeatureSeries, LabeledSequence, LrSchedule,
    Normalisation, Preset, TrainConfig, Trainer,
};
use lsw_runtime::{DetectorInfo, Model, OwnClearance, PipelineConfig, ThresholdSource};

use crate::data::{self, Rec};
use crate::util;

/// Seconds before impact where the positive window starts and ends (the paper's).
pub(crate) const POS_START_S: f64 = 0.5;
const POS_END_S: f64 = 0.2;

/// The front-end output index of recording time `s` (input sample `round(s fs)`; the
/// front end's output `k` is input sample `k + origin`).
pub(crate) fn output_index(s: f64, fs: f64, origin: i64) -> i64 {
    ((s * fs).round() as i64).saturating_sub(origin)
}
/// Bounds on sizes from flags (see their `--help`).
const MAX_STEPS: usize = 1_000_000;
const MAX_EPOCHS: usize = 10_000;
const MAX_CHANNELS: usize = 1024;
const MAX_LAYERS: usize = 12;
const MAX_BATCH: usize = 1024;
/// Most `--batch` (windows per class) × channels: a training step holds about 60 kB
/// of activations and gradients per window and channel, so at most about 4 GB.
const MAX_BATCH_CHANNELS: usize = 32_768;
/// Largest `--unit`.
const MAX_UNIT: f64 = 1000.0;
/// Largest `--order`.
const MAX_ORDER: usize = 2;

/// Options of `aurasense train`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A dataset folder (manifest.json + WAVs); repeat for several (at most 64).
    #[arg(long = "data", required = true, value_name = "DIR")]
    pub data: Vec<PathBuf>,
    /// The model folder to write (replaced whole if it is a model folder already; a
    /// folder that is not a model, or a --data folder, is refused before training).
    #[arg(long, value_name = "MODEL_DIR")]
    pub out: PathBuf,
    /// Network and optimiser preset: `fast` (32 channels, lr 1e-3) or `paper` (256
    /// channels, lr 1e-5, the paper's).
    #[arg(long, default_value = "fast", value_parser = parse_preset)]
    pub preset: Preset,
    /// Recording days to train on (comma-separated, each 1..=30).
    #[arg(long, default_value = "1", value_parser = data::parse_days)]
    pub train_days: data::Days,
    /// Seed of initialisation, sampling and the validation split.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Input channels, comma-separated, of: envelope, phase, context, context_phase,
    /// real, imag (the parts of the analytic signal itself, always z-scored), and
    /// own, own_cos, own_sin (not from the sound: the arm's own-link clearance from
    /// each recording's joint-state track through its dataset's self geometry,
    /// against self-detection; simulated datasets only so far). The default is the
    /// configuration that does best on the held-out day.
    #[arg(long, default_value = "envelope,phase,context,context_phase")]
    pub features: String,
    /// Normalisation over the context (`--context`): `carrier` (carrier-relative, detrended;
    /// the default, best on the held-out day) or `zscore` (the paper's).
    #[arg(long, default_value = "carrier")]
    pub norm: String,
    /// The paper's inputs exactly: envelope and phase, z-scored over 0.3 s (overrides
    /// --features and --norm; refused with another --context).
    #[arg(long)]
    pub paper_inputs: bool,
    /// Analytic signal of the front end: `stream` (FIR Hilbert, default) or `block`
    /// (the paper's per-300-sample FFT).
    #[arg(long, default_value = "stream")]
    pub analytic: String,
    /// Learning rate, (0, 1) (preset's by default).
    #[arg(long)]
    pub lr: Option<f64>,
    /// Optimiser steps per epoch, 1..=1000000 (preset's by default).
    #[arg(long, value_name = "N", value_parser = util::parse_size)]
    pub steps: Option<usize>,
    /// Maximum epochs, 1..=10000 (preset's by default).
    #[arg(long, value_name = "N", value_parser = util::parse_size)]
    pub epochs: Option<usize>,
    /// Epochs without validation improvement before stopping, 1..=10000 (preset's by
    /// default).
    #[arg(long, value_name = "N", value_parser = util::parse_size)]
    pub patience: Option<usize>,
    /// Cosine learning-rate decay to this fraction of --lr, 0..=1 (constant by
    /// default).
    #[arg(long, value_name = "FINAL_FRACTION")]
    pub cosine: Option<f64>,
    /// Batch-norm recalibration batches before each validation, 0..=1000000 (0 by
    /// default).
    #[arg(long, value_name = "BATCHES", value_parser = util::parse_size)]
    pub recal: Option<usize>,
    /// Carrier-relative unit: the relative change that maps to 1.0, (0, 1000] (1e-3).
    #[arg(long)]
    pub unit: Option<f64>,
    /// Carrier-relative detrend order, 0..=2 (2).
    #[arg(long, value_parser = util::parse_size)]
    pub order: Option<usize>,
    /// Cancel the arm's own link's standing wave in the sound channels: the
    /// carrier-relative detrend also fits the own-link fringe pair and removes it
    /// (needs --norm carrier and own_cos,own_sin in --features).
    #[arg(long)]
    pub own_cancel: bool,
    /// Windows per class per batch, 1..=1024 and at most 32768 / the channels (128 for
    /// the paper's 256): a step's activations stay within about 4 GB (preset's by
    /// default: 16, the paper's).
    #[arg(long, value_name = "N", value_parser = util::parse_size)]
    pub batch: Option<usize>,
    /// Convolution channels, 1..=1024 (preset's by default; small values for quick
    /// tests).
    #[arg(long, value_name = "N", value_parser = util::parse_size)]
    pub channels: Option<usize>,
    /// Convolution layers, 1..=12 (7, the paper's).
    #[arg(long, value_name = "N", value_parser = util::parse_size)]
    pub layers: Option<usize>,
    /// Normalisation context, s: the trailing stretch each 0.01 s window is normalised
    /// over and the context channels show, a whole number of windows from 0.01 to 1 s
    /// (0.3, the paper's). Approaches need this much recording before their positive
    /// window.
    #[arg(long, value_name = "S", default_value_t = 0.3)]
    pub context: f64,
    /// Choose the detector threshold as the lowest at which the validation recordings'
    /// 0.3 s datapoints reach this TNR, (0, 1] (a false-stop budget), instead of the
    /// knee of their ROC.
    #[arg(long, value_name = "TNR")]
    pub threshold_tnr: Option<f64>,
    /// An own-link guard against self-detection, chosen beside the threshold on the same
    /// validation recordings (see `aurasense threshold --own-guard`).
    #[command(flatten)]
    pub guard: GuardArgs,
    /// Share of each class's training-day recordings held out for validation and the
    /// threshold, [0, 1).
    #[arg(long, default_value_t = 0.2)]
    pub val_fraction: f64,
    /// Worker threads, 0..=256 (default, or 0: all cores).
    #[arg(long, value_name = "N", value_parser = util::parse_size)]
    pub threads: Option<usize>,
    /// Hide progress bars.
    #[arg(long)]
    pub no_progress: bool,
    /// The classifier: `cnn` (default) or `svm` (the static-arm RBF-SVM; its model
    /// folder serves `eval` only, and the CNN's flags are refused with it).
    #[arg(long, value_enum, default_value_t = super::svm::Classifier::Cnn)]
    pub classifier: super::svm::Classifier,
}

fn parse_preset(s: &str) -> Result<Preset, String> {
    s.parse::<Preset>().map_err(|e| e.to_string())
}

/// Parses `--features`.
pub fn parse_features(s: &str) -> Result<Vec<Feature>> {
    s.split(',')
        .map(|f| match f.trim() {
            "envelope" => Ok(Feature::Envelope),
            "phase" => Ok(Feature::PhaseDeviation),
            "context" => Ok(Feature::ContextEnvelope),
            "context_phase" => Ok(Feature::ContextPhase),
            "real" => Ok(Feature::AnalyticReal),
            "imag" => Ok(Feature::AnalyticImag),
            "own" => Ok(Feature::OwnProximity),
            "own_cos" => Ok(Feature::OwnFringeCos),
            "own_sin" => Ok(Feature::OwnFringeSin),
            other => bail!(
                "--features: unknown feature {other:?} (envelope, phase, context, context_phase, real, imag, own, own_cos, own_sin)"
            ),
        })
        .collect()
}

/// Parses `--norm`.
pub fn parse_norm(s: &str) -> Result<Normalisation> {
    match s {
        "carrier" => Ok(Normalisation::CarrierRelative),
        "zscore" => Ok(Normalisation::ZScore),
        other => bail!("--norm: unknown normalisation {other:?} (carrier, zscore)"),
    }
}

/// Parses `--analytic`.
pub fn parse_analytic(s: &str) -> Result<AnalyticMode> {
    match s {
        "stream" => Ok(AnalyticMode::Stream),
        "block" => Ok(AnalyticMode::Block { len: 300 }),
        other => bail!("--analytic: unknown mode {other:?} (stream, block)"),
    }
}

/// The network's window, s (the paper's 0.01 s).
const WINDOW_S: f64 = 0.01;
/// The paper's context, in windows (0.3 s).
const PAPER_CONTEXT_WINDOWS: usize = lsw_nn::PAPER_CONTEXT / lsw_nn::PAPER_WINDOW;
/// Longest `--context`, in windows (1 s).
const MAX_CONTEXT_WINDOWS: usize = 100;

/// `--context` in windows: a whole number of [`WINDOW_S`] from 1 to
/// [`MAX_CONTEXT_WINDOWS`].
fn context_windows(s: f64) -> Result<usize> {
    let n = (s / WINDOW_S).round();
    if !(s.is_finite() && (1.0..=MAX_CONTEXT_WINDOWS as f64).contains(&n))
        || (n * WINDOW_S - s).abs() > 1e-9
    {
        bail!(
            "--context {s}: must be a whole number of {WINDOW_S} s windows from {WINDOW_S} to {} s",
            MAX_CONTEXT_WINDOWS as f64 * WINDOW_S
        );
    }
    Ok(n as usize)
}

fn bounded(name: &str, v: Option<usize>, lo: usize, hi: usize) -> Result<Option<usize>> {
    util::check_count_opt(name, v, lo, hi, "")
}

/// Checks every flag's range (and parses the named choices) before anything is read
/// or allocated.
fn check_flags(a: &Args) -> Result<()> {
    if a.data.len() > data::MAX_DATASETS {
        bail!(
            "--data: {} folders given, at most {}",
            a.data.len(),
            data::MAX_DATASETS
        );
    }
    if !(a.val_fraction.is_finite() && (0.0..1.0).contains(&a.val_fraction)) {
        bail!(
            "--val-fraction {}: must be at least 0 and below 1",
            a.val_fraction
        );
    }
    if let Some(lr) = a.lr {
        if !(lr.is_finite() && lr > 0.0 && lr < 1.0) {
            bail!("--lr {lr}: must be above 0 and below 1");
        }
    }
    bounded("--steps", a.steps, 1, MAX_STEPS)?;
    bounded("--epochs", a.epochs, 1, MAX_EPOCHS)?;
    bounded("--patience", a.patience, 1, MAX_EPOCHS)?;
    bounded("--recal", a.recal, 0, MAX_STEPS)?;
    bounded("--order", a.order, 0, MAX_ORDER)?;
    let channels = bounded("--channels", a.channels, 1, MAX_CHANNELS)?
        .unwrap_or_else(|| a.preset.cnn().channels);
    bounded("--layers", a.layers, 1, MAX_LAYERS)?;
    if context_windows(a.context)? != PAPER_CONTEXT_WINDOWS && a.paper_inputs {
        bail!(
            "--context {}: --paper-inputs are the paper's, over its {} s context",
            a.context,
            PAPER_CONTEXT_WINDOWS as f64 * WINDOW_S
        );
    }
    let batch = bounded("--batch", a.batch, 1, MAX_BATCH)?
        .unwrap_or_else(|| a.preset.train().positives_per_batch);
    let most = (MAX_BATCH_CHANNELS / channels.max(1)).clamp(1, MAX_BATCH);
    if batch > most {
        bail!(
            "--batch {batch}: must be between 1 and {most} with {channels} channels (batch × channels at most {MAX_BATCH_CHANNELS})"
        );
    }
    if let Some(f) = a.cosine {
        util::check_number("--cosine", f, 0.0, 1.0, "")?;
    }
    if let Some(u) = a.unit {
        if !(u.is_finite() && u > 0.0 && u <= MAX_UNIT) {
            bail!("--unit {u}: must be above 0 and at most {MAX_UNIT}");
        }
    }
    if !a.paper_inputs {
        parse_features(&a.features)?;
        parse_norm(&a.norm)?;
    }
    parse_analytic(&a.analytic)?;
    Ok(())
}

/// Refuses, before anything is read, an `--out` that is (or holds) a `--data` folder,
/// or that exists and is not a model folder (an empty folder is fine): the conditions
/// under which the model folder's atomic replacement would destroy something.
pub(crate) fn check_out(a: &Args) -> Result<()> {
    let out = &a.out;
    util::check_out_parent("--out", out)?;
    for d in &a.data {
        if util::same_file(out, d) {
            bail!(
                "--out {} is the --data folder {}: a dataset, not a model folder: refusing to overwrite it",
                out.display(),
                d.display()
            );
        }
        if util::is_within(d, out) {
            bail!(
                "--out {} holds the --data folder {}: refusing to replace it",
                out.display(),
                d.display()
            );
        }
    }
    if std::fs::symlink_metadata(out).is_ok() {
        let is_svm = super::svm::is_svm_model(out);
        if is_svm && a.classifier == super::svm::Classifier::Cnn {
            bail!(
                "model {}: an SVM model folder: a CNN does not replace it (remove it, or use another --out)",
                out.display()
            );
        }
        let is_model = out.join(lsw_nn::checkpoint::CONFIG_FILE).is_file() || is_svm;
        let empty = out.is_dir()
            && std::fs::read_dir(out)
                .with_context(|| format!("--out {}: cannot list", out.display()))?
                .next()
                .is_none();
        if !(out.is_dir() && (is_model || empty)) {
            bail!(
                "model {}: exists and is not a model folder: refusing to overwrite it",
                out.display()
            );
        }
    }
    Ok(())
}

/// The front end the flags describe, for signals of `fs` / `carrier` (the CNN's and
/// the SVM's).
pub(crate) fn front_end_config(a: &Args, fs: f64, carrier: f64) -> Result<FrontEndConfig> {
    let mut fe = FrontEndConfig::for_signal(fs, carrier);
    fe.mode = parse_analytic(&a.analytic)?;
    Ok(fe)
}

/// The CNN and training configs the flags describe, for signals of `fs` / `carrier`.
fn configs(a: &Args, fs: f64, carrier: f64) -> Result<(CnnConfig, TrainConfig)> {
    let fe = front_end_config(a, fs, carrier)?;
    let mut cfg = CnnConfig {
        sample_rate_hz: fs,
        carrier_hz: carrier,
        front_end: Some(fe),
        ..a.preset.cnn()
    };
    if a.paper_inputs {
        cfg.features = vec![Feature::Envelope, Feature::PhaseDeviation];
        cfg.normalisation = Normalisation::ZScore;
    } else {
        cfg.features = parse_features(&a.features)?;
        cfg.normalisation = parse_norm(&a.norm)?;
    }
    if let Some(u) = a.unit {
        cfg.relative_unit = u;
    }
    if let Some(o) = a.order {
        cfg.detrend_order = o;
    }
    cfg.own_cancel = a.own_cancel;
    if let Some(c) = bounded("--channels", a.channels, 1, MAX_CHANNELS)? {
        cfg.channels = c;
    }
    if let Some(l) = bounded("--layers", a.layers, 1, MAX_LAYERS)? {
        cfg.layers = l;
    }
    // 0.01 s windows (the paper's) and a context of whole windows at this rate
    cfg.window = (WINDOW_S * fs).round() as usize;
    cfg.context = context_windows(a.context)? * cfg.window;
    cfg.validate().context("invalid network configuration")?;
    let mut t = TrainConfig {
        seed: a.seed,
        progress: !a.no_progress,
        ..a.preset.train()
    };
    if let Some(lr) = a.lr {
        if !(lr.is_finite() && lr > 0.0 && lr < 1.0) {
            bail!("--lr {lr}: must lie in (0, 1)");
        }
        t.learning_rate = lr;
    }
    if let Some(s) = bounded("--steps", a.steps, 1, MAX_STEPS)? {
        t.steps_per_epoch = s;
    }
    if let Some(e) = bounded("--epochs", a.epochs, 1, MAX_EPOCHS)? {
        t.max_epochs = e;
    }
    if let Some(p) = bounded("--patience", a.patience, 1, MAX_EPOCHS)? {
        t.patience = p;
    }
    if let Some(b) = bounded("--batch", a.batch, 1, MAX_BATCH)? {
        t.positives_per_batch = b;
        t.negatives_per_batch = b;
    }
    if let Some(f) = a.cosine {
        t.lr_schedule = LrSchedule::Cosine { final_fraction: f };
    }
    if let Some(n) = bounded("--recal", a.recal, 0, MAX_STEPS)? {
        t.bn_recalibration_batches = n;
    }
    t.validate().context("invalid training configuration")?;
    Ok((cfg, t))
}

/// The common sample rate and carrier of the recordings.
pub fn signal_of(recs: &[Rec]) -> Result<(f64, f64)> {
    let first = recs.first().context("no recordings")?;
    let (fs, fc) = (first.meta.sample_rate, first.meta.carrier_hz);
    for r in recs {
        if r.meta.sample_rate != fs || (r.meta.carrier_hz - fc).abs() > 1e-9 {
            bail!(
                "recordings differ in sample rate or carrier: {} is {} Hz / {} Hz, {} is {fs} Hz / {fc} Hz",
                r.meta.id,
                r.meta.sample_rate,
                r.meta.carrier_hz,
                first.meta.id
            );
        }
    }
    Ok((f64::from(fs), fc))
}

/// A training recording through the front end: its analytic signal and how many input
/// samples it had.
///
/// # Errors
/// An unreadable or empty recording, or the front end's error.
pub(crate) fn analytic(rec: &Rec, fe: &FrontEndConfig) -> Result<(Vec<Complex32>, usize)> {
    let x = data::load_nonempty(rec, "nothing to train on")?;
    let z = FrontEnd::analytic(fe, &x).with_context(|| format!("{}: front end", rec.meta.id))?;
    Ok((z, x.len()))
}

/// The feature series of front-end outputs `z` (the first is output `first`), with
/// the recording's own-link clearance when the network takes it (output `i` is input
/// sample `i + origin`).
fn features(
    rec: &Rec,
    cfg: &CnnConfig,
    z: &[Complex32],
    first: usize,
    origin: i64,
) -> Result<FeatureSeries> {
    if !cfg.needs_own() {
        return Ok(FeatureSeries::from_analytic(cfg, z)?);
    }
    // on the recorder's clock, as the pipeline asks its own-link source
    let mut d = vec![0.0; z.len()];
    data::own_track(rec)?
        .fill(first as i64 + origin, rec.meta.sample_rate, &mut d)
        .map_err(anyhow::Error::msg)
        .with_context(|| format!("recording {}: own-link clearance", rec.meta.id))?;
    Ok(FeatureSeries::from_analytic_and_own(cfg, z, &d)?)
}

/// One recording as a labelled sequence of the front end's output (approaches cropped
/// to the positive window and the context it needs).
/// `origin` is the front end's [`FrontEnd::origin_samples`].
fn sequence(
    rec: &Rec,
    cfg: &CnnConfig,
    fe: &FrontEndConfig,
    origin: i64,
) -> Result<LabeledSequence> {
    let (z, n_samples) = analytic(rec, fe)?;
    let fs = fe.sample_rate;
    match rec.meta.impact_time_s {
        Some(t) => {
            // input sample s is front-end output s - origin
            let (a, b) = (
                output_index(t - POS_START_S, fs, origin),
                output_index(t - POS_END_S, fs, origin),
            );
            if a < (cfg.context - cfg.window) as i64 || b > z.len() as i64 {
                bail!(
                    "{}: impact at {t} s leaves no full positive window with its {} s context",
                    rec.meta.id,
                    cfg.context as f64 / fs
                );
            }
            let (a, b) = (a as usize, b as usize);
            let lo = a - (cfg.context - cfg.window);
            let series = Arc::new(features(rec, cfg, &z[lo..b], lo, origin)?);
            Ok(LabeledSequence {
                series,
                class: Class::Positive,
                range: (a - lo)..(b - lo),
            })
        }
        None => {
            let seq = LabeledSequence::whole(
                Arc::new(features(rec, cfg, &z, 0, origin)?),
                Class::Negative,
            );
            if seq.starts(cfg).is_empty() {
                bail!(
                    "{}: too short: {} samples give no {} s window with its {} s context",
                    rec.meta.id,
                    n_samples,
                    cfg.window as f64 / fs,
                    cfg.context as f64 / fs
                );
            }
            Ok(seq)
        }
    }
}

/// Most training recordings the watchdog is calibrated from.
const WATCHDOG_RECORDINGS: usize = 32;

/// The watchdog from up to [`WATCHDOG_RECORDINGS`] training recordings spread evenly
/// over them (approaches and obstacle-free runs: every one is a healthy sensor), with
/// how many were used.
fn calibrate_watchdog(
    recs: &[Rec],
    fe: &FrontEndConfig,
) -> Result<(
    (lsw_runtime::HealthStats, lsw_runtime::WatchdogConfig),
    usize,
)> {
    let mut cal = lsw_runtime::WatchdogCalibrator::new(fe, 0.005)?;
    let step = recs.len().div_ceil(WATCHDOG_RECORDINGS).max(1);
    let mut used = 0;
    for rec in recs.iter().step_by(step) {
        let x = data::load(rec)?;
        cal.add(&x)
            .with_context(|| format!("{}: watchdog calibration", rec.meta.id))?;
        used += 1;
    }
    Ok((cal.finish().context("watchdog calibration")?, used))
}

/// How the detector threshold is chosen on the validation recordings' datapoints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ThresholdRule {
    /// The knee of their ROC (closest point to (0, 1)): the default.
    Knee,
    /// The lowest threshold at which their TNR is at least this (a false-stop budget).
    Tnr(f64),
}

impl ThresholdRule {
    /// The rule of `--threshold-tnr` (`None`: the knee), checked: a TNR in (0, 1].
    ///
    /// # Errors
    /// A TNR that is not finite or outside (0, 1].
    pub fn from_flag(flag: &str, tnr: Option<f64>) -> Result<Self> {
        match tnr {
            None => Ok(Self::Knee),
            Some(t) if t.is_finite() && t > 0.0 && t <= 1.0 => Ok(Self::Tnr(t)),
            Some(t) => bail!("{flag} {t}: must be above 0 and at most 1"),
        }
    }
}

/// An own-link guard to choose beside the threshold ([`lsw_detect::choose_guarded`]):
/// its clearance, and the TNR its threshold must give the obstacle-free validation
/// datapoints within it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardRule {
    /// The guard's clearance, m.
    pub clearance_m: f64,
    /// The near TNR target, (0, 1].
    pub near_tnr: f64,
}

/// `--own-guard M [--guard-tnr T]` of `train` and `threshold`.
#[derive(Debug, Clone, clap::Args)]
pub struct GuardArgs {
    /// Also choose an own-link guard with this clearance, m (0, 1]: a higher threshold
    /// while the arm's own links are nearer than this, set by the validation
    /// datapoints within it (needs recordings with joint-state tracks and a self
    /// model).
    #[arg(long, value_name = "CLEARANCE_M")]
    pub own_guard: Option<f64>,
    /// The TNR the guard's threshold must give the obstacle-free validation datapoints
    /// within the guard's clearance, (0, 1].
    #[arg(
        long,
        value_name = "TNR",
        default_value_t = 0.995,
        requires = "own_guard"
    )]
    pub guard_tnr: f64,
}

impl GuardArgs {
    /// The guard the flags ask for, checked ([`GuardRule::from_flags`]).
    ///
    /// # Errors
    /// A value outside its range.
    pub fn rule(&self) -> Result<Option<GuardRule>> {
        GuardRule::from_flags(self.own_guard, self.guard_tnr)
    }
}

impl GuardRule {
    /// The rule of `--own-guard` and `--guard-tnr` (`None` without `--own-guard`),
    /// checked: a clearance in (0, `MAX_GUARD_CLEARANCE_M`] m, a TNR in (0, 1].
    ///
    /// # Errors
    /// A value outside its range.
    pub fn from_flags(own_guard: Option<f64>, guard_tnr: f64) -> Result<Option<Self>> {
        let Some(c) = own_guard else {
            return Ok(None);
        };
        lsw_detect::OwnGuard::check_clearance(c).with_context(|| format!("--own-guard {c}"))?;
        let ThresholdRule::Tnr(near_tnr) =
            ThresholdRule::from_flag("--guard-tnr", Some(guard_tnr))?
        else {
            bail!("--guard-tnr: a TNR is needed");
        };
        Ok(Some(Self {
            clearance_m: c,
            near_tnr,
        }))
    }
}

/// A threshold chosen on validation recordings: the value, its origin for
/// `detector.json`, and the summary for `report.json`.
#[derive(Debug, Clone)]
pub struct ChosenThreshold {
    /// The threshold, in [0, 1].
    pub threshold: f64,
    /// The own-link guard chosen with it, if one was asked for.
    pub guard: Option<lsw_detect::OwnGuard>,
    /// Where it came from.
    pub source: ThresholdSource,
    /// The choice and the validation ROC's figures at it (`report.json`'s `threshold`).
    pub info: serde_json::Value,
}

/// The threshold `rule` chooses on the ROC of the validation recordings' 0.3 s
/// datapoints, scored through the streaming pipeline; `None` when a class is missing.
/// With `guard`, the threshold is chosen on the datapoints at or beyond the guard's
/// clearance, and the guard's threshold on the obstacle-free ones within it
/// ([`lsw_detect::choose_guarded`]).
///
/// # Errors
/// Unreadable recordings, a pipeline error, and for [`ThresholdRule::Tnr`] a TNR that
/// no threshold reaches (the highest-scoring datapoints are obstacle-free); with
/// `guard`, recordings without a joint-state track or a self model.
pub fn validation_threshold(
    model: &Model,
    val: &[Rec],
    threads: usize,
    rule: ThresholdRule,
    guard: Option<GuardRule>,
) -> Result<Option<ChosenThreshold>> {
    if !(val.iter().any(|r| r.meta.is_positive()) && val.iter().any(|r| !r.meta.is_positive())) {
        return Ok(None);
    }
    let cfg = PipelineConfig {
        block_len: 32 * model.config().window,
        ..PipelineConfig::default()
    };
    let trials = data::par_map(
        val,
        threads,
        |r| {
            let x = data::load(r)?;
            let dur = x.len() as f64 / f64::from(r.meta.sample_rate);
            let run = data::run_recording(r, x, model, &cfg, guard.is_some())?;
            Ok(TrialScores {
                trial: r.trial(true, dur),
                start_s: run.start_s(),
                scores: run.scores(),
                clearance_m: run.clearances(),
            })
        },
        || {},
    )?;
    let ecfg = EvalConfig {
        detector: model.detector().detector.clone(),
        sample_rate_hz: model.front_end().sample_rate,
        ..EvalConfig::default()
    };
    let points = lsw_detect::datapoints(&trials, &ecfg)?;
    if let Some(g) = guard {
        return guarded_threshold(&points, rule, g).map(Some);
    }
    let scores: Vec<f64> = points.iter().map(|p| p.score).collect();
    let labels: Vec<bool> = points.iter().map(|p| p.positive).collect();
    let roc = Roc::new(&scores, &labels, Intermediate::Keep)?;
    let (choice, method, source) = match rule {
        ThresholdRule::Knee => (
            roc.knee()?,
            "knee of the validation recordings' 0.3 s datapoint ROC".to_string(),
            ThresholdSource::ValidationKnee,
        ),
        ThresholdRule::Tnr(t) => (
            roc.lowest_threshold_for_tnr(t).with_context(|| {
                format!("no threshold reaches TNR {t} on the validation recordings' datapoints")
            })?,
            format!(
                "lowest threshold with TNR >= {t} on the validation recordings' 0.3 s datapoints"
            ),
            ThresholdSource::ValidationTnr,
        ),
    };
    let mut info = serde_json::json!({
        "method": method,
        "threshold": choice.threshold,
        "tpr": choice.tpr,
        "tnr": choice.tnr,
        "auc": roc.auc(),
        "n_positive": labels.iter().filter(|&&l| l).count(),
        "n_negative": labels.iter().filter(|&&l| !l).count(),
    });
    if let ThresholdRule::Tnr(t) = rule {
        info["tnr_target"] = serde_json::json!(t);
    }
    // A threshold at +inf (nothing positive) would never stop: keep it in [0, 1].
    Ok(Some(ChosenThreshold {
        threshold: choice.threshold.clamp(0.0, 1.0),
        guard: None,
        source,
        info,
    }))
}

/// [`validation_threshold`] with an own-link guard, on the validation datapoints.
fn guarded_threshold(
    points: &[lsw_detect::Datapoint],
    rule: ThresholdRule,
    g: GuardRule,
) -> Result<ChosenThreshold> {
    let (far_method, method, source) = match rule {
        ThresholdRule::Knee => (
            lsw_detect::ThresholdMethod::Knee,
            "knee",
            ThresholdSource::ValidationKnee,
        ),
        ThresholdRule::Tnr(t) => (
            lsw_detect::ThresholdMethod::TnrTarget { target: t },
            "lowest threshold with the TNR target",
            ThresholdSource::ValidationTnr,
        ),
    };
    let c = lsw_detect::choose_guarded(points, g.clearance_m, far_method, g.near_tnr)
        .context("choosing the own-link guard on the validation recordings' datapoints")?;
    let guard = c.guard();
    let far = c.far.threshold.clamp(0.0, 1.0);
    let mut info = serde_json::json!({
        "method": format!(
            "{method} of the validation recordings' 0.3 s datapoints with the own link at {} m or more; \
             within it, the lowest threshold with TNR >= {}",
            g.clearance_m, g.near_tnr
        ),
        "threshold": far,
        "tpr": c.confusion.tpr(),
        "tnr": c.confusion.tnr(),
        "far_tpr": c.far.tpr,
        "far_tnr": c.far.tnr,
        "n_positive": c.confusion.true_positives + c.confusion.false_negatives,
        "n_negative": c.confusion.true_negatives + c.confusion.false_positives,
        "own_guard": {
            "clearance_m": guard.clearance_m,
            "threshold": guard.threshold,
            "near_tnr_target": g.near_tnr,
            "near_negatives": c.near_negatives,
            "near_false_positives": c.near_false_positives,
            "near_positives": c.near_positives,
            "near_true_positives": c.near_true_positives,
        },
    });
    if let ThresholdRule::Tnr(t) = rule {
        info["tnr_target"] = serde_json::json!(t);
    }
    Ok(ChosenThreshold {
        threshold: far,
        guard: Some(guard),
        source,
        info,
    })
}

/// Runs `aurasense train`.
pub fn run(a: Args) -> Result<()> {
    let threads = util::threads(a.threads)?;
    if a.classifier == super::svm::Classifier::Svm {
        return super::svm::train(&a, threads);
    }
    check_flags(&a)?;
    let rule = ThresholdRule::from_flag("--threshold-tnr", a.threshold_tnr)?;
    let guard = a.guard.rule()?;
    check_out(&a)?;
    lsw_nn::set_cpu_threads(threads);
    let t0 = Instant::now();
    let recs = data::recordings(&a.data, &a.train_days.0)?;
    if guard.is_some() {
        // the guard's threshold needs every validation recording's clearance: refuse
        // now rather than after training
        for r in &recs {
            data::own_track(r).context("--own-guard")?;
        }
    }
    let (fs, carrier) = signal_of(&recs)?;
    let (cfg, tcfg) = configs(&a, fs, carrier)?;
    let fe = cfg.front_end.clone().context("no front end")?;
    let bar = util::progress(recs.len() as u64, "front end", a.no_progress);
    let origin = FrontEnd::new(&fe)?.origin_samples();
    let seqs = data::par_map(
        &recs,
        threads,
        |r| sequence(r, &cfg, &fe, origin),
        || bar.inc(1),
    )?;
    bar.finish_and_clear();
    let n_pos = seqs.iter().filter(|s| s.class == Class::Positive).count();
    if n_pos == 0 || n_pos == seqs.len() {
        bail!(
            "training needs approaches and obstacle-free recordings on day {:?}: found {n_pos} approaches of {} recordings",
            a.train_days.0,
            seqs.len()
        );
    }
    let (train, val) = split_validation(&seqs, a.val_fraction, a.seed);
    let val_recs: Vec<Rec> = recs
        .iter()
        .zip(&seqs)
        .filter(|(_, s)| val.iter().any(|v| Arc::ptr_eq(&v.series, &s.series)))
        .map(|(r, _)| r.clone())
        .collect();
    drop(seqs);
    eprintln!(
        "train: {} recordings ({} train, {} validation), {:?} preset, {} channels, features {:?}, {:?}",
        recs.len(),
        train.len(),
        val.len(),
        a.preset,
        cfg.channels,
        cfg.features,
        cfg.normalisation
    );
    let mut trainer = Trainer::new(&cfg, &tcfg, &Device::Cpu)?;
    let names: Vec<String> = a.data.iter().map(|d| data::shown(d)).collect();
    trainer.describe(
        names.join(", "),
        format!(
            "train days {:?}, {} train / {} validation recordings (whole recordings, seed {})",
            a.train_days.0,
            train.len(),
            val.len(),
            a.seed
        ),
    );
    let t_fit = Instant::now();
    let mut bars = util::EpochBars::new(a.no_progress);
    let rep = trainer.fit_with_progress(&train, &val, None, &mut bars)?;
    let fit_s = t_fit.elapsed().as_secs_f64();
    drop((train, val));
    let meta = trainer.meta().clone();
    let cnn = trainer.into_model();
    let model = Model::new(cnn.weights()?, DetectorInfo::default())?;
    let (model, threshold_info) = match validation_threshold(
        &model, &val_recs, threads, rule, guard,
    )? {
        Some(c) => (
            model
                .with_threshold(c.threshold, c.source)?
                .with_own_guard(c.guard)?,
            c.info,
        ),
        None => {
            eprintln!(
                "train: the validation set lacks a class; keeping the paper's threshold {}",
                lsw_detect::PAPER_THRESHOLD
            );
            (
                model,
                serde_json::json!({"method": "paper", "threshold": lsw_detect::PAPER_THRESHOLD}),
            )
        }
    };
    // the signal-health watchdog, calibrated from healthy training recordings
    let (wd_stats, wd_files) = calibrate_watchdog(&recs, model.front_end())?;
    let model = model.with_watchdog(wd_stats.1)?;
    // the int8 path's activation ranges, from training recordings only (not yet for
    // a network with own-link inputs: its calibration would need their clearance)
    let (model, int8_info) = if cfg.needs_own() {
        eprintln!("train: no int8 calibration for a network with own-link inputs (f32 only)");
        (
            model,
            serde_json::json!({"skipped": "own-link inputs: f32 only"}),
        )
    } else {
        let (int8, int8_files) = super::quantize::calibrate(
            &model,
            &recs,
            super::quantize::DEFAULT_RECORDINGS,
            super::quantize::DEFAULT_WINDOWS,
        )?;
        let int8_windows = int8.windows();
        (
            model.with_int8(int8)?,
            serde_json::json!({"recordings": int8_files, "windows": int8_windows}),
        )
    };
    let report = serde_json::json!({
        "watchdog": {"recordings": wd_files, "stats": wd_stats.0},
        "int8": int8_info,
        "datasets": names,
        "train_days": a.train_days.0,
        "recordings": recs.len(),
        "validation_recordings": val_recs.iter().map(|r| r.name(true)).collect::<Vec<_>>(),
        "preset": format!("{:?}", a.preset).to_lowercase(),
        "epochs": rep.epochs,
        "best_epoch": rep.best_epoch,
        "stopped_early": rep.stopped_early,
        "train_seconds": fit_s,
        "total_seconds": t0.elapsed().as_secs_f64(),
        "threads": threads,
        "threshold": threshold_info,
    });
    model
        .save(&a.out, &meta, Some(&report))
        .with_context(|| format!("cannot write the model folder {}", a.out.display()))?;
    eprintln!(
        "train: {} epochs (best {:?}) in {:.1} s; threshold {:.4} ({:?}); model written to {}",
        rep.epochs.len(),
        rep.best_epoch,
        fit_s,
        model.detector().detector.threshold,
        model.detector().threshold_source,
        a.out.display()
    );
    Ok(())
}
