//! The paper's static-arm classifier: an RBF-kernel SVM on 0.3 s windows.
//!
//! **Features** ([`svm_features`], 6 + number of bands values per 0.3 s window of
//! envelope `a` and phase). The day-to-day coupling and noise level of the rig must not
//! move obstacle-free windows, so amplitudes are measured against the window's own
//! white-noise level: `sigma_n = std(diff(a)) / sqrt(2)` at the full rate, and after
//! block-averaging to `decimate_to_hz` (200 Hz, `B` samples per block, `K` blocks)
//! `sigma_d = sigma_n / sqrt(B)`. With `d` the block-averaged envelope, linearly
//! detrended, the features are, in this order:
//!
//! 1. `log10(std(d) / sigma_d)`: slow envelope ripple over the noise;
//! 2. `log10(range(d) / sigma_d)`;
//! 3. least-squares slope of `a` times the window duration, over `mean(a)` (relative drift);
//! 4. skewness and 5. excess kurtosis of `d`;
//! 6. (one per band) `log10` of the DFT power of `d` (`|X_k|^2 / K^2`) summed over the bins
//!    in each band (default 1-5, 5-10, 10-20, 20-40, 40-60 Hz), over the white-noise
//!    expectation `bins * sigma_d^2 / K`;
//! 7. of the carrier-removed phase `psi` (lsw-dsp's `PhaseUnwrapper`, as for the CNN), decimated and
//!    detrended the same way: `log10(std / sigma_psi_d)` with the phase noise level
//!    estimated like `sigma_d`.
//!
//! (`log10` arguments get `1e-12` added.)
//!
//! **Model.** Features are standardised (mean and standard deviation fitted on the training
//! data, saved with the model). The dual soft-margin problem is solved by SMO with
//! libsvm's second-order working-set selection and stopping tolerance (`tol`, default
//! 1e-3, as scikit-learn's `SVC`); kernel `K(x, y) = exp(-gamma |x - y|^2)`; decision
//! `f(x) = sum_i alpha_i y_i K(x_i, x) - rho`, positive means obstacle.
//!
//! **Model selection.** [`Svm::fit_cv`]: stratified k-fold cross-validation on the training
//! data only, over a grid of `C` and `gamma` (gamma given as multiples of `1 / features`),
//! maximising balanced accuracy `(TPR + TNR) / 2`; ties go to the smaller `C`, then the
//! smaller `gamma`. The final model is refitted on all training data.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::config::{
    validate_rate_and_carrier, PAPER_CARRIER_HZ, PAPER_CONTEXT, PAPER_SAMPLE_RATE_HZ,
};
use crate::error::{check_len, NnError, Result};
use lsw_dsp::analytic::PhaseUnwrapper;
use lsw_dsp::Complex32;

use crate::features::{check_finite_z, magnitude};

/// Largest training set the dense kernel matrix is built for.
pub const MAX_TRAIN: usize = 6000;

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
            sample_rate_hz: PAPER_SAMPLE_RATE_HZ,
            carrier_hz: PAPER_CARRIER_HZ,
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

/// Per-feature standardisation fitted on training data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Standardizer {
    /// Mean of each feature.
    pub mean: Vec<f64>,
    /// Standard deviation of each feature (1 where it was 0).
    pub std: Vec<f64>,
}

impl Standardizer {
    /// Fit on rows of equal length.
    ///
    /// # Errors
    /// Empty data, ragged rows or non-finite values.
    pub fn fit(x: &[Vec<f64>]) -> Result<Self> {
        let d = check_rows(x)?;
        let n = x.len() as f64;
        let mut mean = vec![0.0; d];
        for r in x {
            for (m, v) in mean.iter_mut().zip(r) {
                *m += v / n;
            }
        }
        let mut std = vec![0.0; d];
        for r in x {
            for ((s, v), m) in std.iter_mut().zip(r).zip(&mean) {
                *s += (v - m) * (v - m) / n;
            }
        }
        for s in &mut std {
            *s = if *s > 0.0 { s.sqrt() } else { 1.0 };
        }
        Ok(Self { mean, std })
    }

    /// Standardise one row.
    pub fn apply(&self, x: &[f64]) -> Vec<f64> {
        x.iter()
            .zip(&self.mean)
            .zip(&self.std)
            .map(|((v, m), s)| (v - m) / s)
            .collect()
    }
}

