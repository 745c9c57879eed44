//! An int8 inference path for the CNN: `u8` activations, `s8` weights, exact `i32`
//! accumulation on the fastest GEMM kernel of the machine ([`Kernel::detect`]), and an
//! f32 epilogue per layer.
//!
//! Quantisation (static, from an [`Int8Calibration`]):
//! - **Weights**: per output channel, symmetric: `s_w[o] = max_k |w'[k, o]| / 127`,
//!   `q_w = round(w' / s_w[o])` in `[-127, 127]`, from the f32 engine's folded weights
//!   (batch norm already inside `w'`).
//! - **Activations**: `u8`. The inputs of layers 2.. follow a ReLU, so they are
//!   non-negative: zero point 0, `s = max / 255`. Layer 1's input is signed (z-scored
//!   features): zero point 128, `s = max|x| / 127`, `q = clamp(round(x / s), -128, 127)
//!   + 128`, so its zero padding is the byte 128 and the GEMM's `sum_k q_a q_w` carries
//!   `128 * sum_k q_w[k, o]`, subtracted exactly in `i32` per output column.
//! - **Epilogue** (f32, per output value): `y = (acc - comp[o]) * s_in * s_w[o] + b[o]`,
//!   then ReLU and the next layer's quantisation in one step,
//!   `q = clamp(round(y / s_next), 0, 255)` (round half up), written straight into the
//!   next layer's zero-padded `u8` buffer. After the last layer the ReLU output is kept in
//!   f32 for the linear head, which runs in f32 as in [`Engine`].
//!
//! Calibration: the ranges start at the **maximum** of `|x|` per layer input over the
//! calibration windows (onnxruntime's `MinMax`), and are then **tuned on the output**:
//! a common factor `2^(-j/2)` and then per-layer factors are kept wherever they lower the
//! mean `|p_int8 - p_f32|` over (up to 256 of) the calibration windows. The maximum
//! alone is far too wide for this network: on the field study's model the activations
//! are heavy-tailed (the typical value is about 1/100 of the maximum, and a high
//! percentile or the MSE-optimal range stays within 2x of the maximum), so most values
//! fell into the lowest few steps and the int8 network's TNR on the held-out day dropped
//! from 98.0 % to 33.6 %. The tuned ranges sit near 1/30 of the maxima and leave
//! Table I unchanged (docs/benchmarks.md). The tuning compares outputs only on the
//! calibration windows, so pass training-day windows like the ones the network will see
//! (normalised features of real or simulated recordings, both classes), never test data.
//!
//! Layout and batches are those of [`Engine`]: time-major zero-padded buffers, one GEMM
//! per layer on a strided view; one thread runs a batch window by window (measured
//! faster than one GEMM over the batch: each layer's working set stays in the L2
//! cache), `threads > 1` runs the whole batch as one GEMM per layer on a team of that
//! many threads (the caller and `threads - 1` pool workers): each thread computes its
//! share of every layer and that share's epilogue, and the team meets at a spinning
//! barrier between layers, so a pass wakes the pool once. On AMX the share is a part
//! of the column panels for all rows, so each thread streams only its part of the
//! weights (on this pool's 2-core Xeon the paper network's two halves of the int8
//! weights stay in the two L2 caches); on the other kernels it is a part of the rows
//! for all columns, so each thread reads mostly the activations it wrote itself (a
//! layer with few rows, bound by streaming its weights, shares its panels instead). The
//! result is bit for bit the one-thread result. With AMX the epilogue runs on each
//! 32 x 32 block of accumulators while it is in the L1 cache, and with VNNI on the
//! registers of the last `K` block, so the `i32` results are never stored. Every
//! buffer lives in the [`Int8Workspace`], with 64 bytes of slack so that every GEMM row
//! takes the SIMD path, and used from its first 64-byte-aligned byte on (an AMX tile
//! row then never spans two cache lines, and two threads' columns never share one; 2
//! threads, paper network, batch 1: 0.17-0.20 ms against 0.21-0.24 ms before, in the
//! faster 7 of 10 interleaved runs). [`Int8Engine::forward`] allocates nothing itself
//! (rayon's spawned jobs aside, with `threads > 1`).
//!
//! ```
//! # #[cfg(not(feature = "train"))]
//! # fn main() {}
//! # #[cfg(feature = "train")]
//! # fn main() -> lsw_nn::Result<()> {
//! use lsw_nn::engine::{Engine, Int8Calibration, Int8Engine, Int8Workspace, EngineConfig};
//! use lsw_nn::{CnnConfig, CnnModel, Device};
//! let cfg = CnnConfig { window: 64, context: 128, layers: 3, channels: 8, ..CnnConfig::paper() };
//! let engine = Engine::from_model(&CnnModel::new(&cfg, 42, &Device::Cpu)?)?;
//! let calib_windows: Vec<f32> = (0..8 * engine.window_len()).map(|i| (i as f32 * 0.37).sin()).collect();
//! let calib = Int8Calibration::from_windows(&engine, &calib_windows, 8)?;
//! let q = Int8Engine::new(&engine, &calib, EngineConfig::default())?;
//! let mut ws = Int8Workspace::new(&q, 2);
//! let mut p = [0.0f32; 2];
//! q.forward(&calib_windows[..2 * engine.window_len()], 2, &mut ws, &mut p)?;
//! assert!(p.iter().all(|p| (0.0..=1.0).contains(p)));
//! # Ok(())
//! # }
//! ```

