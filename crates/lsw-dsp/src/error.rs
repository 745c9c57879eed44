//! The error type of every fallible operation in this crate.

use lsw_core::{ErrorKind, ParamError};
use thiserror::Error;

/// Everything that can go wrong in `lsw-dsp`.
///
/// Construction errors (bad parameters) are reported by the `new` functions of the
/// processors; processing errors (wrong buffer lengths, non-finite input) by their
/// `process` methods. Nothing in this crate panics on user input.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum DspError {
    /// A parameter is outside its valid range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// The parameter's name, as in the config struct.
        name: &'static str,
        /// The offending value, as a number.
        value: f64,
        /// Why it is invalid (the rule it breaks).
        reason: String,
    },
    /// A buffer has the wrong length.
    #[error("buffer `{name}` has length {got}, expected {expected}")]
    LengthMismatch {
        /// Which buffer.
        name: &'static str,
        /// The length required.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// The input holds a NaN or an infinity.
    #[error("non-finite input sample {value} at index {index}")]
    NonFinite {
        /// The index of the first non-finite sample in the block given.
        index: usize,
        /// The sample's value (NaN or ±inf).
        value: f32,
    },
    /// The input is too short for the operation.
    #[error("input too short: {got} samples, at least {needed} needed")]
    TooShort {
        /// How many samples are needed.
        needed: usize,
        /// How many were given.
        got: usize,
    },
}

/// `Result` with [`DspError`].
pub type Result<T, E = DspError> = std::result::Result<T, E>;

impl DspError {
    /// Shorthand for [`DspError::InvalidParameter`].
    pub fn invalid(name: &'static str, value: f64, reason: impl Into<String>) -> Self {
        ParamError::invalid(name, value, reason).into()
    }

    /// What kind of failure this is: always [`ErrorKind::InvalidInput`], since every
    /// error of this crate is a bad parameter or a bad buffer.
    pub fn kind(&self) -> ErrorKind {
        ErrorKind::InvalidInput
    }
}

impl From<ParamError> for DspError {
    fn from(e: ParamError) -> Self {
        match e {
            ParamError::InvalidParameter {
                name,
                value,
                reason,
            } => DspError::InvalidParameter {
                name,
                value,
                reason,
            },
            ParamError::LengthMismatch {
                name,
                expected,
                got,
            } => DspError::LengthMismatch {
                name,
                expected,
                got,
            },
            // the checks of this crate run on f32 samples, so the value is an f32's
            ParamError::NonFinite { index, value, .. } => DspError::NonFinite {
                index,
                value: value as f32,
            },
        }
    }
}
