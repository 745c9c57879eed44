//! Envelope and phase of the carrier: band-pass, analytic signal, magnitude and unwrapped
//! phase deviation in one streaming processor, plus a decimator.
//!
//! ```text
//! x ─► Bandpass (optional) ─► analytic signal (Block{L} or Stream) ─► |z|            ─► envelope
//!                                                                 └► unwrap(arg z − 2π fc n/fs) ─► phase
//! ```
//!
//! - `envelope[n] = |z[n]|` in the input's units (a carrier of amplitude `A` gives `A`);
//! - `phase[n]` is the unwrapped phase deviation from the nominal carrier in radians,
//!   `unwrap(arg z[n] − 2π·carrier_hz·k/fs)` with `k = n − latency` the index of the input
//!   sample it describes (see [`PhaseUnwrapper`]);
//! - output sample `n` describes input sample `n − latency_samples()` (`L − 1` in block
//!   mode, the FIR half length 32 in stream mode), and additionally lags by the
//!   band-pass's group delay at the carrier ([`EnvelopeExtractor::group_delay_samples`],
//!   39.86 samples for the default design), a fractional delay of the envelope.
//!
//! [`Decimator`] reduces the envelope or phase rate by an integer factor with a boxcar
//! (moving-average) anti-alias filter.

use num_complex::Complex32;
use serde::{Deserialize, Serialize};

use crate::analytic::PhaseUnwrapper;
use crate::bandpass::{BandpassConfig, DEFAULT_BANDWIDTH_HZ, DEFAULT_ORDER};
use crate::error::{DspError, Result};
use crate::frontend::{FrontEnd, FrontEndConfig};
use crate::PAPER_BLOCK_LEN;
use lsw_core::{check_finite, check_len};
use lsw_core::{PAPER_CARRIER_HZ, PAPER_SAMPLE_RATE_HZ};

/// `|z|` through `f64` (no overflow for any finite `f32` parts, fast `sqrt`).
#[inline]
fn magnitude_of(z: Complex32) -> f32 {
    let (re, im) = (f64::from(z.re), f64::from(z.im));
    (re * re + im * im).sqrt() as f32
}

/// Internal chunk size of [`EnvelopeExtractor::process`] (scratch buffers, no allocation).
const CHUNK: usize = 1024;

/// How the analytic signal is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum AnalyticMode {
    /// The paper's: FFT Hilbert on each block of `len` samples on its own
    /// ([`BlockAnalytic`](crate::analytic::BlockAnalytic)); latency `len − 1`.
    Block {
        /// Block length in samples (the paper: 300).
        len: usize,
    },
    /// Streaming FIR Hilbert transformer without block edges ([`StreamingAnalytic`](crate::analytic::StreamingAnalytic),
    /// default design); latency 32 samples.
    Stream,
}

impl Default for AnalyticMode {
    fn default() -> Self {
        AnalyticMode::Block {
            len: PAPER_BLOCK_LEN,
        }
    }
}

/// Parameters of the envelope extractor. `Default` = the paper's values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnvelopeConfig {
    /// Sample rate in samples per second (default 96 000).
    pub sample_rate: f64,
    /// Carrier frequency in Hz: band-pass centre and phase reference (default 19 000).
    pub carrier_hz: f64,
    /// Band-pass bandwidth in Hz (default 2 000, see [`BandpassConfig`]).
    pub bandwidth_hz: f64,
    /// Band-pass Butterworth prototype order (default 4).
    pub order: usize,
    /// Analytic-signal mode (default `Block { len: 300 }`, the paper's).
    pub mode: AnalyticMode,
    /// Whether to band-pass before the analytic signal (default true).
    pub bandpass: bool,
}

impl Default for EnvelopeConfig {
    fn default() -> Self {
        Self {
            sample_rate: f64::from(PAPER_SAMPLE_RATE_HZ),
            carrier_hz: PAPER_CARRIER_HZ,
            bandwidth_hz: DEFAULT_BANDWIDTH_HZ,
            order: DEFAULT_ORDER,
            mode: AnalyticMode::default(),
            bandpass: true,
        }
    }
}

impl EnvelopeConfig {
    /// The band-pass configuration this implies.
    pub fn bandpass_config(&self) -> BandpassConfig {
        self.front_end_config().bandpass_config()
    }

    /// The equivalent front end: the same band-pass and analytic signal, with no latency
    /// alignment and no warm-up (output `n` describes input `n − latency`).
    pub fn front_end_config(&self) -> FrontEndConfig {
        FrontEndConfig {
            sample_rate: self.sample_rate,
            carrier_hz: self.carrier_hz,
            bandpass: self.bandpass,
            bandwidth_hz: self.bandwidth_hz,
            order: self.order,
            mode: self.mode,
            align_latency: false,
            warmup_s: 0.0,
        }
    }