fn check_rows(x: &[Vec<f64>]) -> Result<usize> {
    let d = x
        .first()
        .map(Vec::len)
        .ok_or_else(|| NnError::InvalidData {
            reason: "no samples".into(),
        })?;
    if d == 0 {
        return Err(NnError::InvalidData {
            reason: "zero features".into(),
        });
    }
    for (i, r) in x.iter().enumerate() {
        check_len("feature row", d, r.len())?;
        if let Some(j) = r.iter().position(|v| !v.is_finite()) {
            return Err(NnError::NonFinite {
                name: "features",
                index: i * d + j,
                value: r[j],
            });
        }
    }
    Ok(d)
}

/// SVM training and model-selection settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SvmConfig {
    /// Candidate box constraints `C`.
    pub c_grid: Vec<f64>,
    /// Candidate kernel widths, as multiples of `1 / n_features` (standardised features).
    pub gamma_grid: Vec<f64>,
    /// Cross-validation folds.
    pub folds: usize,
    /// SMO stopping tolerance on the maximal KKT violation (1e-3, as libsvm).
    pub tol: f64,
    /// SMO iteration limit.
    pub max_iter: usize,
    /// Seed of the fold assignment.
    pub seed: u64,
}

impl Default for SvmConfig {
    fn default() -> Self {
        Self {
            c_grid: vec![0.1, 1.0, 10.0, 100.0, 1000.0],
            gamma_grid: vec![0.03, 0.1, 0.3, 1.0, 3.0, 10.0],
            folds: 5,
            tol: 1e-3,
            max_iter: 1_000_000,
            seed: 0,
        }
    }
}

impl SvmConfig {
    /// Check every field.
    ///
    /// # Errors
    /// [`NnError::InvalidConfig`].
    pub fn validate(&self) -> Result<()> {
        if self.c_grid.is_empty() || self.c_grid.iter().any(|c| !(c.is_finite() && *c > 0.0)) {
            return Err(NnError::invalid(
                "c_grid",
                f64::NAN,
                "needs finite values > 0",
            ));
        }
        if self.gamma_grid.is_empty()
            || self.gamma_grid.iter().any(|g| !(g.is_finite() && *g > 0.0))
        {
            return Err(NnError::invalid(
                "gamma_grid",
                f64::NAN,
                "needs finite values > 0",
            ));
        }
        if self.folds < 2 {
            return Err(NnError::invalid("folds", self.folds as f64, "must be >= 2"));
        }
        if !(self.tol.is_finite() && self.tol > 0.0) {
            return Err(NnError::invalid("tol", self.tol, "must be finite and > 0"));
        }
        if self.max_iter == 0 {
            return Err(NnError::invalid("max_iter", 0.0, "must be >= 1"));
        }
        Ok(())
    }
}

/// A trained RBF SVM with its standardisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Svm {
    /// Feature standardisation (fitted on the training data).
    pub standardizer: Standardizer,
    /// Support vectors (standardised).
    pub support: Vec<Vec<f64>>,
    /// `alpha_i * y_i` of each support vector.
    pub coef: Vec<f64>,
    /// Offset: `f(x) = sum coef_i K(sv_i, x) - rho`.
    pub rho: f64,
    /// Kernel width (absolute, on standardised features).
    pub gamma: f64,
    /// Box constraint.
    pub c: f64,
}

/// One grid point of [`Svm::fit_cv`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CvPoint {
    /// `C`.
    pub c: f64,
    /// Absolute `gamma`.
    pub gamma: f64,
    /// Mean balanced accuracy over the folds.
    pub balanced_accuracy: f64,
}

/// Outcome of cross-validation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CvReport {
    /// Every grid point.
    pub grid: Vec<CvPoint>,
    /// The chosen one.
    pub best: CvPoint,
}

