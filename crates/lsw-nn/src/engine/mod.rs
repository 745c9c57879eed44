//! A candle-free f32 inference engine for the CNN's eval-mode forward pass.
//!
//! [`Engine::new`] takes a network's [`CnnWeights`] (from a checkpoint folder through
//! [`checkpoint::load_weights`](crate::checkpoint::load_weights), or, with the `train`
//! feature, from a candle model through `Engine::from_model`), copies them into its own
//! `Vec<f32>` and folds every batch norm into the convolution before it. The network is
//! `conv (no bias) -> batch norm -> ReLU` per block (the `model` module of the `train` feature), so batch norm
//! sits directly after a linear map and folds exactly: with
//! `s[o] = gamma[o] / sqrt(running_var[o] + bn_eps)`,
//! `w'[o, c, k] = w[o, c, k] * s[o]` and `b'[o] = beta[o] - running_mean[o] * s[o]`
//! (the convolution has no bias of its own), computed in f64 and rounded once to f32.
//! ReLU then follows the folded convolution as an epilogue.
//!
//! Layout: activations are kept **time-major** (`[t][channel]`) in zero-padded buffers,
//! so the im2col matrix of a convolution is a strided view of the padded input
//! (row `t` starts at `t * stride * cin` and runs `kernel * cin` values, rows overlap)
//! and each layer is one GEMM `[L_out, kernel * cin] x [kernel * cin, cout]`. Where the
//! CPU has AVX-512F (checked at run time) that GEMM is lsw-nn's own f32 kernel (in the
//! one `unsafe` module, `qgemm`): the weights are packed once into panels of 64 output
//! channels, a 6-row x 64-column tile of the output stays in 24 zmm registers over the
//! whole inner dimension, and bias + ReLU are applied from the registers straight into
//! the next layer's padded input, so the GEMM's output is never stored. Elsewhere (or
//! after [`Engine::with_faer`]) each layer runs on faer's GEMM (safe API over its AVX2
//! and portable kernels), followed by a bias + ReLU pass. The linear head's weights are
//! permuted once to the time-major flatten order, so the result equals candle's
//! `c * T_L + t` flatten; softmax is `1 / (1 + exp(l0 - l1))`.
//!
//! Batches: on one thread the windows of a batch run one after another (each layer's
//! working set then stays in the L2 cache; per window it measured no slower than one
//! GEMM over the whole batch, within the noise of a shared machine). With
//! [`EngineConfig::threads`] > 1 the whole batch is one GEMM per layer: each window's
//! padded block is rounded up to a multiple of the stride so that the batch is still
//! one strided view, and the few rows between windows are computed and discarded. On
//! the AVX-512 kernel the threads are a team (the caller and `threads - 1` pool
//! workers) that shares each layer by its rows (each thread then reads mostly the
//! activations it wrote itself; a layer with few rows, bound by streaming its weights,
//! by its column panels instead), meets at a spinning barrier between layers and wakes
//! the pool once per pass, as the int8 engine does; on faer,
//! faer splits each GEMM over the engine's rayon pool. The forward pass itself never
//! touches candle.
//!
//! Allocation: [`Workspace::new`] allocates every intermediate buffer (each used from
//! its first 64-byte-aligned element on, as in the int8 workspace) and
//! [`Engine::forward`] creates no `Vec` or other heap object itself (its error values
//! aside, and rayon's spawned job with `threads > 1`). faer's GEMM packs its operands
//! into a thread-local buffer that it allocates on its first call on each thread, so on
//! faer the first forward per thread is not allocation-free; later ones are. The
//! AVX-512 kernel keeps a packed copy of the weights beside the row-major one (the
//! int8 engine and the faer path read that), so the engine holds the f32 weights twice
//! (22 MB for the paper network, instead of 11 MB).
//!
//! ```
//! use lsw_nn::engine::{Engine, EngineConfig, Workspace};
//! use lsw_nn::{CnnConfig, CnnWeights};
//! # fn main() -> lsw_nn::Result<()> {
//! let cfg = CnnConfig { window: 64, context: 128, layers: 3, channels: 8, ..CnnConfig::paper() };
//! let weights = CnnWeights::init(&cfg, 42)?;
//! let engine = Engine::new(&weights, EngineConfig::default())?;
//! let mut ws = Workspace::new(&engine, 4);
//! let windows = vec![0.1f32; 4 * engine.window_len()];
//! let mut p = [0.0f32; 4];
//! engine.forward(&windows, 4, &mut ws, &mut p)?;
//! assert!(p.iter().all(|p| (0.0..=1.0).contains(p)));
//! # Ok(())
//! # }
//! ```

