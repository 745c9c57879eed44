//! Spectral estimates: Welch PSD, transfer-function estimates from an excitation and a recording, and carrier selection.
//!
//! # Welch's method
//!
//! [`Welch`] follows `scipy.signal.welch` with its defaults apart from the segment
//! length: the signal is cut into segments of [`WelchConfig::segment_len`] samples that
//! overlap by [`WelchConfig::overlap`] samples (trailing samples that do not fill a
//! segment are dropped, as scipy does); each segment has its mean removed
//! (`detrend='constant'`), is multiplied by a periodic Hann window
//! `w[n] = 0.5 - 0.5 cos(2πn/N)` and transformed with an FFT of its own length. The
//! periodograms are averaged (`average='mean'`) and scaled to a one-sided power
//! spectral density (`scaling='density'`):
//!
//! ```text
//! P(f_k) = c_k / (fs Σ w²) · mean over segments of |X_k|²,   f_k = k fs / N,  k = 0..=N/2
//! c_k = 1 at DC and (N even) at Nyquist, 2 elsewhere
//! ```
//!
//! so the PSD is in (signal unit)²/Hz and its sum times `fs/N` is the signal's variance
//! (after the per-segment mean removal). The cross spectral density is the same with
//! `conj(X_k) Y_k` (scipy's `csd(x, y)` convention).
//!
//! # Transfer function
//!
//! [`transfer_function`] gives the H1 estimate `H(f) = Pxy(f) / Pxx(f)` of the path
//! from an excitation `x` (e.g. the paper's 0-48 kHz sweep) to a recording `y`, and the
//! magnitude-squared coherence `|Pxy|² / (Pxx Pyy)` (1 for a noiseless linear path,
//! lower where noise or non-linearity dominates; `scipy.signal.coherence`). Bins where
//! the excitation has no power get `H = 0` and coherence 0.
//!
//! # Carrier selection
//!
//! [`select_carrier`] picks, inside an allowed band (default [`DEFAULT_CARRIER_BAND`],
//! 15-25 kHz: above the robot's mechanical noise, below its 30 kHz electrical line, and
//! around the paper's 18-19 kHz sweet spot), the bin that maximises
//! `10 log10(response / noise)`, where `response` is a power quantity for the link
//! (`|H|²` from [`TransferEstimate::gain`], or the PSD of the recorded sweep) and
//! `noise` the PSD of a recording without excitation, both on the same frequency grid.
//! Ties go to the lowest frequency.

use std::sync::Arc;

use num_complex::Complex;
use realfft::{RealFftPlanner, RealToComplex};
use serde::{Deserialize, Serialize};

use crate::error::{DspError, Result};
use lsw_core::{check_finite, check_len};

/// Default segment length, 4096 samples (23.4 Hz bins at 96 kHz). scipy's default is
/// 256; the longer segment resolves the carrier band finely.
pub const DEFAULT_SEGMENT_LEN: usize = 4096;
/// The longest segment [`WelchConfig::validate`] accepts, 2^24 samples.
pub const MAX_SEGMENT_LEN: usize = 1 << 24;
/// The allowed carrier band of [`select_carrier`] by default, hertz: 15-25 kHz.
pub const DEFAULT_CARRIER_BAND: (f64, f64) = (15_000.0, 25_000.0);

/// Parameters of Welch's method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WelchConfig {
    /// Sample rate, samples per second; finite and `> 0`.
    pub sample_rate: f64,
    /// Samples per segment (also the FFT length); `2..=`[`MAX_SEGMENT_LEN`].
    pub segment_len: usize,
    /// Samples shared by consecutive segments; `< segment_len`. scipy's default is
    /// half the segment.
    pub overlap: usize,
}

impl Default for WelchConfig {
    fn default() -> Self {
        Self {
            sample_rate: f64::from(lsw_core::PAPER_SAMPLE_RATE_HZ),
            segment_len: DEFAULT_SEGMENT_LEN,
            overlap: DEFAULT_SEGMENT_LEN / 2,
        }
    }
}