use std::sync::Arc;

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use serde::{Deserialize, Serialize};

use super::qgemm::{run_layers, Kernel, LayerStep, PackedB, Team};
use super::{Engine, EngineConfig, Shape};
use crate::error::{check_finite, check_len, NnError, Result};

/// Bytes after every `u8` activation buffer, so that the SIMD kernels' reads past the
/// last row's `kdim` (up to 63 bytes for AMX) stay inside it.
const SLACK: usize = 64;

/// The zero point of layer 1's (signed) input.
const ZERO_POINT_IN: u8 = 128;

/// Per-layer activation ranges of a network, measured on f32 calibration windows; the
/// static quantisation parameters of an [`Int8Engine`]. Serialises to JSON
/// ([`Int8Calibration::to_json`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Int8Calibration {
    /// Format version ([`Int8Calibration::VERSION`]).
    version: u32,
    /// How `input_range` was measured.
    method: String,
    /// Windows it was measured on.
    windows: usize,
    /// The network's input channels and window length.
    in_channels: usize,
    window: usize,
    /// Input channels of every layer (the network's shape, checked on use).
    layer_inputs: Vec<usize>,
    /// Per layer: the range its input is quantised over (> 0), larger values saturate:
    /// the largest `|x|` over the calibration windows, tuned on the output.
    input_range: Vec<f32>,
}

/// Most calibration windows [`Int8Calibration::from_windows`] tunes the ranges on.
pub const TUNING_WINDOWS: usize = 256;

impl Int8Calibration {
    /// The current format version.
    pub const VERSION: u32 = 1;