mod int8;
mod qgemm;

pub use int8::{Int8Calibration, Int8Engine, Int8Workspace, TUNING_WINDOWS};
pub use qgemm::{qgemm, Kernel, PackedB};

use std::sync::Arc;

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

use crate::error::{check_finite, check_len, NnError, Result};
#[cfg(feature = "train")]
use crate::model::CnnModel;
use crate::weights::{CnnWeights, N_CLASSES};

/// The numeric precision of the CNN's forward pass.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    /// f32 throughout: the [`Engine`] (the reference).
    #[default]
    F32,
    /// int8 convolutions on a calibrated network: the [`Int8Engine`].
    Int8,
}

impl Precision {
    /// `"f32"` or `"int8"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::F32 => "f32",
            Self::Int8 => "int8",
        }
    }
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Precision {
    type Err = NnError;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "f32" => Ok(Self::F32),
            "int8" => Ok(Self::Int8),
            other => Err(NnError::InvalidData {
                reason: format!("precision {other:?}: expected f32 or int8"),
            }),
        }
    }
}

/// Settings of an [`Engine`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EngineConfig {
    /// Threads of a forward pass: 1 runs on the calling thread (no parallelism);
    /// `n > 1` shares each layer between the calling thread and `n - 1` engine-owned
    /// pool threads (with faer's GEMM: an engine-owned rayon pool of `n`). Must be >= 1.
    pub threads: usize,
}

impl Default for EngineConfig {
    fn default() -> Self {
        Self { threads: 1 }
    }
}

/// The geometry of one convolution block, the same for the f32 and the int8 layers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Shape {
    cin: usize,
    cout: usize,
    kernel: usize,
    stride: usize,
    padding: usize,
    l_in: usize,
    l_out: usize,
    /// Rows per window in this layer's padded input buffer: `l_in + 2 padding` rounded
    /// up to a multiple of `stride`.
    rows: usize,
}

impl Shape {
    /// GEMM rows per window (`rows / stride`), of which the first `l_out` are kept.
    fn m_per_window(&self) -> usize {
        self.rows / self.stride
    }

    /// GEMM rows for `batch` windows (the last window's discarded rows are not computed).
    fn m_rows(&self, batch: usize) -> usize {
        batch.saturating_sub(1) * self.m_per_window() + self.l_out
    }

    /// Rows per window and leading padding rows of the buffer this layer's output goes
    /// to: the `next` layer's padded input, or (last layer) the head's unpadded input.
    fn out_rows(&self, next: Option<&Shape>) -> (usize, usize) {
        next.map_or((self.l_out, 0), |n| (n.rows, n.padding))
    }

    /// Where this layer's GEMM rows for `batch` windows go in the `next` layer's input
    /// (or, last, the head's).
    fn row_map(&self, batch: usize, next: Option<&Shape>) -> qgemm::RowMap {
        let (out_rows, out_pad) = self.out_rows(next);
        qgemm::RowMap {
            windows: batch,
            mpw: self.m_per_window(),
            l_out: self.l_out,
            out_rows,
            out_pad,
        }
    }

    /// Values of the padded input buffer for `batch` windows: `batch * rows` plus slack
    /// so that the strided im2col view of the last row stays inside.
    fn input_len(&self, batch: usize) -> usize {
        (batch * self.rows + self.kernel.saturating_sub(self.stride)) * self.cin
    }
}

