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
//! end of each `process` call (or when the batch buffer is full) by the candle-free
//! [`Engine`]. Nothing in this module allocates per block.

use crate::config::{CnnConfig, RawSignal};
use crate::error::{NnError, Result};
use lsw_dsp::analytic::PhaseUnwrapper;
use lsw_dsp::Complex32;

use crate::engine::{
    Engine, EngineConfig, Int8Calibration, Int8Engine, Int8Workspace, Precision, Workspace,
};
use crate::features::{
    check_finite_z, check_own, magnitude, needs_own_error, normalise, own_fringe_index, own_raw,
    unwrapper, OwnFringe,
};
use crate::weights::CnnWeights;

/// Windows staged before a forward pass.
pub const DEFAULT_MAX_BATCH: usize = 32;
/// Samples unwrapped at a time (scratch size).
const PSI_CHUNK: usize = 1024;

/// The forward pass of a [`StreamScorer`] with its preallocated buffers.
#[derive(Debug)]
enum Forward {
    F32(Engine, Workspace),
    Int8(Int8Engine, Int8Workspace),
}

/// Streaming scorer: the network's config and its inference engine.
///
/// Its forward pass runs on the candle-free [`Engine`] (batch norm folded, one thread, a
/// preallocated [`Workspace`]): the same probabilities as the model's candle forward to
/// about 1e-6, without allocating per window; or, made with [`StreamScorer::int8`], on
/// the [`Int8Engine`] with a calibration.
#[derive(Debug)]
pub struct StreamScorer {
    config: CnnConfig,
    forward: Forward,
    window_len: usize,
    unwrapper: PhaseUnwrapper,
    /// Scratch for the unwrapped phase of one chunk.
    psi: Vec<f64>,
    rings: Vec<Vec<f64>>,
    /// The rings of the own link's fringe pair, when the config cancels it.
    own_fringe: Option<(usize, usize)>,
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
    /// A scorer for the network `weights` that stages up to [`DEFAULT_MAX_BATCH`]
    /// windows per forward.
    ///
    /// # Errors
    /// An invalid model config.
    pub fn new(weights: &CnnWeights) -> Result<Self> {
        Self::with_max_batch(weights, DEFAULT_MAX_BATCH)
    }

    /// As [`StreamScorer::new`] with a given batch limit (>= 1).
    ///
    /// # Errors
    /// `max_batch == 0` or an invalid model config.
    pub fn with_max_batch(weights: &CnnWeights, max_batch: usize) -> Result<Self> {
        let cfg = weights.config();
        cfg.validate()?;
        if max_batch == 0 {
            return Err(NnError::invalid("max_batch", 0.0, "must be >= 1"));
        }
        let engine = Engine::new(weights, EngineConfig::default())?;
        let workspace = Workspace::new(&engine, max_batch);
        Self::with_forward(cfg, Forward::F32(engine, workspace), max_batch)
    }

    /// A scorer on the int8 path: `weights` quantised with `calibration` (see
    /// [`crate::engine::Int8Engine`]), the fastest kernel of this machine, one thread.
    ///
    /// # Errors
    /// `max_batch == 0`, an invalid model config, a calibration for another network or
    /// of another version.
    pub fn int8(
        weights: &CnnWeights,
        calibration: &Int8Calibration,
        max_batch: usize,
    ) -> Result<Self> {
        let cfg = weights.config();
        cfg.validate()?;
        if max_batch == 0 {
            return Err(NnError::invalid("max_batch", 0.0, "must be >= 1"));
        }
        let engine = Engine::new(weights, EngineConfig::default())?;
        let q = Int8Engine::new(&engine, calibration, EngineConfig::default())?;
        let workspace = Int8Workspace::new(&q, max_batch);
        Self::with_forward(cfg, Forward::Int8(q, workspace), max_batch)
    }

    fn with_forward(cfg: &CnnConfig, forward: Forward, max_batch: usize) -> Result<Self> {
        let window_len = cfg.in_channels() * cfg.window;
        Ok(Self {
            config: cfg.clone(),
            forward,
            window_len,
            unwrapper: unwrapper(cfg)?,
            psi: vec![0.0; PSI_CHUNK],
            rings: vec![vec![0.0; cfg.context]; cfg.in_channels()],
            own_fringe: own_fringe_index(cfg),
            pos: 0,
            seen: 0,
            batch: vec![0.0; max_batch * window_len],
            staged: 0,
            max_batch,
            scratch: vec![0.0; max_batch],
        })
    }

    /// Upper bound on the windows one call with `block_len` samples can finish: size
    /// the `probs` buffer with it.
    pub fn max_outputs(&self, block_len: usize) -> usize {
        block_len / self.config.window + 1
    }

    /// Samples pushed since construction or [`StreamScorer::reset`].
    pub fn samples_seen(&self) -> u64 {
        self.seen
    }

