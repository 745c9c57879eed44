//! Per-feature standardisation ([`Standardizer`]) and the row checks shared by fitting.

use serde::{Deserialize, Serialize};

use crate::error::{check_len, NnError, Result};

/// Per-feature standardisation fitted on training data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Standardizer {
    /// Mean of each feature.
    mean: Vec<f64>,
    /// Standard deviation of each feature (1 where it was 0).
    std: Vec<f64>,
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

    /// Mean of each feature.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// Standard deviation of each feature (1 where it was 0); every value is > 0.
    pub fn std(&self) -> &[f64] {
        &self.std
    }

    /// Number of features.
    pub fn n_features(&self) -> usize {
        self.mean.len()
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

pub(super) fn check_rows(x: &[Vec<f64>]) -> Result<usize> {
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
