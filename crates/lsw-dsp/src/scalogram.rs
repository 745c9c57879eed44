//! Continuous wavelet transform with a complex Morlet wavelet, computed through the FFT.
//!
//! The paper shows the proximity pattern of a moving arm as a scalogram of the
//! analytic signal (Fig. "wavelet"). [`Scalogram`] computes `|W(f, t)|` on
//! logarithmically spaced frequencies for a whole recording, typically the envelope
//! decimated to a few kHz with frequencies of 1-500 Hz.
//!
//! # Wavelet
//!
//! The complex Morlet wavelet of PyWavelets' `cmorB-C` family, with bandwidth `B`
//! ([`ScalogramConfig::bandwidth`]) and centre frequency `C`
//! ([`ScalogramConfig::center`], cycles per unit of wavelet time):
//!
//! ```text
//! ψ(t) = (π B)^(-1/2) exp(-t²/B) exp(2πi C t),      ψ̂(f) = exp(-π² B (f - C)²)
//! ```
//!
//! Row `r` analyses frequency `f_r` (hertz) at scale `a_r = C fs / f_r` samples
//! (pywt's `scale2frequency`: `f = C / (a · sampling_period)`). The frequencies are
//! `f_r = f_min (f_max / f_min)^(r / (n_freqs - 1))`, increasing with the row index.
//!
//! # Computation and normalisation
//!
//! The signal is zero-padded to `M ≥ N + pad` samples (`pad = ceil(max(8, 5√B) ·
//! a_max)`, so no circular wrap-around reaches the output; outside the signal it is
//! taken as zero, as pywt does), transformed once with a real FFT, and each row is one
//! inverse complex FFT of `X(ν) · G_r(ν)` (`ν` in cycles per sample), keeping the first
//! `N` samples. Both plans and all scratch are made by [`Scalogram::new`].
//!
//! [`Normalisation::Pywt`] (the default) reproduces
//! `pywt.cwt(x, scales, 'cmorB-C', sampling_period=1/fs)`. pywt convolves the signal
//! with the wavelet's running integral sampled at the scale and differentiates the
//! result, times `-√a`. That is, per output sample, `√a` times the integral of
//! `conj ψ` over one sample's width, so in the frequency domain
//!
//! ```text
//! G(ν) = √a · ψ̂(a ν) · sinc(ν) · exp(2πi ν s(a)),     sinc(ν) = sin(πν)/(πν)
//! ```
//!
//! The `√a` is pywt's L2 normalisation (a tone of amplitude `A` at the row's
//! frequency gives `|W| = A √a / 2`). `sinc(ν)` is the box of the one-sample
//! integration: it lowers rows near Nyquist, 10 % at `fs/4`. `s(a)` is the
//! sub-sample shift left by pywt's integer kernel length and centring
//! (`s = floor((L-2)/2) + 8a - L + 1.5` with
//! `L = min(ceil(16a + 1), ceil(2^p · a · Δ))`, `Δ = 16/(2^p - 1)` the step of pywt's
//! wavelet grid on `[-8, 8]` at precision `p`, default 12). This form and pywt agree to
//! a fraction of a percent wherever pywt resolves its own wavelet (see below and
//! `docs/dsp-analysis.md`).
//!
//! [`Normalisation::Amplitude`] uses `G(ν) = 2 ψ̂(a ν)`: a real sinusoid of amplitude
//! `A` at a row's frequency gives `|W| = A` away from the edges, on every row, which
//! reads more easily than pywt's `√a` growth toward low frequencies.
//!
//! # Where pywt is not a reference
//!
//! pywt samples its integrated wavelet on `2^p` points over `[-8, 8]`. For scales above
//! `2^p / 16` samples (256 at the default `p = 12`, i.e. below `C fs / 256`, 7.8 Hz for
//! `cmor1.5-1.0` at 2 kHz) consecutive samples of its kernel repeat and pywt's output
//! becomes a sparse, aliased sum; this transform stays smooth there. Wavelets whose
//! mean `ψ̂(0) = exp(-π² B C²)` is not negligible are not admissible (pywt then adds a
//! truncation step); the config requires `B C² ≥ 0.5` (mean below 0.8 %).
//!
//! # Edges
//!
//! Near both ends of the signal a row sees the zero padding: [`ScalogramMatrix::edge_samples`]
//! gives, per row, the `3σ` half-width `ceil(3 √(B/2) a)` of the wavelet's Gaussian
//! envelope, the usual cone of influence.
//!
//! # Example
//!
//! ```
//! use lsw_dsp::scalogram::{Normalisation, Scalogram, ScalogramConfig};
//!
//! let cfg = ScalogramConfig {
//!     sample_rate: 2000.0,
//!     f_min: 5.0,
//!     f_max: 400.0,
//!     n_freqs: 24,
//!     normalisation: Normalisation::Amplitude,
//!     ..Default::default()
//! };
//! // 2 s of a 50 Hz tone of amplitude 0.5
//! let x: Vec<f32> = (0..4000)
//!     .map(|n| 0.5 * (2.0 * std::f32::consts::PI * 50.0 * n as f32 / 2000.0).sin())
//!     .collect();
//! let mut cwt = Scalogram::new(&cfg, x.len())?;
//! let mut out = cwt.make_output();
//! cwt.process(&x, &mut out)?;
//! assert_eq!(out.shape(), (24, 4000));
//! let row = out.nearest_row(50.0);
//! assert!((out.row(row)[2000] - 0.5).abs() < 0.05);
//! # Ok::<(), lsw_dsp::DspError>(())
//! ```