    /// Calibrate on `n_windows` windows (laid out as for [`Engine::forward`]): measure
    /// the largest `|x|` entering every layer of `engine`'s folded f32 network, then
    /// tune the ranges on the network's output (see the module docs): starting from the
    /// maxima, a common factor `2^(-j/2)`, `j = 0..=16`, and then one pass of per-layer
    /// factors `2^(±1/2)`, `2^(±1)`, each kept where it lowers the mean `|p_int8 - p_f32|`
    /// over up to [`TUNING_WINDOWS`] of the windows (evenly spread). A layer whose inputs
    /// were all zero gets 1.0 (any scale represents zero exactly).
    ///
    /// # Errors
    /// [`NnError::InvalidConfig`] for `n_windows == 0`; [`NnError::LengthMismatch`] for
    /// `windows.len() != n_windows * engine.window_len()`; [`NnError::NonFinite`] for a
    /// NaN or infinite value.
    pub fn from_windows(engine: &Engine, windows: &[f32], n_windows: usize) -> Result<Self> {
        let mut calib = Self::measure(engine, windows, n_windows, "max |x|, tuned on the output")?;
        // the tuning set: up to TUNING_WINDOWS windows, evenly spread
        let wl = engine.window_len();
        let step = n_windows.div_ceil(TUNING_WINDOWS).max(1);
        let tune: Vec<f32> = windows
            .chunks_exact(wl)
            .step_by(step)
            .flatten()
            .copied()
            .collect();
        let nt = tune.len() / wl;
        const CHUNK: usize = 16;
        let mut want = vec![0.0f32; nt];
        let mut ws = super::Workspace::new(engine, CHUNK);
        for (x, p) in tune.chunks(CHUNK * wl).zip(want.chunks_mut(CHUNK)) {
            engine.forward(x, p.len(), &mut ws, p)?;
        }
        let kernel = Kernel::detect();
        let mut got = vec![0.0f32; nt];
        let mut cost = |c: &Self| -> Result<f64> {
            let q = Int8Engine::with_kernel(engine, c, EngineConfig::default(), kernel)?;
            let mut qws = Int8Workspace::new(&q, CHUNK);
            for (x, p) in tune.chunks(CHUNK * wl).zip(got.chunks_mut(CHUNK)) {
                q.forward(x, p.len(), &mut qws, p)?;
            }
            Ok(want
                .iter()
                .zip(&got)
                .map(|(a, b)| f64::from((a - b).abs()))
                .sum::<f64>()
                / nt as f64)
        };
        let base = calib.input_range.clone();
        let mut best = (cost(&calib)?, base.clone());
        for j in 1..=16 {
            let f = (-(j as f32) / 2.0).exp2();
            calib.input_range = base.iter().map(|r| r * f).collect();
            let c = cost(&calib)?;
            if c < best.0 {
                best = (c, calib.input_range.clone());
            }
        }
        for layer in 0..base.len() {
            for f in [
                0.5f32,
                std::f32::consts::FRAC_1_SQRT_2,
                std::f32::consts::SQRT_2,
                2.0,
            ] {
                let mut r = best.1.clone();
                r[layer] *= f;
                calib.input_range = r;
                let c = cost(&calib)?;
                if c < best.0 {
                    best = (c, calib.input_range.clone());
                }
            }
        }
        calib.input_range = best.1;
        calib.validate()?;
        Ok(calib)
    }

