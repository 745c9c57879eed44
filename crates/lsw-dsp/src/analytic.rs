//! The analytic signal: per-block FFT Hilbert transform (as in the paper) and a streaming form without block-edge artefacts; envelope and phase.
//!
//! The analytic signal of a real signal `x` is `z = x + j·H{x}`, `H` the Hilbert
//! transform (`H{cos} = sin`). Its magnitude `|z|` is the envelope, its argument the
//! instantaneous phase. Two ways to compute it:
//!
//! - [`BlockAnalytic`] (the paper's): each block of `L` samples (default
//!   [`PAPER_BLOCK_LEN`](crate::PAPER_BLOCK_LEN) = 300) is transformed on its own through
//!   the FFT, exactly as `scipy.signal.hilbert` applied per block: spectrum `X = FFT(x)`,
//!   weights 1 at bin 0, 2 at bins `1..⌈L/2⌉`, 1 at bin `L/2` when `L` is even, 0 above;
//!   inverse FFT scaled by `1/L`. The forward FFT is real-to-complex (`realfft`, bins
//!   `0..=L/2`), the inverse complex (`rustfft`), both planned once. The real part is the
//!   input itself (copied, so equal bit for bit), the imaginary part the Hilbert transform.
//!   Each block is treated as one period of a periodic signal, so the envelope shows
//!   artefacts at block edges when the carrier does not fit a whole number of periods in
//!   the block (a few per cent at 19 kHz, L = 300).
//! - [`StreamingAnalytic`]: a linear-phase FIR Hilbert transformer (type III, `2M+1`
//!   taps, ideal taps `2/(πk)` for odd `k`, Kaiser window `β`), run sample by sample.
//!   `z[n] = x[n−M] + j·(h∗x)[n]`: the real part is the input delayed by exactly
//!   `M` samples (the latency, default 32 samples = 0.33 ms at 96 kHz); there are no
//!   block edges. With the default `M = 32`, `β = 12` the gain of the Hilbert branch is
//!   within 1e-6 of 1 over 17–21 kHz, within 3e-6 over 6–42 kHz (f32 taps) and within
//!   1e-3 over 4.85–43.15 kHz, so after the band-pass the envelope error is far below 0.1 %.
//!
//! [`PhaseUnwrapper`] turns analytic samples into an unwrapped phase, optionally relative
//! to a nominal carrier, keeping its state across calls.
//!
//! All streaming processors give bit-identical output for any split of the input into
//! blocks, never allocate in `process`, and report non-finite input as
//! [`DspError::NonFinite`].

use std::sync::Arc;

use num_complex::Complex32;
use realfft::{RealFftPlanner, RealToComplex};
use rustfft::{Fft, FftPlanner};
use serde::{Deserialize, Serialize};

use crate::error::{DspError, Result};
use lsw_core::{check_finite, check_len};

/// Default half length `M` of the streaming FIR Hilbert transformer (latency in samples).
pub const DEFAULT_HILBERT_HALF_LEN: usize = 32;
/// Default Kaiser window parameter of the streaming FIR Hilbert transformer.
pub const DEFAULT_HILBERT_KAISER_BETA: f64 = 12.0;
/// Largest accepted half length of the streaming FIR Hilbert transformer.
pub const MAX_HILBERT_HALF_LEN: usize = 4096;

fn fft_error(e: impl std::fmt::Display) -> DspError {
    // Buffers are sized by construction; an FFT error would be a bug, reported not panicked.
    DspError::invalid("fft", 0.0, format!("FFT buffer error: {e}"))
}

/// Per-block analytic signal through the FFT, as `scipy.signal.hilbert` on each block.
///
/// ```
/// use lsw_dsp::analytic::BlockAnalytic;
/// use lsw_dsp::Complex32;
/// let mut h = BlockAnalytic::new(8)?;
/// // cos over a whole number of periods: its analytic signal is exp(j·θ)
/// let x: Vec<f32> = (0..8).map(|n| (std::f32::consts::PI * n as f32 / 2.0).cos()).collect();
/// let mut z = vec![Complex32::default(); 8];
/// h.process_block(&x, &mut z)?;
/// assert!(z.iter().all(|c| (c.norm() - 1.0).abs() < 1e-5));
/// # Ok::<(), lsw_dsp::DspError>(())
/// ```
pub struct BlockAnalytic {
    len: usize,
    r2c: Arc<dyn RealToComplex<f32>>,
    c2c: Arc<dyn Fft<f32>>,
    work_in: Vec<f32>,
    spectrum: Vec<Complex32>,
    work_c: Vec<Complex32>,
    scratch_r: Vec<Complex32>,
    scratch_c: Vec<Complex32>,
    // streaming state
    pending: Vec<f32>,
    ready: Vec<Complex32>,
    pos: usize,
}

