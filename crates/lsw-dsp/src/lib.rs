//! # lsw-dsp
//!
//! The signal-processing blocks of AuraSense: everything between the recorder's
//! 96 kHz samples and the classifier's input.
//!
//! ```text
//! samples ─► Bandpass ─► AnalyticSignal ─► envelope, phase ─► CUSUM / CNN features
//!                                       └► Scalogram (offline analysis)
//! sweep + noise ─► spectra ─► carrier selection
//! ```
//!
//! The front end turns the recorder's samples into the carrier's analytic signal:
//!
//! ```
//! use lsw_dsp::frontend::{FrontEnd, FrontEndConfig};
//! use lsw_dsp::Complex32;
//! // 0.1 s of the paper's 19 kHz carrier at half scale, sampled at 96 kHz
//! let x: Vec<f32> = (0..9600)
//!     .map(|n| 0.5 * (std::f32::consts::TAU * 19_000.0 * n as f32 / 96_000.0).cos())
//!     .collect();
//! let mut fe = FrontEnd::new(&FrontEndConfig::default())?;
//! let mut z = vec![Complex32::default(); x.len()];
//! let k = fe.process(&x, &mut z)?; // k outputs, after the warm-up and latency
//! assert!((z[k - 1].norm() - 0.5).abs() < 5e-3); // the envelope is the amplitude
//! # Ok::<(), lsw_dsp::DspError>(())
//! ```
//!
//! Conventions shared by every processor:
//! - built from a validated config (`new(&config) -> Result<Self>`); bad parameters
//!   are a [`DspError`] at construction, never a panic later;
//! - streaming `process(&mut self, input, output) -> Result<()>` that never allocates;
//!   any split of a signal into blocks gives the same output as one call;
//! - non-finite input is reported as [`DspError::NonFinite`], not propagated;
//! - `reset()` returns the processor to its freshly constructed state.
//!
//! Units: frequencies in hertz, times in seconds, sample rates in samples per second.

#![cfg_attr(not(test), warn(clippy::unwrap_used, clippy::expect_used))]

pub mod analytic;
pub mod bandpass;
pub mod cusum;
pub mod envelope;
mod error;
pub mod frontend;
#[cfg(feature = "analysis")]
pub mod scalogram;
#[cfg(feature = "analysis")]
pub mod spectra;

pub use error::{DspError, Result};
pub use num_complex::Complex32;

/// The paper's analytic-signal block length, 300 samples.
pub const PAPER_BLOCK_LEN: usize = 300;
