//! The front end: raw recorder samples in, the carrier's analytic signal out, aligned to
//! the recorder's clock. It is the one way samples become classifier input: training,
//! evaluation and the live pipeline all build a [`FrontEnd`] from the same
//! [`FrontEndConfig`], and a CNN checkpoint records the config it was trained with.
//!
//! ```text
//! x[n] ─► Bandpass (optional) ─► analytic signal (Stream or Block{L}) ─► drop latency ─► drop warm-up ─► z[k]
//! ```
//!
//! # Time base
//!
//! Output sample `k` (counted from construction or [`FrontEnd::reset`]) describes input
//! sample `k + origin_samples()`: with `align_latency` the analytic stage's latency
//! ([`FrontEnd::latency_samples`]) is dropped, so `origin = warmup`; without it
//! `origin = warmup − latency` (the output lags). The band-pass's group delay at the
//! carrier ([`FrontEnd::group_delay_samples`], about 40 samples = 0.4 ms for the default
//! design) is a fractional delay of the envelope and is not compensated.
//!
//! The first `warmup_s` seconds of output are dropped: they hold the band-pass start-up
//! transient (about 3 ms to settle below 1e-3 of the carrier), which must not reach a
//! classifier's 0.3 s normalisation context.
//!
//! # Phase convention
//!
//! The output is the complex analytic signal `z` itself, carrier included: its magnitude
//! is the envelope and its argument the instantaneous phase. Whoever needs the phase
//! deviation from the carrier takes it from `z` with [`PhaseUnwrapper`]
//! (`crate::analytic`), the single unwrapper of the workspace.
//!
//! [`PhaseUnwrapper`]: crate::analytic::PhaseUnwrapper
//!
//! ```
//! use lsw_dsp::frontend::{FrontEnd, FrontEndConfig};
//! use lsw_dsp::Complex32;
//! let mut fe = FrontEnd::new(&FrontEndConfig::default())?;
//! let x: Vec<f32> = (0..9600)
//!     .map(|n| 0.5 * (std::f32::consts::TAU * 19_000.0 * n as f32 / 96_000.0).cos())
//!     .collect();
//! let mut z = vec![Complex32::default(); x.len()];
//! let k = fe.process(&x, &mut z)?;
//! assert_eq!(k, 9600 - fe.warmup_samples() - fe.latency_samples());
//! assert!((z[k - 1].norm() - 0.5).abs() < 5e-3);
//! # Ok::<(), lsw_dsp::DspError>(())
//! ```

use num_complex::Complex32;
use serde::{Deserialize, Serialize};

use crate::analytic::{BlockAnalytic, StreamingAnalytic, StreamingAnalyticConfig};
use crate::bandpass::{Bandpass, BandpassConfig, DEFAULT_BANDWIDTH_HZ, DEFAULT_ORDER};
use crate::envelope::AnalyticMode;
use crate::error::{DspError, Result};
use lsw_core::check_finite;
use lsw_core::{PAPER_CARRIER_HZ, PAPER_SAMPLE_RATE_HZ};

/// Default warm-up dropped at the start of a stream, seconds (20 ms).
pub const DEFAULT_WARMUP_S: f64 = 0.02;
/// Longest accepted warm-up, seconds.
pub const MAX_WARMUP_S: f64 = 10.0;
/// Internal chunk of [`FrontEnd::process`] (scratch buffers, no allocation per block).
const CHUNK: usize = 1024;

/// How samples become the analytic signal. `Default` is the configuration the
/// published models were trained with: the paper's band-pass (4th-order Butterworth,
/// 2 kHz wide around 19 kHz at 96 kHz), the streaming FIR Hilbert transformer (the
/// paper's per-block FFT is `mode = Block { len: 300 }`), latency aligned, 20 ms warm-up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrontEndConfig {
    /// Sample rate of the input, samples per second (default 96 000).
    pub sample_rate: f64,
    /// Carrier frequency, Hz: the band-pass centre (default 19 000).
    pub carrier_hz: f64,
    /// Whether to band-pass before the analytic signal (default true).
    pub bandpass: bool,
    /// Band-pass bandwidth, Hz (default 2 000).
    pub bandwidth_hz: f64,
    /// Band-pass Butterworth prototype order (default 4).
    pub order: usize,
    /// Analytic-signal mode (default `Stream`; the paper's is `Block { len: 300 }`).
    pub mode: AnalyticMode,
    /// Drop the analytic stage's latency so output `k` describes input `k + warmup`
    /// (default true).
    pub align_latency: bool,
    /// Seconds of output dropped at the start of a stream (default 0.02).
    pub warmup_s: f64,
}

