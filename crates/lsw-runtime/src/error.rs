//! The runtime's error type.

use std::path::PathBuf;

use lsw_core::{ErrorKind, ParamError};

/// Everything the runtime can fail with.
///
/// Every message is complete on its own: a variant that wraps a cause includes its
/// text and does not also return it from [`std::error::Error::source`], so a chain
/// printer never shows a cause twice.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RuntimeError {
    /// A front-end (signal-processing) error.
    #[error("front end: {0}")]
    Dsp(lsw_dsp::DspError),
    /// A scorer (CNN) error.
    #[error("scorer: {0}")]
    Nn(lsw_nn::NnError),
    /// A detector error.
    #[error("detector: {0}")]
    Detect(lsw_detect::DetectError),
    /// The recorder failed.
    #[error("recorder: {message}")]
    Recorder {
        /// What kind of failure (retryable or not).
        kind: ErrorKind,
        /// The recorder's message.
        message: String,
    },
    /// The stop sink failed.
    #[error("stop sink: {message}")]
    Sink {
        /// What kind of failure.
        kind: ErrorKind,
        /// The sink's message.
        message: String,
    },
    /// The recorder delivers another sample rate than the model was trained for.
    #[error("the recorder runs at {got} Hz but the model expects {expected} Hz")]
    SampleRateMismatch {
        /// The model's rate, Hz.
        expected: f64,
        /// The recorder's rate, Hz.
        got: f64,
    },
    /// The recording's carrier differs from the model's.
    #[error("the recording's carrier is {got} Hz but the model was trained at {expected} Hz")]
    CarrierMismatch {
        /// The model's carrier, Hz.
        expected: f64,
        /// The recording's carrier, Hz.
        got: f64,
    },
    /// The recorder lost samples: the scores would be computed across a gap.
    #[error("the recorder dropped {dropped} samples before sample {at_sample}")]
    Dropped {
        /// How many samples were lost.
        dropped: u64,
        /// The first sample after the gap, on the recorder's clock.
        at_sample: u64,
    },
    /// The stream ended before a single sample was processed, or too early to give any
    /// score: processing nothing is an error, not an empty success.
    #[error("{0}")]
    Empty(String),
    /// A folder that is not a model, or a model that cannot be used.
    #[error("model {path}: {reason}")]
    Model {
        /// The model folder.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {cause}")]
    Io {
        /// The file (or what was being done).
        path: PathBuf,
        /// The cause.
        cause: std::io::Error,
    },
    /// A bad parameter.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// Why it is rejected.
        reason: String,
    },
}

impl From<lsw_dsp::DspError> for RuntimeError {
    fn from(e: lsw_dsp::DspError) -> Self {
        RuntimeError::Dsp(e)
    }
}

impl From<lsw_nn::NnError> for RuntimeError {
    fn from(e: lsw_nn::NnError) -> Self {
        RuntimeError::Nn(e)
    }
}

impl From<lsw_detect::DetectError> for RuntimeError {
    fn from(e: lsw_detect::DetectError) -> Self {
        RuntimeError::Detect(e)
    }
}

/// A parameter error becomes [`RuntimeError::InvalidParameter`]; a buffer error keeps
/// its whole message as the reason.
impl From<ParamError> for RuntimeError {
    fn from(e: ParamError) -> Self {
        let (name, value, reason) = e.into_parameter();
        RuntimeError::InvalidParameter {
            name,
            value,
            reason,
        }
    }
}

/// The runtime's result type.
pub type Result<T, E = RuntimeError> = std::result::Result<T, E>;

impl RuntimeError {
    /// A bad parameter.
    pub fn invalid(name: &'static str, value: f64, reason: impl Into<String>) -> Self {
        ParamError::invalid(name, value, reason).into()
    }

    /// A model-folder error.
    pub fn model(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        RuntimeError::Model {
            path: path.into(),
            reason: reason.into(),
        }
    }

    /// Whether calling again can help ([`ErrorKind`]): recorder overruns and
    /// time-outs are retryable; the layers' errors keep their own kind; everything else
    /// is bad input, or an I/O error on a model folder.
    pub fn kind(&self) -> ErrorKind {
        match self {
            RuntimeError::Recorder { kind, .. } | RuntimeError::Sink { kind, .. } => *kind,
            RuntimeError::Dropped { .. } => ErrorKind::Overrun,
            RuntimeError::Io { .. } => ErrorKind::Io,
            RuntimeError::Dsp(e) => e.kind(),
            RuntimeError::Nn(e) => e.kind(),
            RuntimeError::Detect(e) => e.kind(),
            _ => ErrorKind::InvalidInput,
        }
    }
}
