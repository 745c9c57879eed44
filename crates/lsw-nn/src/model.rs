//! The 1D CNN: `layers` x (Conv1d without bias -> batch norm -> ReLU), flatten, linear
//! head to 2 logits (`[no obstacle, obstacle]`).
//!
//! Tensor names (frozen as the checkpoint format, see docs/checkpoint-format.md), with
//! `i = 1..=layers`:
//!
//! | name | shape |
//! | --- | --- |
//! | `conv{i}.weight` | `[channels, in_i, kernel]`, `in_1 = features`, else `channels` |
//! | `bn{i}.weight`, `bn{i}.bias`, `bn{i}.running_mean`, `bn{i}.running_var` | `[channels]` |
//! | `head.weight` | `[2, channels * L_last]` |
//! | `head.bias` | `[2]` |

use std::collections::HashMap;

use crate::config::CnnConfig;
use crate::error::{check_finite, check_len, NnError, Result};
use crate::features::FeatureSeries;
use crate::weights::{CnnWeights, N_CLASSES};
use candle_core::backprop::GradStore;
use candle_core::{DType, Device, Tensor, Var, D};
use candle_nn::{
    BatchNorm, BatchNormConfig, Conv1d, Conv1dConfig, Linear, Module, ModuleT, VarBuilder, VarMap,
};

/// What [`Cnn::forward_probed`] keeps of a training forward pass so that
/// [`Cnn::correct_conv_grads`] can recompute the convolution kernel gradients.
///
/// candle 0.11.1's CPU `conv1d` ignores the contiguous copy it makes of a
/// non-contiguous kernel (`cpu_backend::conv1d`, the `else` branch multiplies with the
/// original strided buffer), and its backward pass for `Conv1D` computes the kernel
/// gradient as a `conv1d` whose kernel is `grad.transpose(0, 1)`, which is never
/// contiguous: every `conv1d` kernel gradient on the CPU is wrong (relative errors of
/// order 1 on random data; the input gradient is right). The test
/// `conv_kernel_gradients_match_the_closed_form` checks this workaround against the
/// closed-form gradient.
#[derive(Debug)]
pub(crate) struct ConvTape {
    /// Per layer: the convolution's input (detached).
    inputs: Vec<Tensor>,
    /// Per layer: a zero variable added to the convolution's output; its gradient is the
    /// gradient of the loss with respect to that output.
    probes: Vec<Var>,
}

/// The gradient of `sum(conv1d(x, w) * g)` with respect to `w` (shape `[O, C, kernel]`)
/// for `x` `[N, C, L]` and `grad_y` `[N, O, L_out]`:
/// `dw[o, c, j] = sum_{n, t} grad_y[n, o, t] * x_pad[n, c, t * stride + j]`, computed as
/// one `conv1d` over contiguous operands (batch and channel axes swapped, dilation =
/// stride).
///
/// # Errors
/// candle's shape errors.
pub(crate) fn conv1d_kernel_grad(
    x: &Tensor,
    grad_y: &Tensor,
    kernel: usize,
    padding: usize,
    stride: usize,
) -> Result<Tensor> {
    let xt = x.transpose(0, 1)?.contiguous()?; // [C, N, L]
    let gt = grad_y.transpose(0, 1)?.contiguous()?; // [O, N, L_out]
    let g = xt.conv1d(&gt, padding, 1, stride, 1)?; // [C, O, >= kernel]
    Ok(g.transpose(0, 1)?.narrow(2, 0, kernel)?.contiguous()?)
}

/// The network built from a [`VarBuilder`] (candle's usual pattern).
#[derive(Debug, Clone)]
pub struct Cnn {
    convs: Vec<Conv1d>,
    bns: Vec<BatchNorm>,
    head: Linear,
}

