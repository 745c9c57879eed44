//! Signal generators for the exciter: a [`ToneSource`] (the carrier) and a
//! [`ChirpSource`] (linear or logarithmic sweeps, e.g. 0-48 kHz at equal intensity).
//!
//! Both are phase-continuous across calls: filling one buffer of `n` samples or any
//! split of it into smaller buffers gives bit-identical output. Output is
//! `amplitude * sin(2π φ)` with the phase `φ` in cycles kept in `f64`.
//!
//! - [`ToneSource`] keeps an `f64` phase accumulator (`φ += f / fs`, wrapped to
//!   `[0, 1)`), so its frequency can change without a phase jump.
//! - [`ChirpSource`] evaluates the closed-form phase from a sample counter, so it does
//!   not drift over long sweeps. For a sweep from `f0` to `f1` over `T` seconds:
//!   - linear: `f(t) = f0 + (f1 - f0) t / T`, `φ(t) = f0 t + (f1 - f0) t² / (2T)`;
//!   - logarithmic (`f0, f1 > 0`, `k = f1 / f0`): `f(t) = f0 k^(t/T)`,
//!     `φ(t) = f0 T (k^(t/T) - 1) / ln k`.
//!
//!   With [`SweepEnd::Repeat`] the sweep restarts every `T` with the phase carried on;
//!   with [`SweepEnd::Silence`] it outputs zeros after `T`.

use serde::{Deserialize, Serialize};

use crate::error::{HwError, Result};
use crate::wav::check_rate;
use lsw_core::{PAPER_CARRIER_HZ, PAPER_SAMPLE_RATE_HZ};

/// Something that produces samples on demand, phase-continuous across calls.
pub trait Generator {
    /// The sample rate the output is meant for, Hz.
    fn sample_rate(&self) -> u32;
    /// Overwrites `out` with the next `out.len()` samples.
    fn fill(&mut self, out: &mut [f32]);
    /// Starts over from sample 0.
    fn reset(&mut self);
}

impl<T: Generator + ?Sized> Generator for &mut T {
    fn sample_rate(&self) -> u32 {
        T::sample_rate(self)
    }
    fn fill(&mut self, out: &mut [f32]) {
        T::fill(self, out);
    }
    fn reset(&mut self) {
        T::reset(self);
    }
}

fn check_freq(name: &'static str, f: f64, sample_rate: u32) -> Result<()> {
    let nyquist = f64::from(sample_rate) / 2.0;
    if !(f.is_finite() && (0.0..=nyquist).contains(&f)) {
        return Err(HwError::invalid(
            name,
            f,
            format!("must be within 0..={nyquist} Hz (the Nyquist frequency)"),
        ));
    }
    Ok(())
}

fn check_amplitude(a: f64) -> Result<()> {
    if !(a.is_finite() && (0.0..=1.0).contains(&a)) {
        return Err(HwError::invalid(
            "amplitude",
            a,
            "must be within 0..=1 (full scale)",
        ));
    }
    Ok(())
}

/// Settings of a [`ToneSource`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ToneConfig {
    /// Frequency, Hz, within `0..=sample_rate/2`. Default: the paper's 19 kHz carrier.
    pub frequency_hz: f64,
    /// Peak amplitude, full scale, within `0..=1`. Default 1.
    pub amplitude: f64,
    /// Sample rate, Hz. Default: the paper's 96 kHz.
    pub sample_rate: u32,
    /// Phase of the first sample, rad. Default 0 (the tone starts at a zero crossing).
    pub phase_rad: f64,
}

impl Default for ToneConfig {
    fn default() -> Self {
        ToneConfig {
            frequency_hz: PAPER_CARRIER_HZ,
            amplitude: 1.0,
            sample_rate: PAPER_SAMPLE_RATE_HZ,
            phase_rad: 0.0,
        }
    }
}

impl ToneConfig {
    /// Checks the fields.
    ///
    /// # Errors
    /// [`HwError::InvalidParameter`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        check_rate(self.sample_rate)?;
        check_freq("frequency_hz", self.frequency_hz, self.sample_rate)?;
        check_amplitude(self.amplitude)?;
        if !self.phase_rad.is_finite() {
            return Err(HwError::invalid(
                "phase_rad",
                self.phase_rad,
                "must be finite",
            ));
        }
        Ok(())
    }
}

/// A sine tone, phase-continuous across calls and across frequency changes.
///
/// ```
/// use lsw_hw::{Generator, ToneConfig, ToneSource};
/// let mut tone = ToneSource::new(&ToneConfig { frequency_hz: 24_000.0, ..ToneConfig::default() })?;
/// let mut a = [0.0f32; 3];
/// let mut b = [0.0f32; 2];
/// tone.fill(&mut a);
/// tone.fill(&mut b); // continues where `a` stopped: 0, 1, 0, -1, 0
/// assert!((a[1] - 1.0).abs() < 1e-6 && (b[0] + 1.0).abs() < 1e-6);
/// # Ok::<(), lsw_hw::HwError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ToneSource {
    cfg: ToneConfig,
    /// Phase of the next sample, cycles, in `[0, 1)`.
    phase: f64,
    /// Phase increment per sample, cycles.
    step: f64,
}

