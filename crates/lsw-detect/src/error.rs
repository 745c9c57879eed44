//! The error type of every fallible operation in this crate.

use lsw_core::{Class, ErrorKind, ParamError};
use thiserror::Error;

/// Everything that can go wrong in `lsw-detect`.
///
/// Bad configuration is reported by `validate()` and the constructors; bad data (NaN
/// scores, empty score sets, a class with no examples, thresholds outside `[0, 1]`,
/// evaluation windows that fall outside a recording) by the function that receives it.
/// Nothing in this crate panics on user input.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum DetectError {
    /// A configuration parameter is outside its valid range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// The parameter's name, as in the config struct.
        name: &'static str,
        /// The offending value, as a number.
        value: f64,
        /// Why it is invalid (the rule it breaks).
        reason: String,
    },
    /// A score is NaN or infinite.
    #[error("non-finite score {value} at index {index}")]
    NonFiniteScore {
        /// Index of the first offending score in the slice given.
        index: usize,
        /// The score (NaN or ±inf).
        value: f64,
    },
    /// A score is finite but outside `[0, 1]` where a probability is required.
    #[error("score {value} at index {index} is outside [0, 1]")]
    ScoreOutOfRange {
        /// Index of the first offending score in the slice given.
        index: usize,
        /// The score.
        value: f64,
    },
    /// A decision threshold is outside `[0, 1]` (or not finite).
    #[error("threshold {value} is outside [0, 1]")]
    ThresholdOutOfRange {
        /// The threshold.
        value: f64,
    },
    /// No scores at all were given.
    #[error("empty score set: {what}")]
    Empty {
        /// What was empty.
        what: &'static str,
    },
    /// One class has no examples, so a rate over it is undefined.
    #[error("no {class} examples: {what} is undefined")]
    MissingClass {
        /// The class without examples.
        class: Class,
        /// What cannot be computed without it.
        what: &'static str,
    },
    /// Two parallel slices have different lengths.
    #[error("`{name}` has length {got}, expected {expected}")]
    LengthMismatch {
        /// Which slice.
        name: &'static str,
        /// The length required.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// An evaluation window of a trial is not covered by its score stream.
    #[error(
        "trial `{trial}`: evaluation window [{start_s} s, {end_s} s) is not covered by its scores \
         [{covered_start_s} s, {covered_end_s} s)"
    )]
    WindowOutOfRange {
        /// The trial's id.
        trial: String,
        /// Start of the window wanted, in seconds of recording time.
        start_s: f64,
        /// End of the window wanted, in seconds of recording time.
        end_s: f64,
        /// Start of the scored span, in seconds of recording time.
        covered_start_s: f64,
        /// End of the scored span, in seconds of recording time.
        covered_end_s: f64,
    },
    /// A trial's metadata is inconsistent (for example a non-finite impact time).
    #[error("trial `{trial}`: {reason}")]
    InvalidTrial {
        /// The trial's id.
        trial: String,
        /// What is wrong with it.
        reason: String,
    },
    /// No threshold meets a requested TNR target.
    #[error(
        "no finite threshold reaches TNR >= {target}; the best finite threshold gives {best_tnr}"
    )]
    TargetUnreachable {
        /// The TNR asked for.
        target: f64,
        /// The highest TNR any finite threshold reaches.
        best_tnr: f64,
    },
    /// An error in the data of one trial of an evaluation.
    #[error("trial `{trial}`: {cause}")]
    InTrial {
        /// The trial's id.
        trial: String,
        /// What went wrong.
        cause: Box<DetectError>,
    },
    /// A detector with an own-link guard ([`crate::OwnGuard`]) was given a score
    /// without the arm's own-link clearance.
    #[error(
        "the detector has an own-link guard: it needs the arm's own-link clearance beside \
         every score"
    )]
    MissingClearance,
    /// An error from the signal-processing layer (the CUSUM detector).
    #[error(transparent)]
    Dsp(#[from] lsw_dsp::DspError),
    /// Drawing or writing a plot failed.
    #[error("plot `{path}`: {reason}")]
    Plot {
        /// The file being written.
        path: String,
        /// What failed.
        reason: String,
    },
}