    /// Checks every parameter.
    ///
    /// # Errors
    /// [`DspError::InvalidParameter`] for a bad sample rate, a carrier not inside
    /// `(0, fs/2)`, a block length of 0, or (with `bandpass`) a bad band-pass design
    /// (see [`BandpassConfig::validate`]).
    pub fn validate(&self) -> Result<()> {
        if !(self.sample_rate.is_finite() && self.sample_rate > 0.0) {
            return Err(DspError::invalid(
                "sample_rate",
                self.sample_rate,
                "must be positive and finite",
            ));
        }
        let nyq = self.sample_rate / 2.0;
        if !(self.carrier_hz.is_finite() && self.carrier_hz > 0.0 && self.carrier_hz < nyq) {
            return Err(DspError::invalid(
                "carrier_hz",
                self.carrier_hz,
                format!("must lie strictly between 0 and the Nyquist frequency {nyq} Hz"),
            ));
        }
        if let AnalyticMode::Block { len: 0 } = self.mode {
            return Err(DspError::invalid(
                "len",
                0.0,
                "block length must be at least 1",
            ));
        }
        if self.bandpass {
            self.bandpass_config().validate()?;
        }
        Ok(())
    }
}

/// Streaming envelope and phase extractor.
///
/// ```
/// use lsw_dsp::envelope::{AnalyticMode, EnvelopeConfig, EnvelopeExtractor};
/// let cfg = EnvelopeConfig { mode: AnalyticMode::Stream, ..Default::default() };
/// let mut ex = EnvelopeExtractor::new(&cfg)?;
/// let x: Vec<f32> = (0..9600)
///     .map(|n| 0.5 * (2.0 * std::f32::consts::PI * 19_000.0 * n as f32 / 96_000.0).cos())
///     .collect();
/// let (mut env, mut ph) = (vec![0.0; x.len()], vec![0.0; x.len()]);
/// ex.process(&x, &mut env, &mut ph)?;
/// assert!((env[9000] - 0.5).abs() < 5e-4);
/// # Ok::<(), lsw_dsp::DspError>(())
/// ```
#[derive(Debug)]
pub struct EnvelopeExtractor {
    config: EnvelopeConfig,
    /// Band-pass and analytic signal, unaligned and without warm-up.
    front: FrontEnd,
    unwrapper: PhaseUnwrapper,
    z: Vec<Complex32>,
    ph: Vec<f64>,
    emitted: u64,
}

impl EnvelopeExtractor {
    /// Builds the chain.
    ///
    /// # Errors
    /// Whatever [`EnvelopeConfig::validate`] reports.
    pub fn new(config: &EnvelopeConfig) -> Result<Self> {
        config.validate()?;
        let front = FrontEnd::new(&config.front_end_config())?;
        let unwrapper = PhaseUnwrapper::new(config.carrier_hz, config.sample_rate)?;
        Ok(Self {
            config: config.clone(),
            front,
            unwrapper,
            z: vec![Complex32::default(); CHUNK],
            ph: vec![0.0; CHUNK],
            emitted: 0,
        })
    }

    /// The configuration it was built from.
    pub fn config(&self) -> &EnvelopeConfig {
        &self.config
    }

    /// Latency of the analytic stage in samples: output `n` describes input
    /// `n − latency_samples()` (the band-pass group delay comes on top).
    pub fn latency_samples(&self) -> usize {
        self.front.latency_samples()
    }

    /// Group delay of the band-pass at the carrier in samples (0 without band-pass).
    pub fn group_delay_samples(&self) -> f64 {
        self.front.group_delay_samples()
    }

    /// Processes a block of any length; `envelope` and `phase` must have the input's
    /// length. Any split of a signal into blocks gives the same output.
    ///
    /// # Errors
    /// [`DspError::LengthMismatch`] naming the wrong buffer, [`DspError::NonFinite`] for
    /// NaN or infinite input (nothing is processed then, state untouched).
    pub fn process(
        &mut self,
        input: &[f32],
        envelope: &mut [f32],
        phase: &mut [f32],
    ) -> Result<()> {
        check_len("envelope", input.len(), envelope.len())?;
        check_len("phase", input.len(), phase.len())?;
        check_finite("input", input)?;
        let latency = self.latency_samples() as u64;
        for ((x, e), p) in input
            .chunks(CHUNK)
            .zip(envelope.chunks_mut(CHUNK))
            .zip(phase.chunks_mut(CHUNK))
        {
            let n = x.len();
            let z = &mut self.z[..n];
            // unaligned and without warm-up: one output per input sample
            self.front.process(x, z)?;
            // Outputs before the latency describe no input sample: they are zero and
            // must not advance the phase reference.
            let skip = latency.saturating_sub(self.emitted).min(n as u64) as usize;
            for (zz, (ee, pp)) in z[..skip].iter().zip(e.iter_mut().zip(p.iter_mut())) {
                *ee = magnitude_of(*zz);
                *pp = 0.0;
            }
            let ph = &mut self.ph[skip..n];
            self.unwrapper.process(&z[skip..], ph)?;
            for ((zz, v), (ee, pp)) in z[skip..]
                .iter()
                .zip(ph.iter())
                .zip(e[skip..].iter_mut().zip(p[skip..].iter_mut()))
            {
                *ee = magnitude_of(*zz);
                *pp = *v as f32;
            }
            self.emitted += n as u64;
        }
        Ok(())
    }