impl Cnn {
    /// Build the network, fetching (or creating) its variables under the names above.
    ///
    /// # Errors
    /// An invalid config, or candle's error when an existing variable has another shape.
    pub fn new(cfg: &CnnConfig, vb: VarBuilder) -> Result<Self> {
        cfg.validate()?;
        let conv_cfg = Conv1dConfig {
            padding: cfg.padding,
            stride: cfg.stride,
            dilation: 1,
            groups: 1,
            cudnn_fwd_algo: None,
        };
        let bn_cfg = BatchNormConfig {
            eps: cfg.bn_eps,
            remove_mean: true,
            affine: true,
            momentum: cfg.bn_momentum,
        };
        let mut convs = Vec::with_capacity(cfg.layers);
        let mut bns = Vec::with_capacity(cfg.layers);
        let mut cin = cfg.in_channels();
        for i in 1..=cfg.layers {
            let w = vb
                .pp(format!("conv{i}"))
                .get((cfg.channels, cin, cfg.kernel), "weight")?;
            convs.push(Conv1d::new(w, None, conv_cfg));
            bns.push(candle_nn::batch_norm(
                cfg.channels,
                bn_cfg,
                vb.pp(format!("bn{i}")),
            )?);
            cin = cfg.channels;
        }
        let head = candle_nn::linear(cfg.head_inputs()?, N_CLASSES, vb.pp("head"))?;
        Ok(Self { convs, bns, head })
    }

    /// Forward pass: `[N, features, window]` -> logits `[N, 2]`. `train` selects batch
    /// statistics (and updates the running statistics) or the running statistics.
    ///
    /// # Errors
    /// candle's shape errors.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let mut h = x.clone();
        for (conv, bn) in self.convs.iter().zip(&self.bns) {
            h = bn.forward_t(&conv.forward(&h)?, train)?.relu()?;
        }
        Ok(self.head.forward(&h.flatten_from(1)?)?)
    }

    /// [`Cnn::forward_t`] for training: the same logits, plus what
    /// [`Cnn::correct_conv_grads`] needs after `loss.backward()`.
    ///
    /// # Errors
    /// candle's shape errors.
    pub(crate) fn forward_probed(&self, x: &Tensor, train: bool) -> Result<(Tensor, ConvTape)> {
        let mut tape = ConvTape {
            inputs: Vec::with_capacity(self.convs.len()),
            probes: Vec::with_capacity(self.convs.len()),
        };
        let mut h = x.clone();
        for (conv, bn) in self.convs.iter().zip(&self.bns) {
            let y = conv.forward(&h)?;
            let probe = Var::zeros(y.shape(), y.dtype(), y.device())?;
            tape.inputs.push(h.detach());
            let y = (y + probe.as_tensor())?;
            tape.probes.push(probe);
            h = bn.forward_t(&y, train)?.relu()?;
        }
        Ok((self.head.forward(&h.flatten_from(1)?)?, tape))
    }

    /// Replace the convolution kernel gradients in `grads` (from the backward pass of a
    /// loss computed with [`Cnn::forward_probed`]) by the closed-form ones
    /// ([`conv1d_kernel_grad`]); see [`ConvTape`] for why candle's are wrong.
    ///
    /// # Errors
    /// candle's shape errors.
    pub(crate) fn correct_conv_grads(&self, tape: &ConvTape, grads: &mut GradStore) -> Result<()> {
        for ((conv, x), probe) in self.convs.iter().zip(&tape.inputs).zip(&tape.probes) {
            let Some(gy) = grads.get(probe.as_tensor()) else {
                continue;
            };
            let cfg = conv.config();
            let gw = conv1d_kernel_grad(x, gy, conv.weight().dim(2)?, cfg.padding, cfg.stride)?;
            grads.insert(conv.weight(), gw);
        }
        Ok(())
    }

    /// The output of every block (after ReLU) and the logits, for inspection.
    ///
    /// # Errors
    /// candle's shape errors.
    pub fn forward_layers(&self, x: &Tensor, train: bool) -> Result<Vec<Tensor>> {
        let mut out = Vec::with_capacity(self.convs.len() + 1);
        let mut h = x.clone();
        for (conv, bn) in self.convs.iter().zip(&self.bns) {
            h = bn.forward_t(&conv.forward(&h)?, train)?.relu()?;
            out.push(h.clone());
        }
        out.push(self.head.forward(&h.flatten_from(1)?)?);
        Ok(out)
    }
}