impl Default for FrontEndConfig {
    fn default() -> Self {
        Self {
            sample_rate: f64::from(PAPER_SAMPLE_RATE_HZ),
            carrier_hz: PAPER_CARRIER_HZ,
            bandpass: true,
            bandwidth_hz: DEFAULT_BANDWIDTH_HZ,
            order: DEFAULT_ORDER,
            mode: AnalyticMode::Stream,
            align_latency: true,
            warmup_s: DEFAULT_WARMUP_S,
        }
    }
}

impl FrontEndConfig {
    /// The default front end for another sample rate and carrier.
    pub fn for_signal(sample_rate: f64, carrier_hz: f64) -> Self {
        Self {
            sample_rate,
            carrier_hz,
            ..Self::default()
        }
    }

    /// The band-pass this implies.
    pub fn bandpass_config(&self) -> BandpassConfig {
        BandpassConfig {
            sample_rate: self.sample_rate,
            center_hz: self.carrier_hz,
            bandwidth_hz: self.bandwidth_hz,
            order: self.order,
        }
    }

    /// Warm-up in samples, `round(warmup_s * sample_rate)`.
    pub fn warmup_samples(&self) -> usize {
        (self.warmup_s * self.sample_rate).round().max(0.0) as usize
    }

    /// Checks every parameter.
    ///
    /// # Errors
    /// [`DspError::InvalidParameter`] for a bad sample rate, a carrier outside
    /// `(0, fs/2)`, a bad band-pass (see [`BandpassConfig::validate`]), a block length of
    /// 0, or a warm-up outside `[0, 10] s`.
    pub fn validate(&self) -> Result<()> {
        if !(self.sample_rate.is_finite() && self.sample_rate > 0.0) {
            return Err(DspError::invalid(
                "sample_rate",
                self.sample_rate,
                "must be positive and finite",
            ));
        }
        if !(self.carrier_hz.is_finite()
            && self.carrier_hz > 0.0
            && self.carrier_hz < self.sample_rate / 2.0)
        {
            return Err(DspError::invalid(
                "carrier_hz",
                self.carrier_hz,
                "must lie in (0, sample_rate / 2)",
            ));
        }
        if self.bandpass {
            self.bandpass_config().validate()?;
        }
        if let AnalyticMode::Block { len } = self.mode {
            if len == 0 {
                return Err(DspError::invalid("mode.len", 0.0, "must be >= 1"));
            }
        }
        if !(self.warmup_s.is_finite() && (0.0..=MAX_WARMUP_S).contains(&self.warmup_s)) {
            return Err(DspError::invalid(
                "warmup_s",
                self.warmup_s,
                format!("must lie in [0, {MAX_WARMUP_S}] s"),
            ));
        }
        Ok(())
    }
}

#[derive(Debug)]
enum Analytic {
    Block(BlockAnalytic),
    Stream(StreamingAnalytic),
}

/// The streaming front end of [`FrontEndConfig`] (see the module docs).
#[derive(Debug)]
pub struct FrontEnd {
    config: FrontEndConfig,
    bandpass: Option<Bandpass>,
    analytic: Analytic,
    /// Raw analytic outputs still to drop (latency and warm-up).
    skip_total: u64,
    /// Raw analytic outputs produced since construction or reset.
    produced: u64,
    buf: Vec<f32>,
    z: Vec<Complex32>,
}

impl FrontEnd {
    /// Builds the chain, allocating all state and scratch.
    ///
    /// # Errors
    /// Whatever [`FrontEndConfig::validate`] reports.
    pub fn new(config: &FrontEndConfig) -> Result<Self> {
        config.validate()?;
        let bandpass = if config.bandpass {
            Some(Bandpass::new(&config.bandpass_config())?)
        } else {
            None
        };
        let analytic = match config.mode {
            AnalyticMode::Block { len } => Analytic::Block(BlockAnalytic::new(len)?),
            AnalyticMode::Stream => {
                Analytic::Stream(StreamingAnalytic::new(&StreamingAnalyticConfig::default())?)
            }
        };
        let mut fe = Self {
            config: config.clone(),
            bandpass,
            analytic,
            skip_total: 0,
            produced: 0,
            buf: vec![0.0; CHUNK],
            z: vec![Complex32::default(); CHUNK],
        };
        let latency = if config.align_latency {
            fe.latency_samples()
        } else {
            0
        };
        fe.skip_total = (latency + config.warmup_samples()) as u64;
        Ok(fe)
    }

