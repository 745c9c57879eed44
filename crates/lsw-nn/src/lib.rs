//! Learned detectors for AuraSense: the paper's 7-layer 1D CNN (candle), its training,
//! checkpoints (safetensors + JSON), batch and streaming inference, and the RBF-SVM
//! baseline for the static arm.
//!
//! Signal chain: analytic signal (envelope + phase, from lsw-dsp) -> [`features`]
//! (envelope, carrier-removed phase; z-scored over the trailing 0.3 s) -> 960-sample
//! windows -> [`Cnn`] -> softmax p(obstacle) per 0.01 s window. The 0.3 s sliding
//! detector that averages these lives in lsw-detect.
//!
//! ```
//! use lsw_nn::{CnnConfig, CnnModel, Device};
//! # fn main() -> lsw_nn::Result<()> {
//! let cfg = CnnConfig { window: 64, context: 128, layers: 3, channels: 8, ..CnnConfig::paper() };
//! let model = CnnModel::new(&cfg, 42, &Device::Cpu)?;
//! let windows = vec![0.0f32; 4 * model.window_len()]; // 4 normalised windows
//! let p = model.score_windows(&windows)?;
//! assert_eq!(p.len(), 4);
//! # Ok(())
//! # }
//! ```
//!
//! Threads: candle's CPU kernels run on rayon (conv1d im2col) and gemm's thread pool;
//! both follow `RAYON_NUM_THREADS` when set before the first tensor operation (see
//! docs/nn.md and [`set_cpu_threads`]).

pub mod checkpoint;
pub mod config;
pub mod engine;
pub mod error;
pub mod features;
pub mod model;
pub mod optim;
pub mod stream;
pub mod svm;
pub mod train;

pub use candle_core::Device;
pub use checkpoint::{Checkpoint, EpochMetrics, TrainingMeta};
pub use config::{CnnConfig, Feature, LrSchedule, Normalisation, Preset, RawSignal, TrainConfig};
pub use error::{NnError, Result};
pub use features::FeatureSeries;
pub use model::{conv1d_kernel_grad, Cnn, CnnModel, ConvTape};
pub use stream::StreamScorer;
pub use svm::{Svm, SvmConfig, SvmFeatureConfig};
pub use train::{split_validation, Class, LabeledSequence, TrainReport, Trainer};

/// Set the number of CPU threads candle uses, by setting `RAYON_NUM_THREADS` (read by
/// rayon's global pool and by gemm's parallelism when they first start). Call it before
/// the first tensor operation of the process; later calls have no effect on pools that
/// already exist.
pub fn set_cpu_threads(n: usize) {
    std::env::set_var("RAYON_NUM_THREADS", n.max(1).to_string());
}