fn sqdist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// SMO on indices `idx` of a squared-distance matrix `d2` (row-major `n x n`).
/// Returns (alpha, rho).
#[allow(clippy::too_many_arguments)]
fn smo(
    d2: &[f64],
    n: usize,
    idx: &[usize],
    y: &[f64],
    c: f64,
    gamma: f64,
    tol: f64,
    max_iter: usize,
) -> (Vec<f64>, f64) {
    let m = idx.len();
    let mut k = vec![0.0; m * m];
    for (a, &i) in idx.iter().enumerate() {
        for (b, &j) in idx.iter().enumerate() {
            k[a * m + b] = (-gamma * d2[i * n + j]).exp();
        }
    }
    let yy: Vec<f64> = idx.iter().map(|&i| y[i]).collect();
    let mut alpha = vec![0.0; m];
    let mut g = vec![-1.0; m];
    const TAU: f64 = 1e-12;
    let up = |t: usize, al: &[f64]| (yy[t] > 0.0 && al[t] < c) || (yy[t] < 0.0 && al[t] > 0.0);
    let low = |t: usize, al: &[f64]| (yy[t] > 0.0 && al[t] > 0.0) || (yy[t] < 0.0 && al[t] < c);
    for _ in 0..max_iter {
        // Working set selection (Fan, Chen, Lin 2005; libsvm WSS 3).
        let (mut gmax, mut i_sel) = (f64::NEG_INFINITY, usize::MAX);
        for t in 0..m {
            if up(t, &alpha) && -yy[t] * g[t] >= gmax {
                gmax = -yy[t] * g[t];
                i_sel = t;
            }
        }
        if i_sel == usize::MAX {
            break;
        }
        let i = i_sel;
        let (mut gmin, mut obj_min, mut j_sel) = (f64::INFINITY, f64::INFINITY, usize::MAX);
        for t in 0..m {
            if !low(t, &alpha) {
                continue;
            }
            let v = -yy[t] * g[t];
            gmin = gmin.min(v);
            let b = gmax - v;
            if b > 0.0 {
                let a = k[i * m + i] + k[t * m + t] - 2.0 * k[i * m + t];
                let a = if a > 0.0 { a } else { TAU };
                let obj = -(b * b) / a;
                if obj <= obj_min {
                    obj_min = obj;
                    j_sel = t;
                }
            }
        }
        if gmax - gmin < tol || j_sel == usize::MAX {
            break;
        }
        let j = j_sel;
        let (ai_old, aj_old) = (alpha[i], alpha[j]);
        let kij = k[i * m + j];
        if yy[i] != yy[j] {
            let quad = (k[i * m + i] + k[j * m + j] + 2.0 * (-kij)).max(TAU);
            let delta = (-g[i] - g[j]) / quad;
            let diff = alpha[i] - alpha[j];
            alpha[i] += delta;
            alpha[j] += delta;
            if diff > 0.0 {
                if alpha[j] < 0.0 {
                    alpha[j] = 0.0;
                    alpha[i] = diff;
                }
            } else if alpha[i] < 0.0 {
                alpha[i] = 0.0;
                alpha[j] = -diff;
            }
            if diff > 0.0 {
                if alpha[i] > c {
                    alpha[i] = c;
                    alpha[j] = c - diff;
                }
            } else if alpha[j] > c {
                alpha[j] = c;
                alpha[i] = c + diff;
            }
        } else {
            let quad = (k[i * m + i] + k[j * m + j] - 2.0 * kij).max(TAU);
            let delta = (g[i] - g[j]) / quad;
            let sum = alpha[i] + alpha[j];
            alpha[i] -= delta;
            alpha[j] += delta;
            if sum > c {
                if alpha[i] > c {
                    alpha[i] = c;
                    alpha[j] = sum - c;
                }
            } else if alpha[j] < 0.0 {
                alpha[j] = 0.0;
                alpha[i] = sum;
            }
            if sum > c {
                if alpha[j] > c {
                    alpha[j] = c;
                    alpha[i] = sum - c;
                }
            } else if alpha[i] < 0.0 {
                alpha[i] = 0.0;
                alpha[j] = sum;
            }
        }
        let (dai, daj) = (alpha[i] - ai_old, alpha[j] - aj_old);
        for t in 0..m {
            // Q_ti = y_t y_i K_ti
            g[t] += yy[t] * (yy[i] * k[t * m + i] * dai + yy[j] * k[t * m + j] * daj);
        }
    }
    // rho (libsvm calculate_rho).
    let (mut ub, mut lb, mut sum_free, mut n_free) =
        (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0usize);
    for t in 0..m {
        let yg = yy[t] * g[t];
        if alpha[t] >= c {
            if yy[t] < 0.0 {
                ub = ub.min(yg);
            } else {
                lb = lb.max(yg);
            }
        } else if alpha[t] <= 0.0 {
            if yy[t] > 0.0 {
                ub = ub.min(yg);
            } else {
                lb = lb.max(yg);
            }
        } else {
            n_free += 1;
            sum_free += yg;
        }
    }
    let rho = if n_free > 0 {
        sum_free / n_free as f64
    } else {
        (ub + lb) / 2.0
    };
    (alpha, rho)
}