impl ModuleT for Cnn {
    fn forward_t(&self, xs: &Tensor, train: bool) -> candle_core::Result<Tensor> {
        Cnn::forward_t(self, xs, train).map_err(|e| match e {
            NnError::Candle(c) => c,
            other => candle_core::Error::Msg(other.to_string()),
        })
    }
}

/// A network with its weights: config, [`VarMap`], device.
#[derive(Clone)]
pub struct CnnModel {
    cfg: CnnConfig,
    varmap: VarMap,
    cnn: Cnn,
    device: Device,
}

impl std::fmt::Debug for CnnModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CnnModel")
            .field("cfg", &self.cfg)
            .field("device", &self.device)
            .finish()
    }
}

impl CnnModel {
    /// A freshly initialised network (seeded, repeatable; see the init rules in
    /// docs/nn.md).
    ///
    /// # Errors
    /// An invalid config or a candle error.
    pub fn new(cfg: &CnnConfig, seed: u64, device: &Device) -> Result<Self> {
        Self::from_weights(&CnnWeights::init(cfg, seed)?, device)
    }

    /// A network holding `weights` (their config and values) on `device`.
    ///
    /// # Errors
    /// A candle error.
    pub fn from_weights(weights: &CnnWeights, device: &Device) -> Result<Self> {
        let cfg = weights.config();
        let varmap = VarMap::new();
        {
            let mut data = varmap.data().lock().map_err(|_| NnError::InvalidData {
                reason: "poisoned VarMap lock".into(),
            })?;
            for (name, shape, vals) in weights.iter() {
                let t = Tensor::from_slice(vals, shape, device)?;
                data.insert(name.to_string(), Var::from_tensor(&t)?);
            }
        }
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, device);
        let cnn = Cnn::new(cfg, vb)?;
        Ok(Self {
            cfg: cfg.clone(),
            varmap,
            cnn,
            device: device.clone(),
        })
    }

    /// A copy of every parameter as plain f32 arrays (for the
    /// [`engine`](crate::engine) and for saving).
    ///
    /// # Errors
    /// A poisoned lock or a candle error.
    pub fn weights(&self) -> Result<CnnWeights> {
        let mut out = Vec::new();
        for (name, var) in self.vars()? {
            let t = var.as_tensor().to_device(&Device::Cpu)?;
            let shape = t.dims().to_vec();
            let values = t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
            out.push((name, shape, values));
        }
        CnnWeights::new(&self.cfg, out)
    }

    /// The configuration.
    pub fn config(&self) -> &CnnConfig {
        &self.cfg
    }

    /// The network.
    pub fn cnn(&self) -> &Cnn {
        &self.cnn
    }

    /// The variables (weights and batch-norm running statistics).
    pub fn varmap(&self) -> &VarMap {
        &self.varmap
    }

    /// The device the weights live on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// All variables by name (shared handles: setting one changes the model).
    ///
    /// # Errors
    /// A poisoned lock.
    pub fn vars(&self) -> Result<Vec<(String, Var)>> {
        let data = self
            .varmap
            .data()
            .lock()
            .map_err(|_| NnError::InvalidData {
                reason: "poisoned VarMap lock".into(),
            })?;
        let mut v: Vec<(String, Var)> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(v)
    }

    /// Copies of every tensor by name.
    ///
    /// # Errors
    /// A poisoned lock or a candle error.
    pub fn snapshot(&self) -> Result<HashMap<String, Tensor>> {
        self.vars()?
            .into_iter()
            .map(|(k, v)| Ok((k, v.as_tensor().copy()?)))
            .collect()
    }

    /// Overwrite every variable from `values` (names and shapes must match exactly).
    ///
    /// # Errors
    /// [`NnError::InvalidData`] on a missing, extra or mis-shaped tensor.
    pub fn restore(&self, values: &HashMap<String, Tensor>) -> Result<()> {
        let vars = self.vars()?;
        if vars.len() != values.len() {
            return Err(NnError::InvalidData {
                reason: format!("expected {} tensors, got {}", vars.len(), values.len()),
            });
        }
        for (name, var) in vars {
            let t = values.get(&name).ok_or_else(|| NnError::InvalidData {
                reason: format!("missing tensor {name}"),
            })?;
            if t.dims() != var.dims() {
                return Err(NnError::InvalidData {
                    reason: format!("{name}: shape {:?}, expected {:?}", t.dims(), var.dims()),
                });
            }
            var.set(&t.to_device(&self.device)?.to_dtype(DType::F32)?)?;
        }
        Ok(())
    }

    /// Values per window: `features * window`.
    pub fn window_len(&self) -> usize {
        self.cfg.in_channels() * self.cfg.window
    }

    /// Logits `[N, 2]` (eval mode) of `windows` (`N * features * window` values,
    /// channel-major, already normalised, see [`crate::FeatureSeries`]).
    ///
    /// # Errors
    /// A length that is not a multiple of the window size, non-finite values, candle errors.
    pub fn logits(&self, windows: &[f32]) -> Result<Tensor> {
        let x = self.windows_tensor(windows)?;
        check_finite("windows", windows)?;
        self.cnn.forward_t(&x, false)
    }

    /// `windows` (`N * features * window` values, channel-major) as the network's input
    /// tensor `[N, features, window]` on the model's device.
    ///
    /// # Errors
    /// [`NnError::LengthMismatch`] for an empty input or a length that is not a multiple
    /// of [`CnnModel::window_len`]; candle errors.
    pub fn windows_tensor(&self, windows: &[f32]) -> Result<Tensor> {
        let wl = self.window_len();
        if windows.is_empty() || !windows.len().is_multiple_of(wl) {
            return Err(NnError::LengthMismatch {
                name: "windows",
                expected: wl * (windows.len() / wl).max(1),
                got: windows.len(),
            });
        }
        let n = windows.len() / wl;
        Ok(Tensor::from_slice(
            windows,
            (n, self.cfg.in_channels(), self.cfg.window),
            &self.device,
        )?)
    }

    /// `p(obstacle) = softmax(logits)[1]` of every window into `out` (one per window).
    ///
    /// # Errors
    /// As [`CnnModel::logits`]; `out` must hold exactly one value per window.
    pub fn score_windows_into(&self, windows: &[f32], out: &mut [f32]) -> Result<()> {
        let wl = self.window_len();
        check_len("scores", windows.len() / wl.max(1), out.len())?;
        let p = candle_nn::ops::softmax(&self.logits(windows)?, D::Minus1)?;
        let p1 = p.narrow(1, 1, 1)?.flatten_all()?.to_vec1::<f32>()?;
        out.copy_from_slice(&p1);
        Ok(())
    }

    /// p(obstacle) of every window.
    ///
    /// # Errors
    /// As [`CnnModel::logits`].
    pub fn score_windows(&self, windows: &[f32]) -> Result<Vec<f32>> {
        let mut out = vec![0.0; windows.len() / self.window_len().max(1)];
        self.score_windows_into(windows, &mut out)?;
        Ok(out)
    }

    /// p(obstacle) of the windows of `series` ending at `ends` (exclusive ends), scored
    /// in batches of `batch`.
    ///
    /// # Errors
    /// An end without full context, or as [`CnnModel::logits`].
    pub fn score_series(
        &self,
        series: &FeatureSeries,
        ends: &[usize],
        batch: usize,
    ) -> Result<Vec<f32>> {
        let wl = self.window_len();
        let batch = batch.max(1);
        let mut buf = vec![0.0f32; wl * batch.min(ends.len().max(1))];
        let mut out = Vec::with_capacity(ends.len());
        for chunk in ends.chunks(batch) {
            let b = &mut buf[..chunk.len() * wl];
            for (e, w) in chunk.iter().zip(b.chunks_exact_mut(wl)) {
                series.write_window(&self.cfg, *e, w)?;
            }
            out.extend(self.score_windows(b)?);
        }
        Ok(out)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::weights::expected_tensors;

    fn tiny() -> CnnConfig {
        CnnConfig {
            window: 32,
            context: 64,
            layers: 3,
            channels: 8,
            ..CnnConfig::paper()
        }
    }

    #[test]
    fn shapes_through_every_layer() {
        let cfg = tiny();
        let m = CnnModel::new(&cfg, 1, &Device::Cpu).unwrap();
        let x = Tensor::zeros((5, 2, 32), DType::F32, &Device::Cpu).unwrap();
        let outs = m.cnn().forward_layers(&x, false).unwrap();
        let lens = cfg.layer_lengths().unwrap();
        assert_eq!(lens, vec![16, 8, 4]);
        for (o, l) in outs.iter().zip(&lens) {
            assert_eq!(o.dims(), &[5, 8, *l]);
        }
        assert_eq!(outs[3].dims(), &[5, 2]);
        let names: Vec<String> = m.vars().unwrap().into_iter().map(|(n, _)| n).collect();
        let want: Vec<String> = expected_tensors(&cfg)
            .unwrap()
            .into_iter()
            .map(|(n, _)| n)
            .collect();
        assert_eq!(names, want);
        for ((_, v), (_, s)) in m
            .vars()
            .unwrap()
            .iter()
            .zip(expected_tensors(&cfg).unwrap())
        {
            assert_eq!(v.dims(), s.as_slice());
        }
    }

    #[test]
    fn odd_depths_and_widths_work() {
        for (layers, channels, window) in [(1, 1, 7), (5, 3, 100), (2, 16, 9)] {
            let cfg = CnnConfig {
                window,
                context: window,
                layers,
                channels,
                ..CnnConfig::paper()
            };
            let m = CnnModel::new(&cfg, 0, &Device::Cpu).unwrap();
            let p = m.score_windows(&vec![0.5; 3 * 2 * window]).unwrap();
            assert_eq!(p.len(), 3);
            assert!(p.iter().all(|v| (0.0..=1.0).contains(v)));
        }
    }

    #[test]
    fn init_is_seeded() {
        let a = CnnModel::new(&tiny(), 7, &Device::Cpu).unwrap();
        let b = CnnModel::new(&tiny(), 7, &Device::Cpu).unwrap();
        let c = CnnModel::new(&tiny(), 8, &Device::Cpu).unwrap();
        let x: Vec<f32> = (0..2 * 2 * 32).map(|i| (i as f32 * 0.1).sin()).collect();
        assert_eq!(a.score_windows(&x).unwrap(), b.score_windows(&x).unwrap());
        assert_ne!(a.score_windows(&x).unwrap(), c.score_windows(&x).unwrap());
    }

    #[test]
    fn wrong_window_lengths_are_errors() {
        let m = CnnModel::new(&tiny(), 1, &Device::Cpu).unwrap();
        assert!(m.score_windows(&[0.0; 63]).is_err());
        assert!(m.score_windows(&[]).is_err());
        let mut bad = vec![0.0; 64];
        bad[3] = f32::INFINITY;
        assert!(matches!(
            m.score_windows(&bad),
            Err(NnError::NonFinite { index: 3, .. })
        ));
    }
}
