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
pub mod error;
pub mod frontend;
pub mod scalogram;
pub mod spectra;

pub use error::{DspError, Result};
pub use num_complex::Complex32;

/// The paper's sample rate, 96 kHz.
pub const PAPER_SAMPLE_RATE: f64 = 96_000.0;
/// The paper's carrier on the robot arm, 19 kHz (20 kHz on the aluminium pipe).
pub const PAPER_CARRIER_HZ: f64 = 19_000.0;
/// The paper's analytic-signal block length, 300 samples.
pub const PAPER_BLOCK_LEN: usize = 300;