impl std::fmt::Debug for BlockAnalytic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BlockAnalytic")
            .field("len", &self.len)
            .field("pos", &self.pos)
            .finish_non_exhaustive()
    }
}

impl BlockAnalytic {
    /// Plans the FFTs for blocks of `len` samples.
    ///
    /// # Errors
    /// [`DspError::InvalidParameter`] if `len` is 0.
    pub fn new(len: usize) -> Result<Self> {
        if len == 0 {
            return Err(DspError::invalid(
                "len",
                0.0,
                "block length must be at least 1",
            ));
        }
        let r2c = RealFftPlanner::<f32>::new().plan_fft_forward(len);
        let c2c = FftPlanner::<f32>::new().plan_fft_inverse(len);
        let scratch_r = r2c.make_scratch_vec();
        let scratch_c = vec![Complex32::default(); c2c.get_inplace_scratch_len()];
        Ok(Self {
            len,
            work_in: r2c.make_input_vec(),
            spectrum: r2c.make_output_vec(),
            work_c: vec![Complex32::default(); len],
            r2c,
            c2c,
            scratch_r,
            scratch_c,
            pending: vec![0.0; len],
            ready: vec![Complex32::default(); len],
            pos: 0,
        })
    }

    /// A zeroed output buffer for `len` input samples.
    pub fn make_output_vec(&self, len: usize) -> Vec<Complex32> {
        vec![Complex32::default(); len]
    }

    /// The block length `L`.
    pub fn block_len(&self) -> usize {
        self.len
    }

    /// Latency of [`BlockAnalytic::process`] in samples, `L − 1`: output sample `n`
    /// describes input sample `n − (L − 1)`.
    pub fn latency_samples(&self) -> usize {
        self.len - 1
    }

    /// The analytic signal of one block of exactly `L` samples, on its own (no state).
    ///
    /// # Errors
    /// [`DspError::LengthMismatch`] unless both buffers have length `L`;
    /// [`DspError::NonFinite`] for NaN or infinite input.
    pub fn process_block(&mut self, input: &[f32], output: &mut [Complex32]) -> Result<()> {
        check_len("input", self.len, input.len())?;
        check_len("output", self.len, output.len())?;
        check_finite("input", input)?;
        self.transform(input, output)
    }

    fn transform(&mut self, input: &[f32], output: &mut [Complex32]) -> Result<()> {
        let n = self.len;
        self.work_in.copy_from_slice(input);
        self.r2c
            .process_with_scratch(&mut self.work_in, &mut self.spectrum, &mut self.scratch_r)
            .map_err(fft_error)?;
        let half = n.div_ceil(2); // bins 1..half get weight 2
        for (k, c) in self.work_c.iter_mut().enumerate() {
            *c = if k == 0 || (n.is_multiple_of(2) && k == n / 2) {
                self.spectrum[k]
            } else if k < half {
                self.spectrum[k] * 2.0
            } else {
                Complex32::default()
            };
        }
        self.c2c
            .process_with_scratch(&mut self.work_c, &mut self.scratch_c);
        let scale = 1.0 / n as f32;
        for ((o, c), x) in output.iter_mut().zip(&self.work_c).zip(input) {
            *o = Complex32::new(*x, c.im * scale);
        }
        Ok(())
    }

