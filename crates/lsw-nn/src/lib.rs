//! Learned detectors for AuraSense: the paper's 7-layer 1D CNN, its candle-free
//! inference engine (f32, and int8 on CPUID-chosen kernels), checkpoints (safetensors +
//! JSON), streaming inference and the RBF-SVM baseline for the static arm; with the
//! default-on `train` feature also the candle model (`CnnModel`), its training
//! (`Trainer`) and `checkpoint::{save, load}`.
//!
//! Signal chain: analytic signal (envelope + phase, from lsw-dsp) -> [`features`]
//! (envelope, carrier-removed phase; z-scored over the trailing 0.3 s) -> 960-sample
//! windows -> the CNN ([`engine::Engine`]) -> softmax p(obstacle) per 0.01 s window. The
//! 0.3 s sliding detector that averages these lives in lsw-detect.
//!
//! ```
//! use lsw_nn::engine::{Engine, EngineConfig, Workspace};
//! use lsw_nn::{CnnConfig, CnnWeights};
//! # fn main() -> lsw_nn::Result<()> {
//! let cfg = CnnConfig { window: 64, context: 128, layers: 3, channels: 8, ..CnnConfig::paper() };
//! let weights = CnnWeights::init(&cfg, 42)?; // or checkpoint::load_weights(dir)?.0
//! let engine = Engine::new(&weights, EngineConfig::default())?;
//! let windows = vec![0.0f32; 4 * engine.window_len()]; // 4 normalised windows
//! let mut p = [0.0f32; 4];
//! engine.forward(&windows, 4, &mut Workspace::new(&engine, 4), &mut p)?;
//! assert!(p.iter().all(|p| (0.0..=1.0).contains(p)));
//! # Ok(())
//! # }
//! ```
//!
//! Threads: the engine runs on the calling thread or its own rayon pool
//! ([`engine::EngineConfig::threads`]). candle's CPU kernels (training) run on rayon and
//! gemm's thread pool; both follow `RAYON_NUM_THREADS` when set before the first tensor
//! operation (see docs/nn.md and `set_cpu_threads`).

pub mod checkpoint;
pub mod config;
pub mod engine;
pub mod error;
pub mod features;
#[cfg(feature = "train")]
pub mod model;
#[cfg(feature = "train")]
pub mod optim;
pub mod stream;
pub mod svm;
#[cfg(feature = "train")]
pub mod train;
pub mod weights;

#[cfg(feature = "train")]
pub use candle_core::Device;
#[cfg(feature = "train")]
pub use checkpoint::Checkpoint;
pub use checkpoint::{EpochMetrics, TrainingMeta};
pub use config::{CnnConfig, Feature, LrSchedule, Normalisation, Preset, RawSignal, TrainConfig};
pub use error::{NnError, Result};
pub use features::FeatureSeries;
#[cfg(feature = "train")]
pub use model::{conv1d_kernel_grad, Cnn, CnnModel, ConvTape};
pub use stream::StreamScorer;
pub use svm::{Svm, SvmConfig, SvmFeatureConfig};
#[cfg(feature = "train")]
pub use train::{split_validation, Class, LabeledSequence, TrainReport, Trainer};
pub use weights::CnnWeights;

/// Set the number of CPU threads candle uses, by setting `RAYON_NUM_THREADS` (read by
/// rayon's global pool and by gemm's parallelism when they first start). Call it before
/// the first tensor operation of the process; later calls have no effect on pools that
/// already exist.
#[cfg(feature = "train")]
pub fn set_cpu_threads(n: usize) {
    std::env::set_var("RAYON_NUM_THREADS", n.max(1).to_string());
}
