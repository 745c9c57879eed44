//! The error type of every fallible operation in this crate.

pub(crate) use lsw_core::check_range;
use lsw_core::{ErrorKind, ParamError};
use thiserror::Error;

/// Everything that can go wrong in `lsw-sim`.
///
/// Impossible parameters (a negative speed, an impact before the recording starts, an
/// unknown object, a carrier above the Nyquist frequency, ...) are reported when a
/// [`crate::Simulator`] is built or a recording is requested, never as a panic or as a
/// silently wrong recording.
///
/// Every message is complete on its own: a variant that wraps another error
/// ([`SimError::Hw`], [`SimError::Io`]) includes its text and does not also return it
/// from [`std::error::Error::source`], so a chain printer shows each cause once.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum SimError {
    /// A parameter is outside its valid range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// The parameter's name, as in the config or spec struct.
        name: &'static str,
        /// The offending value, as a number.
        value: f64,
        /// Why it is invalid (the rule it breaks).
        reason: String,
    },
    /// The carrier (or a sweep end) lies at or above half the sample rate.
    #[error(
        "frequency {frequency_hz} Hz needs a sample rate above {needed} Hz, got {sample_rate} Hz"
    )]
    AboveNyquist {
        /// The frequency that cannot be represented.
        frequency_hz: f64,
        /// The configured sample rate, samples per second.
        sample_rate: u32,
        /// Twice the frequency: the smallest sample rate that would do.
        needed: f64,
    },
    /// A scenario name that is not one of [`crate::Scenario::NAMES`].
    #[error("unknown scenario `{name}`; valid scenarios: {valid}")]
    UnknownScenario {
        /// The name given.
        name: String,
        /// The valid names, comma separated.
        valid: String,
    },
    /// An object name that is not in the catalogue ([`crate::catalogue::objects`]).
    #[error("unknown object `{name}`; valid objects: {valid}")]
    UnknownObject {
        /// The name given.
        name: String,
        /// The valid names, comma separated.
        valid: String,
    },
    /// A link material that is not in the catalogue ([`crate::catalogue::materials`]).
    #[error("unknown material `{name}`; valid materials: {valid}")]
    UnknownMaterial {
        /// The name given.
        name: String,
        /// The valid names, comma separated.
        valid: String,
    },
    /// The obstacle's track makes contact before the recording starts, or a segment
    /// runs backwards in time.
    #[error("obstacle track invalid: {reason}")]
    InvalidTrack {
        /// What is wrong with it.
        reason: String,
    },
    /// Writing a dataset or a file failed in `lsw-hw` (converted by `?` through
    /// `From`; the message includes the `lsw-hw` error's).
    #[error("hardware / dataset I/O: {0}")]
    Hw(lsw_hw::HwError),
    /// A file-system operation failed.
    #[error("I/O error on {path}: {cause}")]
    Io {
        /// The path involved.
        path: String,
        /// The underlying error (its text is part of this error's message).
        cause: std::io::Error,
    },
}

/// Wraps an `lsw-hw` error as [`SimError::Hw`] (written by hand rather than with
/// `#[from]`, which would also make it the `source()`).
impl From<lsw_hw::HwError> for SimError {
    fn from(e: lsw_hw::HwError) -> Self {
        SimError::Hw(e)
    }
}

/// `Result` with [`SimError`].
pub type Result<T, E = SimError> = std::result::Result<T, E>;

impl SimError {
    /// Shorthand for [`SimError::InvalidParameter`].
    pub fn invalid(name: &'static str, value: f64, reason: impl Into<String>) -> Self {
        ParamError::invalid(name, value, reason).into()
    }

    /// What kind of failure this is: the hardware layer's kind for
    /// [`SimError::Hw`], [`ErrorKind::Io`] for file errors, and
    /// [`ErrorKind::InvalidInput`] for everything else (a bad parameter, an unknown
    /// name, an invalid track).
    pub fn kind(&self) -> ErrorKind {
        match self {
            SimError::Hw(e) => e.kind(),
            SimError::Io { .. } => ErrorKind::Io,
            _ => ErrorKind::InvalidInput,
        }
    }
}

/// A parameter error becomes [`SimError::InvalidParameter`]; a buffer error (which the
/// simulator's own checks never raise) keeps its whole message as the reason.
impl From<ParamError> for SimError {
    fn from(e: ParamError) -> Self {
        let (name, value, reason) = e.into_parameter();
        SimError::InvalidParameter {
            name,
            value,
            reason,
        }
    }
}
