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
//!
//! The code is split by concern: `features` (window features and their settings),
//! `standardise` (the per-feature standardisation), `solver` (SMO and [`Svm::fit`]),
//! `select` (cross-validation, [`Svm::fit_cv`]) and `persist` ([`Svm::save`],
//! [`Svm::load`]); everything public is re-exported here.

use serde::{Deserialize, Serialize};

use crate::error::{check_len, NnError, Result};

mod features;
mod persist;
mod select;
mod solver;
mod standardise;

pub use features::{svm_features, SvmFeatureConfig};
pub use select::{CvPoint, CvReport};
pub use standardise::Standardizer;

use solver::sqdist;

/// Largest training set the dense kernel matrix is built for.
pub const MAX_TRAIN: usize = 6000;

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
    standardizer: Standardizer,
    /// Support vectors (standardised).
    support: Vec<Vec<f64>>,
    /// `alpha_i * y_i` of each support vector.
    coef: Vec<f64>,
    /// Offset: `f(x) = sum coef_i K(sv_i, x) - rho`.
    rho: f64,
    /// Kernel width (absolute, on standardised features).
    gamma: f64,
    /// Box constraint.
    c: f64,
}

impl Svm {
    /// Feature standardisation (fitted on the training data).
    pub fn standardizer(&self) -> &Standardizer {
        &self.standardizer
    }

    /// Support vectors (standardised), one row per support vector.
    pub fn support(&self) -> &[Vec<f64>] {
        &self.support
    }

    /// `alpha_i * y_i` of each support vector (same order as [`Svm::support`]).
    pub fn coef(&self) -> &[f64] {
        &self.coef
    }

    /// Offset: `f(x) = sum coef_i K(sv_i, x) - rho`.
    pub fn rho(&self) -> f64 {
        self.rho
    }

    /// Kernel width (absolute, on standardised features).
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// Box constraint.
    pub fn c(&self) -> f64 {
        self.c
    }

    /// Number of raw features a row must have.
    pub fn n_features(&self) -> usize {
        self.standardizer.n_features()
    }

    /// Decision value of one raw (unstandardised) feature row; > 0 means obstacle.
    ///
    /// # Errors
    /// Wrong feature count or non-finite values.
    pub fn decision(&self, x: &[f64]) -> Result<f64> {
        check_len("features", self.standardizer.mean().len(), x.len())?;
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
}
