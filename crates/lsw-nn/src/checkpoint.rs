//! Checkpoints: one folder holding
//!
//! * `model.safetensors`: every tensor of [`crate::weights::expected_tensors`], f32, little
//!   endian;
//! * `config.json`: the [`CnnConfig`];
//! * `training.json`: [`TrainingMeta`] (dataset, split, seed, per-epoch metrics, and the
//!   FNV-1a 64 checksums of the safetensors files);
//! * `optimizer.safetensors` (optional): the Adam moments `m.<name>`, `v.<name>`.
//!
//! Loading reads whole files (no mmap, no `unsafe`), checks the checksum, then checks that
//! the file holds exactly the expected names with the expected shapes, dtype f32 and finite
//! values before any weight is set. Anything else is an [`NnError::Checkpoint`].
//! The format is specified in docs/checkpoint-format.md.

#[cfg(feature = "train")]
use std::collections::HashMap;
use std::path::{Path, PathBuf};

#[cfg(feature = "train")]
use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::config::{CnnConfig, TrainConfig};
use crate::error::{NnError, Result};
#[cfg(feature = "train")]
use crate::model::CnnModel;
use crate::weights::CnnWeights;
#[cfg(feature = "train")]
use crate::weights::{expected_tensors, read_safetensors};

/// Version of the checkpoint folder layout.
pub const FORMAT_VERSION: u32 = 1;
/// Weights file name.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// Config file name.
pub const CONFIG_FILE: &str = "config.json";
/// Training metadata file name.
pub const META_FILE: &str = "training.json";
/// Optimiser state file name.
pub const OPTIMIZER_FILE: &str = "optimizer.safetensors";

/// Metrics of one epoch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpochMetrics {
    /// 1-based epoch number.
    pub epoch: usize,
    /// Mean training cross-entropy over the epoch's batches (nats).
    pub train_loss: f64,
    /// Training accuracy over the epoch's batches.
    pub train_accuracy: f64,
    /// Validation cross-entropy (nats); NaN-free, `None` without a validation set.
    pub val_loss: Option<f64>,
    /// Validation accuracy (argmax of the logits).
    pub val_accuracy: Option<f64>,
}

/// Training metadata saved beside the weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainingMeta {
    /// [`FORMAT_VERSION`].
    pub format_version: u32,
    /// Free-form description of the dataset (path, scenario).
    pub dataset: String,
    /// Free-form description of the train/validation split.
    pub split: String,
    /// The training configuration (its seed drives init and sampling).
    pub train_config: TrainConfig,
    /// Optimiser steps taken.
    pub steps: usize,
    /// Per-epoch metrics, in order.
    pub epochs: Vec<EpochMetrics>,
    /// Epoch (1-based) whose weights have the best validation loss.
    pub best_epoch: Option<usize>,
    /// Best validation loss so far.
    pub best_val_loss: Option<f64>,
    /// Epochs since the last improvement (early-stopping counter).
    pub epochs_without_improvement: usize,
    /// True once early stopping (or `max_epochs`) ended the run.
    pub finished: bool,
    /// FNV-1a 64 of `model.safetensors`, lowercase hex; written by [`save_weights`] (and `save`, `train` feature).
    pub weights_fnv1a64: String,
    /// FNV-1a 64 of `optimizer.safetensors`, empty when absent.
    pub optimizer_fnv1a64: String,
}

impl Default for TrainingMeta {
    fn default() -> Self {
        Self {
            format_version: FORMAT_VERSION,
            dataset: String::new(),
            split: String::new(),
            train_config: TrainConfig::default(),
            steps: 0,
            epochs: Vec::new(),
            best_epoch: None,
            best_val_loss: None,
            epochs_without_improvement: 0,
            finished: false,
            weights_fnv1a64: String::new(),
            optimizer_fnv1a64: String::new(),
        }
    }
}

/// FNV-1a 64-bit hash.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

