//! Learned detectors for AuraSense: the paper's 7-layer 1D CNN, its candle-free
//! inference engine (f32, and int8 on CPUID-chosen kernels), checkpoints (safetensors +
//! JSON), streaming inference and the RBF-SVM baseline for the static arm; with the
//! default-on `train` feature also the candle model (`CnnModel`), its training
//! (`Trainer`) and `checkpoint::{save, load}`.
//!
//! Signal chain: analytic signal (envelope + phase, from lsw-dsp) -> [`FeatureSeries`]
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
//! Threads: the engine runs on the calling thread, or on a team of the calling thread
//! and its own rayon pool ([`engine::EngineConfig::threads`]). candle's CPU kernels (training) run on rayon and
//! gemm's thread pool; both follow `RAYON_NUM_THREADS` when set before the first tensor
//! operation (see docs/nn.md and `set_cpu_threads`).

pub mod checkpoint;
mod config;
pub mod engine;
mod error;
mod features;
#[cfg(all(test, feature = "train"))]
mod grad_tests;
#[cfg(feature = "train")]
mod model;
#[cfg(feature = "train")]
pub mod optim;
mod stream;
mod svm;
#[cfg(feature = "train")]
mod train;
mod weights;

#[cfg(feature = "train")]
pub use candle_core::Device;
pub use config::{
    CnnConfig, Feature, LrSchedule, Normalisation, Preset, RawSignal, TrainConfig, MAX_CHANNELS,
    MAX_CONTEXT, MAX_KERNEL, MAX_LAYERS, MAX_PARAMETERS, MAX_WINDOW, PAPER_CHANNELS, PAPER_CONTEXT,
    PAPER_KERNEL, PAPER_LAYERS, PAPER_LEARNING_RATE, PAPER_NEGATIVES_PER_BATCH, PAPER_PADDING,
    PAPER_POSITIVES_PER_BATCH, PAPER_STRIDE, PAPER_WINDOW,
};
pub use error::{NnError, Result};
pub use features::FeatureSeries;
#[cfg(feature = "train")]
pub use model::{Cnn, CnnModel};
pub use stream::{StreamScorer, DEFAULT_MAX_BATCH};
pub use svm::{
    svm_features, CvPoint, CvReport, Standardizer, Svm, SvmConfig, SvmFeatureConfig, MAX_TRAIN,
};
#[cfg(feature = "train")]
pub use train::{
    checkpoint_dirs, split_validation, LabeledSequence, NoProgress, Progress, TrainReport, Trainer,
};
pub use weights::{expected_tensors, CnnWeights, N_CLASSES};

/// Set the number of CPU threads candle uses, by setting `RAYON_NUM_THREADS` (read by
/// rayon's global pool and by gemm's parallelism when they first start). Call it before
/// the first tensor operation of the process; later calls have no effect on pools that
/// already exist.
#[cfg(feature = "train")]
pub fn set_cpu_threads(n: usize) {
    std::env::set_var("RAYON_NUM_THREADS", n.max(1).to_string());
}
