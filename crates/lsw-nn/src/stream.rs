//! Streaming inference: analytic-signal samples in, one p(obstacle) per 960-sample
//! window out.
//!
//! The normalisation context is **causal, the trailing 0.3 s**: a window ending at sample
//! `n` (inclusive) is normalised over samples `n - C + 1 ..= n` (C = 28 800; z-scored
//! with their mean and standard deviation by default, or carrier-relative, see
//! [`crate::features`]), exactly as [`crate::features::FeatureSeries::write_window`]
//! does offline. Windows end every `window` samples (hop = window, non-overlapping), the
//! first one at sample `C - 1` (after the first 0.3 s); before that nothing is emitted.
//!
//! The raw channels live in a preallocated ring buffer of `C` samples per channel (f64);
//! finished windows are staged in a preallocated batch buffer and scored together at the
//! end of each `process` call (or when the batch buffer is full). Nothing in this module
//! allocates per block; candle's forward pass allocates its own tensors.

use crate::config::RawSignal;
use crate::error::{NnError, Result};
use lsw_dsp::analytic::PhaseUnwrapper;
use lsw_dsp::Complex32;

use crate::features::{check_finite_z, magnitude, normalise, unwrapper};
use crate::model::CnnModel;

/// Windows staged before a forward pass.
pub const DEFAULT_MAX_BATCH: usize = 32;
/// Samples unwrapped at a time (scratch size).
const PSI_CHUNK: usize = 1024;

/// Streaming scorer owning a (cheaply cloned) model.
///
/// Its forward pass runs on the candle-free [`Engine`](crate::engine::Engine) (batch
/// norm folded, one thread, a preallocated [`Workspace`](crate::engine::Workspace)):
/// the same probabilities as the model's candle forward to about 1e-6, without
/// allocating per window.
#[derive(Debug)]
pub struct StreamScorer {
    model: CnnModel,
    engine: crate::engine::Engine,
    workspace: crate::engine::Workspace,
    unwrapper: PhaseUnwrapper,
    /// Scratch for the unwrapped phase of one chunk.
    psi: Vec<f64>,
    rings: Vec<Vec<f64>>,
    /// Next write position in the rings.
    pos: usize,
    /// Samples pushed since `reset`.
    seen: u64,
    batch: Vec<f32>,
    staged: usize,
    max_batch: usize,
    scratch: Vec<f32>,
}

impl StreamScorer {
    /// A scorer for `model` that stages up to [`DEFAULT_MAX_BATCH`] windows per forward.
    ///
    /// # Errors
    /// An invalid model config.
    pub fn new(model: &CnnModel) -> Result<Self> {
        Self::with_max_batch(model, DEFAULT_MAX_BATCH)
    }

    /// As [`StreamScorer::new`] with a given batch limit (>= 1).
    ///
    /// # Errors
    /// `max_batch == 0` or an invalid model config.
    pub fn with_max_batch(model: &CnnModel, max_batch: usize) -> Result<Self> {
        let cfg = model.config();
        cfg.validate()?;
        if max_batch == 0 {
            return Err(NnError::invalid("max_batch", 0.0, "must be >= 1"));
        }
        let engine = crate::engine::Engine::from_model(model)?;
        let workspace = crate::engine::Workspace::new(&engine, max_batch);
        Ok(Self {
            model: model.clone(),
            engine,
            workspace,
            unwrapper: unwrapper(cfg)?,
            psi: vec![0.0; PSI_CHUNK],
            rings: vec![vec![0.0; cfg.context]; cfg.in_channels()],
            pos: 0,
            seen: 0,
            batch: vec![0.0; max_batch * model.window_len()],
            staged: 0,
            max_batch,
            scratch: vec![0.0; max_batch],
        })
    }

    /// Upper bound on the windows one call with `block_len` samples can finish: size
    /// the `probs` buffer with it.
    pub fn max_outputs(&self, block_len: usize) -> usize {
        block_len / self.model.config().window + 1
    }

