//! Adam (Kingma & Ba) with its moments exposed so a checkpoint can save them.
//!
//! The update is candle-nn's `AdamW` with `weight_decay = 0` (decoupled decay
//! `theta -= lr * wd * theta` when `weight_decay > 0`):
//! `m = b1 m + (1 - b1) g`, `v = b2 v + (1 - b2) g^2`,
//! `theta -= lr * (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps)`.
//! candle's own optimisers keep their moments private, so resuming with them would
//! restart the moments; this one saves them (`optimizer.safetensors`).

use std::collections::HashMap;

use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};

use crate::config::TrainConfig;
use crate::error::{NnError, Result};

/// Adam state for a named set of variables.
#[derive(Debug)]
pub struct Adam {
    vars: Vec<(String, Var)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    step: usize,
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    weight_decay: f64,
}

impl Adam {
    /// Adam over `vars` with zero moments.
    ///
    /// # Errors
    /// An invalid config or a candle error.
    pub fn new(vars: Vec<(String, Var)>, cfg: &TrainConfig) -> Result<Self> {
        cfg.validate()?;
        let m = vars
            .iter()
            .map(|(_, v)| v.zeros_like())
            .collect::<candle_core::Result<Vec<_>>>()?;
        let v2 = vars
            .iter()
            .map(|(_, v)| v.zeros_like())
            .collect::<candle_core::Result<Vec<_>>>()?;
        Ok(Self {
            vars,
            m,
            v: v2,
            step: 0,
            lr: cfg.learning_rate,
            beta1: cfg.beta1,
            beta2: cfg.beta2,
            eps: cfg.adam_eps,
            weight_decay: cfg.weight_decay,
        })
    }

    /// Change the learning rate (a schedule calls this before each step).
    pub fn set_learning_rate(&mut self, lr: f64) {
        self.lr = lr;
    }

    /// Steps taken so far.
    pub fn step_count(&self) -> usize {
        self.step
    }

    /// One update from `grads`; variables without a gradient are left alone.
    ///
    /// # Errors
    /// A candle error.
    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.step += 1;
        let t = self.step as i32;
        let c1 = 1.0 - self.beta1.powi(t);
        let c2 = 1.0 - self.beta2.powi(t);
        for (i, (_, var)) in self.vars.iter().enumerate() {
            let Some(g) = grads.get(var) else { continue };
            // Detached: the moments must not keep the autograd graph of every step alive.
            let g = g.detach();
            let m = ((&self.m[i] * self.beta1)? + (&g * (1.0 - self.beta1))?)?.detach();
            let v = ((&self.v[i] * self.beta2)? + (g.sqr()? * (1.0 - self.beta2))?)?.detach();
            let mhat = (&m / c1)?;
            let vhat = (&v / c2)?;
            let theta = if self.weight_decay > 0.0 {
                (var.as_detached_tensor() * (1.0 - self.lr * self.weight_decay))?
            } else {
                var.as_detached_tensor()
            };
            let upd = ((mhat * self.lr)? / (vhat.sqrt()? + self.eps)?)?;
            var.set(&(theta - upd)?)?;
            self.m[i] = m;
            self.v[i] = v;
        }
        Ok(())
    }

    /// The moments as named tensors `m.<var>` and `v.<var>`.
    pub fn state(&self) -> HashMap<String, Tensor> {
        let mut out = HashMap::new();
        for (i, (name, _)) in self.vars.iter().enumerate() {
            out.insert(format!("m.{name}"), self.m[i].clone());
            out.insert(format!("v.{name}"), self.v[i].clone());
        }
        out
    }

    /// Restore moments saved by [`Adam::state`] and the step count.
    ///
    /// # Errors
    /// [`NnError::InvalidData`] on a missing, extra or mis-shaped moment.
    pub fn load_state(&mut self, state: &HashMap<String, Tensor>, step: usize) -> Result<()> {
        if state.len() != 2 * self.vars.len() {
            return Err(NnError::InvalidData {
                reason: format!(
                    "optimizer state has {} tensors, expected {}",
                    state.len(),
                    2 * self.vars.len()
                ),
            });
        }
        for (i, (name, var)) in self.vars.iter().enumerate() {
            for (prefix, slot) in [("m", 0), ("v", 1)] {
                let key = format!("{prefix}.{name}");
                let t = state.get(&key).ok_or_else(|| NnError::InvalidData {
                    reason: format!("optimizer state lacks {key}"),
                })?;
                if t.dims() != var.dims() {
                    return Err(NnError::InvalidData {
                        reason: format!("{key}: shape {:?}, expected {:?}", t.dims(), var.dims()),
                    });
                }
                let t = t.to_device(var.device())?;
                if slot == 0 {
                    self.m[i] = t;
                } else {
                    self.v[i] = t;
                }
            }
        }
        self.step = step;
        Ok(())
    }
}
