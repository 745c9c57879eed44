//! The error type of every fallible operation in this crate.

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
        DspError::InvalidParameter {
            name,
            value,
            reason: reason.into(),
        }
    }
}

/// Returns an error naming the first non-finite sample of `x`, if any.
///
/// # Errors
/// [`DspError::NonFinite`] with the index and value of the first NaN or infinity.
pub fn check_finite(x: &[f32]) -> Result<()> {
    match x.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(DspError::NonFinite {
            index,
            value: x[index],
        }),
        None => Ok(()),
    }
}

/// Returns an error unless `got == expected`.
///
/// # Errors
/// [`DspError::LengthMismatch`] naming the buffer.
pub fn check_len(name: &'static str, expected: usize, got: usize) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        Err(DspError::LengthMismatch {
            name,
            expected,
            got,
        })
    }
}
