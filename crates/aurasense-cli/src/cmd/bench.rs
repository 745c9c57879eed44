//! `aurasense bench`: the CNN forward pass on this machine. Prints (with `--json`)
//! `{"ms_per_window":..,"gflops":..,"threads":..,"batch":..,"precision":..,"kernel":..,
//! "backend":..}`: the wall time per 0.01 s window, averaged over `--seconds` of
//! repeated batches after a warm-up, and the arithmetic rate it implies (2 FLOP per
//! multiply-add of every convolution and of the head; for int8, operations).
//!
//! It times what the pipeline runs: the candle-free engine (`--precision f32`, faer's
//! GEMM) or its int8 path (`--precision int8`, the kernel chosen by CPUID, or
//! `--kernel`); `--backend candle` times candle's eval forward instead, the oracle the
//! engine is tested against.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Result};
use lsw_nn::engine::{
    Engine, EngineConfig, Int8Calibration, Int8Engine, Int8Workspace, Kernel, Precision, Workspace,
};
use lsw_nn::{CnnConfig, CnnModel, CnnWeights, Device, Preset};

use crate::util;

/// Options of `aurasense bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Time a freshly initialised network of this preset (`paper` or `fast`).
    #[arg(long, conflicts_with = "model", value_parser = parse_preset)]
    pub preset: Option<Preset>,
    /// Time the network of this model folder.
    #[arg(long, value_name = "MODEL_DIR")]
    pub model: Option<PathBuf>,
    /// CPU threads, 1..=256 (0 counts as 1).
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = util::parse_size)]
    pub threads: usize,
    /// Windows per forward pass, 1..=1024, and at most 65536 / the network's channels
    /// (256 for the paper's network): the activations stay within about 2 GB.
    #[arg(long, value_name = "B", default_value_t = 1, value_parser = util::parse_size)]
    pub batch: usize,
    /// Seconds of timed forward passes (after one second of warm-up), (0, 600].
    #[arg(long, value_name = "S", default_value_t = 3.0)]
    pub seconds: f64,
    /// The forward pass's precision: `f32` or `int8`. int8 uses the model's
    /// `int8.json`; a `--preset` network (random weights) is calibrated on the timed
    /// windows themselves.
    #[arg(long, value_name = "P", default_value = "f32", value_parser = util::parse_precision)]
    pub precision: Precision,
    /// The GEMM kernel: for int8 `amx`, `avx512-vnni`, `avx2` or `portable`; for f32
    /// `avx512f` (lsw-nn's own) or `faer`. Default: the fastest this CPU has. An error
    /// where the CPU lacks it.
    #[arg(long, value_name = "K")]
    pub kernel: Option<String>,
    /// What runs the forward pass: `engine` (the pipeline's) or `candle` (the oracle,
    /// f32 only).
    #[arg(long, value_enum, default_value_t = Backend::Engine)]
    pub backend: Backend,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// One timed forward pass into the output buffer.
type Forward = Box<dyn FnMut(&mut [f32]) -> Result<()>>;

/// The forward pass `aurasense bench` times.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// lsw-nn's candle-free engine (what the pipeline runs).
    Engine,
    /// candle's eval-mode forward (the training crate; the engine's oracle).
    Candle,
}

/// The int8 kernel named `s`.
fn int8_kernel(s: &str) -> Result<Kernel> {
    Kernel::from_name(s).ok_or_else(|| {
        anyhow::anyhow!("unknown int8 kernel {s:?}: expected amx, avx512-vnni, avx2 or portable")
    })
}

fn parse_preset(s: &str) -> Result<Preset, String> {
    s.parse::<Preset>().map_err(|e| e.to_string())
}

/// Floating-point operations of one window's forward pass.
pub fn flops_per_window(cfg: &CnnConfig) -> Result<f64> {
    let lens = cfg.layer_lengths()?;
    let mut flops = 0.0;
    let mut c_in = cfg.in_channels();
    for l_out in &lens {
        flops += 2.0 * (*l_out * cfg.channels * c_in * cfg.kernel) as f64;
        c_in = cfg.channels;
    }
    flops += 2.0 * (cfg.head_inputs()? * lsw_nn::N_CLASSES) as f64;
    Ok(flops)
}

/// Most windows per forward pass.
pub const MAX_BATCH: usize = 1024;
/// Most windows × channels per forward pass (the activations grow with both: about
/// 22 kB per window and channel, so at most about 1.5 GB).
pub const MAX_BATCH_CHANNELS: usize = 65_536;
/// Longest `--seconds`.
const MAX_SECONDS: f64 = 600.0;

/// Fails when `batch` windows of a network with `channels` channels exceed
/// [`MAX_BATCH_CHANNELS`].
fn check_batch_channels(batch: usize, channels: usize) -> Result<()> {
    let most = (MAX_BATCH_CHANNELS / channels.max(1)).clamp(1, MAX_BATCH);
    if batch > most {
        bail!(
            "--batch {batch}: must be between 1 and {most} for a network of {channels} channels (batch × channels at most {MAX_BATCH_CHANNELS})"
        );
    }
    Ok(())
}