    /// The largest `|x|` entering every layer (the untuned ranges).
    fn measure(engine: &Engine, windows: &[f32], n_windows: usize, method: &str) -> Result<Self> {
        if n_windows == 0 {
            return Err(NnError::invalid("n_windows", 0.0, "must be >= 1"));
        }
        check_len(
            "windows",
            n_windows.saturating_mul(engine.window_len()),
            windows.len(),
        )?;
        check_finite("windows", windows)?;
        let layers = &engine.layers;
        let mut bufs: Vec<Vec<f32>> = layers
            .iter()
            .map(|l| vec![0.0; l.shape.input_len(1)])
            .collect();
        let dst_len = layers
            .iter()
            .map(|l| l.shape.l_out * l.shape.cout)
            .max()
            .unwrap_or(0);
        let mut dst = vec![0.0f32; dst_len];
        let mut max = vec![0.0f32; layers.len()];
        for win in windows.chunks_exact(engine.window_len()) {
            if let (Some(first), Some(m0)) = (layers.first(), max.first_mut()) {
                let a0 = &mut bufs[0];
                for t in 0..engine.window {
                    for c in 0..first.shape.cin {
                        let v = win[c * engine.window + t];
                        a0[(first.shape.padding + t) * first.shape.cin + c] = v;
                        *m0 = m0.max(v.abs());
                    }
                }
            }
            for (i, layer) in layers.iter().enumerate() {
                let (m, kc, cout) = (
                    layer.shape.l_out,
                    layer.shape.kernel * layer.shape.cin,
                    layer.shape.cout,
                );
                let d = &mut dst[..m * cout];
                {
                    let a = MatRef::from_row_major_slice_with_stride(
                        &bufs[i],
                        m,
                        kc,
                        layer.shape.stride * layer.shape.cin,
                    );
                    let w = MatRef::from_row_major_slice(&layer.w, kc, cout);
                    let dm = MatMut::from_row_major_slice_mut(d, m, cout);
                    matmul(dm, Accum::Replace, a, w, 1.0f32, Par::Seq);
                }
                let Some(next) = layers.get(i + 1) else {
                    break;
                };
                let nb = &mut bufs[i + 1];
                let mut mx = max[i + 1];
                for (t, row) in d.chunks_exact(cout).enumerate() {
                    let start = (next.shape.padding + t) * cout;
                    for ((o, &s), &bias) in
                        nb[start..start + cout].iter_mut().zip(row).zip(&layer.b)
                    {
                        let v = (s + bias).max(0.0);
                        *o = v;
                        mx = mx.max(v);
                    }
                }
                max[i + 1] = mx;
            }
        }
        let range: Vec<f32> = max.iter().map(|&m| if m > 0.0 { m } else { 1.0 }).collect();
        Ok(Self {
            version: Self::VERSION,
            method: method.to_string(),
            windows: n_windows,
            in_channels: engine.in_channels,
            window: engine.window,
            layer_inputs: layers.iter().map(|l| l.shape.cin).collect(),
            input_range: range,
        })
    }

    /// The format version this calibration was written with.
    pub fn version(&self) -> u32 {
        self.version
    }

    /// Windows it was measured on.
    pub fn windows(&self) -> usize {
        self.windows
    }

    /// Per layer: the range its input is quantised over (larger values saturate).
    pub fn input_range(&self) -> &[f32] {
        &self.input_range
    }

    /// Per layer: the input's quantisation step (`max / 127` for layer 1, zero point
    /// 128; `max / 255` for the others, zero point 0).
    pub fn input_scales(&self) -> Vec<f32> {
        self.input_range
            .iter()
            .enumerate()
            .map(|(i, &m)| if i == 0 { m / 127.0 } else { m / 255.0 })
            .collect()
    }