/// `Result` with [`DetectError`].
pub type Result<T, E = DetectError> = std::result::Result<T, E>;

impl DetectError {
    /// Shorthand for [`DetectError::InvalidParameter`].
    pub fn invalid(name: &'static str, value: f64, reason: impl Into<String>) -> Self {
        ParamError::invalid(name, value, reason).into()
    }

    /// What kind of failure this is: the signal layer's kind for
    /// [`DetectError::Dsp`] and for an error inside a trial, [`ErrorKind::Io`] for a
    /// plot that could not be written, and [`ErrorKind::InvalidInput`] for everything
    /// else (bad parameters, scores, thresholds, trials).
    pub fn kind(&self) -> ErrorKind {
        match self {
            DetectError::Dsp(e) => e.kind(),
            DetectError::InTrial { cause, .. } => cause.kind(),
            DetectError::Plot { .. } => ErrorKind::Io,
            _ => ErrorKind::InvalidInput,
        }
    }
}

impl From<ParamError> for DetectError {
    fn from(e: ParamError) -> Self {
        match e {
            ParamError::InvalidParameter {
                name,
                value,
                reason,
            } => DetectError::InvalidParameter {
                name,
                value,
                reason,
            },
            ParamError::LengthMismatch {
                name,
                expected,
                got,
            } => DetectError::LengthMismatch {
                name,
                expected,
                got,
            },
            // the values this crate checks are scores
            ParamError::NonFinite { index, value, .. } => {
                DetectError::NonFiniteScore { index, value }
            }
        }
    }
}

/// Returns an error unless every value of `x` is a finite probability in `[0, 1]`.
///
/// # Errors
/// [`DetectError::NonFiniteScore`] or [`DetectError::ScoreOutOfRange`] for the first
/// offending value.
pub(crate) fn check_probabilities(x: &[f32]) -> Result<()> {
    for (index, &v) in x.iter().enumerate() {
        if !v.is_finite() {
            return Err(DetectError::NonFiniteScore {
                index,
                value: f64::from(v),
            });
        }
        if !(0.0..=1.0).contains(&v) {
            return Err(DetectError::ScoreOutOfRange {
                index,
                value: f64::from(v),
            });
        }
    }
    Ok(())
}

/// Returns an error unless `threshold` is a finite number in `[0, 1]`.
///
/// # Errors
/// [`DetectError::ThresholdOutOfRange`].
pub(crate) fn check_threshold(threshold: f64) -> Result<()> {
    if threshold.is_finite() && (0.0..=1.0).contains(&threshold) {
        Ok(())
    } else {
        Err(DetectError::ThresholdOutOfRange { value: threshold })
    }
}

/// A guard's clearance must be finite, > 0 and at most `MAX_GUARD_CLEARANCE_M`.
pub(crate) fn check_guard_clearance(name: &'static str, clearance_m: f64) -> Result<()> {
    let max = crate::MAX_GUARD_CLEARANCE_M;
    if clearance_m.is_finite() && clearance_m > 0.0 && clearance_m <= max {
        Ok(())
    } else {
        Err(DetectError::invalid(
            name,
            clearance_m,
            format!("must be finite, > 0 and at most {max} m"),
        ))
    }
}

/// A clearance must be a finite distance `>= 0` in metres (`+inf`: nothing near).
pub(crate) fn check_clearance(clearance_m: f64) -> Result<()> {
    if clearance_m >= 0.0 {
        Ok(())
    } else {
        Err(DetectError::invalid(
            "clearance_m",
            clearance_m,
            "must be >= 0 m (+inf: no own link near)",
        ))
    }
}