use std::f64::consts::PI;
use std::sync::Arc;

use num_complex::Complex;
use realfft::{RealFftPlanner, RealToComplex};
use rustfft::{Fft, FftPlanner};
use serde::{Deserialize, Serialize};

use crate::error::{DspError, Result};
use lsw_core::{check_finite, check_len};

/// Default bandwidth `B` (pywt's `cmor1.5-1.0`).
pub const DEFAULT_BANDWIDTH: f64 = 1.5;
/// Default centre frequency `C` (pywt's `cmor1.5-1.0`).
pub const DEFAULT_CENTER: f64 = 1.0;
/// pywt's default `precision` of `cwt`.
pub const PYWT_DEFAULT_PRECISION: u32 = 12;
/// The largest FFT length [`Scalogram::new`] accepts (2^26 samples).
pub const MAX_FFT_LEN: usize = 1 << 26;
/// The most matrix cells (`n_freqs × n_samples`) [`Scalogram::new`] accepts (2^28, 1 GiB).
pub const MAX_CELLS: usize = 1 << 28;

/// How the coefficients are scaled and discretised; see the module docs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Normalisation {
    /// Exactly `pywt.cwt(x, scales, 'cmorB-C', sampling_period=1/fs,
    /// precision=p)`: pywt's sampled, integrated and differentiated wavelet, applied
    /// through the FFT.
    Pywt {
        /// pywt's `precision` (its wavelet grid has `2^precision` points); 4-20.
        precision: u32,
    },
    /// pywt's normalisation and time alignment on the exact (continuous) Morlet
    /// spectrum, `√a ψ̂(aν) sinc(ν) e^{2πiνs}`: the limit pywt approaches as its
    /// precision grows, smooth at every scale.
    PywtSmooth {
        /// The pywt precision whose time alignment `s` is reproduced; 4-20.
        precision: u32,
    },
    /// A real sinusoid of amplitude `A` at a row's frequency gives `|W| = A`.
    Amplitude,
}

impl Default for Normalisation {
    fn default() -> Self {
        Normalisation::Pywt {
            precision: PYWT_DEFAULT_PRECISION,
        }
    }
}

/// Parameters of the scalogram.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScalogramConfig {
    /// Sample rate of the analysed signal, samples per second; finite, `> 0`.
    pub sample_rate: f64,
    /// Lowest analysed frequency, hertz; `> 0`.
    pub f_min: f64,
    /// Highest analysed frequency, hertz; `f_min <= f_max <= sample_rate / 2`.
    pub f_max: f64,
    /// Number of rows (log-spaced frequencies); `>= 1` (1 row analyses `f_min`).
    pub n_freqs: usize,
    /// Morlet bandwidth `B` (pywt's `cmorB-C`), in wavelet time units²; `> 0`.
    pub bandwidth: f64,
    /// Morlet centre frequency `C`, cycles per wavelet time unit; `> 0`, `B C² >= 0.5`.
    pub center: f64,
    /// How the coefficients are scaled.
    pub normalisation: Normalisation,
}

