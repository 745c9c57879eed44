//! Network input features from the analytic signal, and their normalisation.
//!
//! The analytic signal `z[n] = a[n] e^{j phi[n]}` (from lsw-dsp) is passed in as its
//! envelope `a[n] >= 0` and its instantaneous phase `phi[n]` in radians (wrapped or
//! unwrapped: only differences are used). Two raw channels are formed, in the order the
//! config lists them (default: envelope, then phase deviation):
//!
//! * `Feature::Envelope`: `a[n]`.
//! * `Feature::PhaseDeviation`: the carrier-removed, unwrapped phase
//!   `psi[n] = psi[n-1] + wrap(phi[n] - phi[n-1] - 2 pi f_c / f_s)` with `psi[0] = 0`
//!   and `wrap` into `[-pi, pi)`. It is kept in f64 so long streams lose no precision.
//!
//! **Normalisation.** A window is the `W` samples ending at sample `e - 1` (exclusive end
//! `e`). Its context is the trailing `C` samples `[e - C, e)` (C = 28 800 = 0.3 s): causal,
//! the window is the last `W` samples of its context, so the batch and streaming paths
//! see exactly the same numbers. Each channel of the window is z-scored with the context's
//! mean and population standard deviation (two-pass, f64):
//! `x'[n] = (x[n] - mean) / (std + norm_eps)`.
//! A window needs `e >= C`: the first window of a recording ends at sample `C - 1`.
//!
//! Windows are laid out channel-major: `[c * W + i]` for channel `c`, sample `i`, and a
//! batch of `N` windows is `N * channels * W` values, i.e. the `[N, channels, W]` tensor.

use crate::config::{CnnConfig, Feature};
use crate::error::{check_finite, check_len, NnError, Result};

/// Removes the carrier from a stream of instantaneous phases and unwraps it.
#[derive(Debug, Clone, PartialEq)]
pub struct PhaseDemod {
    step: f64,
    prev: Option<f64>,
    psi: f64,
}

/// Wrap an angle into `[-pi, pi)`.
pub fn wrap_angle(x: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    x - two_pi * ((x + std::f64::consts::PI) / two_pi).floor()
}

impl PhaseDemod {
    /// A demodulator removing `carrier_hz` at `sample_rate_hz`.
    pub fn new(carrier_hz: f64, sample_rate_hz: f64) -> Self {
        Self {
            step: std::f64::consts::TAU * carrier_hz / sample_rate_hz,
            prev: None,
            psi: 0.0,
        }
    }

    /// Push one phase sample (radians), returning `psi[n]`.
    pub fn push(&mut self, phi: f64) -> f64 {
        if let Some(prev) = self.prev {
            self.psi += wrap_angle(phi - prev - self.step);
        }
        self.prev = Some(phi);
        self.psi
    }

    /// Forget the history (`psi` restarts at 0).
    pub fn reset(&mut self) {
        self.prev = None;
        self.psi = 0.0;
    }
}

/// Normalise one channel of one window into `out` (length `window`).
///
/// The context is `older ++ newer` (two parts so a ring buffer can pass its halves); the
/// window is its last `out.len()` values.
pub(crate) fn normalise_channel(older: &[f64], newer: &[f64], eps: f64, out: &mut [f32]) {
    let n = (older.len() + newer.len()) as f64;
    let sum: f64 = older.iter().chain(newer).sum();
    let mean = sum / n;
    let var: f64 = older
        .iter()
        .chain(newer)
        .map(|x| (x - mean) * (x - mean))
        .sum::<f64>()
        / n;
    let scale = 1.0 / (var.sqrt() + eps);
    let w = out.len();
    let skip = older.len() + newer.len() - w;
    for (o, x) in out.iter_mut().zip(older.iter().chain(newer).skip(skip)) {
        *o = ((x - mean) * scale) as f32;
    }
}