    /// Streaming form: collects samples into blocks of `L`, transforms each completed
    /// block on its own, and emits it sample by sample with a latency of `L − 1`
    /// samples (zeros before the first block is complete). Any split of the input gives
    /// the same output.
    ///
    /// # Errors
    /// [`DspError::LengthMismatch`] if the lengths differ; [`DspError::NonFinite`] for NaN
    /// or infinite input (state untouched).
    pub fn process(&mut self, input: &[f32], output: &mut [Complex32]) -> Result<()> {
        check_len("output", input.len(), output.len())?;
        check_finite("input", input)?;
        for (x, o) in input.iter().zip(output.iter_mut()) {
            self.pending[self.pos] = *x;
            if self.pos + 1 == self.len {
                let pending = std::mem::take(&mut self.pending);
                let mut ready = std::mem::take(&mut self.ready);
                let r = self.transform(&pending, &mut ready);
                self.pending = pending;
                self.ready = ready;
                r?;
                self.pos = 0;
                *o = self.ready[0];
            } else {
                self.pos += 1;
                *o = self.ready[self.pos];
            }
        }
        Ok(())
    }

    /// Clears the streaming state.
    pub fn reset(&mut self) {
        self.pending.iter_mut().for_each(|v| *v = 0.0);
        self.ready
            .iter_mut()
            .for_each(|v| *v = Complex32::default());
        self.pos = 0;
    }
}

/// The analytic signal of `signal`, block by block (blocks of `len` samples, the last
/// one possibly shorter, each transformed on its own), aligned with the input.
/// Offline convenience; it allocates.
///
/// # Errors
/// [`DspError::InvalidParameter`] for `len = 0`, [`DspError::NonFinite`] for NaN or
/// infinite input.
pub fn hilbert_blocks(signal: &[f32], len: usize) -> Result<Vec<Complex32>> {
    let mut full = BlockAnalytic::new(len)?;
    check_finite("signal", signal)?;
    let mut out = vec![Complex32::default(); signal.len()];
    let mut chunks = signal.chunks_exact(len);
    let mut outs = out.chunks_exact_mut(len);
    for (x, o) in (&mut chunks).zip(&mut outs) {
        full.transform(x, o)?;
    }
    let rest = chunks.remainder();
    if !rest.is_empty() {
        let mut tail = BlockAnalytic::new(rest.len())?;
        tail.transform(rest, outs.into_remainder())?;
    }
    Ok(out)
}

/// Parameters of the streaming FIR Hilbert transformer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StreamingAnalyticConfig {
    /// Half length `M` (taps `−M..=M`); the latency in samples (default 32).
    pub half_len: usize,
    /// Kaiser window parameter `β` (default 12).
    pub kaiser_beta: f64,
}

impl Default for StreamingAnalyticConfig {
    fn default() -> Self {
        Self {
            half_len: DEFAULT_HILBERT_HALF_LEN,
            kaiser_beta: DEFAULT_HILBERT_KAISER_BETA,
        }
    }
}

impl StreamingAnalyticConfig {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`DspError::InvalidParameter`] if `half_len` is 0 or above
    /// [`MAX_HILBERT_HALF_LEN`], or `kaiser_beta` is negative or not finite.
    pub fn validate(&self) -> Result<()> {
        if self.half_len == 0 || self.half_len > MAX_HILBERT_HALF_LEN {
            return Err(DspError::invalid(
                "half_len",
                self.half_len as f64,
                format!("must be between 1 and {MAX_HILBERT_HALF_LEN}"),
            ));
        }
        if !(self.kaiser_beta.is_finite() && self.kaiser_beta >= 0.0) {
            return Err(DspError::invalid(
                "kaiser_beta",
                self.kaiser_beta,
                "must be non-negative and finite",
            ));
        }
        Ok(())
    }
}

/// Modified Bessel function of the first kind, order 0 (power series).
fn bessel_i0(x: f64) -> f64 {
    let mut sum = 1.0;
    let mut term = 1.0;
    let q = x * x / 4.0;
    for k in 1..200 {
        term *= q / (k as f64 * k as f64);
        sum += term;
        if term < sum * 1e-17 {
            break;
        }
    }
    sum
}

