//! `aurasense threshold`: chooses a trained CNN's detector threshold again, on the
//! same validation recordings `train` held out, without training.
//!
//! ```text
//! aurasense threshold --model MODEL_DIR --data DIR [--data DIR ...] [--tnr T]
//!     [--own-guard CLEARANCE_M [--guard-tnr T]] [--json] [--threads N] [--no-progress]
//! ```
//!
//! `train` holds out whole recordings of the training day for validation and lists
//! them in the model folder's `report.json` (`validation_recordings`, as
//! `DATASET_INDEX/ID`, beside the `datasets` it read). Given the same `--data` folders
//! in the same order (the same paths, or paths to the same folders), this command
//! scores exactly those recordings through the streaming pipeline and chooses the
//! threshold on their 0.3 s datapoints as `train` does: the knee of their ROC, or with
//! `--tnr T` the lowest threshold at which their TNR is at least `T` (a false-stop
//! budget; `train --threshold-tnr T` makes the same choice). Nothing of a test day is
//! read. It rewrites `detector.json` (threshold and origin) and the `threshold` entry
//! of `report.json`, each atomically; the weights are untouched.
//!
//! With `--own-guard CLEARANCE_M` it also chooses an own-link guard against
//! self-detection (`lsw_detect::OwnGuard`): the validation datapoints whose least
//! own-link clearance (from each recording's joint-state track through its dataset's
//! self model) is at least `CLEARANCE_M` choose the threshold as above; the
//! obstacle-free ones within it choose the guard's threshold, the lowest at which their
//! TNR is at least `--guard-tnr` (default 0.995). Without the flag any guard is
//! removed.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use lsw_runtime::{Model, DETECTOR_FILE, REPORT_FILE};

use super::train::{validation_threshold, GuardArgs, ThresholdRule};
use crate::data::{self, Rec};
use crate::util;

/// Options of `aurasense threshold`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The model folder (from `aurasense train`): its `detector.json` and `report.json`
    /// are rewritten.
    #[arg(long, value_name = "MODEL_DIR")]
    pub model: PathBuf,
    /// The dataset folders the model was trained on, in the same order (repeatable).
    #[arg(long = "data", required = true, value_name = "DIR")]
    pub data: Vec<PathBuf>,
    /// Choose the lowest threshold whose validation TNR is at least this, (0, 1]
    /// (default: the knee of the validation ROC).
    #[arg(long, value_name = "TNR")]
    pub tnr: Option<f64>,
    /// An own-link guard to choose beside the threshold.
    #[command(flatten)]
    pub guard: GuardArgs,
    /// Print the choice as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Worker threads, 0..=256 (default, or 0: all cores).
    #[arg(long, value_name = "N", value_parser = util::parse_size)]
    pub threads: Option<usize>,
    /// Hide progress output.
    #[arg(long)]
    pub no_progress: bool,
}

/// A model folder's `report.json`, parsed.
///
/// # Errors
/// A missing, oversized or unreadable file, or one that is not JSON.
pub fn read_report(model: &Path) -> Result<serde_json::Value> {
    let path = model.join(REPORT_FILE);
    let text = util::read_small(&path)?;
    serde_json::from_str(&text).with_context(|| format!("{}: invalid JSON", path.display()))
}