/// Block-average the context `older ++ newer` into `out.len()` values (blocks of
/// `len / out.len()` samples, oldest first) and z-score them.
pub(crate) fn context_channel(older: &[f64], newer: &[f64], eps: f64, out: &mut [f32]) {
    let w = out.len();
    let block = (older.len() + newer.len()) / w;
    let mut it = older.iter().chain(newer);
    let mut sum = 0.0;
    let mut sumsq = 0.0;
    for _ in 0..w {
        let mut acc = 0.0;
        for _ in 0..block {
            acc += it.next().copied().unwrap_or(0.0);
        }
        sum += acc / block as f64;
    }
    let n = w as f64;
    let mean = sum / n;
    // Second pass for the variance (two-pass, like `normalise_channel`).
    let mut it = older.iter().chain(newer);
    for _ in 0..w {
        let mut acc = 0.0;
        for _ in 0..block {
            acc += it.next().copied().unwrap_or(0.0);
        }
        let d = acc / block as f64 - mean;
        sumsq += d * d;
    }
    let var = sumsq / n;
    let scale = 1.0 / (var.sqrt() + eps);
    let mut it = older.iter().chain(newer);
    for o in out.iter_mut() {
        let mut acc = 0.0;
        for _ in 0..block {
            acc += it.next().copied().unwrap_or(0.0);
        }
        *o = ((acc / block as f64 - mean) * scale) as f32;
    }
}

/// The raw feature channels of one recording, ready for window extraction.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureSeries {
    channels: Vec<Vec<f64>>,
    len: usize,
}