impl Svm {
    /// Fit with fixed `c` and absolute `gamma` (on standardised features).
    ///
    /// # Errors
    /// Bad data (empty, ragged, non-finite, one class only, more than [`MAX_TRAIN`] rows)
    /// or bad parameters.
    pub fn fit(x: &[Vec<f64>], y: &[bool], c: f64, gamma: f64, cfg: &SvmConfig) -> Result<Self> {
        cfg.validate()?;
        if !(c.is_finite() && c > 0.0) {
            return Err(NnError::invalid("c", c, "must be finite and > 0"));
        }
        if !(gamma.is_finite() && gamma > 0.0) {
            return Err(NnError::invalid("gamma", gamma, "must be finite and > 0"));
        }
        let (std, z, yv) = prepare(x, y)?;
        let n = z.len();
        let d2 = distances(&z);
        let idx: Vec<usize> = (0..n).collect();
        let (alpha, rho) = smo(&d2, n, &idx, &yv, c, gamma, cfg.tol, cfg.max_iter);
        let mut support = Vec::new();
        let mut coef = Vec::new();
        for (t, a) in alpha.iter().enumerate() {
            if *a > 0.0 {
                support.push(z[t].clone());
                coef.push(a * yv[t]);
            }
        }
        Ok(Self {
            standardizer: std,
            support,
            coef,
            rho,
            gamma,
            c,
        })
    }

    /// Choose `C` and `gamma` by stratified k-fold cross-validation on (`x`, `y`), then
    /// refit on all of it.
    ///
    /// # Errors
    /// As [`Svm::fit`]; each class needs at least `folds` samples.
    pub fn fit_cv(x: &[Vec<f64>], y: &[bool], cfg: &SvmConfig) -> Result<(Self, CvReport)> {
        cfg.validate()?;
        let (_, z, yv) = prepare(x, y)?;
        let n = z.len();
        let d = z[0].len();
        for class in [true, false] {
            let cnt = y.iter().filter(|&&v| v == class).count();
            if cnt < cfg.folds {
                return Err(NnError::InvalidData {
                    reason: format!(
                        "class {class} has {cnt} samples, fewer than {} folds",
                        cfg.folds
                    ),
                });
            }
        }
        // Stratified folds: shuffle each class, deal round-robin.
        let mut fold = vec![0usize; n];
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        for class in [true, false] {
            let mut idx: Vec<usize> = (0..n).filter(|&i| y[i] == class).collect();
            for i in (1..idx.len()).rev() {
                let j = rng.random_range(0..=i);
                idx.swap(i, j);
            }
            for (r, &i) in idx.iter().enumerate() {
                fold[i] = r % cfg.folds;
            }
        }
        // Standardisation inside CV uses all training rows (features only, no labels).
        let d2 = distances(&z);
        let mut grid = Vec::new();
        for &c in &cfg.c_grid {
            for &gm in &cfg.gamma_grid {
                let gamma = gm / d as f64;
                let mut bal = 0.0;
                for f in 0..cfg.folds {
                    let tr: Vec<usize> = (0..n).filter(|&i| fold[i] != f).collect();
                    let te: Vec<usize> = (0..n).filter(|&i| fold[i] == f).collect();
                    let (alpha, rho) = smo(&d2, n, &tr, &yv, c, gamma, cfg.tol, cfg.max_iter);
                    let (mut tp, mut p, mut tn, mut q) = (0, 0, 0, 0);
                    for &t in &te {
                        let s: f64 = tr
                            .iter()
                            .zip(&alpha)
                            .filter(|(_, a)| **a > 0.0)
                            .map(|(&i, a)| a * yv[i] * (-gamma * d2[i * n + t]).exp())
                            .sum::<f64>()
                            - rho;
                        if yv[t] > 0.0 {
                            p += 1;
                            tp += usize::from(s > 0.0);
                        } else {
                            q += 1;
                            tn += usize::from(s <= 0.0);
                        }
                    }
                    bal += 0.5 * (tp as f64 / p.max(1) as f64 + tn as f64 / q.max(1) as f64);
                }
                grid.push(CvPoint {
                    c,
                    gamma,
                    balanced_accuracy: bal / cfg.folds as f64,
                });
            }
        }
        let mut best = grid[0].clone();
        for g in &grid[1..] {
            let better = g.balanced_accuracy > best.balanced_accuracy + 1e-12
                || ((g.balanced_accuracy - best.balanced_accuracy).abs() <= 1e-12
                    && (g.c < best.c || (g.c == best.c && g.gamma < best.gamma)));
            if better {
                best = g.clone();
            }
        }
        let model = Self::fit(x, y, best.c, best.gamma, cfg)?;
        Ok((model, CvReport { grid, best }))
    }