fn wrap(x: f64) -> f64 {
    x - x.floor()
}

impl ToneSource {
    /// A tone from a validated config.
    ///
    /// # Errors
    /// [`ToneConfig::validate`]'s.
    pub fn new(cfg: &ToneConfig) -> Result<Self> {
        cfg.validate()?;
        Ok(ToneSource {
            cfg: cfg.clone(),
            phase: wrap(cfg.phase_rad / std::f64::consts::TAU),
            step: cfg.frequency_hz / f64::from(cfg.sample_rate),
        })
    }

    /// The settings (with the current frequency and amplitude).
    pub fn config(&self) -> &ToneConfig {
        &self.cfg
    }

    /// Changes the frequency from the next sample on, without a phase jump.
    ///
    /// # Errors
    /// [`HwError::InvalidParameter`] if `frequency_hz` is outside `0..=fs/2`.
    pub fn set_frequency(&mut self, frequency_hz: f64) -> Result<()> {
        check_freq("frequency_hz", frequency_hz, self.cfg.sample_rate)?;
        self.cfg.frequency_hz = frequency_hz;
        self.step = frequency_hz / f64::from(self.cfg.sample_rate);
        Ok(())
    }

    /// Changes the amplitude from the next sample on.
    ///
    /// # Errors
    /// [`HwError::InvalidParameter`] if `amplitude` is outside `0..=1`.
    pub fn set_amplitude(&mut self, amplitude: f64) -> Result<()> {
        check_amplitude(amplitude)?;
        self.cfg.amplitude = amplitude;
        Ok(())
    }

    /// The phase of the next sample, cycles in `[0, 1)`.
    pub fn phase_cycles(&self) -> f64 {
        self.phase
    }
}

impl Generator for ToneSource {
    fn sample_rate(&self) -> u32 {
        self.cfg.sample_rate
    }

    fn fill(&mut self, out: &mut [f32]) {
        let a = self.cfg.amplitude;
        for y in out {
            *y = (a * (std::f64::consts::TAU * self.phase).sin()) as f32;
            self.phase += self.step;
            if self.phase >= 1.0 {
                self.phase -= 1.0;
            }
        }
    }

    fn reset(&mut self) {
        self.phase = wrap(self.cfg.phase_rad / std::f64::consts::TAU);
    }
}

/// How the frequency moves during a sweep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SweepLaw {
    /// Frequency linear in time (equal time per hertz).
    #[default]
    Linear,
    /// Frequency exponential in time (equal time per octave); needs `f0, f1 > 0`.
    Logarithmic,
}

/// What a sweep does after its duration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SweepEnd {
    /// Start the next sweep at once, phase-continuous.
    #[default]
    Repeat,
    /// Output zeros.
    Silence,
}

/// Settings of a [`ChirpSource`]. The default sweeps 0-48 kHz linearly in 1 s at
/// 96 kHz, at full, constant amplitude (equal intensity over frequency).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChirpConfig {
    /// Linear or logarithmic.
    pub law: SweepLaw,
    /// Frequency at the start, Hz, within `0..=fs/2` (`> 0` for logarithmic).
    pub start_hz: f64,
    /// Frequency at the end, Hz, within `0..=fs/2` (`> 0` for logarithmic). May be
    /// below `start_hz` (a down-sweep).
    pub end_hz: f64,
    /// Length of one sweep, s (> 0).
    pub duration_s: f64,
    /// Constant peak amplitude, full scale, `0..=1`.
    pub amplitude: f64,
    /// Sample rate, Hz.
    pub sample_rate: u32,
    /// What happens after `duration_s`.
    pub end: SweepEnd,
}

impl Default for ChirpConfig {
    fn default() -> Self {
        ChirpConfig {
            law: SweepLaw::Linear,
            start_hz: 0.0,
            end_hz: f64::from(PAPER_SAMPLE_RATE_HZ) / 2.0,
            duration_s: 1.0,
            amplitude: 1.0,
            sample_rate: PAPER_SAMPLE_RATE_HZ,
            end: SweepEnd::Repeat,
        }
    }
}