impl Default for ScalogramConfig {
    /// The envelope decimated to 2 kHz, 1-500 Hz on 64 rows, `cmor1.5-1.0`, pywt scale.
    fn default() -> Self {
        Self {
            sample_rate: 2000.0,
            f_min: 1.0,
            f_max: 500.0,
            n_freqs: 64,
            bandwidth: DEFAULT_BANDWIDTH,
            center: DEFAULT_CENTER,
            normalisation: Normalisation::default(),
        }
    }
}

impl ScalogramConfig {
    /// Checks every field.
    ///
    /// # Errors
    /// [`DspError::InvalidParameter`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        let pos = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(DspError::invalid(name, v, "must be finite and positive"))
            }
        };
        pos("sample_rate", self.sample_rate)?;
        pos("f_min", self.f_min)?;
        pos("f_max", self.f_max)?;
        pos("bandwidth", self.bandwidth)?;
        pos("center", self.center)?;
        if self.f_max < self.f_min {
            return Err(DspError::invalid(
                "f_max",
                self.f_max,
                format!("must be at least f_min = {}", self.f_min),
            ));
        }
        if self.f_max > self.sample_rate / 2.0 {
            return Err(DspError::invalid(
                "f_max",
                self.f_max,
                format!("must not exceed Nyquist, {} Hz", self.sample_rate / 2.0),
            ));
        }
        if self.n_freqs == 0 {
            return Err(DspError::invalid("n_freqs", 0.0, "must be at least 1"));
        }
        let bc2 = self.bandwidth * self.center * self.center;
        if bc2 < 0.5 {
            return Err(DspError::invalid(
                "center",
                self.center,
                format!(
                    "bandwidth * center² = {bc2} < 0.5: the wavelet's mean exp(-π²BC²) is not \
                     negligible (not admissible)"
                ),
            ));
        }
        if let Normalisation::Pywt { precision } | Normalisation::PywtSmooth { precision } =
            self.normalisation
        {
            if !(4..=20).contains(&precision) {
                return Err(DspError::invalid(
                    "precision",
                    f64::from(precision),
                    "pywt precision must be in 4..=20",
                ));
            }
        }
        Ok(())
    }

    /// The row frequencies, hertz, log-spaced from `f_min` to `f_max`.
    pub fn frequencies_hz(&self) -> Vec<f64> {
        if self.n_freqs <= 1 {
            return vec![self.f_min; self.n_freqs];
        }
        let ratio = self.f_max / self.f_min;
        (0..self.n_freqs)
            .map(|r| {
                if r + 1 == self.n_freqs {
                    self.f_max
                } else {
                    self.f_min * ratio.powf(r as f64 / (self.n_freqs - 1) as f64)
                }
            })
            .collect()
    }

    /// The row scales in samples, `C · fs / f` (pywt's `scales` argument).
    pub fn scales(&self) -> Vec<f64> {
        self.frequencies_hz()
            .iter()
            .map(|f| self.center * self.sample_rate / f)
            .collect()
    }
}

/// A magnitude scalogram: one row per frequency (increasing), one column per sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScalogramMatrix {
    rows: usize,
    cols: usize,
    /// Row-major magnitudes.
    data: Vec<f32>,
    frequencies_hz: Vec<f64>,
    scales: Vec<f64>,
    sample_rate: f64,
    bandwidth: f64,
}

impl ScalogramMatrix {
    /// `(rows, cols)` = `(n_freqs, n_samples)`.
    pub fn shape(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }

    /// Number of rows (frequencies).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns (samples).
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Row `r` (`|W(f_r, t)|` for every sample). Panics if `r >= rows()`, like slice
    /// indexing.
    pub fn row(&self, r: usize) -> &[f32] {
        &self.data[r * self.cols..(r + 1) * self.cols]
    }