    /// The calibration as JSON.
    ///
    /// # Errors
    /// [`NnError::InvalidData`] when serialisation fails (it cannot for finite values).
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string_pretty(self).map_err(|e| NnError::InvalidData {
            reason: format!("int8 calibration: {e}"),
        })
    }

    /// A calibration from [`Int8Calibration::to_json`]'s output, checked
    /// ([`Int8Calibration::validate`]).
    ///
    /// # Errors
    /// [`NnError::InvalidData`] for malformed JSON, another version, or bad values.
    pub fn from_json(json: &str) -> Result<Self> {
        let c: Self = serde_json::from_str(json).map_err(|e| NnError::InvalidData {
            reason: format!("int8 calibration: {e}"),
        })?;
        c.validate()?;
        Ok(c)
    }

    /// Check the version and that every range is finite and positive.
    ///
    /// # Errors
    /// [`NnError::InvalidData`] naming what is wrong.
    pub fn validate(&self) -> Result<()> {
        if self.version != Self::VERSION {
            return Err(NnError::InvalidData {
                reason: format!(
                    "int8 calibration version {} (this build reads {})",
                    self.version,
                    Self::VERSION
                ),
            });
        }
        if self.input_range.len() != self.layer_inputs.len() {
            return Err(NnError::InvalidData {
                reason: format!(
                    "int8 calibration has {} ranges for {} layers",
                    self.input_range.len(),
                    self.layer_inputs.len()
                ),
            });
        }
        if let Some((i, m)) = self
            .input_range
            .iter()
            .enumerate()
            .find(|(_, m)| !m.is_finite() || **m <= 0.0)
        {
            return Err(NnError::InvalidData {
                reason: format!(
                    "int8 calibration: layer {} input range {m} (must be finite and > 0)",
                    i + 1
                ),
            });
        }
        Ok(())
    }

    /// Check that this calibration was made for `engine`'s network.
    fn check_matches(&self, engine: &Engine) -> Result<()> {
        let shape: Vec<usize> = engine.layers.iter().map(|l| l.shape.cin).collect();
        self.check_shape(engine.in_channels, engine.window, &shape)
    }

    /// Check the version and that this calibration was made for a network of `config`'s
    /// shape (what [`Int8Engine::new`] checks, without building an engine).
    ///
    /// # Errors
    /// [`NnError::InvalidData`] for another version, bad ranges or another shape.
    pub fn check_config(&self, config: &crate::CnnConfig) -> Result<()> {
        let shape: Vec<usize> = (0..config.layers)
            .map(|i| {
                if i == 0 {
                    config.in_channels()
                } else {
                    config.channels
                }
            })
            .collect();
        self.check_shape(config.in_channels(), config.window, &shape)
    }

    /// [`Int8Calibration::validate`], then the input and the layers' input channels.
    fn check_shape(&self, in_channels: usize, window: usize, shape: &[usize]) -> Result<()> {
        self.validate()?;
        if self.in_channels != in_channels || self.window != window || self.layer_inputs != shape {
            return Err(NnError::InvalidData {
                reason: format!(
                    "int8 calibration for {} x {} input, layer inputs {:?}; the engine has \
                     {} x {}, {:?}",
                    self.in_channels, self.window, self.layer_inputs, in_channels, window, shape
                ),
            });
        }
        Ok(())
    }
}

/// One quantised convolution block.
#[derive(Debug, Clone)]
struct QLayer {
    shape: Shape,
    /// The `s8` weights `[kernel * cin, cout]`, packed.
    w: PackedB,
    /// `zero_point * sum_k q_w[k, o]`, subtracted from the accumulators.
    comp: Vec<i32>,
    /// `s_in * s_w[o] / s_next` (last layer: `s_in * s_w[o]`).
    mult: Vec<f32>,
    /// `b[o] / s_next` (last layer: `b[o]`).
    add: Vec<f32>,
}

impl QLayer {
    /// The padded `u8` input for `batch` windows, with the SIMD slack.
    fn input_len(&self, batch: usize) -> usize {
        self.shape.input_len(batch) + SLACK
    }
}

/// The CNN's forward pass in int8 (see the module docs), built from an [`Engine`] and an
/// [`Int8Calibration`].
#[derive(Debug, Clone)]
pub struct Int8Engine {
    in_channels: usize,
    window: usize,
    /// `1 / s_in` of layer 1.
    in_inv_scale: f32,
    layers: Vec<QLayer>,
    head_w: Vec<f32>,
    head_b: [f32; 2],
    kernel: Kernel,
    threads: usize,
    /// The workers of a multi-thread engine (shared by its clones).
    team: Option<Arc<Team>>,
}

/// Preallocated buffers of [`Int8Engine::forward`] for up to `max_batch` windows.
#[derive(Debug, Clone)]
pub struct Int8Workspace {
    max_batch: usize,
    geometry: Vec<Shape>,
    /// Per layer: its zero-padded `u8` input (layer 1 padded with its zero point 128).
    acts: Vec<Vec<u8>>,
    /// The head's f32 input `[batch][l_last][channels]`.
    head: Vec<f32>,
    /// The current layer's accumulators `[m_rows][cout]`.
    dst: Vec<i32>,
}

