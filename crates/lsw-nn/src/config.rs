//! Configurations of the CNN and its training, with the paper's values as defaults.
//!
//! Units: sample counts are samples of the 96 kHz analytic signal; frequencies in Hz.
//! The paper (section IV-B and V) fixes: 960-sample windows (0.01 s at 96 kHz) normalised
//! over 0.3 s, 7 Conv1d layers with kernel 7, 256 channels, stride 2, batch norm, ReLU, a
//! linear head, softmax cross-entropy, Adam at learning rate 1e-5, batches of 16 positive
//! and 16 negative windows.

use lsw_dsp::frontend::FrontEndConfig;
use serde::{Deserialize, Serialize};

use lsw_core::{PAPER_CARRIER_HZ, PAPER_SAMPLE_RATE_HZ};

use crate::error::{NnError, Result};

/// Classifier window: 0.01 s at 96 kHz.
pub const PAPER_WINDOW: usize = 960;
/// Normalisation context: 0.3 s at 96 kHz.
pub const PAPER_CONTEXT: usize = 28_800;
/// Number of convolution layers.
pub const PAPER_LAYERS: usize = 7;
/// Hidden channels of every convolution.
pub const PAPER_CHANNELS: usize = 256;
/// Convolution kernel length.
pub const PAPER_KERNEL: usize = 7;
/// Convolution stride.
pub const PAPER_STRIDE: usize = 2;
/// Zero padding on each side of every convolution ("same"-style for kernel 7).
pub const PAPER_PADDING: usize = 3;
/// Adam learning rate.
pub const PAPER_LEARNING_RATE: f64 = 1e-5;
/// Longest accepted window, samples (10 s at 96 kHz).
pub const MAX_WINDOW: usize = 960_000;
/// Longest accepted normalisation context, samples (10 s at 96 kHz).
pub const MAX_CONTEXT: usize = 960_000;
/// Most accepted convolution layers.
pub const MAX_LAYERS: usize = 64;
/// Most accepted channels per layer.
pub const MAX_CHANNELS: usize = 4096;
/// Largest accepted kernel and stride, samples.
pub const MAX_KERNEL: usize = 1024;
/// Most accepted weights of a network (400 MB of f32): bounds what a config from a
/// file may make the model allocate before its checkpoint is read.
pub const MAX_PARAMETERS: u64 = 100_000_000;
/// The length `d0` of the own-link channels' fall-off with clearance `d`,
/// `w(d) = (d0 / (d0 + d))^2`, m: the spreading of the leaked wave and of its echo
/// (`docs/lsw-physics`'s `decay(d)`; the simulated rig's 2 cm).
pub const OWN_DECAY_M: f64 = 0.02;
/// The speed of sound of [`Feature::OwnFringeCos`]'s wavenumber, m/s (air at 20 C).
pub const SPEED_OF_SOUND_M_S: f64 = 343.0;
/// Positive windows per batch.
pub const PAPER_POSITIVES_PER_BATCH: usize = 16;
/// Negative windows per batch.
pub const PAPER_NEGATIVES_PER_BATCH: usize = 16;