    /// The configuration it was built from.
    pub fn config(&self) -> &FrontEndConfig {
        &self.config
    }

    /// The analytic stage's latency in samples (32 for `Stream`, `L − 1` for
    /// `Block { len: L }`).
    pub fn latency_samples(&self) -> usize {
        match &self.analytic {
            Analytic::Block(b) => b.latency_samples(),
            Analytic::Stream(s) => s.latency_samples(),
        }
    }

    /// Band-pass group delay at the carrier, samples (0 without band-pass).
    pub fn group_delay_samples(&self) -> f64 {
        self.bandpass
            .as_ref()
            .map_or(0.0, |b| b.carrier_group_delay_samples())
    }

    /// Samples of warm-up dropped at the start.
    pub fn warmup_samples(&self) -> usize {
        self.config.warmup_samples()
    }

    /// The input sample that output sample 0 describes: `warmup` with latency
    /// alignment, `warmup − latency` without (may be negative).
    pub fn origin_samples(&self) -> i64 {
        let lat = if self.config.align_latency {
            0
        } else {
            self.latency_samples() as i64
        };
        self.warmup_samples() as i64 - lat
    }

    /// How many output samples a block of `input_len` samples can produce at most (size
    /// the output with it; equal to `input_len`).
    pub fn max_output(&self, input_len: usize) -> usize {
        input_len
    }

    /// Input samples consumed since construction or [`FrontEnd::reset`].
    pub fn consumed(&self) -> u64 {
        self.produced
    }

    /// Processes a block of any length. Writes the aligned analytic samples this block
    /// produces to the start of `output` and returns how many (fewer than the input
    /// during latency and warm-up, then equal). Any split of a signal into blocks gives
    /// the same output. Never allocates.
    ///
    /// # Errors
    /// [`DspError::LengthMismatch`] if `output` is shorter than `input`,
    /// [`DspError::NonFinite`] for NaN or infinite input (nothing is consumed then).
    pub fn process(&mut self, input: &[f32], output: &mut [Complex32]) -> Result<usize> {
        if output.len() < input.len() {
            return Err(DspError::LengthMismatch {
                name: "output",
                expected: input.len(),
                got: output.len(),
            });
        }
        check_finite("input", input)?;
        let mut written = 0;
        for x in input.chunks(CHUNK) {
            let n = x.len();
            let buf = &mut self.buf[..n];
            match &mut self.bandpass {
                Some(bp) => bp.process(x, buf)?,
                None => buf.copy_from_slice(x),
            }
            let z = &mut self.z[..n];
            match &mut self.analytic {
                Analytic::Block(b) => b.process(buf, z)?,
                Analytic::Stream(s) => s.process(buf, z)?,
            }
            let skip = self.skip_total.saturating_sub(self.produced).min(n as u64) as usize;
            let keep = &z[skip..];
            output[written..written + keep.len()].copy_from_slice(keep);
            written += keep.len();
            self.produced += n as u64;
        }
        Ok(written)
    }

    /// Back to the freshly constructed state.
    pub fn reset(&mut self) {
        if let Some(bp) = &mut self.bandpass {
            bp.reset();
        }
        match &mut self.analytic {
            Analytic::Block(b) => b.reset(),
            Analytic::Stream(s) => s.reset(),
        }
        self.produced = 0;
    }

    /// Convenience for a whole recording: the aligned analytic signal of `signal` from a
    /// fresh front end (through [`FrontEnd::process`]).
    ///
    /// # Errors
    /// As [`FrontEnd::new`] and [`FrontEnd::process`], and [`DspError::InvalidParameter`]
    /// when the signal is not longer than latency plus warm-up (no output at all).
    pub fn analytic(config: &FrontEndConfig, signal: &[f32]) -> Result<Vec<Complex32>> {
        let mut fe = FrontEnd::new(config)?;
        let mut z = vec![Complex32::default(); signal.len()];
        let k = fe.process(signal, &mut z)?;
        if k == 0 {
            return Err(DspError::invalid(
                "signal",
                signal.len() as f64,
                format!(
                    "too short: {} samples give no output after {} samples of latency and warm-up",
                    signal.len(),
                    fe.skip_total
                ),
            ));
        }
        z.truncate(k);
        Ok(z)
    }
}