impl Int8Workspace {
    /// Buffers for `engine` and batches of up to `max_batch` windows (at least 1).
    pub fn new(engine: &Int8Engine, max_batch: usize) -> Self {
        let max_batch = max_batch.max(1);
        let acts = engine
            .layers
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let fill = if i == 0 { ZERO_POINT_IN } else { 0 };
                super::aligned_vec(fill, l.input_len(max_batch))
            })
            .collect();
        let dst_len = engine
            .layers
            .iter()
            .map(|l| l.shape.m_rows(max_batch) * l.shape.cout)
            .max()
            .unwrap_or(0);
        Self {
            max_batch,
            geometry: engine.layers.iter().map(|l| l.shape).collect(),
            acts,
            head: super::aligned_vec(0.0, max_batch * engine.head_w.len() / 2),
            dst: super::aligned_vec(0, dst_len),
        }
    }

    /// The largest batch this workspace holds.
    pub fn max_batch(&self) -> usize {
        self.max_batch
    }
}

/// Per-output-channel symmetric `s8` quantisation of `w` (`[kdim, n]` row-major):
/// the quantised weights and each column's scale.
fn quantise_weights(w: &[f32], kdim: usize, n: usize) -> (Vec<i8>, Vec<f32>) {
    let mut scale = vec![0.0f32; n];
    for row in w.chunks_exact(n) {
        for (s, &v) in scale.iter_mut().zip(row) {
            *s = s.max(v.abs());
        }
    }
    for s in &mut scale {
        *s = if *s > 0.0 { *s / 127.0 } else { 1.0 };
    }
    let mut q = vec![0i8; kdim * n];
    for (qrow, row) in q.chunks_exact_mut(n).zip(w.chunks_exact(n)) {
        for ((qv, &v), &s) in qrow.iter_mut().zip(row).zip(&scale) {
            *qv = (v / s).round().clamp(-127.0, 127.0) as i8;
        }
    }
    (q, scale)
}

impl Int8Engine {
    /// The int8 engine for `engine`'s network with `calib`'s ranges, on the best kernel of
    /// this machine ([`Kernel::detect`]) and `config.threads` threads.
    ///
    /// # Errors
    /// A calibration of another version, made for another network, or with a
    /// non-finite or non-positive range ([`NnError::InvalidData`]); `threads == 0` or a
    /// pool that cannot start ([`NnError::InvalidConfig`]).
    pub fn new(engine: &Engine, calib: &Int8Calibration, config: EngineConfig) -> Result<Self> {
        Self::with_kernel(engine, calib, config, Kernel::detect())
    }

    /// [`Int8Engine::new`] on a given kernel.
    ///
    /// # Errors
    /// As [`Int8Engine::new`], and [`NnError::InvalidConfig`] when this machine lacks
    /// `kernel`.
    pub fn with_kernel(
        engine: &Engine,
        calib: &Int8Calibration,
        config: EngineConfig,
        kernel: Kernel,
    ) -> Result<Self> {
        let kernel = kernel.require()?;
        calib.check_matches(engine)?;
        if config.threads == 0 {
            return Err(NnError::invalid("threads", 0.0, "must be >= 1"));
        }
        let scales = calib.input_scales();
        let n_layers = engine.layers.len();
        let mut layers = Vec::with_capacity(n_layers);
        for (i, l) in engine.layers.iter().enumerate() {
            let shape = l.shape;
            let (cin, cout) = (shape.cin, shape.cout);
            let kdim = shape.kernel * cin;
            let (q, sw) = quantise_weights(&l.w, kdim, cout);
            let w = PackedB::new(&q, kdim, cout)?;
            let zero = if i == 0 { i32::from(ZERO_POINT_IN) } else { 0 };
            let comp = w.col_sums().iter().map(|&s| zero * s).collect();
            let s_in = scales[i];
            let s_next = scales.get(i + 1).copied().unwrap_or(1.0);
            let mult = sw.iter().map(|&s| s_in * s / s_next).collect();
            let add = l.b.iter().map(|&b| b / s_next).collect();
            layers.push(QLayer {
                shape,
                w,
                comp,
                mult,
                add,
            });
        }
        let team = if config.threads > 1 {
            Some(Arc::new(Team::new(config.threads)?))
        } else {
            None
        };
        Ok(Self {
            in_channels: engine.in_channels,
            window: engine.window,
            in_inv_scale: scales.first().map_or(1.0, |s| 1.0 / s),
            layers,
            head_w: engine.head_w.clone(),
            head_b: [engine.head_b[0], engine.head_b[1]],
            kernel,
            threads: config.threads,
            team,
        })
    }

