//! Model selection: [`Svm::fit_cv`], stratified k-fold cross-validation over the `C` x
//! `gamma` grid, and its report ([`CvReport`], [`CvPoint`]).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::solver::{distances, prepare, smo};
use super::{Svm, SvmConfig};
use crate::error::{NnError, Result};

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

impl Svm {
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
}
