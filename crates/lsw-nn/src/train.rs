//! Training: random balanced batches, Adam, validation each epoch, early stopping,
//! checkpoints and resume.
//!
//! **Data.** A [`LabeledSequence`] is a recording ([`FeatureSeries`], shared) plus the
//! sample range whose windows carry one [`Class`]. A window (start `s`, exclusive end
//! `e = s + W`) belongs to the range when `range.start <= s` and `e <= range.end`, and it
//! needs a full trailing context `e >= C`; the context may reach before `range.start`
//! (for example into the approach before a 0.3 s positive segment).
//!
//! **Batches.** Each step draws `positives_per_batch` windows uniformly from all
//! contiguous windows of all positive sequences, and `negatives_per_batch` from the
//! negatives (paper: 16 + 16), with replacement. The batch sampler of epoch `k` (1-based)
//! is ChaCha8 seeded with `seed`, stream `k`, so epoch `k` draws the same batches whether
//! or not the run was resumed.
//!
//! **Epochs.** `steps_per_epoch` Adam steps with batch norm in training mode, then the
//! validation windows (every `val_hop` samples of each validation sequence, at most
//! `max_val_windows`, a seeded subsample) in eval mode. Early stopping: stop after
//! `patience` epochs without a validation-loss decrease larger than `min_delta`; the
//! returned model has the best epoch's weights.
//!
//! **Progress.** The library draws nothing itself: [`Trainer::fit_with_progress`] reports
//! each epoch's start, every step's running means and each finished epoch's metrics to a
//! [`Progress`] that the caller supplies (the command line draws terminal bars with it);
//! [`Trainer::fit`] reports to [`NoProgress`]. Reporting reads values the run computes
//! anyway, so it changes no computation and no random draw.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use candle_core::{Device, Tensor, D};
use lsw_core::Class;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::checkpoint::{self, is_trainable, EpochMetrics, TrainingMeta};
use crate::config::{CnnConfig, TrainConfig};
use crate::error::{NnError, Result};
use crate::features::FeatureSeries;
use crate::model::CnnModel;
use crate::optim::Adam;

/// A labelled stretch of a recording.
#[derive(Debug, Clone)]
pub struct LabeledSequence {
    /// The recording's features.
    pub series: Arc<FeatureSeries>,
    /// The class of every window inside `range`.
    pub class: Class,
    /// Sample range (of `series`) that the windows must lie in.
    pub range: Range<usize>,
}

impl LabeledSequence {
    /// A whole recording with one class.
    pub fn whole(series: Arc<FeatureSeries>, class: Class) -> Self {
        let range = 0..series.len();
        Self {
            series,
            class,
            range,
        }
    }

    /// Valid window starts: `max(range.start, C - W) ..= range.end - W` (empty if none).
    pub fn starts(&self, cfg: &CnnConfig) -> Range<usize> {
        let lo = self.range.start.max(cfg.context - cfg.window);
        let end = self.range.end.min(self.series.len());
        if end < cfg.window || end - cfg.window < lo {
            return 0..0;
        }
        lo..end - cfg.window + 1
    }

    /// Exclusive window ends every `hop` samples over the valid starts.
    pub fn ends(&self, cfg: &CnnConfig, hop: usize) -> Vec<usize> {
        self.starts(cfg)
            .step_by(hop.max(1))
            .map(|s| s + cfg.window)
            .collect()
    }
}

/// Uniform sampler over the windows of a set of sequences.
struct WindowPool<'a> {
    seqs: Vec<(&'a LabeledSequence, Range<usize>)>,
    cumulative: Vec<usize>,
}

impl<'a> WindowPool<'a> {
    fn new(seqs: &'a [LabeledSequence], class: Class, cfg: &CnnConfig) -> Self {
        let mut v = Vec::new();
        let mut cumulative = Vec::new();
        let mut total = 0;
        for s in seqs.iter().filter(|s| s.class == class) {
            let r = s.starts(cfg);
            if !r.is_empty() {
                total += r.len();
                cumulative.push(total);
                v.push((s, r));
            }
        }
        Self {
            seqs: v,
            cumulative,
        }
    }