    /// The GEMM kernel this engine runs.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// The GEMM threads.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Input channels per window.
    pub fn in_channels(&self) -> usize {
        self.in_channels
    }

    /// Samples per channel of a window.
    pub fn window(&self) -> usize {
        self.window
    }

    /// Values per window: `in_channels * window`.
    pub fn window_len(&self) -> usize {
        self.in_channels * self.window
    }

    /// p(obstacle) of each of `batch` windows into `out`, as [`Engine::forward`] but in
    /// int8 (so within quantisation error of it, not equal). Allocates nothing.
    ///
    /// # Errors
    /// [`NnError::InvalidConfig`] for `batch == 0`, a batch above
    /// [`Int8Workspace::max_batch`] or a workspace made for another network;
    /// [`NnError::LengthMismatch`] for `input` or `out` of the wrong length;
    /// [`NnError::NonFinite`] for a NaN or infinite input value.
    pub fn forward(
        &self,
        input: &[f32],
        batch: usize,
        ws: &mut Int8Workspace,
        out: &mut [f32],
    ) -> Result<()> {
        super::check_forward(
            super::ForwardArgs {
                batch,
                max_batch: ws.max_batch,
                workspace_matches: ws.acts.len() == self.layers.len()
                    && self
                        .layers
                        .iter()
                        .map(|l| l.shape)
                        .eq(ws.geometry.iter().copied()),
                window_len: self.window_len(),
            },
            input,
            out,
        )?;
        if self.team.is_none() {
            // One thread: window by window, so that each layer's activations and
            // accumulators stay in the L2 cache (measured faster than one GEMM over the
            // batch, which would read the weights once per batch instead).
            for (x, p) in input
                .chunks_exact(self.window_len())
                .zip(out.chunks_exact_mut(1))
            {
                self.run(x, 1, ws, p)?;
            }
            Ok(())
        } else {
            self.run(input, batch, ws, out)
        }
    }