/// One folded convolution block (`conv + batch norm`, then ReLU).
#[derive(Debug, Clone)]
struct ConvLayer {
    shape: Shape,
    /// `[kernel * cin, cout]` row-major: `w[(k * cin + c) * cout + o] = w'[o, c, k]`.
    w: Vec<f32>,
    /// `[cout]`, the folded bias.
    b: Vec<f32>,
}

/// The CNN's eval-mode forward pass on plain f32 buffers, batch norm folded.
#[derive(Debug, Clone)]
pub struct Engine {
    in_channels: usize,
    window: usize,
    layers: Vec<ConvLayer>,
    /// `[N_CLASSES][l_last * channels]`, time-major (`t * channels + c`).
    head_w: Vec<f32>,
    head_b: [f32; N_CLASSES],
    threads: usize,
    /// faer's pool, for `threads > 1` without the f32 kernel.
    pool: Option<Arc<rayon::ThreadPool>>,
    /// The f32 kernel's team, for `threads > 1` with it.
    team: Option<Arc<qgemm::Team>>,
    /// Per layer, its weights and bias packed for the AVX-512 f32 kernel; empty where
    /// this CPU lacks AVX-512F (the layers then run on faer's GEMM).
    packed: Vec<qgemm::PackedF32>,
}

/// Preallocated buffers of [`Engine::forward`] for up to `max_batch` windows.
#[derive(Debug, Clone)]
pub struct Workspace {
    max_batch: usize,
    /// The geometry it was made for
    /// per layer.
    geometry: Vec<Shape>,
    /// Per layer: its zero-padded, time-major input; the last entry is the head's input
    /// `[batch][l_last][channels]`.
    acts: Vec<Vec<f32>>,
    /// GEMM output of the current layer, `[m_rows][cout]`.
    dst: Vec<f32>,
}

impl Workspace {
    /// Buffers for `engine` and batches of up to `max_batch` windows (at least 1).
    pub fn new(engine: &Engine, max_batch: usize) -> Self {
        let max_batch = max_batch.max(1);
        let mut acts: Vec<Vec<f32>> = engine
            .layers
            .iter()
            .map(|l| aligned_vec(0.0, l.shape.input_len(max_batch)))
            .collect();
        let dst_len = engine
            .layers
            .iter()
            .map(|l| l.shape.m_rows(max_batch) * l.shape.cout)
            .max()
            .unwrap_or(0);
        acts.push(aligned_vec(
            0.0,
            max_batch * engine.head_w.len() / N_CLASSES,
        ));
        Self {
            max_batch,
            geometry: engine.layers.iter().map(|l| l.shape).collect(),
            acts,
            dst: aligned_vec(0.0, dst_len),
        }
    }

    /// The largest batch this workspace holds.
    pub fn max_batch(&self) -> usize {
        self.max_batch
    }
}

/// A tensor's values, checked against the expected length.
fn values<'a>(weights: &'a CnnWeights, name: &str, expected: usize) -> Result<&'a [f32]> {
    let v = weights.tensor(name)?;
    if v.len() != expected {
        return Err(NnError::InvalidData {
            reason: format!("{name}: {} values, expected {expected}", v.len()),
        });
    }
    Ok(v)
}

impl Engine {
    /// The engine for `model` on one thread (see [`Engine::with_config`]).
    ///
    /// # Errors
    /// An invalid model config, a missing or mis-sized tensor, candle errors.
    #[cfg(feature = "train")]
    pub fn from_model(model: &CnnModel) -> Result<Self> {
        Self::with_config(model, EngineConfig::default())
    }

    /// Copy the weights out of `model` and set up `config.threads` threads (see
    /// [`Engine::new`]).
    ///
    /// # Errors
    /// As [`Engine::new`], and candle errors.
    #[cfg(feature = "train")]
    pub fn with_config(model: &CnnModel, config: EngineConfig) -> Result<Self> {
        Self::new(&model.weights()?, config)
    }