/// One input channel of the network, derived from the analytic signal.
///
/// Each channel is z-scored over the trailing normalisation context (see
/// [`crate::FeatureSeries`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Feature {
    /// The envelope `|z[n]|` of the analytic signal.
    Envelope,
    /// The carrier-removed, unwrapped phase `psi[n]` in radians:
    /// `psi[n] = psi[n-1] + wrap(phi[n] - phi[n-1] - 2 pi f_c / f_s)`, `psi[0] = 0`.
    PhaseDeviation,
    /// Not in the paper: the whole trailing context of the envelope, block-averaged down
    /// to `window` samples (blocks of `context / window` samples, oldest first), so that
    /// the network also sees the slow (10-20 Hz) ripple that a 0.01 s window cannot
    /// resolve. Z-scored over its own `window` values. Needs `context % window == 0`.
    ContextEnvelope,
    /// Not in the paper: the same block-averaged context for the phase deviation `psi`.
    /// Needs `context % window == 0`.
    ContextPhase,
    /// The real part of the analytic signal itself, `Re z[n]` (carrier included): the
    /// other reading of the paper's "windowed analytic signals". Always z-scored over
    /// the 0.3 s context, whose standard deviation is about the carrier's RMS, so the
    /// channel is carrier-relative by construction.
    AnalyticReal,
    /// The imaginary part, `Im z[n]`, normalised as [`Feature::AnalyticReal`].
    AnalyticImag,
    /// Not in the paper, and not from the sound: how near the arm's own nearest link
    /// is, `w(d) = (OWN_DECAY_M / (OWN_DECAY_M + d))^2` of its clearance `d` (m) from the
    /// sensorised link, which the robot knows from its joint state and its geometry
    /// (see [`crate::FeatureSeries::from_analytic_and_own`]). Block-averaged over the
    /// whole context as the context channels are, and not normalised (its level is
    /// the information). Needs `context % window == 0`.
    OwnProximity,
    /// Not in the paper: `w(d) cos(2 k d)` with `k = 2 pi carrier_hz /
    /// SPEED_OF_SOUND_M_S`, the in-phase shape of the standing wave that the own link
    /// forms at clearance `d` (an obstacle at `d` forms the same), so that the network
    /// can tell the own link's fringes from an obstacle's. Block-averaged and not
    /// normalised, as [`Feature::OwnProximity`].
    OwnFringeCos,
    /// Not in the paper: `w(d) sin(2 k d)`, the quadrature partner of
    /// [`Feature::OwnFringeCos`].
    OwnFringeSin,
}

/// Which raw signal a [`Feature`] is computed from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RawSignal {
    /// `|z|`.
    Envelope,
    /// The carrier-removed unwrapped phase.
    Phase,
    /// `Re z`.
    Real,
    /// `Im z`.
    Imag,
    /// `w(d)` of the own-link clearance (see [`Feature::OwnProximity`]).
    OwnProximity,
    /// `w(d) cos(2 k d)`.
    OwnCos,
    /// `w(d) sin(2 k d)`.
    OwnSin,
}

impl Feature {
    /// True for the channels whose raw samples are the envelope (`envelope`,
    /// `context_envelope`).
    pub fn is_envelope(self) -> bool {
        matches!(self, Self::Envelope | Self::ContextEnvelope)
    }

    /// The raw signal the channel is made of.
    pub fn raw(self) -> RawSignal {
        match self {
            Self::Envelope | Self::ContextEnvelope => RawSignal::Envelope,
            Self::PhaseDeviation | Self::ContextPhase => RawSignal::Phase,
            Self::AnalyticReal => RawSignal::Real,
            Self::AnalyticImag => RawSignal::Imag,
            Self::OwnProximity => RawSignal::OwnProximity,
            Self::OwnFringeCos => RawSignal::OwnCos,
            Self::OwnFringeSin => RawSignal::OwnSin,
        }
    }

    /// True for the channels made from the own-link clearance rather than the sound.
    pub fn is_own(self) -> bool {
        matches!(
            self,
            Self::OwnProximity | Self::OwnFringeCos | Self::OwnFringeSin
        )
    }

    /// True for the parts of `z` itself (always z-scored).
    pub fn is_analytic_part(self) -> bool {
        matches!(self, Self::AnalyticReal | Self::AnalyticImag)
    }

    /// True for the block-averaged whole-context channels.
    pub fn is_context(self) -> bool {
        matches!(self, Self::ContextEnvelope | Self::ContextPhase)
    }
}

/// How each channel is scaled over its trailing normalisation context
/// (see [`crate::FeatureSeries`] for the exact formulas).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Normalisation {
    /// The paper: subtract the context mean, divide by the context's standard deviation
    /// (+ `norm_eps`).
    ZScore,
    /// Not in the paper: subtract the context's least-squares polynomial trend of degree
    /// `detrend_order` (the slow pose-driven swing), then divide the envelope by
    /// `relative_unit` times the context's mean envelope (the carrier level) and the
    /// phase deviation by `relative_unit` radians. A ripple of relative depth `r` on
    /// the carrier then has amplitude `r / relative_unit` in every window, whatever the
    /// size of the pose trend, the coupling or the day's gain.
    CarrierRelative,
}

/// Which preset to start from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// The paper's network and optimiser settings.
    Paper,
    /// A narrow network (32 channels) with a larger learning rate for quick CPU runs.
    Fast,
}

