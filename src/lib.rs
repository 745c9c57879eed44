//! # aurasense
//!
//! Whole-surface proximity sensing for robot arms with a leaky surface wave
//! (AuraSense). This facade re-exports the workspace's crates, so a robot stack can
//! depend on one package:
//!
//! | module | crate | owns |
//! | --- | --- | --- |
//! | [`core`] | `lsw-core` | the shared vocabulary: the paper's sample rate and carrier, `StreamTime`, `ArmMotion`, `Class`, `ParamError`, `ErrorKind` |
//! | [`dsp`] | `lsw-dsp` | band-pass, analytic signal, envelope and phase, CUSUM, scalogram, spectra |
//! | [`hw`] | `lsw-hw` | exciter, recorder, stop-sink and joint-state traits; WAV; dataset format |
//! | [`sim`] | `lsw-sim` | the physics-grounded rig simulator |
//! | [`nn`] | `lsw-nn` | the paper's 1D CNN: candle-free inference engine, checkpoints; training with candle (feature `train`, on by default); the RBF-SVM baseline |
//! | [`detect`] | `lsw-detect` | sliding-window and CUSUM detectors, ROC, evaluation protocol |
//! | [`runtime`] | `lsw-runtime` | the streaming `Pipeline` (recorder → front end → CNN → detector → stop sink), model folders, the UDP heartbeat |
//!
//! Each crate's optional parts are features of this package too, forwarded one to one:
//! `train` (lsw-nn), `analysis` (lsw-dsp), `eval` and `plots` (lsw-detect), all on by
//! default, and `live-audio` (lsw-hw) and `cuda` (lsw-nn), off.
//!
//! ```
//! use aurasense::core::{StreamTime, PAPER_CARRIER_HZ, PAPER_SAMPLE_RATE_HZ};
//! use aurasense::dsp::{frontend::FrontEnd, frontend::FrontEndConfig, Complex32};
//!
//! // 0.1 s of the carrier through the front end that feeds the CNN
//! let fs = PAPER_SAMPLE_RATE_HZ;
//! let x: Vec<f32> = (0..fs / 10)
//!     .map(|n| 0.25 * (std::f64::consts::TAU * PAPER_CARRIER_HZ * f64::from(n) / f64::from(fs)).sin() as f32)
//!     .collect();
//! let mut fe = FrontEnd::new(&FrontEndConfig::default())?;
//! let mut z = vec![Complex32::default(); x.len()];
//! let k = fe.process(&x, &mut z)?;
//! assert!((z[k - 1].norm() - 0.25).abs() < 5e-3);
//! // where that last output sits on the recorder's clock
//! let t = StreamTime::new(k as u64 - 1 + fe.origin_samples().unsigned_abs(), fs);
//! assert!(t.seconds() < 0.1);
//! # Ok::<(), aurasense::dsp::DspError>(())
//! ```
//!
//! The examples in `examples/` are the runnable entry points; `docs/architecture.md`
//! explains how the pieces fit.

pub use lsw_core as core;
pub use lsw_detect as detect;
pub use lsw_dsp as dsp;
pub use lsw_hw as hw;
pub use lsw_nn as nn;
pub use lsw_runtime as runtime;
pub use lsw_sim as sim;