    fn total(&self) -> usize {
        self.cumulative.last().copied().unwrap_or(0)
    }

    fn draw(&self, rng: &mut ChaCha8Rng) -> (&'a LabeledSequence, usize) {
        let k = rng.random_range(0..self.total());
        let i = self.cumulative.partition_point(|&c| c <= k);
        let before = if i == 0 { 0 } else { self.cumulative[i - 1] };
        let (s, r) = &self.seqs[i];
        (s, r.start + (k - before))
    }
}

/// Outcome of [`Trainer::fit`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrainReport {
    /// Every epoch's metrics (including epochs before a resume).
    pub epochs: Vec<EpochMetrics>,
    /// The best epoch (1-based), whose weights the model now has.
    pub best_epoch: Option<usize>,
    /// True when early stopping ended the run before `max_epochs`.
    pub stopped_early: bool,
}

/// Receives progress reports from [`Trainer::fit_with_progress`].
///
/// Every method has an empty default, so an implementation overrides only what it
/// shows. Per epoch the calls are: [`start_epoch`](Progress::start_epoch) once,
/// [`step`](Progress::step) after each of the `steps` optimiser steps, then
/// [`finish_epoch`](Progress::finish_epoch) once after validation (before the epoch's
/// checkpoints are written). Epochs finished before a resume are not reported again.
/// The reports only read the run's values: with any `Progress` the training results are
/// bit-identical to those with [`NoProgress`].
///
/// ```
/// use lsw_nn::Progress;
/// use lsw_nn::checkpoint::EpochMetrics;
///
/// /// Prints one line per epoch.
/// struct Lines;
///
/// impl Progress for Lines {
///     fn finish_epoch(&mut self, m: &EpochMetrics) {
///         eprintln!("epoch {}: train loss {:.4}", m.epoch, m.train_loss);
///     }
/// }
///
/// // trainer.fit_with_progress(&train, &val, None, &mut Lines)?;
/// let mut p = Lines;
/// p.start_epoch(1, 10); // the defaults do nothing
/// p.finish_epoch(&EpochMetrics {
///     epoch: 1,
///     train_loss: 0.5,
///     train_accuracy: 0.8,
///     val_loss: None,
///     val_accuracy: None,
/// });
/// ```
pub trait Progress {
    /// Epoch `epoch` (1-based) starts; it will take `steps` optimiser steps.
    fn start_epoch(&mut self, epoch: usize, steps: usize) {
        let _ = (epoch, steps);
    }

    /// Step `step` (1-based, `1..=steps`) of the current epoch is done; `mean_loss` and
    /// `mean_accuracy` are the means over the epoch's steps so far.
    fn step(&mut self, step: usize, mean_loss: f64, mean_accuracy: f64) {
        let _ = (step, mean_loss, mean_accuracy);
    }

    /// The current epoch is done and validated: its metrics, as recorded in
    /// [`TrainingMeta::epochs`] and [`TrainReport::epochs`].
    fn finish_epoch(&mut self, metrics: &EpochMetrics) {
        let _ = metrics;
    }
}

/// A [`Progress`] that ignores every report (what [`Trainer::fit`] uses).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NoProgress;

impl Progress for NoProgress {}

/// A model, its optimiser and the training state.
#[derive(Debug)]
pub struct Trainer {
    model: CnnModel,
    adam: Adam,
    cfg: TrainConfig,
    meta: TrainingMeta,
    best: Option<std::collections::HashMap<String, Tensor>>,
}

fn trainable_vars(model: &CnnModel) -> Result<Vec<(String, candle_core::Var)>> {
    Ok(model
        .vars()?
        .into_iter()
        .filter(|(n, _)| is_trainable(n))
        .collect())
}

