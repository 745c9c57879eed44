//! Gradients used in training, checked against independent truths: the closed-form
//! convolution kernel gradient (`conv1d_kernel_grad`, the candle conv1d workaround),
//! and central finite differences of the whole network's loss along random directions.
//! (Moved here from `tests/gradients.rs` when the workaround became crate-private.)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use candle_core::{Device, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::model::conv1d_kernel_grad;
use crate::CnnModel;

fn randn(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect()
}

/// `dw[o, c, j] = sum_{n, t} g[n, o, t] x_pad[n, c, t * stride + j]`, by loops in f64.
#[allow(clippy::too_many_arguments)]
fn closed_form_kernel_grad(
    x: &[f32],
    g: &[f32],
    (n, c, l): (usize, usize, usize),
    (o, k): (usize, usize),
    padding: usize,
    stride: usize,
    l_out: usize,
) -> Vec<f64> {
    let mut dw = vec![0.0f64; o * c * k];
    for b in 0..n {
        for oo in 0..o {
            for t in 0..l_out {
                let gv = f64::from(g[(b * o + oo) * l_out + t]);
                for cc in 0..c {
                    for j in 0..k {
                        let pos = (t * stride + j) as isize - padding as isize;
                        if pos < 0 || pos >= l as isize {
                            continue;
                        }
                        let xv = f64::from(x[(b * c + cc) * l + pos as usize]);
                        dw[(oo * c + cc) * k + j] += gv * xv;
                    }
                }
            }
        }
    }
    dw
}

#[test]
fn conv_kernel_gradients_match_the_closed_form() {
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    // (batch, in channels, length, out channels, kernel, padding, stride), including
    // the paper's k7/s2/p3 and lengths where the last layer has 1-2 outputs.
    for &(n, c, l, o, k, p, s) in &[
        (3usize, 4usize, 20usize, 5usize, 7usize, 3usize, 2usize),
        (3, 4, 20, 5, 7, 3, 1),
        (4, 2, 960, 8, 7, 3, 2),
        (8, 16, 15, 16, 7, 3, 2),
        (8, 16, 2, 16, 7, 3, 2),
        (2, 3, 17, 4, 5, 0, 3),
    ] {
        let l_out = (l + 2 * p - k) / s + 1;
        let x = randn(&mut rng, n * c * l);
        let g = randn(&mut rng, n * o * l_out);
        let xt = Tensor::from_slice(&x, (n, c, l), &dev).unwrap();
        let gt = Tensor::from_slice(&g, (n, o, l_out), &dev).unwrap();
        let ours = conv1d_kernel_grad(&xt, &gt, k, p, s)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let truth = closed_form_kernel_grad(&x, &g, (n, c, l), (o, k), p, s, l_out);
        let scale = truth.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let err = ours
            .iter()
            .zip(&truth)
            .fold(0.0f64, |m, (a, b)| m.max((f64::from(*a) - b).abs()));
        assert!(
            err <= 1e-5 * scale.max(1.0),
            "shape {:?}: max error {err} of {scale}",
            (n, c, l, o, k, p, s)
        );
    }
}

/// The loss of one fixed batch in training mode (batch statistics).
fn batch_loss(model: &CnnModel, x: &Tensor, y: &Tensor) -> f64 {
    let logits = model.cnn().forward_t(x, true).unwrap();
    let loss = candle_nn::loss::cross_entropy(&logits, y).unwrap();
    f64::from(loss.to_scalar::<f32>().unwrap())
}

#[test]
fn network_gradients_match_finite_differences() {
    let dev = Device::Cpu;
    let cfg = crate::CnnConfig {
        window: 64,
        context: 64,
        layers: 3,
        channels: 6,
        ..crate::CnnConfig::paper()
    };
    let model = CnnModel::new(&cfg, 5, &dev).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let n = 8;
    let x = Tensor::from_vec(
        randn(&mut rng, n * cfg.in_channels() * cfg.window),
        (n, cfg.in_channels(), cfg.window),
        &dev,
    )
    .unwrap();
    let labels: Vec<u32> = (0..n as u32).map(|i| i % 2).collect();
    let y = Tensor::from_slice(&labels, n, &dev).unwrap();
    let (logits, tape) = model.cnn().forward_probed(&x, true).unwrap();
    let loss = candle_nn::loss::cross_entropy(&logits, &y).unwrap();
    let mut grads = loss.backward().unwrap();
    model.cnn().correct_conv_grads(&tape, &mut grads).unwrap();
    let vars: Vec<(String, Var)> = model
        .vars()
        .unwrap()
        .into_iter()
        .filter(|(name, _)| crate::checkpoint::is_trainable(name))
        .collect();
    assert_eq!(vars.len(), 3 * cfg.layers + 2);
    for (name, var) in &vars {
        let g = grads.get(var.as_tensor()).unwrap().clone();
        let theta = var.as_tensor().copy().unwrap();
        // Directional derivative along a random unit direction d: <grad, d> against
        // (L(theta + eps d) - L(theta - eps d)) / (2 eps).
        let d = Tensor::from_vec(randn(&mut rng, theta.elem_count()), theta.shape(), &dev).unwrap();
        let norm = d
            .sqr()
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
            .sqrt();
        let d = (d / f64::from(norm)).unwrap();
        let analytic = f64::from(
            (&g * &d)
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap(),
        );
        let eps = 1e-3;
        var.set(&(&theta + (&d * eps).unwrap()).unwrap()).unwrap();
        let up = batch_loss(&model, &x, &y);
        var.set(&(&theta - (&d * eps).unwrap()).unwrap()).unwrap();
        let down = batch_loss(&model, &x, &y);
        var.set(&theta).unwrap();
        let numeric = (up - down) / (2.0 * eps);
        let gnorm = f64::from(
            g.sqr()
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap(),
        )
        .sqrt();
        eprintln!("{name}: analytic {analytic:.6} numeric {numeric:.6} grad norm {gnorm:.4}");
        assert!(
            (analytic - numeric).abs() <= 0.03 * gnorm + 1e-4,
            "{name}: analytic {analytic}, finite difference {numeric} (|grad| {gnorm})"
        );
    }
}