    /// The engine for `weights` (eval mode: batch norm with its running statistics,
    /// folded into the convolutions) on `config.threads` threads.
    ///
    /// # Errors
    /// `threads == 0` or a thread pool that cannot start, an invalid model config, a
    /// missing or mis-sized tensor.
    pub fn new(weights: &CnnWeights, config: EngineConfig) -> Result<Self> {
        let cfg = weights.config();
        cfg.validate()?;
        if config.threads == 0 {
            return Err(NnError::invalid("threads", 0.0, "must be >= 1"));
        }
        let lens = cfg.layer_lengths()?;
        let (kernel, stride, padding, ch) = (cfg.kernel, cfg.stride, cfg.padding, cfg.channels);
        let mut layers = Vec::with_capacity(cfg.layers);
        let mut cin = cfg.in_channels();
        let mut l_in = cfg.window;
        for (i, &l_out) in lens.iter().enumerate() {
            let n = i + 1;
            let w = values(weights, &format!("conv{n}.weight"), ch * cin * kernel)?;
            let gamma = values(weights, &format!("bn{n}.weight"), ch)?;
            let beta = values(weights, &format!("bn{n}.bias"), ch)?;
            let mean = values(weights, &format!("bn{n}.running_mean"), ch)?;
            let var = values(weights, &format!("bn{n}.running_var"), ch)?;
            let scale: Vec<f64> = gamma
                .iter()
                .zip(var)
                .map(|(&g, &v)| f64::from(g) / (f64::from(v) + cfg.bn_eps).sqrt())
                .collect();
            let mut wf = vec![0.0f32; kernel * cin * ch];
            for o in 0..ch {
                for c in 0..cin {
                    for k in 0..kernel {
                        wf[(k * cin + c) * ch + o] =
                            (f64::from(w[(o * cin + c) * kernel + k]) * scale[o]) as f32;
                    }
                }
            }
            let bf: Vec<f32> = (0..ch)
                .map(|o| (f64::from(beta[o]) - f64::from(mean[o]) * scale[o]) as f32)
                .collect();
            let padded = l_in + 2 * padding;
            layers.push(ConvLayer {
                shape: Shape {
                    cin,
                    cout: ch,
                    kernel,
                    stride,
                    padding,
                    l_in,
                    l_out,
                    rows: padded.div_ceil(stride) * stride,
                },
                w: wf,
                b: bf,
            });
            cin = ch;
            l_in = l_out;
        }
        let t_last = l_in;
        let hw = values(weights, "head.weight", N_CLASSES * ch * t_last)?;
        let hb = values(weights, "head.bias", N_CLASSES)?;
        // candle flattens [C, T] as c * T + t; the engine's head input is t * C + c.
        let mut head_w = vec![0.0f32; N_CLASSES * ch * t_last];
        for j in 0..N_CLASSES {
            for c in 0..ch {
                for t in 0..t_last {
                    head_w[j * ch * t_last + t * ch + c] = hw[j * ch * t_last + c * t_last + t];
                }
            }
        }
        // Every layer packed for the AVX-512 f32 kernel where this CPU has it; else the
        // layers run on faer's GEMM.
        let packed = if qgemm::PackedF32::is_available() {
            layers
                .iter()
                .map(|l| {
                    qgemm::PackedF32::new(&l.w, &l.b, l.shape.kernel * l.shape.cin, l.shape.cout)
                })
                .collect::<Result<Vec<_>>>()?
        } else {
            Vec::new()
        };
        let (pool, team) = match (config.threads > 1, !packed.is_empty()) {
            (false, _) => (None, None),
            (true, true) => (None, Some(Arc::new(qgemm::Team::new(config.threads)?))),
            (true, false) => {
                let p = rayon::ThreadPoolBuilder::new()
                    .num_threads(config.threads)
                    .build()
                    .map_err(|e| {
                        NnError::invalid("threads", config.threads as f64, e.to_string())
                    })?;
                (Some(Arc::new(p)), None)
            }
        };
        Ok(Self {
            in_channels: cfg.in_channels(),
            window: cfg.window,
            layers,
            head_w,
            head_b: [hb[0], hb[1]],
            threads: config.threads,
            pool,
            team,
            packed,
        })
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

    /// The GEMM threads.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// The convolutions' GEMM: `"avx512f"` (lsw-nn's own AVX-512 f32 kernel, the
    /// default where the CPU has AVX-512F) or `"faer"` (faer's GEMM, elsewhere or after
    /// [`Engine::with_faer`]).
    pub fn kernel(&self) -> &'static str {
        if self.packed.is_empty() {
            "faer"
        } else {
            "avx512f"
        }
    }