impl Preset {
    /// The network configuration of this preset.
    pub fn cnn(self) -> CnnConfig {
        match self {
            Self::Paper => CnnConfig::paper(),
            Self::Fast => CnnConfig::fast(),
        }
    }

    /// The training configuration of this preset.
    pub fn train(self) -> TrainConfig {
        match self {
            Self::Paper => TrainConfig::paper(),
            Self::Fast => TrainConfig::fast(),
        }
    }
}

impl std::str::FromStr for Preset {
    type Err = NnError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "paper" => Ok(Self::Paper),
            "fast" => Ok(Self::Fast),
            _ => Err(NnError::invalid(
                "preset",
                f64::NAN,
                format!("unknown preset {s:?} (expected \"paper\" or \"fast\")"),
            )),
        }
    }
}

/// The network and its input features.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CnnConfig {
    /// Sample rate of the analytic signal, Hz (96 000).
    pub sample_rate_hz: f64,
    /// Excitation frequency removed from the phase, Hz (19 000). Use 0 when the
    /// analytic signal passed in is already baseband.
    pub carrier_hz: f64,
    /// The front end the network's input was made with (band-pass, analytic mode,
    /// latency alignment, warm-up), recorded in every checkpoint so that inference uses
    /// exactly the training front end. `None` (the default, and checkpoints written
    /// before it existed) means unknown: the runtime refuses to stream such a model.
    /// When set, its sample rate and carrier must equal `sample_rate_hz` and
    /// `carrier_hz`.
    pub front_end: Option<FrontEndConfig>,
    /// Input channels, in this order (envelope, phase deviation).
    pub features: Vec<Feature>,
    /// Window length in samples (960 = 0.01 s).
    pub window: usize,
    /// Normalisation context in samples (28 800 = 0.3 s), the trailing samples ending with
    /// the window's last sample; must be at least `window`.
    pub context: usize,
    /// Added to the context standard deviation (z-score) or to the divisor
    /// (carrier-relative) before dividing, in the channel's units.
    pub norm_eps: f64,
    /// How windows are scaled over their context (paper: `z_score`).
    pub normalisation: Normalisation,
    /// `carrier_relative` only: degree (0, 1 or 2) of the least-squares polynomial
    /// trend fitted to the whole context and subtracted (2).
    pub detrend_order: usize,
    /// `carrier_relative` only: the relative envelope change (fraction of the carrier
    /// level; for the phase, radians) that maps to 1.0 (1e-3).
    pub relative_unit: f64,
    /// Not in the paper; `carrier_relative` with the own-link fringe pair
    /// ([`Feature::OwnFringeCos`], [`Feature::OwnFringeSin`]) among the features only:
    /// the detrend of every sound channel also fits the own link's standing wave (the
    /// pair's raw values over the context, two more least-squares regressors) and
    /// removes it, so what is left is the sound of everything but the arm's own link
    /// (false; absent from a config file when false).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub own_cancel: bool,
    /// Number of Conv1d + batch norm + ReLU blocks (7).
    pub layers: usize,
    /// Output channels of every convolution (256).
    pub channels: usize,
    /// Kernel length (7).
    pub kernel: usize,
    /// Stride of every convolution (2).
    pub stride: usize,
    /// Zero padding on each side (3).
    pub padding: usize,
    /// Batch-norm epsilon added to the variance (1e-5).
    pub bn_eps: f64,
    /// Batch-norm running-statistics momentum: `r = (1 - m) r + m batch` (0.1).
    pub bn_momentum: f64,
}

impl Default for CnnConfig {
    fn default() -> Self {
        Self {
            sample_rate_hz: f64::from(PAPER_SAMPLE_RATE_HZ),
            carrier_hz: PAPER_CARRIER_HZ,
            front_end: None,
            features: vec![Feature::Envelope, Feature::PhaseDeviation],
            window: PAPER_WINDOW,
            context: PAPER_CONTEXT,
            norm_eps: 1e-8,
            normalisation: Normalisation::ZScore,
            detrend_order: 2,
            relative_unit: 1e-3,
            own_cancel: false,
            layers: PAPER_LAYERS,
            channels: PAPER_CHANNELS,
            kernel: PAPER_KERNEL,
            stride: PAPER_STRIDE,
            padding: PAPER_PADDING,
            bn_eps: 1e-5,
            bn_momentum: 0.1,
        }
    }
}