/// Streaming analytic signal through a linear-phase FIR Hilbert transformer.
///
/// ```
/// use lsw_dsp::analytic::{StreamingAnalytic, StreamingAnalyticConfig};
/// use lsw_dsp::Complex32;
/// let mut h = StreamingAnalytic::new(&StreamingAnalyticConfig::default())?;
/// let x: Vec<f32> = (0..500).map(|n| (0.4 * std::f32::consts::PI * n as f32).cos()).collect();
/// let mut z = vec![Complex32::default(); x.len()];
/// h.process(&x, &mut z)?;
/// let m = h.latency_samples();
/// assert_eq!(z[400].re, x[400 - m]); // the real part is the delayed input
/// assert!((z[400].norm() - 1.0).abs() < 1e-4);
/// # Ok::<(), lsw_dsp::DspError>(())
/// ```
#[derive(Debug, Clone)]
pub struct StreamingAnalytic {
    config: StreamingAnalyticConfig,
    /// Taps `g_k` for odd `k = 1, 3, …` (`h[±k] = ±g_k`).
    taps: Vec<f32>,
    /// Dense coefficients over the window (oldest first): `g_k` at `M−k`, `−g_k` at
    /// `M+k`, zero elsewhere, padded with zeros to a multiple of [`LANES`].
    dense: Vec<f32>,
    /// History, written twice so the window is contiguous; length `W + padded`,
    /// `W = 2M+1`.
    hist: Vec<f32>,
    pos: usize,
}

/// Accumulator lanes of the FIR dot product (fixed summation order, vectorisable).
const LANES: usize = 8;

impl StreamingAnalytic {
    /// Designs the transformer.
    ///
    /// # Errors
    /// Whatever [`StreamingAnalyticConfig::validate`] reports.
    pub fn new(config: &StreamingAnalyticConfig) -> Result<Self> {
        config.validate()?;
        let m = config.half_len;
        let i0b = bessel_i0(config.kaiser_beta);
        let taps: Vec<f32> = (1..=m)
            .step_by(2)
            .map(|k| {
                let r = k as f64 / m as f64;
                let w = bessel_i0(config.kaiser_beta * (1.0 - r * r).max(0.0).sqrt()) / i0b;
                (2.0 / (std::f64::consts::PI * k as f64) * w) as f32
            })
            .collect();
        let w = 2 * m + 1;
        let padded = w.div_ceil(LANES) * LANES;
        let mut dense = vec![0.0f32; padded];
        for (i, g) in taps.iter().enumerate() {
            let k = 2 * i + 1;
            dense[m - k] = *g;
            dense[m + k] = -*g;
        }
        Ok(Self {
            config: config.clone(),
            taps,
            dense,
            hist: vec![0.0; w + padded],
            pos: 0,
        })
    }

    /// The configuration it was built from.
    pub fn config(&self) -> &StreamingAnalyticConfig {
        &self.config
    }

    /// A zeroed output buffer for `len` input samples.
    pub fn make_output_vec(&self, len: usize) -> Vec<Complex32> {
        vec![Complex32::default(); len]
    }

    /// Latency in samples, `M`: output sample `n` describes input sample `n − M`.
    pub fn latency_samples(&self) -> usize {
        self.config.half_len
    }

    /// Gain of the Hilbert branch at normalised frequency `f / fs` (ideally 1 for
    /// `0 < f < fs/2`); `|gain − 1|` bounds the relative envelope error.
    pub fn hilbert_gain(&self, fnorm: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI * fnorm;
        self.taps
            .iter()
            .enumerate()
            .map(|(i, g)| 2.0 * f64::from(*g) * (w * (2 * i + 1) as f64).sin())
            .sum()
    }

    /// Computes the analytic signal sample by sample, carrying the history across calls.
    ///
    /// # Errors
    /// [`DspError::LengthMismatch`] if the lengths differ; [`DspError::NonFinite`] for NaN
    /// or infinite input (state untouched).
    pub fn process(&mut self, input: &[f32], output: &mut [Complex32]) -> Result<()> {
        check_len("output", input.len(), output.len())?;
        check_finite("input", input)?;
        let m = self.config.half_len;
        let w = 2 * m + 1;
        let padded = self.dense.len();
        for (x, o) in input.iter().zip(output.iter_mut()) {
            self.hist[self.pos] = *x;
            self.hist[self.pos + w] = *x;
            // window: x[n-2M] .. x[n] (then zero-weighted padding)
            let win = &self.hist[self.pos + 1..self.pos + 1 + padded];
            let mut acc = [0.0f32; LANES];
            for (c, v) in self.dense.chunks_exact(LANES).zip(win.chunks_exact(LANES)) {
                for l in 0..LANES {
                    acc[l] += c[l] * v[l];
                }
            }
            let im =
                ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
            *o = Complex32::new(win[m], im);
            self.pos += 1;
            if self.pos == w {
                self.pos = 0;
            }
        }
        Ok(())
    }