    /// Samples pushed since construction or [`StreamScorer::reset`].
    pub fn samples_seen(&self) -> u64 {
        self.seen
    }

    /// The model.
    pub fn model(&self) -> &CnnModel {
        &self.model
    }

    /// Push a block of analytic-signal samples (any block size; carrier included, as
    /// the front end gives them) and write the p(obstacle) of every window finished in
    /// this block, in order, to the start of `probs`. Returns how many were written.
    ///
    /// # Errors
    /// Non-finite samples (nothing is consumed then), `probs` shorter than the number of
    /// finished windows (see [`StreamScorer::max_outputs`]), candle errors.
    pub fn process(&mut self, z: &[Complex32], probs: &mut [f32]) -> Result<usize> {
        check_finite_z("z", z)?;
        let (window, context) = (
            self.model.config().window as u64,
            self.model.config().context as u64,
        );
        // Windows this block finishes: ends e (count of samples) with e >= C, (e - C) % W == 0.
        let finished = |seen: u64| {
            if seen < context {
                0
            } else {
                (seen - context) / window + 1
            }
        };
        let need = (finished(self.seen + z.len() as u64) - finished(self.seen)) as usize;
        if probs.len() < need {
            return Err(NnError::LengthMismatch {
                name: "probs",
                expected: need,
                got: probs.len(),
            });
        }
        let mut written = 0;
        for chunk in z.chunks(PSI_CHUNK) {
            let psi = &mut self.psi[..chunk.len()];
            self.unwrapper
                .process(chunk, psi)
                .map_err(|e| NnError::InvalidData {
                    reason: e.to_string(),
                })?;
            for (k, &c) in chunk.iter().enumerate() {
                let a = magnitude(c);
                let p = self.psi[k];
                let cfg = self.model.config();
                for (ring, f) in self.rings.iter_mut().zip(&cfg.features) {
                    ring[self.pos] = match f.raw() {
                        RawSignal::Envelope => a,
                        RawSignal::Phase => p,
                        RawSignal::Real => f64::from(c.re),
                        RawSignal::Imag => f64::from(c.im),
                    };
                }
                self.pos = (self.pos + 1) % context as usize;
                self.seen += 1;
                if self.seen >= context && (self.seen - context).is_multiple_of(window) {
                    self.stage();
                    if self.staged == self.max_batch {
                        written += self.flush(&mut probs[written..])?;
                    }
                }
            }
        }
        written += self.flush(&mut probs[written..])?;
        Ok(written)
    }

    /// Normalise the window that just ended into the next batch slot.
    fn stage(&mut self) {
        let cfg = self.model.config();
        let wl = self.model.window_len();
        let slot = &mut self.batch[self.staged * wl..(self.staged + 1) * wl];
        for ((ring, f), out) in self
            .rings
            .iter()
            .zip(&cfg.features)
            .zip(slot.chunks_exact_mut(cfg.window))
        {
            // Oldest sample is at `pos` (the ring is full when a window is staged).
            let (newer, older) = ring.split_at(self.pos);
            normalise(cfg, *f, older, newer, out);
        }
        self.staged += 1;
    }

    fn flush(&mut self, probs: &mut [f32]) -> Result<usize> {
        let n = self.staged;
        if n == 0 {
            return Ok(0);
        }
        self.staged = 0;
        let wl = self.model.window_len();
        self.engine.forward(
            &self.batch[..n * wl],
            n,
            &mut self.workspace,
            &mut self.scratch[..n],
        )?;
        probs[..n].copy_from_slice(&self.scratch[..n]);
        Ok(n)
    }

    /// Forget all history: the next window ends `C` samples after this call.
    pub fn reset(&mut self) {
        self.unwrapper.reset();
        for r in &mut self.rings {
            r.fill(0.0);
        }
        self.pos = 0;
        self.seen = 0;
        self.staged = 0;
    }
}