impl Trainer {
    /// A trainer for a freshly initialised model of `cnn` (init seeded with `train.seed`).
    ///
    /// # Errors
    /// Invalid configs or candle errors.
    pub fn new(cnn: &CnnConfig, train: &TrainConfig, device: &Device) -> Result<Self> {
        train.validate()?;
        let model = CnnModel::new(cnn, train.seed, device)?;
        Self::from_model(model, train)
    }

    /// A trainer for an existing model (fresh Adam moments).
    ///
    /// # Errors
    /// An invalid config or candle errors.
    pub fn from_model(model: CnnModel, train: &TrainConfig) -> Result<Self> {
        train.validate()?;
        let adam = Adam::new(trainable_vars(&model)?, train)?;
        let meta = TrainingMeta {
            train_config: train.clone(),
            ..TrainingMeta::default()
        };
        Ok(Self {
            model,
            adam,
            cfg: train.clone(),
            meta,
            best: None,
        })
    }

    /// Resume from a checkpoint folder written by [`Trainer::fit`] (its `last/`
    /// sub-folder, or any folder with `optimizer.safetensors`): weights, Adam moments and
    /// step, epoch counter, early-stopping state. The next epoch continues exactly as the
    /// uninterrupted run would have. `best/` beside it, when present, restores the best
    /// weights seen so far.
    ///
    /// # Errors
    /// Checkpoint errors; [`NnError::Checkpoint`] when the optimiser state is absent.
    pub fn resume(dir: &Path, device: &Device) -> Result<Self> {
        let ck = checkpoint::load(dir, device)?;
        let cfg = ck.meta.train_config.clone();
        let mut t = Self::from_model(ck.model, &cfg)?;
        let state = ck.optimizer.ok_or_else(|| {
            NnError::checkpoint(dir, "no optimizer.safetensors: cannot resume Adam exactly")
        })?;
        t.adam.load_state(&state, ck.meta.steps)?;
        t.meta = ck.meta;
        if let Some(parent) = dir.parent() {
            let best_dir = parent.join("best");
            if best_dir.join(checkpoint::WEIGHTS_FILE).exists() {
                t.best = Some(checkpoint::load(&best_dir, device)?.model.snapshot()?);
            }
        }
        Ok(t)
    }

    /// The model (best weights after [`Trainer::fit`]).
    pub fn model(&self) -> &CnnModel {
        &self.model
    }

    /// Take the model.
    pub fn into_model(self) -> CnnModel {
        self.model
    }

    /// Change `max_epochs` (for example to continue a finished run after a resume). A
    /// run that ended by early stopping stays finished.
    pub fn set_max_epochs(&mut self, max_epochs: usize) {
        self.cfg.max_epochs = max_epochs.max(1);
        self.meta.train_config.max_epochs = self.cfg.max_epochs;
        let stopped_early = self.meta.epochs_without_improvement >= self.cfg.patience;
        self.meta.finished = stopped_early || self.meta.epochs.len() >= self.cfg.max_epochs;
    }

    /// The metadata so far.
    pub fn meta(&self) -> &TrainingMeta {
        &self.meta
    }

    /// Set the free-form dataset and split descriptions saved in checkpoints.
    pub fn describe(&mut self, dataset: impl Into<String>, split: impl Into<String>) {
        self.meta.dataset = dataset.into();
        self.meta.split = split.into();
    }