impl CnnConfig {
    /// The paper's network (same as `Default`).
    pub fn paper() -> Self {
        Self::default()
    }

    /// A narrow 7-layer network with 32 channels for quick CPU runs.
    pub fn fast() -> Self {
        Self {
            channels: 32,
            ..Self::default()
        }
    }

    /// Number of input channels.
    pub fn in_channels(&self) -> usize {
        self.features.len()
    }

    /// True when an input channel is made from the own-link clearance
    /// ([`Feature::is_own`]): the network then needs it beside the sound.
    pub fn needs_own(&self) -> bool {
        self.features.iter().any(|f| f.is_own())
    }

    /// The wavenumber of the own-link fringe channels, `2 pi carrier_hz /
    /// SPEED_OF_SOUND_M_S`, rad/m.
    pub fn own_wavenumber(&self) -> f64 {
        std::f64::consts::TAU * self.carrier_hz / SPEED_OF_SOUND_M_S
    }

    /// Output length of every convolution, first to last:
    /// `L_out = (L_in + 2 padding - kernel) / stride + 1` (integer division).
    ///
    /// # Errors
    /// [`NnError::LayerTooShort`] when a layer's input is shorter than the padded kernel.
    pub fn layer_lengths(&self) -> Result<Vec<usize>> {
        let mut out = Vec::with_capacity(self.layers);
        let mut len = self.window;
        for layer in 1..=self.layers {
            let padded = len + 2 * self.padding;
            if padded < self.kernel || self.stride == 0 {
                return Err(NnError::LayerTooShort {
                    layer,
                    input_len: len,
                    kernel: self.kernel,
                    stride: self.stride,
                    padding: self.padding,
                });
            }
            len = (padded - self.kernel) / self.stride + 1;
            out.push(len);
        }
        Ok(out)
    }

    /// Input width of the linear head: `channels * L_last`.
    ///
    /// # Errors
    /// As [`CnnConfig::layer_lengths`].
    pub fn head_inputs(&self) -> Result<usize> {
        let lens = self.layer_lengths()?;
        Ok(self.channels * lens.last().copied().unwrap_or(self.window))
    }