    /// This engine on faer's GEMM (the path of CPUs without AVX-512F), to compare the
    /// two kernels or to rule one out.
    ///
    /// # Errors
    /// [`NnError::InvalidConfig`] when a pool of `threads > 1` cannot start.
    pub fn with_faer(mut self) -> Result<Self> {
        self.packed = Vec::new();
        self.team = None;
        if self.threads > 1 && self.pool.is_none() {
            let p = rayon::ThreadPoolBuilder::new()
                .num_threads(self.threads)
                .build()
                .map_err(|e| NnError::invalid("threads", self.threads as f64, e.to_string()))?;
            self.pool = Some(Arc::new(p));
        }
        Ok(self)
    }

    /// p(obstacle) of each of `batch` windows into `out`, exactly what candle's
    /// eval-mode forward (`CnnModel::score_windows_into`, `train` feature) computes up to
    /// f32 rounding.
    ///
    /// `input` is `batch x in_channels x window` values, channel-major per window (the
    /// layout of `CnnModel::score_windows`); `out` holds `batch` values. Allocates
    /// nothing.
    ///
    /// # Errors
    /// [`NnError::InvalidConfig`] for `batch == 0`, a batch above
    /// [`Workspace::max_batch`] or a workspace made for another network;
    /// [`NnError::LengthMismatch`] for `input` or `out` of the wrong length;
    /// [`NnError::NonFinite`] for a NaN or infinite input value.
    pub fn forward(
        &self,
        input: &[f32],
        batch: usize,
        ws: &mut Workspace,
        out: &mut [f32],
    ) -> Result<()> {
        check_forward(
            ForwardArgs {
                batch,
                max_batch: ws.max_batch,
                workspace_matches: ws.acts.len() == self.layers.len() + 1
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
        if self.threads == 1 {
            // One thread: window by window, so that each layer's working set stays in
            // cache.
            for (x, p) in input
                .chunks_exact(self.window_len())
                .zip(out.chunks_exact_mut(1))
            {
                self.run(x, 1, ws, p)?;
            }
        } else {
            self.run(input, batch, ws, out)?;
        }
        Ok(())
    }

    /// The forward pass on checked arguments (`batch <= ws.max_batch`, matching
    /// lengths and workspace).
    fn run(&self, input: &[f32], batch: usize, ws: &mut Workspace, out: &mut [f32]) -> Result<()> {
        // Input [b][c][t] -> time-major padded rows of layer 1 (padding rows stay zero).
        if let Some(first) = self.layers.first() {
            let a0 = aligned_mut(&mut ws.acts[0]);
            let cin = first.shape.cin;
            for (b, win) in input.chunks_exact(self.window_len()).enumerate() {
                let base = (b * first.shape.rows + first.shape.padding) * cin;
                for (c, chan) in win.chunks_exact(self.window).enumerate() {
                    for (t, &v) in chan.iter().enumerate() {
                        a0[base + t * cin + c] = v;
                    }
                }
            }
        }

        if !self.packed.is_empty() {
            let step = |i: usize| {
                let layer = &self.layers[i];
                let shape = layer.shape;
                qgemm::F32Step {
                    b: &self.packed[i],
                    lda: shape.stride * shape.cin,
                    m: shape.m_rows(batch),
                    rows: shape.row_map(batch, self.layers.get(i + 1).map(|l| &l.shape)),
                }
            };
            qgemm::run_layers_f32(
                self.layers.len(),
                &step,
                &mut ws.acts,
                aligned_mut(&mut ws.dst),
                self.team.as_deref(),
            )?;
        } else {
            self.run_faer(batch, ws);
        }
        // Head and softmax: p = 1 / (1 + exp(l0 - l1)).
        let h = self.head_w.len() / N_CLASSES;
        let (w0, w1) = self.head_w.split_at(h);
        let x_all = aligned(&ws.acts[self.layers.len()]);
        for (b, p) in out.iter_mut().enumerate() {
            let x = &x_all[b * h..(b + 1) * h];
            let l0 = dot(w0, x) + self.head_b[0];
            let l1 = dot(w1, x) + self.head_b[1];
            *p = 1.0 / (1.0 + (l0 - l1).exp());
        }
        Ok(())
    }

    /// The convolutions on faer's GEMM, each followed by its bias + ReLU epilogue.
    fn run_faer(&self, batch: usize, ws: &mut Workspace) {
        let par = if self.threads > 1 {
            Par::rayon(self.threads)
        } else {
            Par::Seq
        };
        for (i, layer) in self.layers.iter().enumerate() {
            let m = layer.shape.m_rows(batch);
            let kc = layer.shape.kernel * layer.shape.cin;
            let cout = layer.shape.cout;
            let (head, tail) = ws.acts.split_at_mut(i + 1);
            let src = &aligned(&head[i])[..layer.shape.input_len(batch)];
            let dst = &mut ws.dst[..m * cout];
            let a = MatRef::from_row_major_slice_with_stride(
                src,
                m,
                kc,
                layer.shape.stride * layer.shape.cin,
            );
            let w = MatRef::from_row_major_slice(&layer.w, kc, cout);
            let d = MatMut::from_row_major_slice_mut(dst, m, cout);
            match &self.pool {
                Some(pool) => pool.install(|| matmul(d, Accum::Replace, a, w, 1.0f32, par)),
                None => matmul(d, Accum::Replace, a, w, 1.0f32, par),
            }
            // Epilogue: bias + ReLU into the next layer's padded input (or the head's).
            let (next_rows, next_pad) = layer
                .shape
                .out_rows(self.layers.get(i + 1).map(|l| &l.shape));
            let next = aligned_mut(&mut tail[0]);
            let mpw = layer.shape.m_per_window();
            for b in 0..batch {
                let src_rows = &ws.dst[b * mpw * cout..(b * mpw + layer.shape.l_out) * cout];
                let start = (b * next_rows + next_pad) * cout;
                let dst_rows = &mut next[start..start + layer.shape.l_out * cout];
                for (drow, srow) in dst_rows
                    .chunks_exact_mut(cout)
                    .zip(src_rows.chunks_exact(cout))
                {
                    for ((d, &s), &bias) in drow.iter_mut().zip(srow).zip(&layer.b) {
                        *d = (s + bias).max(0.0);
                    }
                }
            }
        }
    }
}

/// Bytes to which the workspaces align their buffers: one cache line, and the row of an
/// AMX tile.
const ALIGN: usize = 64;

/// Elements of `T` that a workspace allocates beyond a buffer's length, so that
/// [`aligned`] can start it on an [`ALIGN`]-byte boundary. Without that, the heap
/// buffers started 16 to 48 bytes past one here: every 64-byte row of an AMX tile load
/// then spans two cache lines, and in a team pass the line at the border of two
/// threads' columns is written by both cores.
const fn align_slack<T>() -> usize {
    ALIGN / std::mem::size_of::<T>()
}

/// A workspace buffer of `len` values `fill`, with the slack [`aligned`] needs.
fn aligned_vec<T: Clone>(fill: T, len: usize) -> Vec<T> {
    vec![fill; len + align_slack::<T>()]
}

/// Where [`aligned`] starts `v`: its first element on an [`ALIGN`]-byte boundary, or 0
/// if none lies within the slack (then correct, only slower).
fn align_offset<T>(v: &[T]) -> usize {
    match v.as_ptr().align_offset(ALIGN) {
        off if off < align_slack::<T>() && off <= v.len() => off,
        _ => 0,
    }
}

/// `v` from its first [`ALIGN`]-byte-aligned element (see [`align_slack`]). A clone of
/// a workspace lies elsewhere in memory, so the offset is found on every use.
pub(crate) fn aligned<T>(v: &[T]) -> &[T] {
    &v[align_offset(v)..]
}

/// [`aligned`], mutable.
pub(crate) fn aligned_mut<T>(v: &mut [T]) -> &mut [T] {
    let off = align_offset(v);
    &mut v[off..]
}

/// A dot product with 16 independent accumulators (vectorisable).
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 16];
    let ca = a.chunks_exact(16);
    let cb = b.chunks_exact(16);
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for i in 0..16 {
            acc[i] += x[i] * y[i];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// What [`check_forward`] checks of a forward pass's arguments.
pub(crate) struct ForwardArgs {
    /// Windows asked for.
    pub(crate) batch: usize,
    /// The workspace's largest batch.
    pub(crate) max_batch: usize,
    /// Whether the workspace was made for this network.
    pub(crate) workspace_matches: bool,
    /// Values per window.
    pub(crate) window_len: usize,
}

/// The argument checks every engine's `forward` makes, in order: a batch of at least 1
/// and at most the workspace's, a workspace of this network, `input` and `out` of the
/// right lengths, finite input.
pub(crate) fn check_forward(a: ForwardArgs, input: &[f32], out: &[f32]) -> Result<()> {
    if a.batch == 0 {
        return Err(NnError::invalid("batch", 0.0, "must be >= 1"));
    }
    if a.batch > a.max_batch {
        return Err(NnError::invalid(
            "batch",
            a.batch as f64,
            format!("exceeds the workspace's max_batch ({})", a.max_batch),
        ));
    }
    if !a.workspace_matches {
        return Err(NnError::invalid(
            "workspace",
            f64::NAN,
            "made for a network of another shape",
        ));
    }
    check_len("input", a.batch.saturating_mul(a.window_len), input.len())?;
    check_len("out", a.batch, out.len())?;
    Ok(check_finite("input", input)?)
}

#[cfg(test)]
mod tests {
    use super::{align_slack, aligned, aligned_mut, aligned_vec, ALIGN};

    /// Whatever the allocator returns, a buffer allocated with the slack is aligned from
    /// [`aligned`] on and still holds the length asked for; and it is the same memory.
    fn check<T: Copy + Default>() {
        let need = 1000;
        let big = vec![T::default(); need + 2 * align_slack::<T>() + 16];
        for start in 0..align_slack::<T>() + 8 {
            let v = &big[start..start + need + align_slack::<T>()];
            let a = aligned(v);
            assert_eq!(a.as_ptr() as usize % ALIGN, 0, "start {start}");
            assert!(a.len() >= need, "start {start}: {} < {need}", a.len());
            let off = v.len() - a.len();
            assert!(std::ptr::eq(a.as_ptr(), v[off..].as_ptr()));
        }
        let mut m = aligned_vec(T::default(), need);
        let a = aligned_mut(&mut m);
        assert_eq!(a.as_ptr() as usize % ALIGN, 0);
        assert!(a.len() >= need);
    }

    #[test]
    fn aligned_views_start_on_a_cache_line_and_keep_the_length() {
        check::<u8>();
        check::<i32>();
        check::<f32>();
    }

    #[test]
    fn a_slice_too_short_to_reach_a_cache_line_is_kept_whole() {
        let big = vec![0u8; 4 * ALIGN];
        // A start one byte past a line: the next line is 63 bytes on, past a 2-byte slice.
        let s = (0..ALIGN)
            .find(|&s| (big.as_ptr() as usize + s) % ALIGN == 1)
            .unwrap_or(1);
        let short = &big[s..s + 2];
        assert!(std::ptr::eq(aligned(short), short));
    }
}