/// Runs `aurasense bench`.
pub fn run(a: Args) -> Result<()> {
    if let Some(dir) = &a.model {
        super::svm::refuse(dir, "bench")?;
    }
    util::check_count("--batch", a.batch, 1, MAX_BATCH, " windows")?;
    if !(a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= MAX_SECONDS) {
        bail!(
            "--seconds {}: must be above 0 and at most {MAX_SECONDS} s",
            a.seconds
        );
    }
    let threads = util::check_count("--threads", a.threads.max(1), 1, util::MAX_THREADS, "")?;
    if let (Some(p), None) = (&a.preset, &a.model) {
        check_batch_channels(a.batch, p.cnn().channels)?;
    }
    lsw_nn::set_cpu_threads(threads);
    if a.kernel.is_some() && a.backend == Backend::Candle {
        bail!("--kernel chooses an engine kernel: not with --backend candle");
    }
    if a.backend == Backend::Candle && a.precision != Precision::F32 {
        bail!("--backend candle runs f32 only");
    }
    let (weights, int8) = match (&a.preset, &a.model) {
        (Some(p), None) => (CnnWeights::init(&p.cnn(), 1)?, None),
        (None, Some(dir)) => {
            let m = lsw_runtime::Model::load(dir)?;
            (m.weights().clone(), m.int8().cloned())
        }
        _ => bail!("give --preset paper|fast or --model MODEL_DIR"),
    };
    let cfg = weights.config().clone();
    check_batch_channels(a.batch, cfg.channels)?;
    let wl = cfg.in_channels() * cfg.window;
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let windows: Vec<f32> = (0..wl * a.batch)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        })
        .collect();
    let mut out = vec![0.0f32; a.batch];
    let (precision, kernel, mut forward): (&str, &str, Forward) = match a.backend {
        Backend::Candle => {
            let model = CnnModel::from_weights(&weights, &Device::Cpu)?;
            (
                "f32",
                "candle",
                Box::new(move |out| Ok(model.score_windows_into(&windows, out)?)),
            )
        }
        Backend::Engine if a.precision == Precision::Int8 => {
            let engine = Engine::new(&weights, EngineConfig::default())?;
            let calib = match int8 {
                Some(c) => c,
                None => Int8Calibration::from_windows(&engine, &windows, a.batch)?,
            };
            let config = EngineConfig { threads };
            let q = match a.kernel.as_deref() {
                Some(k) => Int8Engine::with_kernel(&engine, &calib, config, int8_kernel(k)?)?,
                None => Int8Engine::new(&engine, &calib, config)?,
            };
            let mut ws = Int8Workspace::new(&q, a.batch);
            let batch = a.batch;
            (
                "int8",
                q.kernel().name(),
                Box::new(move |out| Ok(q.forward(&windows, batch, &mut ws, out)?)),
            )
        }
        Backend::Engine => {
            let engine = Engine::new(&weights, EngineConfig { threads })?;
            let engine = match a.kernel.as_deref() {
                None => engine,
                Some("faer") => engine.with_faer()?,
                Some("avx512f") if engine.kernel() == "avx512f" => engine,
                Some("avx512f") => bail!("--kernel avx512f: this CPU lacks AVX-512F"),
                Some(k) => bail!("unknown f32 kernel {k:?}: expected avx512f or faer"),
            };
            let mut ws = Workspace::new(&engine, a.batch);
            let batch = a.batch;
            (
                "f32",
                engine.kernel(),
                Box::new(move |out| Ok(engine.forward(&windows, batch, &mut ws, out)?)),
            )
        }
    };
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < 1.0_f64.min(a.seconds) {
        forward(&mut out)?;
    }
    let mut iters = 0u64;
    let t1 = Instant::now();
    while iters == 0 || t1.elapsed().as_secs_f64() < a.seconds {
        forward(&mut out)?;
        iters += 1;
    }
    let secs = t1.elapsed().as_secs_f64();
    let per_window = secs / (iters as f64 * a.batch as f64);
    let gflops = flops_per_window(&cfg)? / per_window / 1e9;
    let backend = match a.backend {
        Backend::Engine => "engine",
        Backend::Candle => "candle",
    };
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "ms_per_window": per_window * 1e3,
                "gflops": gflops,
                "threads": threads,
                "batch": a.batch,
                "precision": precision,
                "kernel": kernel,
                "backend": backend,
            })
        );
    } else {
        println!(
            "{:.3} ms per window ({gflops:.1} GFLOP/s), {backend} {precision} ({kernel}), {threads} threads, batch {}, {} passes",
            per_window * 1e3,
            a.batch,
            iters
        );
    }
    Ok(())
}
