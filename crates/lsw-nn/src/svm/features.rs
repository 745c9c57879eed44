//! Window features of the SVM baseline ([`svm_features`]) and their settings
//! ([`SvmFeatureConfig`]); the feature list is in the [`svm`](super) module docs.

use serde::{Deserialize, Serialize};

use crate::config::{validate_rate_and_carrier, PAPER_CONTEXT};
use crate::error::{check_len, NnError, Result};
use crate::features::{check_finite_z, magnitude};
use lsw_dsp::analytic::PhaseUnwrapper;
use lsw_dsp::Complex32;

/// How the SVM features of a 0.3 s window are computed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SvmFeatureConfig {
    /// Sample rate, Hz (96 000).
    pub sample_rate_hz: f64,
    /// Carrier removed from the phase, Hz (19 000).
    pub carrier_hz: f64,
    /// Window length in samples (28 800 = 0.3 s, the paper's detector window).
    pub window: usize,
    /// Rate the envelope is block-averaged to before its spectrum, Hz (200).
    pub decimate_to_hz: f64,
    /// Envelope-spectrum bands `[low, high)` in Hz.
    pub bands: Vec<[f64; 2]>,
}

impl Default for SvmFeatureConfig {
    fn default() -> Self {
        Self {
            sample_rate_hz: f64::from(lsw_core::PAPER_SAMPLE_RATE_HZ),
            carrier_hz: lsw_core::PAPER_CARRIER_HZ,
            window: PAPER_CONTEXT,
            decimate_to_hz: 200.0,
            bands: vec![
                [1.0, 5.0],
                [5.0, 10.0],
                [10.0, 20.0],
                [20.0, 40.0],
                [40.0, 60.0],
            ],
        }
    }
}

impl SvmFeatureConfig {
    /// Samples per decimation block.
    pub fn block(&self) -> usize {
        ((self.sample_rate_hz / self.decimate_to_hz).round() as usize).max(1)
    }

    /// Number of features.
    pub fn n_features(&self) -> usize {
        6 + self.bands.len()
    }

    /// Check every field (each band must contain at least one DFT bin below Nyquist).
    ///
    /// # Errors
    /// [`NnError::InvalidConfig`].
    pub fn validate(&self) -> Result<()> {
        validate_rate_and_carrier(self.sample_rate_hz, self.carrier_hz)?;
        if !(self.decimate_to_hz.is_finite()
            && self.decimate_to_hz > 0.0
            && self.decimate_to_hz <= self.sample_rate_hz)
        {
            return Err(NnError::invalid(
                "decimate_to_hz",
                self.decimate_to_hz,
                "must be in (0, sample_rate_hz]",
            ));
        }
        let k = self.window / self.block();
        if k < 4 {
            return Err(NnError::invalid(
                "window",
                self.window as f64,
                "needs at least 4 decimated blocks",
            ));
        }
        let rate = self.sample_rate_hz / self.block() as f64;
        for b in &self.bands {
            let nbins = (1..=k / 2).filter(|&i| {
                let f = i as f64 * rate / k as f64;
                f >= b[0] && f < b[1]
            });
            if !(b[0].is_finite() && b[1].is_finite() && b[0] >= 0.0 && b[1] > b[0])
                || nbins.count() == 0
            {
                return Err(NnError::invalid(
                    "bands",
                    b[0],
                    format!(
                        "band {b:?} Hz holds no DFT bin (resolution {:.3} Hz, Nyquist {:.1} Hz)",
                        rate / k as f64,
                        rate / 2.0
                    ),
                ));
            }
        }
        Ok(())
    }
}

fn mean_std(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let v = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n;
    (m, v.sqrt())
}

