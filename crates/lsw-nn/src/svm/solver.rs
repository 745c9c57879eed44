//! The dual soft-margin solver (SMO) and [`Svm::fit`]: data preparation, the
//! squared-distance matrix, and the fit at fixed `C` and `gamma`.

use super::standardise::{check_rows, Standardizer};
use super::{Svm, SvmConfig, MAX_TRAIN};
use crate::error::{check_len, NnError, Result};

pub(super) fn sqdist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// SMO on indices `idx` of a squared-distance matrix `d2` (row-major `n x n`).
/// Returns (alpha, rho).
#[allow(clippy::too_many_arguments)]
pub(super) fn smo(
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
}

pub(super) fn prepare(
    x: &[Vec<f64>],
    y: &[bool],
) -> Result<(Standardizer, Vec<Vec<f64>>, Vec<f64>)> {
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

pub(super) fn distances(z: &[Vec<f64>]) -> Vec<f64> {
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