#[cfg(feature = "train")]
fn to_bytes(tensors: &HashMap<String, Tensor>) -> Result<Vec<u8>> {
    let mut raw: Vec<(String, Vec<usize>, Vec<f32>)> = Vec::with_capacity(tensors.len());
    for (name, t) in tensors {
        let vals = t
            .to_dtype(candle_core::DType::F32)?
            .flatten_all()?
            .to_vec1::<f32>()?;
        raw.push((name.clone(), t.dims().to_vec(), vals));
    }
    crate::weights::to_safetensors(
        raw.iter()
            .map(|(n, s, v)| (n.as_str(), s.as_slice(), v.as_slice())),
    )
}

/// Parse a safetensors buffer, requiring exactly the names and shapes of `expected`,
/// dtype f32 and finite values.
#[cfg(feature = "train")]
fn from_bytes(
    path: &Path,
    bytes: &[u8],
    expected: &[(String, Vec<usize>)],
    device: &Device,
) -> Result<HashMap<String, Tensor>> {
    let tensors = read_safetensors(bytes, expected).map_err(|e| in_file(path, e))?;
    let mut out = HashMap::with_capacity(tensors.len());
    for (name, shape, vals) in tensors {
        out.insert(name, Tensor::from_vec(vals, shape.as_slice(), device)?);
    }
    Ok(out)
}

/// An [`NnError::InvalidData`] about file `path` as an [`NnError::Checkpoint`].
fn in_file(path: &Path, e: NnError) -> NnError {
    match e {
        NnError::InvalidData { reason } => NnError::checkpoint(path, reason),
        other => other,
    }
}

/// Writes `path` atomically: a temporary sibling, synced, then renamed over `path` (on
/// failure the temporary file is removed and an existing `path` is untouched).
pub(crate) fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write as _;
    let tmp = path.with_extension("tmp");
    let res = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()
    })();
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(NnError::io(&tmp, e));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        NnError::io(path, e)
    })
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let s = serde_json::to_string_pretty(value).map_err(|e| NnError::Json {
        path: path.into(),
        cause: e,
    })?;
    write_file(path, s.as_bytes())
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T> {
    let s = std::fs::read_to_string(path).map_err(|e| NnError::io(path, e))?;
    serde_json::from_str(&s).map_err(|e| NnError::Json {
        path: path.into(),
        cause: e,
    })
}

/// Save `weights` into folder `dir` (created if needed), without optimiser state (an
/// old `optimizer.safetensors` is removed). The checksums in `meta` are filled in.
///
/// # Errors
/// I/O or JSON errors.
pub fn save_weights(dir: &Path, weights: &CnnWeights, meta: &TrainingMeta) -> Result<()> {
    write_folder(
        dir,
        weights.config(),
        &weights.to_safetensors()?,
        meta,
        None,
    )
}

/// Save `model` (and optionally the optimiser moments) into folder `dir` (created if
/// needed). The checksums in `meta` are filled in.
///
/// # Errors
/// I/O, JSON or candle errors.
#[cfg(feature = "train")]
pub fn save(
    dir: &Path,
    model: &CnnModel,
    meta: &TrainingMeta,
    optimizer: Option<&HashMap<String, Tensor>>,
) -> Result<()> {
    let weights = to_bytes(&model.snapshot()?)?;
    let opt = optimizer.map(to_bytes).transpose()?;
    write_folder(dir, model.config(), &weights, meta, opt.as_deref())
}

/// Write a checkpoint folder from serialised weights (and optimiser state).
fn write_folder(
    dir: &Path,
    config: &CnnConfig,
    weights: &[u8],
    meta: &TrainingMeta,
    optimizer: Option<&[u8]>,
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| NnError::io(dir, e))?;
    let mut meta = meta.clone();
    meta.format_version = FORMAT_VERSION;
    meta.weights_fnv1a64 = format!("{:016x}", fnv1a64(weights));
    let opt_path = dir.join(OPTIMIZER_FILE);
    match optimizer {
        Some(bytes) => {
            meta.optimizer_fnv1a64 = format!("{:016x}", fnv1a64(bytes));
            write_file(&opt_path, bytes)?;
        }
        None => {
            meta.optimizer_fnv1a64.clear();
            if opt_path.exists() {
                std::fs::remove_file(&opt_path).map_err(|e| NnError::io(&opt_path, e))?;
            }
        }
    }
    write_file(&dir.join(WEIGHTS_FILE), weights)?;
    write_json(&dir.join(CONFIG_FILE), config)?;
    write_json(&dir.join(META_FILE), &meta)
}