    /// Check every field.
    ///
    /// # Errors
    /// [`NnError::InvalidConfig`] or [`NnError::LayerTooShort`].
    pub fn validate(&self) -> Result<()> {
        validate_rate_and_carrier(self.sample_rate_hz, self.carrier_hz)?;
        if let Some(fe) = &self.front_end {
            fe.validate()
                .map_err(|e| NnError::invalid("front_end", f64::NAN, e.to_string()))?;
            if fe.sample_rate != self.sample_rate_hz {
                return Err(NnError::invalid(
                    "front_end.sample_rate",
                    fe.sample_rate,
                    format!("must equal sample_rate_hz = {}", self.sample_rate_hz),
                ));
            }
            if fe.carrier_hz != self.carrier_hz {
                return Err(NnError::invalid(
                    "front_end.carrier_hz",
                    fe.carrier_hz,
                    format!("must equal carrier_hz = {}", self.carrier_hz),
                ));
            }
        }
        if self.features.is_empty() {
            return Err(NnError::invalid(
                "features",
                0.0,
                "need at least one input feature",
            ));
        }
        for (i, f) in self.features.iter().enumerate() {
            if self.features[..i].contains(f) {
                return Err(NnError::invalid(
                    "features",
                    i as f64,
                    format!("duplicate feature {f:?}"),
                ));
            }
        }
        if self.window == 0 {
            return Err(NnError::invalid("window", 0.0, "must be >= 1"));
        }
        if self.context < self.window {
            return Err(NnError::invalid(
                "context",
                self.context as f64,
                format!("must be >= window ({})", self.window),
            ));
        }
        if self.own_cancel
            && !(self.normalisation == Normalisation::CarrierRelative
                && self.features.contains(&Feature::OwnFringeCos)
                && self.features.contains(&Feature::OwnFringeSin))
        {
            return Err(NnError::invalid(
                "own_cancel",
                1.0,
                "cancelling the own link's standing wave needs carrier_relative normalisation \
                 and the own_fringe_cos and own_fringe_sin features",
            ));
        }
        if self.features.iter().any(|f| f.is_context() || f.is_own())
            && !self.context.is_multiple_of(self.window)
        {
            return Err(NnError::invalid(
                "context",
                self.context as f64,
                format!(
                    "context and own-link channels need context to be a multiple of window ({})",
                    self.window
                ),
            ));
        }
        if !(self.norm_eps.is_finite() && self.norm_eps >= 0.0) {
            return Err(NnError::invalid(
                "norm_eps",
                self.norm_eps,
                "must be finite and >= 0",
            ));
        }
        if self.detrend_order > 2 {
            return Err(NnError::invalid(
                "detrend_order",
                self.detrend_order as f64,
                "must be 0, 1 or 2",
            ));
        }
        if self.context <= self.detrend_order {
            return Err(NnError::invalid(
                "context",
                self.context as f64,
                "must exceed detrend_order",
            ));
        }
        if !(self.relative_unit.is_finite() && self.relative_unit > 0.0) {
            return Err(NnError::invalid(
                "relative_unit",
                self.relative_unit,
                "must be finite and > 0",
            ));
        }
        if self.layers == 0 {
            return Err(NnError::invalid("layers", 0.0, "must be >= 1"));
        }
        if self.channels == 0 {
            return Err(NnError::invalid("channels", 0.0, "must be >= 1"));
        }
        if self.kernel == 0 {
            return Err(NnError::invalid("kernel", 0.0, "must be >= 1"));
        }
        if self.stride == 0 {
            return Err(NnError::invalid("stride", 0.0, "must be >= 1"));
        }
        if self.padding >= self.kernel {
            return Err(NnError::invalid(
                "padding",
                self.padding as f64,
                format!("must be < kernel ({})", self.kernel),
            ));
        }
        // sizes from a file are bounded before anything is allocated from them
        for (name, v, max) in [
            ("window", self.window, MAX_WINDOW),
            ("context", self.context, MAX_CONTEXT),
            ("layers", self.layers, MAX_LAYERS),
            ("channels", self.channels, MAX_CHANNELS),
            ("kernel", self.kernel, MAX_KERNEL),
            ("stride", self.stride, MAX_KERNEL),
        ] {
            if v > max {
                return Err(NnError::invalid(
                    name,
                    v as f64,
                    format!("must be at most {max}"),
                ));
            }
        }
        let (ch, k) = (self.channels as u64, self.kernel as u64);
        let first = self.in_channels() as u64 * k * ch;
        let rest = (self.layers as u64 - 1) * ch * k * ch;
        // the head is at most channels x window inputs, 2 outputs
        let head = 2 * ch * self.window as u64;
        let params = first + rest + 4 * ch * self.layers as u64 + head;
        if params > MAX_PARAMETERS {
            return Err(NnError::invalid(
                "channels",
                params as f64,
                format!(
                    "the network would have about {params} weights, more than {MAX_PARAMETERS}"
                ),
            ));
        }
        if !(self.bn_eps.is_finite() && self.bn_eps > 0.0) {
            return Err(NnError::invalid(
                "bn_eps",
                self.bn_eps,
                "must be finite and > 0",
            ));
        }
        if !(self.bn_momentum.is_finite() && self.bn_momentum > 0.0 && self.bn_momentum <= 1.0) {
            return Err(NnError::invalid(
                "bn_momentum",
                self.bn_momentum,
                "must be in (0, 1]",
            ));
        }
        self.layer_lengths()?;
        Ok(())
    }
}