    /// The value at row `r`, column `c`, or `None` outside the matrix.
    pub fn get(&self, r: usize, c: usize) -> Option<f32> {
        (r < self.rows && c < self.cols).then(|| self.data[r * self.cols + c])
    }

    /// All values, row-major.
    pub fn as_slice(&self) -> &[f32] {
        &self.data
    }

    /// The row frequencies, hertz.
    pub fn frequencies_hz(&self) -> &[f64] {
        &self.frequencies_hz
    }

    /// The row scales, samples.
    pub fn scales(&self) -> &[f64] {
        &self.scales
    }

    /// The sample rate of the columns, samples per second.
    pub fn sample_rate(&self) -> f64 {
        self.sample_rate
    }

    /// The row whose frequency is closest to `frequency_hz` (log distance).
    pub fn nearest_row(&self, frequency_hz: f64) -> usize {
        let target = frequency_hz.max(f64::MIN_POSITIVE).ln();
        self.frequencies_hz
            .iter()
            .enumerate()
            .min_by(|a, b| {
                (a.1.ln() - target)
                    .abs()
                    .total_cmp(&(b.1.ln() - target).abs())
            })
            .map_or(0, |(i, _)| i)
    }

    /// Samples at each end of row `r` influenced by the zero padding:
    /// `ceil(3 √(B/2) a_r)`, the 3σ half-width of the wavelet's envelope.
    pub fn edge_samples(&self, r: usize) -> usize {
        self.scales.get(r).map_or(0, |a| {
            (3.0 * (self.bandwidth / 2.0).sqrt() * a).ceil() as usize
        })
    }

    /// The largest value of row `r` (0 for an empty row or `r` out of range).
    pub fn row_max(&self, r: usize) -> f32 {
        if r >= self.rows {
            return 0.0;
        }
        self.row(r).iter().fold(0.0f32, |m, &v| m.max(v))
    }
}

/// Per-row kernel parameters.
#[derive(Debug, Clone)]
enum Row {
    /// `gain · ψ̂(aν) · [sinc ν] · e^{2πiνs}` applied in the frequency domain.
    Smooth {
        scale: f64,
        gain: f64,
        shift: f64,
        use_sinc: bool,
    },
    /// pywt's quantised kernel: `L` taps read from the integrated wavelet at
    /// `j_i = floor(i / (a Δ))`, output offset `fd + 1`.
    Quantised {
        sqrt_a: f64,
        inv_a_step: f64,
        taps: usize,
        offset: usize,
    },
}

/// pywt's grid step `Δ` at `precision`, computed as numpy does
/// (`x = linspace(-8, 8, 2^p)`, `Δ = x[1] - x[0]`), and the number of grid points.
fn pywt_grid(precision: u32) -> (f64, usize) {
    let n = 1usize << precision;
    ((16.0 / (n - 1) as f64 + -8.0) - -8.0, n)
}

