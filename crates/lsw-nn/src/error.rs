//! The crate's error type.

use std::path::PathBuf;

pub(crate) use lsw_core::{check_finite, check_len};
use lsw_core::{ErrorKind, ParamError};

/// Errors of lsw-nn: invalid configurations and inputs, checkpoint problems, and failures
/// reported by candle.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum NnError {
    /// A configuration value is out of range.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidConfig {
        /// The field name.
        name: &'static str,
        /// The offending value (as f64 for reporting).
        value: f64,
        /// Why it is invalid.
        reason: String,
    },
    /// A network whose feature map would shrink below one sample.
    #[error("layer {layer}: input length {input_len} is too short for kernel {kernel}, stride {stride}, padding {padding}")]
    LayerTooShort {
        /// 1-based layer index.
        layer: usize,
        /// The length entering that layer.
        input_len: usize,
        /// Kernel size.
        kernel: usize,
        /// Stride.
        stride: usize,
        /// Padding on each side.
        padding: usize,
    },
    /// A slice has the wrong length.
    #[error("{name}: expected length {expected}, got {got}")]
    LengthMismatch {
        /// Which argument.
        name: &'static str,
        /// The expected length.
        expected: usize,
        /// The length that was passed.
        got: usize,
    },
    /// An input value is NaN or infinite.
    #[error("{name}: non-finite value {value} at index {index}")]
    NonFinite {
        /// Which argument.
        name: &'static str,
        /// Index of the first non-finite value.
        index: usize,
        /// The value.
        value: f64,
    },
    /// Training or evaluation data are unusable (for example no window fits).
    #[error("invalid data: {reason}")]
    InvalidData {
        /// What is wrong.
        reason: String,
    },
    /// A checkpoint is missing, corrupted or does not match the model.
    #[error("checkpoint {path}: {reason}")]
    Checkpoint {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// An I/O error on a file.
    #[error("I/O error on {path}: {cause}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        cause: std::io::Error,
    },
    /// A JSON (de)serialisation error.
    #[error("JSON error on {path}: {cause}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        cause: serde_json::Error,
    },
    /// An error from candle (`train` feature).
    #[cfg(feature = "train")]
    #[error("candle: {0}")]
    Candle(candle_core::Error),
    /// Training diverged (a NaN or infinite loss).
    #[error("training diverged at step {step}: loss {loss}")]
    Diverged {
        /// The optimiser step.
        step: usize,
        /// The loss value.
        loss: f64,
    },
}

#[cfg(feature = "train")]
impl From<candle_core::Error> for NnError {
    fn from(e: candle_core::Error) -> Self {
        NnError::Candle(e)
    }
}

impl From<ParamError> for NnError {
    fn from(e: ParamError) -> Self {
        match e {
            ParamError::InvalidParameter {
                name,
                value,
                reason,
            } => NnError::InvalidConfig {
                name,
                value,
                reason,
            },
            ParamError::LengthMismatch {
                name,
                expected,
                got,
            } => NnError::LengthMismatch {
                name,
                expected,
                got,
            },
            ParamError::NonFinite { name, index, value } => {
                NnError::NonFinite { name, index, value }
            }
        }
    }
}

/// Result alias of lsw-nn.
pub type Result<T, E = NnError> = std::result::Result<T, E>;

impl NnError {
    /// An [`NnError::InvalidConfig`].
    pub fn invalid(name: &'static str, value: f64, reason: impl Into<String>) -> Self {
        ParamError::invalid(name, value, reason).into()
    }

    /// What kind of failure this is: [`ErrorKind::Io`] for file errors,
    /// [`ErrorKind::Other`] for a diverged training run and candle's own errors, and
    /// [`ErrorKind::InvalidInput`] for everything else (a bad configuration, input,
    /// data set or checkpoint).
    pub fn kind(&self) -> ErrorKind {
        match self {
            NnError::Io { .. } => ErrorKind::Io,
            NnError::Diverged { .. } => ErrorKind::Other,
            #[cfg(feature = "train")]
            NnError::Candle(_) => ErrorKind::Other,
            _ => ErrorKind::InvalidInput,
        }
    }

    /// An [`NnError::Checkpoint`].
    pub fn checkpoint(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Self::Checkpoint {
            path: path.into(),
            reason: reason.into(),
        }
    }

    /// An [`NnError::Io`].
    pub fn io(path: impl Into<PathBuf>, cause: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            cause,
        }
    }
}