/// The model's validation recordings (its `report.json`'s `validation_recordings`)
/// among the recordings of its training days in `data`, which must be the folders it
/// was trained on, in the same order (`eval --validation` reads them the same way).
///
/// # Errors
/// A report not written by `train`, no validation recordings, other folders than the
/// model's, or a listed recording that is not in them.
pub fn validation_recordings(data: &[PathBuf], report: &serde_json::Value) -> Result<Vec<Rec>> {
    let field = |k: &str| {
        report.get(k).with_context(|| {
            format!("{REPORT_FILE} has no `{k}`: not written by `aurasense train`")
        })
    };
    let names: BTreeSet<&str> = field("validation_recordings")?
        .as_array()
        .context("`validation_recordings` is not a list")?
        .iter()
        .map(|v| {
            v.as_str()
                .context("a validation recording that is not a name")
        })
        .collect::<Result<_>>()?;
    if names.is_empty() {
        bail!("the model has no validation recordings (trained with --val-fraction 0)");
    }
    let days: Vec<u32> = field("train_days")?
        .as_array()
        .context("`train_days` is not a list")?
        .iter()
        .map(|v| {
            v.as_u64()
                .and_then(|d| u32::try_from(d).ok())
                .context("a training day that is not a day number")
        })
        .collect::<Result<_>>()?;
    let trained_on: Vec<&str> = field("datasets")?
        .as_array()
        .context("`datasets` is not a list")?
        .iter()
        .map(|v| v.as_str().context("a dataset that is not a path"))
        .collect::<Result<_>>()?;
    if trained_on.len() != data.len() {
        bail!(
            "--data: {} folders given, the model was trained on {} (give the same folders in the same order)",
            data.len(),
            trained_on.len()
        );
    }
    // the same folders: recording ids repeat between datasets of one scenario
    for (given, was) in data.iter().zip(&trained_on) {
        let same = data::shown(given) == *was
            || matches!(
                (std::fs::canonicalize(given), std::fs::canonicalize(was)),
                (Ok(x), Ok(y)) if x == y
            );
        if !same {
            bail!(
                "--data {}: the model was trained on {was} there (give the folders it was trained on, in the same order)",
                data::shown(given)
            );
        }
    }
    let recs: Vec<Rec> = data::recordings(data, &days)?
        .into_iter()
        .filter(|r| names.contains(r.name(true).as_str()))
        .collect();
    if recs.len() != names.len() {
        let found: BTreeSet<String> = recs.iter().map(|r| r.name(true)).collect();
        let missing = names
            .iter()
            .find(|n| !found.contains(**n))
            .copied()
            .unwrap_or_default();
        bail!(
            "validation recording {missing} is not in the --data folders ({} of {} found: give the folders the model was trained on, in the same order)",
            found.len(),
            names.len()
        );
    }
    Ok(recs)
}

/// Runs `aurasense threshold`.
pub fn run(a: Args) -> Result<()> {
    super::svm::refuse(&a.model, "threshold")?;
    let rule = ThresholdRule::from_flag("--tnr", a.tnr)?;
    let guard = a.guard.rule()?;
    let threads = util::threads(a.threads)?;
    let model = Model::load(&a.model)?;
    let report_path = a.model.join(REPORT_FILE);
    let mut report = read_report(&a.model)?;
    let val = validation_recordings(&a.data, &report)?;
    if !a.no_progress {
        eprintln!("threshold: scoring {} validation recordings", val.len());
    }
    let chosen = validation_threshold(&model, &val, threads, rule, guard)?
        .context("the validation recordings lack a class: no ROC to choose on")?;
    let old = model.detector().detector.threshold;
    let model = model
        .with_threshold(chosen.threshold, chosen.source)?
        .with_own_guard(chosen.guard)?;
    report["threshold"] = chosen.info.clone();
    let report_text = serde_json::to_string_pretty(&report)?;
    let detector_text = serde_json::to_string_pretty(model.detector())?;
    util::write_string_atomic(&report_path, &report_text)
        .with_context(|| format!("cannot write {}", report_path.display()))?;
    let det_path = a.model.join(DETECTOR_FILE);
    util::write_string_atomic(&det_path, &detector_text)
        .with_context(|| format!("cannot write {}", det_path.display()))?;
    if a.json {
        let mut out = chosen.info;
        out["previous_threshold"] = serde_json::json!(old);
        out["validation_recordings"] = serde_json::json!(val.len());
        println!("{out}");
    } else {
        eprintln!(
            "threshold: {:.4} ({:?}; was {old:.4}) on {} validation recordings; written to {}",
            chosen.threshold,
            chosen.source,
            val.len(),
            det_path.display()
        );
        if let Some(g) = chosen.guard {
            let info = &chosen.info["own_guard"];
            eprintln!(
                "own-link guard: {:.4} within {} m ({} obstacle-free datapoints there, {} false positives; {} of {} approaches there detected)",
                g.threshold,
                g.clearance_m,
                info["near_negatives"],
                info["near_false_positives"],
                info["near_true_positives"],
                info["near_positives"]
            );
        }
    }
    Ok(())
}