    /// Decision value of one raw (unstandardised) feature row; > 0 means obstacle.
    ///
    /// # Errors
    /// Wrong feature count or non-finite values.
    pub fn decision(&self, x: &[f64]) -> Result<f64> {
        check_len("features", self.standardizer.mean.len(), x.len())?;
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(NnError::NonFinite {
                name: "features",
                index: i,
                value: x[i],
            });
        }
        let z = self.standardizer.apply(x);
        Ok(self
            .support
            .iter()
            .zip(&self.coef)
            .map(|(s, a)| a * (-self.gamma * sqdist(s, &z)).exp())
            .sum::<f64>()
            - self.rho)
    }

    /// True (obstacle) when the decision value is positive.
    ///
    /// # Errors
    /// As [`Svm::decision`].
    pub fn predict(&self, x: &[f64]) -> Result<bool> {
        Ok(self.decision(x)? > 0.0)
    }

    /// Save as JSON.
    ///
    /// # Errors
    /// I/O or JSON errors.
    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        let s = serde_json::to_string(self).map_err(|e| NnError::Json {
            path: path.into(),
            cause: e,
        })?;
        crate::checkpoint::write_file(path, s.as_bytes())
    }

    /// Load from JSON, checking consistency.
    ///
    /// # Errors
    /// I/O, JSON, or inconsistent dimensions / non-finite values.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let s = std::fs::read_to_string(path).map_err(|e| NnError::io(path, e))?;
        let m: Self = serde_json::from_str(&s).map_err(|e| NnError::Json {
            path: path.into(),
            cause: e,
        })?;
        let d = m.standardizer.mean.len();
        let ok = m.standardizer.std.len() == d
            && m.support.len() == m.coef.len()
            && m.support
                .iter()
                .all(|r| r.len() == d && r.iter().all(|v| v.is_finite()))
            && m.coef
                .iter()
                .chain([&m.rho, &m.gamma, &m.c])
                .all(|v| v.is_finite())
            && m.standardizer.std.iter().all(|v| v.is_finite() && *v > 0.0);
        if !ok {
            return Err(NnError::checkpoint(
                path,
                "inconsistent SVM model (dimensions or non-finite values)",
            ));
        }
        Ok(m)
    }
}

fn prepare(x: &[Vec<f64>], y: &[bool]) -> Result<(Standardizer, Vec<Vec<f64>>, Vec<f64>)> {
    check_rows(x)?;
    check_len("labels", x.len(), y.len())?;
    if x.len() > MAX_TRAIN {
        return Err(NnError::InvalidData {
            reason: format!("{} training rows, at most {MAX_TRAIN}", x.len()),
        });
    }
    if y.iter().all(|&v| v) || y.iter().all(|&v| !v) {
        return Err(NnError::InvalidData {
            reason: "SVM training needs both classes".into(),
        });
    }
    let std = Standardizer::fit(x)?;
    let z: Vec<Vec<f64>> = x.iter().map(|r| std.apply(r)).collect();
    let yv = y.iter().map(|&v| if v { 1.0 } else { -1.0 }).collect();
    Ok((std, z, yv))
}

fn distances(z: &[Vec<f64>]) -> Vec<f64> {
    let n = z.len();
    let mut d2 = vec![0.0; n * n];
    for i in 0..n {
        for j in i + 1..n {
            let v = sqdist(&z[i], &z[j]);
            d2[i * n + j] = v;
            d2[j * n + i] = v;
        }
    }
    d2
}