/// Training settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Adam learning rate (paper: 1e-5).
    pub learning_rate: f64,
    /// Adam beta1 (0.9).
    pub beta1: f64,
    /// Adam beta2 (0.999).
    pub beta2: f64,
    /// Adam epsilon (1e-8).
    pub adam_eps: f64,
    /// Decoupled weight decay (0: plain Adam as in the paper).
    pub weight_decay: f64,
    /// Positive windows per batch (16).
    pub positives_per_batch: usize,
    /// Negative windows per batch (16).
    pub negatives_per_batch: usize,
    /// Optimiser steps per epoch.
    pub steps_per_epoch: usize,
    /// Upper bound on epochs.
    pub max_epochs: usize,
    /// Early stopping: stop after this many epochs without a validation-loss improvement
    /// larger than `min_delta`.
    pub patience: usize,
    /// Smallest validation-loss decrease that counts as an improvement.
    pub min_delta: f64,
    /// Seed of weight initialisation and batch sampling.
    pub seed: u64,
    /// Validation uses windows every `val_hop` samples of each validation sequence.
    pub val_hop: usize,
    /// At most this many validation windows (a seeded subsample if there are more).
    pub max_val_windows: usize,
    /// Show a progress bar (hidden anyway when stderr is not a terminal).
    pub progress: bool,
    /// Learning-rate schedule over the run (the paper: constant).
    pub lr_schedule: LrSchedule,
    /// Before every validation (and so before the best weights are kept), run this many
    /// training batches forward in training mode, without an update, so that the batch
    /// norm running statistics describe the current weights rather than an average over
    /// the last, already changed, steps. 0 (the paper, the default) skips it.
    pub bn_recalibration_batches: usize,
}

/// How the learning rate changes with the optimiser step `t` (1-based).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum LrSchedule {
    /// `learning_rate` at every step (the paper).
    #[default]
    Constant,
    /// Cosine decay over `T = max_epochs * steps_per_epoch` steps from `learning_rate`
    /// to `final_fraction * learning_rate`:
    /// `lr(t) = lr_min + (lr - lr_min) (1 + cos(pi min(t - 1, T) / T)) / 2`.
    Cosine {
        /// The last step's learning rate as a fraction of `learning_rate`, in `[0, 1]`.
        final_fraction: f64,
    },
}

impl LrSchedule {
    /// The learning rate of step `t` (1-based) for a base rate `lr` over `total` steps.
    pub fn rate(&self, lr: f64, t: usize, total: usize) -> f64 {
        match *self {
            Self::Constant => lr,
            Self::Cosine { final_fraction } => {
                let total = total.max(1) as f64;
                let done = (t.saturating_sub(1) as f64).min(total);
                let lr_min = lr * final_fraction;
                lr_min + (lr - lr_min) * 0.5 * (1.0 + (std::f64::consts::PI * done / total).cos())
            }
        }
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            learning_rate: PAPER_LEARNING_RATE,
            beta1: 0.9,
            beta2: 0.999,
            adam_eps: 1e-8,
            weight_decay: 0.0,
            positives_per_batch: PAPER_POSITIVES_PER_BATCH,
            negatives_per_batch: PAPER_NEGATIVES_PER_BATCH,
            steps_per_epoch: 500,
            max_epochs: 100,
            patience: 5,
            min_delta: 0.0,
            seed: 0,
            val_hop: PAPER_WINDOW,
            max_val_windows: 4096,
            progress: true,
            lr_schedule: LrSchedule::Constant,
            bn_recalibration_batches: 0,
        }
    }
}

impl TrainConfig {
    /// The paper's optimiser settings (same as `Default`).
    pub fn paper() -> Self {
        Self::default()
    }

    /// Settings for the [`CnnConfig::fast`] network: learning rate 1e-3, shorter epochs.
    pub fn fast() -> Self {
        Self {
            learning_rate: 1e-3,
            steps_per_epoch: 100,
            max_epochs: 30,
            patience: 4,
            max_val_windows: 2048,
            ..Self::default()
        }
    }