    /// Back to the freshly constructed state.
    pub fn reset(&mut self) {
        self.front.reset();
        self.unwrapper.reset();
        self.emitted = 0;
    }
}

/// The result of [`extract`].
#[derive(Debug, Clone, PartialEq)]
pub struct Envelope {
    /// `|z|` per sample, same length as the input.
    pub envelope: Vec<f32>,
    /// Unwrapped phase deviation from the carrier in radians, per sample.
    pub phase: Vec<f32>,
    /// Sample `n` describes input sample `n − latency_samples` (analytic stage).
    pub latency_samples: usize,
    /// Band-pass group delay at the carrier in samples (0 without band-pass).
    pub group_delay_samples: f64,
}

/// Runs a fresh [`EnvelopeExtractor`] over the whole signal in one call (the streaming
/// path; the output is exactly what any block split would give).
///
/// # Errors
/// As [`EnvelopeExtractor::new`] and [`EnvelopeExtractor::process`].
pub fn extract(signal: &[f32], cfg: &EnvelopeConfig) -> Result<Envelope> {
    let mut ex = EnvelopeExtractor::new(cfg)?;
    let mut envelope = vec![0.0; signal.len()];
    let mut phase = vec![0.0; signal.len()];
    ex.process(signal, &mut envelope, &mut phase)?;
    Ok(Envelope {
        envelope,
        phase,
        latency_samples: ex.latency_samples(),
        group_delay_samples: ex.group_delay_samples(),
    })
}

/// Streaming decimator by an integer factor `D` with a boxcar anti-alias filter: output
/// `j` is the mean of inputs `jD .. (j+1)D` (sums in `f64`). Any split of the input gives
/// the same output.
#[derive(Debug, Clone, PartialEq)]
pub struct Decimator {
    factor: usize,
    sum: f64,
    count: usize,
}

impl Decimator {
    /// A decimator by `factor`.
    ///
    /// # Errors
    /// [`DspError::InvalidParameter`] if `factor` is 0.
    pub fn new(factor: usize) -> Result<Self> {
        if factor == 0 {
            return Err(DspError::invalid("factor", 0.0, "must be at least 1"));
        }
        Ok(Self {
            factor,
            sum: 0.0,
            count: 0,
        })
    }

    /// The decimation factor.
    pub fn factor(&self) -> usize {
        self.factor
    }

    /// How many outputs the next [`Decimator::process`] call with `input_len` samples
    /// produces (it depends on the samples already buffered).
    pub fn output_len(&self, input_len: usize) -> usize {
        (self.count + input_len) / self.factor
    }

    /// Decimates `input`; `output.len()` must equal [`Decimator::output_len`].
    ///
    /// # Errors
    /// [`DspError::LengthMismatch`] for a wrong output length, [`DspError::NonFinite`] for
    /// NaN or infinite input (state untouched).
    pub fn process(&mut self, input: &[f32], output: &mut [f32]) -> Result<()> {
        check_len("output", self.output_len(input.len()), output.len())?;
        check_finite("input", input)?;
        let mut j = 0;
        for x in input {
            self.sum += f64::from(*x);
            self.count += 1;
            if self.count == self.factor {
                output[j] = (self.sum / self.factor as f64) as f32;
                j += 1;
                self.sum = 0.0;
                self.count = 0;
            }
        }
        Ok(())
    }

    /// Clears the partial sum.
    pub fn reset(&mut self) {
        self.sum = 0.0;
        self.count = 0;
    }
}

/// Decimates a whole signal by `factor` (boxcar mean of each full group; a trailing
/// partial group is dropped).
///
/// # Errors
/// As [`Decimator::new`] and [`Decimator::process`].
pub fn decimate(signal: &[f32], factor: usize) -> Result<Vec<f32>> {
    let mut d = Decimator::new(factor)?;
    let mut out = vec![0.0; d.output_len(signal.len())];
    d.process(signal, &mut out)?;
    Ok(out)
}