    /// The forward pass on checked arguments.
    fn run(
        &self,
        input: &[f32],
        batch: usize,
        ws: &mut Int8Workspace,
        out: &mut [f32],
    ) -> Result<()> {
        // Layer 1's input: q = clamp(round(x / s), -128, 127) + 128, time-major.
        if let Some(first) = self.layers.first() {
            let a0 = super::aligned_mut(&mut ws.acts[0]);
            let cin = first.shape.cin;
            let inv = self.in_inv_scale;
            for (b, win) in input.chunks_exact(self.window_len()).enumerate() {
                let base = (b * first.shape.rows + first.shape.padding) * cin;
                for (c, chan) in win.chunks_exact(self.window).enumerate() {
                    for (t, &v) in chan.iter().enumerate() {
                        let q = (v * inv + 128.0).clamp(0.0, 255.0) + 0.5;
                        a0[base + t * cin + c] = q as u8;
                    }
                }
            }
        }
        let n_layers = self.layers.len();
        let step = |i: usize| {
            let layer = &self.layers[i];
            let shape = layer.shape;
            LayerStep {
                b: &layer.w,
                lda: shape.stride * shape.cin,
                m: shape.m_rows(batch),
                comp: &layer.comp,
                mult: &layer.mult,
                add: &layer.add,
                rows: shape.row_map(batch, self.layers.get(i + 1).map(|l| &l.shape)),
            }
        };
        run_layers(
            self.kernel,
            n_layers,
            &step,
            &mut ws.acts,
            super::aligned_mut(&mut ws.dst),
            super::aligned_mut(&mut ws.head),
            self.team.as_deref(),
        )?;
        // Head and softmax: p = 1 / (1 + exp(l0 - l1)).
        let h = self.head_w.len() / 2;
        let (w0, w1) = self.head_w.split_at(h);
        let head = super::aligned(&ws.head);
        for (b, p) in out.iter_mut().enumerate() {
            let x = &head[b * h..(b + 1) * h];
            let l0 = super::dot(w0, x) + self.head_b[0];
            let l1 = super::dot(w1, x) + self.head_b[1];
            *p = 1.0 / (1.0 + (l0 - l1).exp());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::engine::qgemm::requantise_u8;

    /// Mean `|p_int8 - p_f32|` of `calib` over `windows`.
    fn gap(engine: &Engine, calib: &Int8Calibration, windows: &[f32], n: usize) -> f64 {
        let mut want = vec![0.0; n];
        engine
            .forward(
                windows,
                n,
                &mut super::super::Workspace::new(engine, n),
                &mut want,
            )
            .unwrap();
        let q = Int8Engine::new(engine, calib, EngineConfig::default()).unwrap();
        let mut got = vec![0.0; n];
        q.forward(windows, n, &mut Int8Workspace::new(&q, n), &mut got)
            .unwrap();
        want.iter()
            .zip(&got)
            .map(|(a, b)| f64::from((a - b).abs()))
            .sum::<f64>()
            / n as f64
    }

    /// The tuned ranges start at the maxima and only move where the output gets closer
    /// to f32's, so on the calibration windows they are never worse than the maxima
    /// (what they gain on a trained network is in docs/benchmarks.md).
    #[test]
    fn tuning_never_loses_to_the_maxima() {
        let cfg = crate::CnnConfig {
            window: 64,
            context: 128,
            layers: 3,
            channels: 8,
            ..crate::CnnConfig::paper()
        };
        let engine = Engine::new(
            &crate::CnnWeights::init(&cfg, 5).unwrap(),
            EngineConfig::default(),
        )
        .unwrap();
        let wl = engine.window_len();
        let n = 32;
        // typical values about 1, one spike of 20 per window
        let windows: Vec<f32> = (0..n * wl)
            .map(|i| {
                if i % wl == 17 {
                    20.0
                } else {
                    ((i as f32) * 0.37).sin() + 0.5 * ((i as f32) * 0.071).cos()
                }
            })
            .collect();
        let max = Int8Calibration::measure(&engine, &windows, n, "max").unwrap();
        let tuned = Int8Calibration::from_windows(&engine, &windows, n).unwrap();
        let (g_max, g_tuned) = (
            gap(&engine, &max, &windows, n),
            gap(&engine, &tuned, &windows, n),
        );
        assert!(g_tuned <= g_max, "tuned {g_tuned} > max {g_max}");
    }

    #[test]
    fn weights_quantise_per_column() {
        let w = [0.5f32, -2.0, 0.0, 1.0, 0.25, 0.0];
        let (q, s) = quantise_weights(&w, 2, 3);
        assert_eq!(s, vec![1.0 / 127.0, 2.0 / 127.0, 1.0]);
        assert_eq!(q, vec![64, -127, 0, 127, 16, 0]);
    }

    #[test]
    fn requantise_rounds_and_clamps() {
        let mut d = [0u8; 4];
        requantise_u8(
            &[10, -10, 1000, 3],
            &[0, 0, 0, 1],
            &[1.0, 1.0, 1.0, 0.25],
            &[0.4, 0.0, 0.0, 0.0],
            &mut d,
        );
        assert_eq!(d, [10, 0, 255, 1]);
    }
}