impl FeatureSeries {
    /// Compute the raw channels of `cfg.features` from an envelope and phase.
    ///
    /// # Errors
    /// Length mismatch, non-finite input, or an invalid config.
    pub fn from_analytic(cfg: &CnnConfig, envelope: &[f32], phase: &[f32]) -> Result<Self> {
        cfg.validate()?;
        check_len("phase", envelope.len(), phase.len())?;
        check_finite("envelope", envelope)?;
        check_finite("phase", phase)?;
        let mut channels = Vec::with_capacity(cfg.features.len());
        for f in &cfg.features {
            let ch = match f {
                Feature::Envelope | Feature::ContextEnvelope => {
                    envelope.iter().map(|&a| f64::from(a)).collect()
                }
                Feature::PhaseDeviation => {
                    let mut d = PhaseDemod::new(cfg.carrier_hz, cfg.sample_rate_hz);
                    phase.iter().map(|&p| d.push(f64::from(p))).collect()
                }
            };
            channels.push(ch);
        }
        Ok(Self {
            channels,
            len: envelope.len(),
        })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Number of channels.
    pub fn n_channels(&self) -> usize {
        self.channels.len()
    }

    /// Raw channel `c` (envelope or `psi`, in input units).
    pub fn channel(&self, c: usize) -> Option<&[f64]> {
        self.channels.get(c).map(Vec::as_slice)
    }

    /// Write the normalised window with exclusive end `end` into `out`
    /// (`channels * window` values, channel-major).
    ///
    /// # Errors
    /// [`NnError::InvalidData`] when `end < context` or `end > len`; a length error for `out`.
    pub fn write_window(&self, cfg: &CnnConfig, end: usize, out: &mut [f32]) -> Result<()> {
        check_len("window buffer", self.channels.len() * cfg.window, out.len())?;
        if end < cfg.context || end > self.len {
            return Err(NnError::InvalidData {
                reason: format!(
                    "window end {end} needs {} <= end <= {} (full trailing context)",
                    cfg.context, self.len
                ),
            });
        }
        for ((ch, f), o) in self
            .channels
            .iter()
            .zip(&cfg.features)
            .zip(out.chunks_exact_mut(cfg.window))
        {
            let ctx = &ch[end - cfg.context..end];
            match f {
                Feature::ContextEnvelope => context_channel(ctx, &[], cfg.norm_eps, o),
                _ => normalise_channel(ctx, &[], cfg.norm_eps, o),
            }
        }
        Ok(())
    }

    /// Exclusive window ends `context, context + hop, ...` up to `len`.
    pub fn window_ends(&self, cfg: &CnnConfig, hop: usize) -> Vec<usize> {
        if hop == 0 || self.len < cfg.context {
            return Vec::new();
        }
        (cfg.context..=self.len).step_by(hop).collect()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn tiny() -> CnnConfig {
        CnnConfig {
            window: 8,
            context: 32,
            layers: 2,
            channels: 4,
            ..CnnConfig::paper()
        }
    }

    #[test]
    fn demod_recovers_phase_offset() {
        // phi[n] = w n + 0.3 sin(2 pi n / 50), wrapped; psi must be 0.3 sin(...) - 0.3 sin(0)
        let fs = 96_000.0;
        let fc = 19_000.0;
        let mut d = PhaseDemod::new(fc, fs);
        for n in 0..2000 {
            let dev = 0.3 * (std::f64::consts::TAU * n as f64 / 50.0).sin();
            let phi = wrap_angle(std::f64::consts::TAU * fc / fs * n as f64 + dev);
            let psi = d.push(phi);
            assert!((psi - dev).abs() < 1e-9, "n {n}: {psi} vs {dev}");
        }
    }

    #[test]
    fn window_is_zscored_over_trailing_context() {
        let cfg = tiny();
        let env: Vec<f32> = (0..100).map(|i| (i as f32 * 0.37).sin() + 2.0).collect();
        let ph = vec![0.0f32; 100];
        let s = FeatureSeries::from_analytic(
            &CnnConfig {
                carrier_hz: 0.0,
                ..cfg.clone()
            },
            &env,
            &ph,
        )
        .unwrap();
        let mut out = vec![0.0; 2 * 8];
        s.write_window(&cfg, 50, &mut out).unwrap();
        let ctx: Vec<f64> = env[18..50].iter().map(|&v| f64::from(v)).collect();
        let m = ctx.iter().sum::<f64>() / 32.0;
        let sd = (ctx.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 32.0).sqrt();
        for i in 0..8 {
            let want = (f64::from(env[42 + i]) - m) / (sd + cfg.norm_eps);
            assert!((f64::from(out[i]) - want).abs() < 1e-5);
        }
        // constant phase: zero after normalisation, not NaN
        assert!(out[8..].iter().all(|&v| v == 0.0));
        assert!(s.write_window(&cfg, 31, &mut out).is_err());
        assert!(s.write_window(&cfg, 101, &mut out).is_err());
        assert_eq!(
            s.window_ends(&cfg, 8),
            vec![32, 40, 48, 56, 64, 72, 80, 88, 96]
        );
    }

    #[test]
    fn context_channel_is_zscored_block_means() {
        let cfg = CnnConfig {
            features: vec![Feature::ContextEnvelope],
            ..tiny()
        };
        let env: Vec<f32> = (0..80).map(|i| ((i * i) % 17) as f32).collect();
        let s = FeatureSeries::from_analytic(&cfg, &env, &vec![0.0; 80]).unwrap();
        let mut out = vec![0.0; 8];
        s.write_window(&cfg, 70, &mut out).unwrap();
        // context [38, 70): 8 blocks of 4
        let means: Vec<f64> = (0..8)
            .map(|b| (0..4).map(|j| f64::from(env[38 + 4 * b + j])).sum::<f64>() / 4.0)
            .collect();
        let m = means.iter().sum::<f64>() / 8.0;
        let sd = (means.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 8.0).sqrt();
        for (o, x) in out.iter().zip(&means) {
            assert!((f64::from(*o) - (x - m) / (sd + cfg.norm_eps)).abs() < 1e-5);
        }
        assert!(CnnConfig { context: 33, ..cfg }.validate().is_err());
    }

    #[test]
    fn bad_input_is_rejected() {
        let cfg = tiny();
        assert!(FeatureSeries::from_analytic(&cfg, &[1.0, 2.0], &[0.0]).is_err());
        assert!(matches!(
            FeatureSeries::from_analytic(&cfg, &[1.0, f32::NAN], &[0.0, 0.0]),
            Err(NnError::NonFinite { index: 1, .. })
        ));
    }
}
