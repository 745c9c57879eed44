//! # aurasense
//!
//! Whole-surface proximity sensing for robot arms with a leaky surface wave
//! (AuraSense). This facade re-exports the workspace's crates, so a robot stack can
//! depend on one package:
//!
//! | module | crate | owns |
//! | --- | --- | --- |
//! | [`dsp`] | `lsw-dsp` | band-pass, analytic signal, envelope and phase, CUSUM, scalogram, spectra |
//! | [`hw`] | `lsw-hw` | exciter, recorder, stop-sink and joint-state traits; WAV; dataset format |
//! | [`sim`] | `lsw-sim` | the physics-grounded rig simulator |
//! | [`nn`] | `lsw-nn` | the paper's 1D CNN: candle-free inference engine, checkpoints; training with candle (feature `train`, on by default); the RBF-SVM baseline |
//! | [`detect`] | `lsw-detect` | sliding-window and CUSUM detectors, ROC, evaluation protocol |
//! | [`runtime`] | `lsw-runtime` | the streaming `Pipeline` (recorder → front end → CNN → detector → stop sink), model folders, the UDP heartbeat |
//!
//! The examples in `examples/` are the runnable entry points; `docs/architecture.md`
//! explains how the pieces fit.

pub use lsw_detect as detect;
pub use lsw_dsp as dsp;
pub use lsw_hw as hw;
pub use lsw_nn as nn;
pub use lsw_runtime as runtime;
pub use lsw_sim as sim;