/// A loaded checkpoint.
#[cfg(feature = "train")]
#[derive(Debug)]
pub struct Checkpoint {
    /// The model with the saved weights and running statistics.
    pub model: CnnModel,
    /// The training metadata.
    pub meta: TrainingMeta,
    /// The Adam moments, when saved.
    pub optimizer: Option<HashMap<String, Tensor>>,
}

fn read_checked(path: &Path, want_hash: &str) -> Result<Vec<u8>> {
    let bytes = std::fs::read(path).map_err(|e| NnError::io(path, e))?;
    let got = format!("{:016x}", fnv1a64(&bytes));
    if got != want_hash {
        return Err(NnError::checkpoint(
            path,
            format!("checksum mismatch (file {got}, training.json {want_hash}): corrupted or replaced file"),
        ));
    }
    Ok(bytes)
}

/// Read and check a checkpoint folder's config and metadata.
fn read_header(dir: &Path) -> Result<(CnnConfig, TrainingMeta)> {
    let cfg_path = dir.join(CONFIG_FILE);
    let cfg: CnnConfig = read_json(&cfg_path)?;
    cfg.validate()
        .map_err(|e| NnError::checkpoint(&cfg_path, format!("invalid config: {e}")))?;
    let meta_path = dir.join(META_FILE);
    let meta: TrainingMeta = read_json(&meta_path)?;
    if meta.format_version != FORMAT_VERSION {
        return Err(NnError::checkpoint(
            &meta_path,
            format!(
                "format version {} (this build reads {FORMAT_VERSION})",
                meta.format_version
            ),
        ));
    }
    Ok((cfg, meta))
}

/// Load the weights of a checkpoint folder (no candle, no optimiser state): what
/// inference needs.
///
/// # Errors
/// [`NnError::Checkpoint`] for a missing file, checksum mismatch, malformed or truncated
/// safetensors, missing/extra tensors, wrong shapes or dtypes, non-finite values, an
/// invalid config or an unknown format version.
pub fn load_weights(dir: &Path) -> Result<(CnnWeights, TrainingMeta)> {
    let (cfg, meta) = read_header(dir)?;
    let w_path: PathBuf = dir.join(WEIGHTS_FILE);
    let bytes = read_checked(&w_path, &meta.weights_fnv1a64)?;
    let weights = CnnWeights::from_safetensors(&cfg, &bytes).map_err(|e| in_file(&w_path, e))?;
    Ok((weights, meta))
}

/// Load a checkpoint folder onto `device`.
///
/// # Errors
/// As [`load_weights`], and the same checks of `optimizer.safetensors` when the
/// metadata names one.
#[cfg(feature = "train")]
pub fn load(dir: &Path, device: &Device) -> Result<Checkpoint> {
    let (weights, meta) = load_weights(dir)?;
    let model = CnnModel::from_weights(&weights, device)?;
    let optimizer = if meta.optimizer_fnv1a64.is_empty() {
        None
    } else {
        let o_path = dir.join(OPTIMIZER_FILE);
        let bytes = read_checked(&o_path, &meta.optimizer_fnv1a64)?;
        let exp: Vec<(String, Vec<usize>)> = expected_tensors(weights.config())?
            .iter()
            .filter(|(n, _)| is_trainable(n))
            .flat_map(|(n, s)| [(format!("m.{n}"), s.clone()), (format!("v.{n}"), s.clone())])
            .collect();
        Some(from_bytes(&o_path, &bytes, &exp, device)?)
    };
    Ok(Checkpoint {
        model,
        meta,
        optimizer,
    })
}

/// Load only the model of a checkpoint folder.
///
/// # Errors
/// As [`load`].
#[cfg(feature = "train")]
pub fn load_model(dir: &Path, device: &Device) -> Result<CnnModel> {
    Ok(load(dir, device)?.model)
}

/// Names of the trainable variables (all but batch-norm running statistics).
pub fn is_trainable(name: &str) -> bool {
    !(name.ends_with("running_mean") || name.ends_with("running_var"))
}