    /// One optimiser step on a batch; returns (loss, accuracy).
    ///
    /// # Errors
    /// [`NnError::LengthMismatch`] when `windows` is not one window per label; candle
    /// errors; [`NnError::Diverged`] on a non-finite loss.
    pub fn step_on(&mut self, windows: &[f32], labels: &[u32]) -> Result<(f64, f64)> {
        let x = self.model.windows_tensor(windows)?;
        let n = labels.len();
        if x.dim(0)? != n {
            return Err(NnError::LengthMismatch {
                name: "labels",
                expected: x.dim(0)?,
                got: n,
            });
        }
        let y = Tensor::from_slice(labels, n, self.model.device())?;
        let total = self.cfg.max_epochs * self.cfg.steps_per_epoch;
        let lr =
            self.cfg
                .lr_schedule
                .rate(self.cfg.learning_rate, self.adam.step_count() + 1, total);
        self.adam.set_learning_rate(lr);
        let (logits, tape) = self.model.cnn().forward_probed(&x, true)?;
        let loss = candle_nn::loss::cross_entropy(&logits, &y)?;
        let lv = f64::from(loss.to_scalar::<f32>()?);
        if !lv.is_finite() {
            return Err(NnError::Diverged {
                step: self.adam.step_count() + 1,
                loss: lv,
            });
        }
        let mut grads = loss.backward()?;
        self.model.cnn().correct_conv_grads(&tape, &mut grads)?;
        self.adam.step(&grads)?;
        let acc = accuracy(&logits, labels)?;
        Ok((lv, acc))
    }

    /// Run `windows` (`[N, features, window]` flattened) forward in training mode
    /// without an update: the batch norm running statistics move towards this batch's
    /// statistics (momentum `bn_momentum`), nothing else changes. Repeated on a few
    /// batches with fixed weights, the running statistics describe those weights.
    ///
    /// # Errors
    /// [`NnError::LengthMismatch`] for a length that is not a multiple of one window;
    /// candle errors.
    pub fn recalibrate_on(&mut self, windows: &[f32]) -> Result<()> {
        let x = self.model.windows_tensor(windows)?;
        self.model.cnn().forward_t(&x, true)?;
        Ok(())
    }

    fn fill_batch(
        &self,
        pos: &WindowPool<'_>,
        neg: &WindowPool<'_>,
        rng: &mut ChaCha8Rng,
        windows: &mut [f32],
        labels: &mut [u32],
    ) -> Result<()> {
        let mcfg = self.model.config();
        let wl = self.model.window_len();
        let np = self.cfg.positives_per_batch;
        for (i, w) in windows.chunks_exact_mut(wl).enumerate() {
            let (pool, class) = if i < np {
                (pos, Class::Positive)
            } else {
                (neg, Class::Negative)
            };
            let (seq, start) = pool.draw(rng);
            seq.series.write_window(mcfg, start + mcfg.window, w)?;
            labels[i] = class.index();
        }
        Ok(())
    }

    /// Validation loss and accuracy (eval mode) over windows of `seqs`.
    ///
    /// # Errors
    /// Candle errors or windows without context.
    pub fn evaluate(&self, seqs: &[LabeledSequence]) -> Result<(f64, f64)> {
        let items = val_items(seqs, self.model.config(), &self.cfg);
        evaluate_items(&self.model, &items)
    }

    /// Train until early stopping or `max_epochs`, validating on `val` every epoch.
    /// With `out_dir`, writes `out_dir/last` (weights, Adam state, metadata) after every
    /// epoch and `out_dir/best` whenever validation improves. Reports no progress; see
    /// [`Trainer::fit_with_progress`].
    ///
    /// # Errors
    /// [`NnError::InvalidData`] when a class has no window; candle, I/O or divergence
    /// errors.
    pub fn fit(
        &mut self,
        train: &[LabeledSequence],
        val: &[LabeledSequence],
        out_dir: Option<&Path>,
    ) -> Result<TrainReport> {
        self.fit_with_progress(train, val, out_dir, &mut NoProgress)
    }