    /// Clears the history.
    pub fn reset(&mut self) {
        self.hist.iter_mut().for_each(|v| *v = 0.0);
        self.pos = 0;
    }
}

/// Writes `|z|` of each analytic sample (the envelope, ≥ 0).
///
/// # Errors
/// [`DspError::LengthMismatch`] if the lengths differ.
pub fn magnitude(z: &[Complex32], out: &mut [f32]) -> Result<()> {
    check_len("out", z.len(), out.len())?;
    for (o, c) in out.iter_mut().zip(z) {
        *o = c.re.hypot(c.im);
    }
    Ok(())
}

/// Streaming phase unwrapper: `φ[n] = unwrap(arg z[n] − 2π f_ref n / fs)`.
///
/// With `reference_hz = 0` it is the plain unwrapped instantaneous phase (as
/// `numpy.unwrap(np.angle(z))`); with the carrier as reference it is the phase deviation
/// from the nominal carrier, which stays bounded for a steady carrier. The sample index
/// `n` counts from construction or [`PhaseUnwrapper::reset`]. Where `z = 0` the phase is
/// undefined and the previous value is held. Output in radians, `f64` (a raw phase
/// grows by 2π·19 000 rad per second).
#[derive(Debug, Clone, PartialEq)]
pub struct PhaseUnwrapper {
    cycles_per_sample: f64,
    index: u64,
    prev_wrapped: f64,
    value: f64,
    started: bool,
}

impl PhaseUnwrapper {
    /// A new unwrapper relative to `reference_hz` at `sample_rate`.
    ///
    /// # Errors
    /// [`DspError::InvalidParameter`] if the sample rate is not positive and finite or
    /// the reference is negative, not finite, or not below Nyquist.
    pub fn new(reference_hz: f64, sample_rate: f64) -> Result<Self> {
        if !(sample_rate.is_finite() && sample_rate > 0.0) {
            return Err(DspError::invalid(
                "sample_rate",
                sample_rate,
                "must be positive and finite",
            ));
        }
        if !(reference_hz.is_finite() && reference_hz >= 0.0 && reference_hz < sample_rate / 2.0) {
            return Err(DspError::invalid(
                "reference_hz",
                reference_hz,
                "must lie in [0, fs/2)",
            ));
        }
        Ok(Self {
            cycles_per_sample: reference_hz / sample_rate,
            index: 0,
            prev_wrapped: 0.0,
            value: 0.0,
            started: false,
        })
    }

    /// Unwraps the phase of `z` into `out`, carrying the state across calls.
    ///
    /// # Errors
    /// [`DspError::LengthMismatch`] if the lengths differ.
    pub fn process(&mut self, z: &[Complex32], out: &mut [f64]) -> Result<()> {
        check_len("out", z.len(), out.len())?;
        use std::f64::consts::{PI, TAU};
        for (o, c) in out.iter_mut().zip(z) {
            let reference = TAU * (self.index as f64 * self.cycles_per_sample).fract();
            self.index += 1;
            if c.re == 0.0 && c.im == 0.0 {
                *o = self.value;
                continue;
            }
            // f32 atan2 (error ~1e-7 rad) is several times faster than f64
            let a = f64::from(c.im.atan2(c.re)) - reference;
            let wrapped = a - TAU * ((a + PI) / TAU).floor();
            if self.started {
                let mut d = wrapped - self.prev_wrapped;
                d -= TAU * ((d + PI) / TAU).floor();
                self.value += d;
            } else {
                self.value = wrapped;
                self.started = true;
            }
            self.prev_wrapped = wrapped;
            *o = self.value;
        }
        Ok(())
    }

    /// Back to the freshly constructed state (sample index 0).
    pub fn reset(&mut self) {
        self.index = 0;
        self.prev_wrapped = 0.0;
        self.value = 0.0;
        self.started = false;
    }
}
