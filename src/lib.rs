//! # aurasense
//!
//! Whole-surface proximity sensing for robot arms with a leaky surface wave
//! (AuraSense). This facade re-exports the workspace's crates:
//!
//! | crate | owns |
//! | --- | --- |
//! | [`dsp`] (`lsw-dsp`) | band-pass, analytic signal, CUSUM, scalogram, spectra |
//!
//! The examples in `examples/` are the runnable entry points.

pub use lsw_dsp as dsp;