    /// [`Trainer::fit`], reporting progress to `progress` (see [`Progress`] for the
    /// calls). When [`TrainConfig::progress`] is false, `progress` receives no calls.
    /// The results do not depend on `progress`.
    ///
    /// # Errors
    /// As [`Trainer::fit`].
    pub fn fit_with_progress(
        &mut self,
        train: &[LabeledSequence],
        val: &[LabeledSequence],
        out_dir: Option<&Path>,
        progress: &mut dyn Progress,
    ) -> Result<TrainReport> {
        let mut silent = NoProgress;
        let progress: &mut dyn Progress = if self.cfg.progress {
            progress
        } else {
            &mut silent
        };
        let mcfg = self.model.config().clone();
        let pos = WindowPool::new(train, Class::Positive, &mcfg);
        let neg = WindowPool::new(train, Class::Negative, &mcfg);
        if pos.total() == 0 || neg.total() == 0 {
            return Err(NnError::InvalidData {
                reason: format!(
                    "training needs windows of both classes (positive {}, negative {}); window {} and context {} samples",
                    pos.total(),
                    neg.total(),
                    mcfg.window,
                    mcfg.context
                ),
            });
        }
        let val_items = val_items(val, &mcfg, &self.cfg);
        let (np, nn) = (self.cfg.positives_per_batch, self.cfg.negatives_per_batch);
        let wl = self.model.window_len();
        let mut windows = vec![0.0f32; (np + nn) * wl];
        let mut labels = vec![0u32; np + nn];
        let mut stopped_early = false;
        while !self.meta.finished {
            let epoch = self.meta.epochs.len() + 1;
            if epoch > self.cfg.max_epochs {
                self.meta.finished = true;
                break;
            }
            let mut rng = ChaCha8Rng::seed_from_u64(self.cfg.seed);
            rng.set_stream(epoch as u64);
            progress.start_epoch(epoch, self.cfg.steps_per_epoch);
            let (mut sum_loss, mut sum_acc) = (0.0, 0.0);
            for step in 0..self.cfg.steps_per_epoch {
                self.fill_batch(&pos, &neg, &mut rng, &mut windows, &mut labels)?;
                let (l, a) = self.step_on(&windows, &labels)?;
                sum_loss += l;
                sum_acc += a;
                let k = (step + 1) as f64;
                progress.step(step + 1, sum_loss / k, sum_acc / k);
            }
            for _ in 0..self.cfg.bn_recalibration_batches {
                self.fill_batch(&pos, &neg, &mut rng, &mut windows, &mut labels)?;
                self.recalibrate_on(&windows)?;
            }
            let steps = self.cfg.steps_per_epoch as f64;
            let (val_loss, val_accuracy) = if val_items.is_empty() {
                (None, None)
            } else {
                let (l, a) = evaluate_items(&self.model, &val_items)?;
                (Some(l), Some(a))
            };
            let metrics = EpochMetrics {
                epoch,
                train_loss: sum_loss / steps,
                train_accuracy: sum_acc / steps,
                val_loss,
                val_accuracy,
            };
            progress.finish_epoch(&metrics);
            self.meta.steps = self.adam.step_count();
            self.meta.epochs.push(metrics);
            // Without validation data every epoch counts as an improvement.
            let improved = match (val_loss, self.meta.best_val_loss) {
                (Some(v), Some(b)) => v < b - self.cfg.min_delta,
                _ => true,
            };
            if improved {
                self.meta.best_epoch = Some(epoch);
                self.meta.best_val_loss = val_loss;
                self.meta.epochs_without_improvement = 0;
                self.best = Some(self.model.snapshot()?);
                if let Some(dir) = out_dir {
                    checkpoint::save(&dir.join("best"), &self.model, &self.meta, None)?;
                }
            } else {
                self.meta.epochs_without_improvement += 1;
                if self.meta.epochs_without_improvement >= self.cfg.patience {
                    self.meta.finished = true;
                    stopped_early = true;
                }
            }
            if epoch >= self.cfg.max_epochs {
                self.meta.finished = true;
            }
            if let Some(dir) = out_dir {
                checkpoint::save(
                    &dir.join("last"),
                    &self.model,
                    &self.meta,
                    Some(&self.adam.state()),
                )?;
            }
        }
        if let Some(best) = &self.best {
            self.model.restore(best)?;
        }
        Ok(TrainReport {
            epochs: self.meta.epochs.clone(),
            best_epoch: self.meta.best_epoch,
            stopped_early,
        })
    }
}