impl WelchConfig {
    /// Checks every field.
    ///
    /// # Errors
    /// [`DspError::InvalidParameter`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        if !self.sample_rate.is_finite() || self.sample_rate <= 0.0 {
            return Err(DspError::invalid(
                "sample_rate",
                self.sample_rate,
                "must be finite and positive",
            ));
        }
        if !(2..=MAX_SEGMENT_LEN).contains(&self.segment_len) {
            return Err(DspError::invalid(
                "segment_len",
                self.segment_len as f64,
                format!("must be in 2..={MAX_SEGMENT_LEN}"),
            ));
        }
        if self.overlap >= self.segment_len {
            return Err(DspError::invalid(
                "overlap",
                self.overlap as f64,
                format!("must be less than segment_len = {}", self.segment_len),
            ));
        }
        Ok(())
    }

    /// The number of one-sided bins, `segment_len / 2 + 1`.
    pub fn n_bins(&self) -> usize {
        self.segment_len / 2 + 1
    }

    /// The bin spacing, hertz: `sample_rate / segment_len`.
    pub fn resolution_hz(&self) -> f64 {
        self.sample_rate / self.segment_len as f64
    }
}

/// A real, power-like spectrum on a frequency grid: a PSD in unit²/Hz, or `|H|²`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Spectrum {
    /// Bin frequencies, hertz, increasing.
    pub frequencies_hz: Vec<f64>,
    /// One value per bin.
    pub values: Vec<f64>,
}

impl Spectrum {
    /// The number of bins.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Whether there are no bins.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// The values in decibels, `10 log10(value)` (−∞ for 0).
    pub fn to_db(&self) -> Vec<f64> {
        self.values.iter().map(|v| 10.0 * v.log10()).collect()
    }

    /// The bin closest to `frequency_hz`, or `None` for an empty spectrum.
    pub fn nearest_bin(&self, frequency_hz: f64) -> Option<usize> {
        self.frequencies_hz
            .iter()
            .enumerate()
            .min_by(|a, b| {
                (a.1 - frequency_hz)
                    .abs()
                    .total_cmp(&(b.1 - frequency_hz).abs())
            })
            .map(|(i, _)| i)
    }
}

/// A complex cross spectral density.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CrossSpectrum {
    /// Bin frequencies, hertz.
    pub frequencies_hz: Vec<f64>,
    /// `Pxy` per bin, unit_x·unit_y/Hz, scipy's `csd(x, y)` convention.
    pub values: Vec<Complex<f64>>,
}

/// The H1 frequency-response estimate of a path, with the spectra behind it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransferEstimate {
    /// Bin frequencies, hertz.
    pub frequencies_hz: Vec<f64>,
    /// `H1 = Pxy / Pxx` per bin (0 where the excitation has no power).
    pub h: Vec<Complex<f64>>,
    /// Magnitude-squared coherence per bin, in `[0, 1]`.
    pub coherence: Vec<f64>,
    /// Excitation PSD.
    pub pxx: Vec<f64>,
    /// Recording PSD.
    pub pyy: Vec<f64>,
}

impl TransferEstimate {
    /// `|H|` per bin.
    pub fn magnitude(&self) -> Vec<f64> {
        self.h.iter().map(|h| h.norm()).collect()
    }

    /// `20 log10 |H|` per bin, decibels.
    pub fn magnitude_db(&self) -> Vec<f64> {
        self.h.iter().map(|h| 20.0 * h.norm().log10()).collect()
    }

    /// The power gain `|H|²` as a [`Spectrum`], the `response` of [`select_carrier`].
    pub fn gain(&self) -> Spectrum {
        Spectrum {
            frequencies_hz: self.frequencies_hz.clone(),
            values: self.h.iter().map(|h| h.norm_sqr()).collect(),
        }
    }
}

/// A planned Welch estimator: the FFT plan, window and scratch are made once.
pub struct Welch {
    config: WelchConfig,
    fft: Arc<dyn RealToComplex<f64>>,
    window: Vec<f64>,
    /// `1 / (fs Σ w²)`.
    scale: f64,
    seg_x: Vec<f64>,
    seg_y: Vec<f64>,
    spec_x: Vec<Complex<f64>>,
    spec_y: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
}