    /// The network's config.
    pub fn config(&self) -> &CnnConfig {
        &self.config
    }

    /// The precision of the forward pass.
    pub fn precision(&self) -> Precision {
        match self.forward {
            Forward::F32(..) => Precision::F32,
            Forward::Int8(..) => Precision::Int8,
        }
    }

    /// The GEMM kernel of the forward pass: for f32 [`Engine::kernel`](crate::engine::Engine::kernel)
    /// (`"avx512f"` or `"faer"`), else the int8 [`Kernel`](crate::engine::Kernel)'s name.
    pub fn kernel(&self) -> &'static str {
        match &self.forward {
            Forward::F32(e, _) => e.kernel(),
            Forward::Int8(q, _) => q.kernel().name(),
        }
    }

    /// Push a block of analytic-signal samples (any block size; carrier included, as
    /// the front end gives them) and write the p(obstacle) of every window finished in
    /// this block, in order, to the start of `probs`. Returns how many were written.
    ///
    /// # Errors
    /// Non-finite samples (nothing is consumed then), `probs` shorter than the number of
    /// finished windows (see [`StreamScorer::max_outputs`]), a network with own-link
    /// channels (use [`StreamScorer::process_with_own`]).
    pub fn process(&mut self, z: &[Complex32], probs: &mut [f32]) -> Result<usize> {
        if self.config.needs_own() {
            return Err(needs_own_error());
        }
        self.push(z, &[], probs)
    }

    /// As [`StreamScorer::process`], with the arm's own-link clearance beside the
    /// sound: `own[i]` (m, `>= 0`) at the time of `z[i]` (see
    /// [`FeatureSeries::from_analytic_and_own`](crate::FeatureSeries::from_analytic_and_own)).
    /// A network without own-link channels ignores it.
    ///
    /// # Errors
    /// As [`StreamScorer::process`]; a length error unless `own.len() == z.len()`;
    /// [`NnError::NonFinite`] for a negative or non-finite clearance (nothing is
    /// consumed then).
    pub fn process_with_own(
        &mut self,
        z: &[Complex32],
        own: &[f64],
        probs: &mut [f32],
    ) -> Result<usize> {
        check_own(own, z.len())?;
        self.push(z, own, probs)
    }

    /// [`StreamScorer::process`]'s work; `own` is empty or as long as `z`.
    fn push(&mut self, z: &[Complex32], own: &[f64], probs: &mut [f32]) -> Result<usize> {
        check_finite_z("z", z)?;
        let k_own = self.config.own_wavenumber();
        let (window, context) = (self.config.window as u64, self.config.context as u64);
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
        for (ci, chunk) in z.chunks(PSI_CHUNK).enumerate() {
            let psi = &mut self.psi[..chunk.len()];
            self.unwrapper
                .process(chunk, psi)
                .map_err(|e| NnError::InvalidData {
                    reason: e.to_string(),
                })?;
            for (k, &c) in chunk.iter().enumerate() {
                let a = magnitude(c);
                let p = self.psi[k];
                let d = own.get(ci * PSI_CHUNK + k).copied().unwrap_or(0.0);
                let cfg = &self.config;
                for (ring, f) in self.rings.iter_mut().zip(&cfg.features) {
                    ring[self.pos] = match f.raw() {
                        RawSignal::Envelope => a,
                        RawSignal::Phase => p,
                        RawSignal::Real => f64::from(c.re),
                        RawSignal::Imag => f64::from(c.im),
                        r => own_raw(r, k_own, d),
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
        let cfg = &self.config;
        let wl = self.window_len;
        let slot = &mut self.batch[self.staged * wl..(self.staged + 1) * wl];
        // Oldest sample is at `pos` (the ring is full when a window is staged).
        let parts = |c: usize| {
            let (newer, older) = self.rings[c].split_at(self.pos);
            (older, newer)
        };
        let own = self.own_fringe.map(|(c, s)| OwnFringe {
            cos: parts(c),
            sin: parts(s),
        });
        for (c, (f, out)) in cfg
            .features
            .iter()
            .zip(slot.chunks_exact_mut(cfg.window))
            .enumerate()
        {
            let (older, newer) = parts(c);
            normalise(cfg, *f, older, newer, own, out);
        }
        self.staged += 1;
    }

    fn flush(&mut self, probs: &mut [f32]) -> Result<usize> {
        let n = self.staged;
        if n == 0 {
            return Ok(0);
        }
        self.staged = 0;
        let wl = self.window_len;
        let (x, out) = (&self.batch[..n * wl], &mut self.scratch[..n]);
        match &mut self.forward {
            Forward::F32(e, ws) => e.forward(x, n, ws, out)?,
            Forward::Int8(e, ws) => e.forward(x, n, ws, out)?,
        }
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