/// Where `fit` writes its checkpoints: `(out_dir/best, out_dir/last)`.
pub fn checkpoint_dirs(out_dir: &Path) -> (PathBuf, PathBuf) {
    (out_dir.join("best"), out_dir.join("last"))
}

fn accuracy(logits: &Tensor, labels: &[u32]) -> Result<f64> {
    let pred = logits.argmax(D::Minus1)?.to_vec1::<u32>()?;
    let hits = pred.iter().zip(labels).filter(|(p, l)| p == l).count();
    Ok(hits as f64 / labels.len().max(1) as f64)
}

type ValItem<'a> = (&'a LabeledSequence, usize);

fn val_items<'a>(
    seqs: &'a [LabeledSequence],
    mcfg: &CnnConfig,
    cfg: &TrainConfig,
) -> Vec<ValItem<'a>> {
    let mut items: Vec<ValItem<'a>> = seqs
        .iter()
        .flat_map(|s| s.ends(mcfg, cfg.val_hop).into_iter().map(move |e| (s, e)))
        .collect();
    if items.len() > cfg.max_val_windows {
        // Seeded partial Fisher-Yates: a fixed subsample for every epoch.
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5a5a_5a5a);
        for i in 0..cfg.max_val_windows {
            let j = rng.random_range(i..items.len());
            items.swap(i, j);
        }
        items.truncate(cfg.max_val_windows);
    }
    items
}

fn evaluate_items(model: &CnnModel, items: &[ValItem<'_>]) -> Result<(f64, f64)> {
    const CHUNK: usize = 64;
    let wl = model.window_len();
    let mcfg = model.config();
    let mut buf = vec![0.0f32; CHUNK * wl];
    let (mut loss_sum, mut hits) = (0.0f64, 0usize);
    for chunk in items.chunks(CHUNK) {
        let b = &mut buf[..chunk.len() * wl];
        let mut labels = Vec::with_capacity(chunk.len());
        for ((seq, end), w) in chunk.iter().zip(b.chunks_exact_mut(wl)) {
            seq.series.write_window(mcfg, *end, w)?;
            labels.push(seq.class.index());
        }
        let logits = model.logits(b)?;
        let y = Tensor::from_slice(&labels, labels.len(), model.device())?;
        let l = candle_nn::loss::cross_entropy(&logits, &y)?.to_scalar::<f32>()?;
        loss_sum += f64::from(l) * chunk.len() as f64;
        hits += (accuracy(&logits, &labels)? * chunk.len() as f64).round() as usize;
    }
    let n = items.len().max(1) as f64;
    Ok((loss_sum / n, hits as f64 / n))
}

/// Split sequences into (train, validation): a seeded shuffle per class, the first
/// `round(fraction * n)` sequences of each class (at least one when `n >= 2` and
/// `fraction > 0`) go to validation. Whole sequences are held out, never windows of one
/// recording, so validation measures generalisation to other trials.
pub fn split_validation(
    seqs: &[LabeledSequence],
    fraction: f64,
    seed: u64,
) -> (Vec<LabeledSequence>, Vec<LabeledSequence>) {
    let mut train = Vec::new();
    let mut val = Vec::new();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for class in [Class::Negative, Class::Positive] {
        let mut idx: Vec<usize> = (0..seqs.len())
            .filter(|&i| seqs[i].class == class)
            .collect();
        for i in (1..idx.len()).rev() {
            let j = rng.random_range(0..=i);
            idx.swap(i, j);
        }
        let mut k = (fraction.clamp(0.0, 1.0) * idx.len() as f64).round() as usize;
        if fraction > 0.0 && idx.len() >= 2 {
            k = k.clamp(1, idx.len() - 1);
        }
        for (n, &i) in idx.iter().enumerate() {
            if n < k {
                val.push(seqs[i].clone());
            } else {
                train.push(seqs[i].clone());
            }
        }
    }
    (train, val)
}