impl std::fmt::Debug for Welch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Welch")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl Welch {
    /// Plans the estimator.
    ///
    /// # Errors
    /// [`DspError::InvalidParameter`] for a bad config.
    pub fn new(cfg: &WelchConfig) -> Result<Self> {
        cfg.validate()?;
        let n = cfg.segment_len;
        let fft = RealFftPlanner::<f64>::new().plan_fft_forward(n);
        let window: Vec<f64> = (0..n)
            .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos())
            .collect();
        let sum_sq: f64 = window.iter().map(|w| w * w).sum();
        Ok(Self {
            config: cfg.clone(),
            scale: 1.0 / (cfg.sample_rate * sum_sq),
            window,
            seg_x: fft.make_input_vec(),
            seg_y: fft.make_input_vec(),
            spec_x: fft.make_output_vec(),
            spec_y: fft.make_output_vec(),
            scratch: fft.make_scratch_vec(),
            fft,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &WelchConfig {
        &self.config
    }

    /// The bin frequencies, hertz.
    pub fn frequencies_hz(&self) -> Vec<f64> {
        let df = self.config.resolution_hz();
        (0..self.config.n_bins()).map(|k| k as f64 * df).collect()
    }

    fn n_segments(&self, len: usize) -> Result<usize> {
        let n = self.config.segment_len;
        if len < n {
            return Err(DspError::TooShort {
                needed: n,
                got: len,
            });
        }
        Ok((len - n) / (n - self.config.overlap) + 1)
    }

    /// Windows segment `seg` of `x` into `buf` and transforms it into `spec`.
    fn segment(
        fft: &dyn RealToComplex<f64>,
        window: &[f64],
        x: &[f32],
        start: usize,
        buf: &mut [f64],
        spec: &mut [Complex<f64>],
        scratch: &mut [Complex<f64>],
    ) -> Result<()> {
        let n = window.len();
        let seg = &x[start..start + n];
        let mean = seg.iter().map(|&v| f64::from(v)).sum::<f64>() / n as f64;
        for ((b, &v), w) in buf.iter_mut().zip(seg).zip(window) {
            *b = (f64::from(v) - mean) * w;
        }
        fft.process_with_scratch(buf, spec, scratch)
            .map_err(|e| DspError::invalid("segment_len", n as f64, e.to_string()))
    }

    fn one_sided(&self, k: usize) -> f64 {
        let n = self.config.segment_len;
        if k == 0 || (n.is_multiple_of(2) && k == n / 2) {
            self.scale
        } else {
            2.0 * self.scale
        }
    }

    /// The one-sided PSD of `x`, unit²/Hz.
    ///
    /// # Errors
    /// [`DspError::TooShort`] when `x` is shorter than one segment;
    /// [`DspError::NonFinite`] for NaN or infinite input.
    pub fn psd(&mut self, x: &[f32]) -> Result<Spectrum> {
        check_finite("x", x)?;
        let segments = self.n_segments(x.len())?;
        let step = self.config.segment_len - self.config.overlap;
        let mut acc = vec![0.0f64; self.config.n_bins()];
        for s in 0..segments {
            Self::segment(
                self.fft.as_ref(),
                &self.window,
                x,
                s * step,
                &mut self.seg_x,
                &mut self.spec_x,
                &mut self.scratch,
            )?;
            for (a, c) in acc.iter_mut().zip(&self.spec_x) {
                *a += c.norm_sqr();
            }
        }
        for (k, a) in acc.iter_mut().enumerate() {
            *a *= self.one_sided(k) / segments as f64;
        }
        Ok(Spectrum {
            frequencies_hz: self.frequencies_hz(),
            values: acc,
        })
    }

    /// The one-sided PSDs of `x` and `y` and their cross spectral density
    /// `Pxy = conj(X) Y` (scipy's `csd(x, y)`), returned as `(pxx, pyy, pxy)`.
    ///
    /// # Errors
    /// [`DspError::LengthMismatch`] when `y` is not as long as `x`;
    /// [`DspError::TooShort`] and [`DspError::NonFinite`] as for [`psd`](Self::psd).
    pub fn cross(&mut self, x: &[f32], y: &[f32]) -> Result<(Spectrum, Spectrum, CrossSpectrum)> {
        check_len("y", x.len(), y.len())?;
        check_finite("x", x)?;
        check_finite("y", y)?;
        let segments = self.n_segments(x.len())?;
        let step = self.config.segment_len - self.config.overlap;
        let bins = self.config.n_bins();
        let (mut pxx, mut pyy) = (vec![0.0f64; bins], vec![0.0f64; bins]);
        let mut pxy = vec![Complex::new(0.0f64, 0.0); bins];
        for s in 0..segments {
            Self::segment(
                self.fft.as_ref(),
                &self.window,
                x,
                s * step,
                &mut self.seg_x,
                &mut self.spec_x,
                &mut self.scratch,
            )?;
            Self::segment(
                self.fft.as_ref(),
                &self.window,
                y,
                s * step,
                &mut self.seg_y,
                &mut self.spec_y,
                &mut self.scratch,
            )?;
            for k in 0..bins {
                let (a, b) = (self.spec_x[k], self.spec_y[k]);
                pxx[k] += a.norm_sqr();
                pyy[k] += b.norm_sqr();
                pxy[k] += a.conj() * b;
            }
        }
        for k in 0..bins {
            let c = self.one_sided(k) / segments as f64;
            pxx[k] *= c;
            pyy[k] *= c;
            pxy[k] *= c;
        }
        let f = self.frequencies_hz();
        Ok((
            Spectrum {
                frequencies_hz: f.clone(),
                values: pxx,
            },
            Spectrum {
                frequencies_hz: f.clone(),
                values: pyy,
            },
            CrossSpectrum {
                frequencies_hz: f,
                values: pxy,
            },
        ))
    }

    /// The H1 transfer-function estimate from `excitation` to `recording`.
    ///
    /// # Errors
    /// As for [`cross`](Self::cross).
    pub fn transfer_function(
        &mut self,
        excitation: &[f32],
        recording: &[f32],
    ) -> Result<TransferEstimate> {
        let (pxx, pyy, pxy) = self.cross(excitation, recording)?;
        let mut h = Vec::with_capacity(pxx.len());
        let mut coherence = Vec::with_capacity(pxx.len());
        for k in 0..pxx.len() {
            let (sx, sy, sxy) = (pxx.values[k], pyy.values[k], pxy.values[k]);
            if sx > 0.0 {
                h.push(sxy / sx);
            } else {
                h.push(Complex::new(0.0, 0.0));
            }
            let denom = sx * sy;
            coherence.push(if denom > 0.0 {
                (sxy.norm_sqr() / denom).min(1.0)
            } else {
                0.0
            });
        }
        Ok(TransferEstimate {
            frequencies_hz: pxx.frequencies_hz,
            h,
            coherence,
            pxx: pxx.values,
            pyy: pyy.values,
        })
    }
}

/// Welch PSD of `x` in one call (plans a [`Welch`] each time).
///
/// # Errors
/// As for [`WelchConfig::validate`] and [`Welch::psd`].
pub fn welch(x: &[f32], cfg: &WelchConfig) -> Result<Spectrum> {
    Welch::new(cfg)?.psd(x)
}

/// The H1 transfer-function estimate in one call (plans a [`Welch`] each time).
///
/// # Errors
/// As for [`WelchConfig::validate`] and [`Welch::cross`].
pub fn transfer_function(
    excitation: &[f32],
    recording: &[f32],
    cfg: &WelchConfig,
) -> Result<TransferEstimate> {
    Welch::new(cfg)?.transfer_function(excitation, recording)
}

/// The carrier [`select_carrier`] picked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CarrierChoice {
    /// The chosen frequency (a bin centre), hertz.
    pub frequency_hz: f64,
    /// The bin index in the spectra.
    pub bin: usize,
    /// `10 log10(response / noise)` at the chosen bin, decibels.
    pub response_to_noise_db: f64,
    /// The response value at the chosen bin.
    pub response: f64,
    /// The noise value at the chosen bin.
    pub noise: f64,
    /// The band searched, hertz.
    pub band_hz: (f64, f64),
    /// How many bins of the band were compared.
    pub bins_searched: usize,
}