impl ChirpConfig {
    /// Checks the fields.
    ///
    /// # Errors
    /// [`HwError::InvalidParameter`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        check_rate(self.sample_rate)?;
        check_freq("start_hz", self.start_hz, self.sample_rate)?;
        check_freq("end_hz", self.end_hz, self.sample_rate)?;
        check_amplitude(self.amplitude)?;
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err(HwError::invalid(
                "duration_s",
                self.duration_s,
                "must be a positive number of seconds",
            ));
        }
        if self.law == SweepLaw::Logarithmic {
            for (name, f) in [("start_hz", self.start_hz), ("end_hz", self.end_hz)] {
                if f <= 0.0 {
                    return Err(HwError::invalid(
                        name,
                        f,
                        "a logarithmic sweep needs frequencies above 0 Hz",
                    ));
                }
            }
        }
        Ok(())
    }
}

/// A linear or logarithmic sweep (chirp) at constant amplitude.
#[derive(Debug, Clone, PartialEq)]
pub struct ChirpSource {
    cfg: ChirpConfig,
    /// Index of the next sample.
    n: u64,
    /// ln(f1/f0) for logarithmic sweeps (0 when f0 == f1: then a tone).
    ln_k: f64,
    /// Phase at the end of one sweep, cycles.
    phase_end: f64,
}

impl ChirpSource {
    /// A sweep from a validated config.
    ///
    /// # Errors
    /// [`ChirpConfig::validate`]'s.
    pub fn new(cfg: &ChirpConfig) -> Result<Self> {
        cfg.validate()?;
        let ln_k = match cfg.law {
            SweepLaw::Linear => 0.0,
            SweepLaw::Logarithmic => (cfg.end_hz / cfg.start_hz).ln(),
        };
        let mut s = ChirpSource {
            cfg: cfg.clone(),
            n: 0,
            ln_k,
            phase_end: 0.0,
        };
        s.phase_end = s.sweep_phase(cfg.duration_s);
        Ok(s)
    }

    /// The settings.
    pub fn config(&self) -> &ChirpConfig {
        &self.cfg
    }

    /// The phase `φ(t)` within one sweep, cycles, `0 <= t <= T`.
    fn sweep_phase(&self, t: f64) -> f64 {
        let (f0, f1, big_t) = (self.cfg.start_hz, self.cfg.end_hz, self.cfg.duration_s);
        match self.cfg.law {
            SweepLaw::Linear => f0 * t + (f1 - f0) * t * t / (2.0 * big_t),
            SweepLaw::Logarithmic if self.ln_k.abs() < 1e-12 => f0 * t,
            SweepLaw::Logarithmic => f0 * big_t * (self.ln_k * t / big_t).exp_m1() / self.ln_k,
        }
    }

    /// The instantaneous frequency `f(t) = dφ/dt` at time `t_s` from the start, Hz
    /// (0 after the end under [`SweepEnd::Silence`]).
    pub fn frequency_at(&self, t_s: f64) -> f64 {
        let big_t = self.cfg.duration_s;
        let t = match self.cfg.end {
            SweepEnd::Repeat => t_s - (t_s / big_t).floor() * big_t,
            SweepEnd::Silence if t_s >= big_t => return 0.0,
            SweepEnd::Silence => t_s,
        };
        match self.cfg.law {
            SweepLaw::Linear => {
                self.cfg.start_hz + (self.cfg.end_hz - self.cfg.start_hz) * t / big_t
            }
            SweepLaw::Logarithmic => self.cfg.start_hz * (self.ln_k * t / big_t).exp(),
        }
    }

    /// The phase of sample `n`, cycles, wrapped to `[0, 1)`.
    pub fn phase_at(&self, n: u64) -> f64 {
        let fs = f64::from(self.cfg.sample_rate);
        let big_t = self.cfg.duration_s;
        let t = n as f64 / fs;
        let periods = (t / big_t).floor();
        let t_local = (t - periods * big_t).max(0.0);
        wrap(wrap(periods * wrap(self.phase_end)) + wrap(self.sweep_phase(t_local)))
    }

    /// The index of the next sample.
    pub fn position(&self) -> u64 {
        self.n
    }

    /// Moves to sample `n` (the next `fill` starts there).
    pub fn seek(&mut self, n: u64) {
        self.n = n;
    }

    /// The number of samples in one sweep, `ceil(T fs)`.
    pub fn sweep_len(&self) -> u64 {
        (self.cfg.duration_s * f64::from(self.cfg.sample_rate)).ceil() as u64
    }
}

impl Generator for ChirpSource {
    fn sample_rate(&self) -> u32 {
        self.cfg.sample_rate
    }

    fn fill(&mut self, out: &mut [f32]) {
        let a = self.cfg.amplitude;
        let fs = f64::from(self.cfg.sample_rate);
        for y in out {
            let silent =
                self.cfg.end == SweepEnd::Silence && self.n as f64 / fs >= self.cfg.duration_s;
            *y = if silent {
                0.0
            } else {
                (a * (std::f64::consts::TAU * self.phase_at(self.n)).sin()) as f32
            };
            self.n += 1;
        }
    }

    fn reset(&mut self) {
        self.n = 0;
    }
}