    /// Check every field.
    ///
    /// # Errors
    /// [`NnError::InvalidConfig`].
    pub fn validate(&self) -> Result<()> {
        let pos_finite = |name, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(NnError::invalid(name, v, "must be finite and > 0"))
            }
        };
        pos_finite("learning_rate", self.learning_rate)?;
        pos_finite("adam_eps", self.adam_eps)?;
        for (name, b) in [("beta1", self.beta1), ("beta2", self.beta2)] {
            if !(b.is_finite() && (0.0..1.0).contains(&b)) {
                return Err(NnError::invalid(name, b, "must be in [0, 1)"));
            }
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return Err(NnError::invalid(
                "weight_decay",
                self.weight_decay,
                "must be finite and >= 0",
            ));
        }
        if let LrSchedule::Cosine { final_fraction } = self.lr_schedule {
            if !(final_fraction.is_finite() && (0.0..=1.0).contains(&final_fraction)) {
                return Err(NnError::invalid(
                    "lr_schedule.final_fraction",
                    final_fraction,
                    "must be in [0, 1]",
                ));
            }
        }
        if !(self.min_delta.is_finite() && self.min_delta >= 0.0) {
            return Err(NnError::invalid(
                "min_delta",
                self.min_delta,
                "must be finite and >= 0",
            ));
        }
        for (name, v) in [
            ("positives_per_batch", self.positives_per_batch),
            ("negatives_per_batch", self.negatives_per_batch),
            ("steps_per_epoch", self.steps_per_epoch),
            ("max_epochs", self.max_epochs),
            ("val_hop", self.val_hop),
            ("max_val_windows", self.max_val_windows),
        ] {
            if v == 0 {
                return Err(NnError::invalid(name, 0.0, "must be >= 1"));
            }
        }
        Ok(())
    }
}

/// Checks the sample rate and carrier shared by the CNN and SVM feature configs:
/// `sample_rate_hz` finite and > 0, `carrier_hz` in `[0, sample_rate_hz / 2)`.
///
/// # Errors
/// [`NnError::InvalidConfig`] naming the offending field.
pub(crate) fn validate_rate_and_carrier(sample_rate_hz: f64, carrier_hz: f64) -> Result<()> {
    if !(sample_rate_hz.is_finite() && sample_rate_hz > 0.0) {
        return Err(NnError::invalid(
            "sample_rate_hz",
            sample_rate_hz,
            "must be finite and > 0",
        ));
    }
    if !(carrier_hz.is_finite() && carrier_hz >= 0.0 && carrier_hz < sample_rate_hz / 2.0) {
        return Err(NnError::invalid(
            "carrier_hz",
            carrier_hz,
            "must be in [0, sample_rate_hz / 2)",
        ));
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn paper_lengths_match_closed_form() {
        let c = CnnConfig::paper();
        c.validate().unwrap();
        assert_eq!(
            c.layer_lengths().unwrap(),
            vec![480, 240, 120, 60, 30, 15, 8]
        );
        assert_eq!(c.head_inputs().unwrap(), 256 * 8);
        assert_eq!(c.in_channels(), 2);
    }

    #[test]
    fn invalid_configs_are_typed_errors() {
        let too_deep = CnnConfig {
            window: 4,
            layers: 7,
            kernel: 7,
            padding: 0,
            ..CnnConfig::paper()
        };
        assert!(matches!(
            too_deep.validate(),
            Err(NnError::LayerTooShort { layer: 1, .. })
        ));
        let no_ch = CnnConfig {
            channels: 0,
            ..CnnConfig::paper()
        };
        assert!(matches!(
            no_ch.validate(),
            Err(NnError::InvalidConfig {
                name: "channels",
                ..
            })
        ));
        let ctx = CnnConfig {
            context: 10,
            ..CnnConfig::paper()
        };
        assert!(matches!(
            ctx.validate(),
            Err(NnError::InvalidConfig {
                name: "context",
                ..
            })
        ));
        let dup = CnnConfig {
            features: vec![Feature::Envelope, Feature::Envelope],
            ..CnnConfig::paper()
        };
        assert!(dup.validate().is_err());
        let lr = TrainConfig {
            learning_rate: f64::NAN,
            ..TrainConfig::paper()
        };
        assert!(lr.validate().is_err());
        assert_eq!(TrainConfig::paper().learning_rate, 1e-5);
    }

    #[test]
    fn serde_defaults_and_unknown_fields() {
        let c: CnnConfig = serde_json::from_str(r#"{"channels": 8}"#).unwrap();
        assert_eq!(
            c,
            CnnConfig {
                channels: 8,
                ..CnnConfig::paper()
            }
        );
        assert!(serde_json::from_str::<CnnConfig>(r#"{"chanels": 8}"#).is_err());
        assert_eq!("fast".parse::<Preset>().unwrap().cnn(), CnnConfig::fast());
    }
}