/// Picks the frequency inside `band = (f_lo, f_hi)` (hertz, inclusive) that maximises
/// the response-to-noise ratio; see the module docs. Use [`DEFAULT_CARRIER_BAND`]
/// unless the rig says otherwise.
///
/// # Errors
/// - [`DspError::LengthMismatch`] when the spectra differ in length, or a spectrum's
///   frequencies and values differ in length;
/// - [`DspError::InvalidParameter`] named `noise` when the frequency grids differ or a
///   noise value in the band is not positive, named `response` for a negative value,
///   named `band` when the band is not finite, is inverted, or holds no bin (outside
///   the spectrum or narrower than a bin);
/// - [`DspError::NonFinite`] for a NaN or infinite value in the band.
pub fn select_carrier(
    response: &Spectrum,
    noise: &Spectrum,
    band: (f64, f64),
) -> Result<CarrierChoice> {
    let (f_lo, f_hi) = band;
    check_len(
        "response.values",
        response.frequencies_hz.len(),
        response.values.len(),
    )?;
    check_len(
        "noise.values",
        noise.frequencies_hz.len(),
        noise.values.len(),
    )?;
    check_len("noise", response.len(), noise.len())?;
    if !f_lo.is_finite() || !f_hi.is_finite() || f_lo < 0.0 {
        return Err(DspError::invalid(
            "band",
            f_lo,
            "band edges must be finite and non-negative",
        ));
    }
    if f_hi <= f_lo {
        return Err(DspError::invalid(
            "band",
            f_hi,
            format!("upper edge must exceed the lower edge {f_lo} Hz"),
        ));
    }
    for (k, (a, b)) in response
        .frequencies_hz
        .iter()
        .zip(&noise.frequencies_hz)
        .enumerate()
    {
        if (a - b).abs() > 1e-9 * a.abs().max(b.abs()).max(1.0) {
            return Err(DspError::invalid(
                "noise",
                *b,
                format!("frequency grid differs from the response's at bin {k} ({a} Hz)"),
            ));
        }
    }
    let mut best: Option<(usize, f64)> = None;
    let mut searched = 0usize;
    for (k, &f) in response.frequencies_hz.iter().enumerate() {
        if !(f_lo..=f_hi).contains(&f) {
            continue;
        }
        let (r, n) = (response.values[k], noise.values[k]);
        for v in [r, n] {
            if !v.is_finite() {
                return Err(DspError::NonFinite {
                    index: k,
                    value: v as f32,
                });
            }
        }
        if r < 0.0 {
            return Err(DspError::invalid(
                "response",
                r,
                "power values must be >= 0",
            ));
        }
        if n <= 0.0 {
            return Err(DspError::invalid("noise", n, "power values must be > 0"));
        }
        searched += 1;
        let db = 10.0 * (r / n).log10();
        if best.is_none_or(|(_, b)| db > b) {
            best = Some((k, db));
        }
    }
    let Some((bin, db)) = best else {
        let (lo, hi) = match (
            response.frequencies_hz.first(),
            response.frequencies_hz.last(),
        ) {
            (Some(a), Some(b)) => (*a, *b),
            _ => (f64::NAN, f64::NAN),
        };
        return Err(DspError::invalid(
            "band",
            f_lo,
            format!("no bin in {f_lo}-{f_hi} Hz (spectrum covers {lo}-{hi} Hz)"),
        ));
    };
    Ok(CarrierChoice {
        frequency_hz: response.frequencies_hz[bin],
        bin,
        response_to_noise_db: db,
        response: response.values[bin],
        noise: noise.values[bin],
        band_hz: band,
        bins_searched: searched,
    })
}