/// Least-squares slope of `x` against its index.
fn slope(x: &[f64]) -> f64 {
    let n = x.len() as f64;
    let tm = (n - 1.0) / 2.0;
    let xm = x.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, v) in x.iter().enumerate() {
        let t = i as f64 - tm;
        sxy += t * (v - xm);
        sxx += t * t;
    }
    if sxx > 0.0 {
        sxy / sxx
    } else {
        0.0
    }
}

fn range(x: &[f64]) -> f64 {
    let mx = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mn = x.iter().copied().fold(f64::INFINITY, f64::min);
    mx - mn
}

/// The SVM features of one window (see the module docs for the list).
///
/// # Errors
/// Wrong lengths, non-finite input or an invalid config.
pub fn svm_features(cfg: &SvmFeatureConfig, z: &[Complex32]) -> Result<Vec<f64>> {
    cfg.validate()?;
    check_len("z", cfg.window, z.len())?;
    check_finite_z("z", z)?;
    let a: Vec<f64> = z.iter().map(|&c| magnitude(c)).collect();
    let mut psi = vec![0.0; z.len()];
    PhaseUnwrapper::new(cfg.carrier_hz, cfg.sample_rate_hz)
        .and_then(|mut u| u.process(z, &mut psi))
        .map_err(|e| NnError::invalid("carrier_hz", cfg.carrier_hz, e.to_string()))?;
    let lg = |v: f64| (v.max(0.0) + 1e-12).log10();
    let block = cfg.block();
    let k = a.len() / block;
    let noise = |x: &[f64]| {
        let d: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
        (mean_std(&d).1 / 2f64.sqrt() / (block as f64).sqrt()).max(1e-30)
    };
    let decimate = |x: &[f64]| -> Vec<f64> {
        let mut d: Vec<f64> = x
            .chunks_exact(block)
            .take(k)
            .map(|c| c.iter().sum::<f64>() / block as f64)
            .collect();
        let sl = slope(&d);
        let dm = d.iter().sum::<f64>() / k as f64;
        let tm = (k as f64 - 1.0) / 2.0;
        for (i, v) in d.iter_mut().enumerate() {
            *v -= dm + sl * (i as f64 - tm);
        }
        d
    };
    let (m, _) = mean_std(&a);
    let m_safe = if m.abs() > 1e-30 { m } else { 1e-30 };
    let sd = noise(&a);
    let d = decimate(&a);
    let (_, s) = mean_std(&d);
    let s_safe = s.max(1e-30);
    let (mut m3, mut m4) = (0.0, 0.0);
    for v in &d {
        m3 += v * v * v;
        m4 += v * v * v * v;
    }
    let kf = k as f64;
    let mut f = vec![
        lg(s / sd),
        lg(range(&d) / sd),
        slope(&a) * a.len() as f64 / m_safe,
        m3 / kf / s_safe.powi(3),
        m4 / kf / s_safe.powi(4) - 3.0,
    ];
    let rate = cfg.sample_rate_hz / block as f64;
    let mut power = vec![0.0; cfg.bands.len()];
    let mut bins = vec![0usize; cfg.bands.len()];
    for bin in 1..=k / 2 {
        let freq = bin as f64 * rate / kf;
        let (mut re, mut im) = (0.0, 0.0);
        for (i, v) in d.iter().enumerate() {
            let ph = std::f64::consts::TAU * (bin * i % k) as f64 / kf;
            re += v * ph.cos();
            im -= v * ph.sin();
        }
        let p = (re * re + im * im) / (kf * kf);
        for ((b, acc), nb) in cfg.bands.iter().zip(power.iter_mut()).zip(bins.iter_mut()) {
            if freq >= b[0] && freq < b[1] {
                *acc += p;
                *nb += 1;
            }
        }
    }
    f.extend(
        power
            .iter()
            .zip(&bins)
            .map(|(&p, &nb)| lg(p / (nb as f64 * sd * sd / kf))),
    );
    let psd = noise(&psi);
    let (_, ps) = mean_std(&decimate(&psi));
    f.push(lg(ps / psd));
    Ok(f)
}