/// pywt's kernel length `L` at scale `a`: the `i < ceil(16a + 1)` whose grid index
/// `floor(i / (a Δ))` stays on the grid.
fn pywt_taps(a: f64, precision: u32) -> usize {
    let (step, n) = pywt_grid(precision);
    let len = (a * 16.0 + 1.0).ceil() as usize;
    let denom = a * step;
    // j = floor(i / (a Δ)) increases with i: count the leading j < n.
    if len == 0 || (((len - 1) as f64 / denom) as usize) < n {
        return len;
    }
    let (mut lo, mut hi) = (0usize, len - 1); // the first i with j >= n is in (lo, hi]
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if (mid as f64 / denom) as usize >= n {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

/// pywt's integrated, conjugated wavelet on its grid:
/// `conj(cumsum(ψ(x_j)) · Δ)`.
fn pywt_int_psi(bandwidth: f64, center: f64, precision: u32) -> Vec<Complex<f64>> {
    let (step, n) = pywt_grid(precision);
    let norm = 1.0 / (PI * bandwidth).sqrt();
    let lin = 16.0 / (n - 1) as f64;
    let mut acc = Complex::new(0.0, 0.0);
    (0..n)
        .map(|j| {
            let x = if j + 1 == n {
                8.0
            } else {
                j as f64 * lin - 8.0
            };
            let psi = Complex::from_polar(norm * (-x * x / bandwidth).exp(), 2.0 * PI * center * x);
            acc += psi;
            (acc * step).conj()
        })
        .collect()
}

/// A planned transform for signals of one length.
pub struct Scalogram {
    config: ScalogramConfig,
    n_samples: usize,
    fft_len: usize,
    rows: Vec<Row>,
    frequencies_hz: Vec<f64>,
    scales: Vec<f64>,
    forward: Arc<dyn RealToComplex<f64>>,
    inverse: Arc<dyn Fft<f64>>,
    /// Complex forward plan for pywt's quantised kernels (`None` otherwise).
    kernel_fft: Option<Arc<dyn Fft<f64>>>,
    /// pywt's integrated wavelet (empty unless [`Normalisation::Pywt`]).
    int_psi: Vec<Complex<f64>>,
    /// The full (two-sided) spectrum of the padded signal.
    full: Vec<Complex<f64>>,
    input: Vec<f64>,
    spectrum: Vec<Complex<f64>>,
    fwd_scratch: Vec<Complex<f64>>,
    work: Vec<Complex<f64>>,
    inv_scratch: Vec<Complex<f64>>,
}

impl std::fmt::Debug for Scalogram {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scalogram")
            .field("config", &self.config)
            .field("n_samples", &self.n_samples)
            .field("fft_len", &self.fft_len)
            .finish_non_exhaustive()
    }
}

/// The sub-sample shift `s` of pywt's kernel at scale `a` and precision `p`.
fn pywt_shift(a: f64, precision: u32) -> f64 {
    let l = pywt_taps(a, precision);
    let fd = (l.saturating_sub(2) / 2) as f64;
    fd + 8.0 * a - l as f64 + 1.5
}

/// The smallest `2^i 3^j 5^k >= n`.
fn fast_len(n: usize) -> usize {
    let mut best = n.next_power_of_two();
    let mut p5 = 1usize;
    while p5 < best {
        let mut p35 = p5;
        while p35 < best {
            let mut v = p35;
            while v < n {
                v *= 2;
            }
            best = best.min(v);
            p35 *= 3;
        }
        p5 *= 5;
    }
    best
}

impl Scalogram {
    /// Plans the transform of signals of `n_samples` samples.
    ///
    /// # Errors
    /// [`DspError::InvalidParameter`] for a bad config, when `f_min` is so low that
    /// the padded FFT would exceed [`MAX_FFT_LEN`], or when the matrix would exceed
    /// [`MAX_CELLS`]; [`DspError::TooShort`] for `n_samples == 0`.
    pub fn new(cfg: &ScalogramConfig, n_samples: usize) -> Result<Self> {
        cfg.validate()?;
        if n_samples == 0 {
            return Err(DspError::TooShort { needed: 1, got: 0 });
        }
        if cfg.n_freqs.saturating_mul(n_samples) > MAX_CELLS {
            return Err(DspError::invalid(
                "n_freqs",
                cfg.n_freqs as f64,
                format!(
                    "{} rows of {n_samples} samples exceed {MAX_CELLS} cells",
                    cfg.n_freqs
                ),
            ));
        }
        let frequencies_hz = cfg.frequencies_hz();
        let scales = cfg.scales();
        let a_max = scales.iter().cloned().fold(0.0f64, f64::max);
        // pywt's kernel spans 16 a taps; the smooth kernels ±max(8, 5√B) a samples
        let pad = match cfg.normalisation {
            Normalisation::Pywt { .. } => 16.0 * a_max + 2.0,
            _ => (8.0f64.max(5.0 * cfg.bandwidth.sqrt()) * a_max).ceil(),
        };
        let needed = n_samples as f64 + pad + 1.0;
        if needed > MAX_FFT_LEN as f64 {
            return Err(DspError::invalid(
                "f_min",
                cfg.f_min,
                format!("too low: the padded FFT would need {needed} samples (max {MAX_FFT_LEN})"),
            ));
        }
        let fft_len = fast_len(needed as usize);
        let rows: Vec<Row> = scales
            .iter()
            .map(|&a| match cfg.normalisation {
                Normalisation::Pywt { precision } => {
                    let taps = pywt_taps(a, precision);
                    Row::Quantised {
                        sqrt_a: a.sqrt(),
                        inv_a_step: 1.0 / (a * pywt_grid(precision).0),
                        taps,
                        offset: taps.saturating_sub(2) / 2 + 1,
                    }
                }
                Normalisation::PywtSmooth { precision } => Row::Smooth {
                    scale: a,
                    gain: a.sqrt(),
                    shift: pywt_shift(a, precision),
                    use_sinc: true,
                },
                Normalisation::Amplitude => Row::Smooth {
                    scale: a,
                    gain: 2.0,
                    shift: 0.0,
                    use_sinc: false,
                },
            })
            .collect();
        let mut planner = FftPlanner::<f64>::new();
        let forward = RealFftPlanner::<f64>::new().plan_fft_forward(fft_len);
        let inverse = planner.plan_fft_inverse(fft_len);
        let (kernel_fft, int_psi) = match cfg.normalisation {
            Normalisation::Pywt { precision } => (
                Some(planner.plan_fft_forward(fft_len)),
                pywt_int_psi(cfg.bandwidth, cfg.center, precision),
            ),
            _ => (None, Vec::new()),
        };
        let scratch_len = inverse.get_inplace_scratch_len().max(
            kernel_fft
                .as_ref()
                .map_or(0, |f| f.get_inplace_scratch_len()),
        );
        Ok(Self {
            config: cfg.clone(),
            n_samples,
            fft_len,
            rows,
            frequencies_hz,
            scales,
            input: forward.make_input_vec(),
            spectrum: forward.make_output_vec(),
            fwd_scratch: forward.make_scratch_vec(),
            work: vec![Complex::new(0.0, 0.0); fft_len],
            full: if kernel_fft.is_some() {
                vec![Complex::new(0.0, 0.0); fft_len]
            } else {
                Vec::new()
            },
            inv_scratch: vec![Complex::new(0.0, 0.0); scratch_len],
            forward,
            inverse,
            kernel_fft,
            int_psi,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ScalogramConfig {
        &self.config
    }

    /// The signal length this transform was planned for.
    pub fn n_samples(&self) -> usize {
        self.n_samples
    }

    /// The padded FFT length.
    pub fn fft_len(&self) -> usize {
        self.fft_len
    }

    /// A zeroed output matrix of the right shape.
    pub fn make_output(&self) -> ScalogramMatrix {
        ScalogramMatrix {
            rows: self.rows.len(),
            cols: self.n_samples,
            data: vec![0.0; self.rows.len() * self.n_samples],
            frequencies_hz: self.frequencies_hz.clone(),
            scales: self.scales.clone(),
            sample_rate: self.config.sample_rate,
            bandwidth: self.config.bandwidth,
        }
    }

    /// Computes the magnitude scalogram of `x` into `out`, without allocating.
    ///
    /// # Errors
    /// [`DspError::LengthMismatch`] when `x` is not `n_samples` long or `out` has the
    /// wrong shape (use [`make_output`](Self::make_output));
    /// [`DspError::NonFinite`] for NaN or infinite input.
    pub fn process(&mut self, x: &[f32], out: &mut ScalogramMatrix) -> Result<()> {
        check_len("x", self.n_samples, x.len())?;
        check_len("out", self.rows.len() * self.n_samples, out.data.len())?;
        check_len("out.cols", self.n_samples, out.cols)?;
        check_finite("x", x)?;
        let m = self.fft_len;
        for (d, &s) in self.input.iter_mut().zip(x) {
            *d = f64::from(s);
        }
        self.input[x.len()..].fill(0.0);
        self.forward
            .process_with_scratch(&mut self.input, &mut self.spectrum, &mut self.fwd_scratch)
            .map_err(|e| DspError::invalid("fft_len", m as f64, e.to_string()))?;
        let (b, c) = (self.config.bandwidth, self.config.center);
        // ψ̂ below 1e-13 is dropped: |a ν - C| > w.
        let w = (13.0 * std::f64::consts::LN_10).sqrt() / (PI * b.sqrt());
        let half = m / 2;
        if !self.full.is_empty() {
            for (k, v) in self.full.iter_mut().enumerate() {
                *v = if k <= half {
                    self.spectrum[k]
                } else {
                    self.spectrum[m - k].conj()
                };
            }
        }
        let n_samples = self.n_samples;
        for (r, row) in self.rows.iter().enumerate() {
            self.work.fill(Complex::new(0.0, 0.0));
            let (offset, gain) = match *row {
                Row::Smooth {
                    scale: a,
                    gain,
                    shift,
                    use_sinc,
                } => {
                    // bins k (ν = k/m) with ν in [(C - w)/a, (C + w)/a]; the full
                    // spectrum's bins are k = -(m-1)/2 ..= m/2
                    let lo =
                        ((((c - w) / a) * m as f64).floor() as i64).max(-(((m - 1) / 2) as i64));
                    let hi = ((((c + w) / a) * m as f64).ceil() as i64).min(half as i64);
                    for k in lo..=hi {
                        let nu = k as f64 / m as f64;
                        let mut g = gain * (-(PI * PI) * b * (a * nu - c).powi(2)).exp();
                        if use_sinc && k != 0 {
                            g *= (PI * nu).sin() / (PI * nu);
                        }
                        let (idx, xk) = if k >= 0 {
                            (k as usize, self.spectrum[k as usize])
                        } else {
                            ((m as i64 + k) as usize, self.spectrum[(-k) as usize].conj())
                        };
                        let phase = if shift != 0.0 {
                            Complex::from_polar(1.0, 2.0 * PI * nu * shift)
                        } else {
                            Complex::new(1.0, 0.0)
                        };
                        self.work[idx] = xk * phase * g;
                    }
                    (0usize, 1.0)
                }
                Row::Quantised {
                    sqrt_a,
                    inv_a_step,
                    taps,
                    offset,
                } => {
                    // hs[q] = int_psi[j(L-1-q)], d[q] = hs[q] - hs[q-1] for q = 0..=L,
                    // coef[n] = -√a (x * d)[n + offset]
                    let hs = |q: usize| -> Complex<f64> {
                        let i = taps - 1 - q;
                        self.int_psi[((i as f64 * inv_a_step) as usize).min(self.int_psi.len() - 1)]
                    };
                    let mut prev = Complex::new(0.0, 0.0);
                    for q in 0..taps {
                        let h = hs(q);
                        self.work[q] = h - prev;
                        prev = h;
                    }
                    self.work[taps] = -prev;
                    if let Some(fft) = &self.kernel_fft {
                        fft.process_with_scratch(&mut self.work, &mut self.inv_scratch);
                    }
                    for (wv, xv) in self.work.iter_mut().zip(&self.full) {
                        *wv *= xv;
                    }
                    (offset, -sqrt_a)
                }
            };
            self.inverse
                .process_with_scratch(&mut self.work, &mut self.inv_scratch);
            let scale = gain / m as f64;
            for (o, v) in out.data[r * n_samples..(r + 1) * n_samples]
                .iter_mut()
                .zip(&self.work[offset..offset + n_samples])
            {
                *o = (v.norm() * scale.abs()) as f32;
            }
        }
        Ok(())
    }

    /// Computes the magnitude scalogram of `x` into a new matrix.
    ///
    /// # Errors
    /// As for [`process`](Self::process).
    pub fn compute(&mut self, x: &[f32]) -> Result<ScalogramMatrix> {
        let mut out = self.make_output();
        self.process(x, &mut out)?;
        Ok(out)
    }
}

/// The magnitude scalogram of `x` in one call (plans a [`Scalogram`]).
///
/// # Errors
/// As for [`Scalogram::new`] and [`Scalogram::process`].
pub fn scalogram(x: &[f32], cfg: &ScalogramConfig) -> Result<ScalogramMatrix> {
    Scalogram::new(cfg, x.len())?.compute(x)
}
