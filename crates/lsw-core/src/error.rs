//! The parameter error and the one question every error answers.

use thiserror::Error;

/// What kind of failure an error is, whichever crate raised it.
///
/// Every crate's error has a `kind()` method that returns one of these. Generic code (a
/// watchdog, a recording loop, a robot's supervisor) reacts to the kind alone:
/// [`ErrorKind::is_retryable`] says whether calling the same operation again can
/// succeed, and [`ErrorKind::is_bad_input`] says whether the caller passed something
/// invalid. Everything else is fatal for the object that failed.
///
/// The set is `#[non_exhaustive]`: match with a wildcard arm that treats unknown kinds
/// as fatal, or ask [`ErrorKind::is_retryable`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The consumer was too slow: the device produced samples that could not be stored
    /// (ring buffer full) and were lost. **Retryable**: the stream goes on, and the next
    /// block's `dropped` count says how many samples were lost.
    Overrun,
    /// The device itself skipped samples (an xrun in the driver, a USB hiccup).
    /// **Retryable**, like [`ErrorKind::Overrun`].
    Dropout,
    /// The device went away (unplugged, stream closed by the backend). **Not
    /// retryable**: the object must be rebuilt, and a robot should stop.
    Disconnected,
    /// No data arrived within the allowed time. **Retryable**; a watchdog should count
    /// consecutive timeouts and stop the robot when they exceed its budget.
    Timeout,
    /// The caller passed something invalid (wrong length, non-finite sample, bad
    /// parameter, malformed file). **Not retryable** with the same input.
    InvalidInput,
    /// An operating-system I/O error (file missing, disk full). **Not retryable** in
    /// general.
    Io,
    /// The device or file cannot do what was asked (sample format, rate, channel count).
    /// **Not retryable**.
    Unsupported,
    /// Anything else. **Not retryable**.
    Other,
}

impl ErrorKind {
    /// Whether calling the same operation again may succeed: true for
    /// [`Overrun`](ErrorKind::Overrun), [`Dropout`](ErrorKind::Dropout) and
    /// [`Timeout`](ErrorKind::Timeout); false for everything else.
    pub fn is_retryable(self) -> bool {
        matches!(
            self,
            ErrorKind::Overrun | ErrorKind::Dropout | ErrorKind::Timeout
        )
    }

    /// Whether the caller passed something invalid
    /// ([`InvalidInput`](ErrorKind::InvalidInput)): fix the input, not the system.
    pub fn is_bad_input(self) -> bool {
        matches!(self, ErrorKind::InvalidInput)
    }
}

impl std::fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = match self {
            ErrorKind::Overrun => "overrun",
            ErrorKind::Dropout => "dropout",
            ErrorKind::Disconnected => "disconnected",
            ErrorKind::Timeout => "timeout",
            ErrorKind::InvalidInput => "invalid input",
            ErrorKind::Io => "i/o",
            ErrorKind::Unsupported => "unsupported",
            ErrorKind::Other => "other",
        };
        f.write_str(s)
    }
}

/// A bad parameter or buffer, found before any work is done.
///
/// Every crate's error converts from it (`From<ParamError>`), into its own variants
/// of the same names, so `?` works on the `check_*` helpers anywhere. Its
/// [`kind`](ParamError::kind) is always [`ErrorKind::InvalidInput`].
///
/// The enum is exhaustive on purpose: the conversions into the crates' errors are
/// checked by the compiler to cover every variant.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParamError {
    /// A parameter is outside its valid range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// The parameter's name, as in the config struct or the function's argument.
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
    /// A buffer holds a NaN or an infinity.
    #[error("`{name}`: non-finite value {value} at index {index}")]
    NonFinite {
        /// Which buffer.
        name: &'static str,
        /// The index of the first non-finite value.
        index: usize,
        /// The value (NaN or ±inf).
        value: f64,
    },
}

impl ParamError {
    /// Shorthand for [`ParamError::InvalidParameter`].
    pub fn invalid(name: &'static str, value: f64, reason: impl Into<String>) -> Self {
        ParamError::InvalidParameter {
            name,
            value,
            reason: reason.into(),
        }
    }

    /// The error as a bad parameter `(name, value, reason)`, for an error type that has
    /// only that variant: an [`InvalidParameter`](ParamError::InvalidParameter) as it
    /// is, any other variant with its length or value and its whole message as the
    /// reason.
    pub fn into_parameter(self) -> (&'static str, f64, String) {
        let reason = self.to_string();
        match self {
            ParamError::InvalidParameter {
                name,
                value,
                reason,
            } => (name, value, reason),
            ParamError::LengthMismatch { name, got, .. } => (name, got as f64, reason),
            ParamError::NonFinite { name, value, .. } => (name, value, reason),
        }
    }

    /// Always [`ErrorKind::InvalidInput`]: the same call with the same arguments fails
    /// again.
    pub fn kind(&self) -> ErrorKind {
        ErrorKind::InvalidInput
    }
}

/// Returns an error naming the first non-finite value of `x`, if any.
///
/// # Errors
/// [`ParamError::NonFinite`] with `name` and the index and value of the first NaN or
/// infinity.
pub fn check_finite(name: &'static str, x: &[f32]) -> Result<(), ParamError> {
    match x.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(ParamError::NonFinite {
            name,
            index,
            value: f64::from(x[index]),
        }),
        None => Ok(()),
    }
}

/// [`check_finite`] for `f64` values.
///
/// # Errors
/// [`ParamError::NonFinite`] for the first NaN or infinity.
pub fn check_finite_f64(name: &'static str, x: &[f64]) -> Result<(), ParamError> {
    match x.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(ParamError::NonFinite {
            name,
            index,
            value: x[index],
        }),
        None => Ok(()),
    }
}

/// Returns an error unless `got == expected`.
///
/// # Errors
/// [`ParamError::LengthMismatch`] naming the buffer.
pub fn check_len(name: &'static str, expected: usize, got: usize) -> Result<(), ParamError> {
    if expected == got {
        Ok(())
    } else {
        Err(ParamError::LengthMismatch {
            name,
            expected,
            got,
        })
    }
}

/// Returns an error unless `value` is finite and within `[min, max]`.
///
/// # Errors
/// [`ParamError::InvalidParameter`] naming the parameter: "must be finite" or "must lie
/// in [min, max]".
pub fn check_range(name: &'static str, value: f64, min: f64, max: f64) -> Result<(), ParamError> {
    if !value.is_finite() {
        return Err(ParamError::invalid(name, value, "must be finite"));
    }
    if value < min || value > max {
        return Err(ParamError::invalid(
            name,
            value,
            format!("must lie in [{min}, {max}]"),
        ));
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// check_finite finds exactly the first non-finite value, wherever it is.
        #[test]
        fn check_finite_names_the_first_bad_value(
            x in proptest::collection::vec(-1e6f32..1e6, 0..64),
            bad in proptest::option::of((0usize..64, 0u8..3)),
        ) {
            let mut x = x;
            let mut want = None;
            if let Some((at, which)) = bad {
                if at < x.len() {
                    x[at] = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY][usize::from(which)];
                    want = Some(at);
                }
            }
            match (check_finite("x", &x), want) {
                (Ok(()), None) => {}
                (Err(ParamError::NonFinite { name, index, value }), Some(at)) => {
                    prop_assert_eq!(name, "x");
                    prop_assert_eq!(index, at);
                    prop_assert!(!value.is_finite());
                    prop_assert_eq!(value.is_nan(), x[at].is_nan());
                }
                (got, want) => prop_assert!(false, "got {:?}, want index {:?}", got, want),
            }
            let wide: Vec<f64> = x.iter().map(|&v| f64::from(v)).collect();
            prop_assert_eq!(
                check_finite_f64("x", &wide).err().map(|e| e.to_string()),
                check_finite("x", &x).err().map(|e| e.to_string())
            );
        }

        /// check_range passes exactly the finite values inside the closed interval.
        #[test]
        fn check_range_passes_iff_inside(v in -10.0f64..10.0, lo in -5.0f64..0.0, hi in 0.0f64..5.0) {
            prop_assert_eq!(check_range("v", v, lo, hi).is_ok(), lo <= v && v <= hi);
            prop_assert!(check_range("v", f64::NAN, lo, hi).is_err());
            prop_assert!(check_range("v", f64::INFINITY, f64::MIN, f64::MAX).is_err());
        }

        /// check_len passes exactly when the lengths agree.
        #[test]
        fn check_len_passes_iff_equal(a in 0usize..1000, b in 0usize..1000) {
            prop_assert_eq!(check_len("buf", a, b).is_ok(), a == b);
        }
    }

    #[test]
    fn kinds_answer_the_three_questions() {
        use ErrorKind::*;
        let all = [
            Overrun,
            Dropout,
            Disconnected,
            Timeout,
            InvalidInput,
            Io,
            Unsupported,
            Other,
        ];
        let retryable: Vec<_> = all.iter().filter(|k| k.is_retryable()).collect();
        assert_eq!(retryable, [&Overrun, &Dropout, &Timeout]);
        let bad: Vec<_> = all.iter().filter(|k| k.is_bad_input()).collect();
        assert_eq!(bad, [&InvalidInput]);
        assert_eq!(ParamError::invalid("x", 1.0, "no").kind(), InvalidInput);
        // into_parameter keeps a parameter error as it is and words the others in full
        assert_eq!(
            ParamError::invalid("gain", 2.0, "must be <= 1").into_parameter(),
            ("gain", 2.0, "must be <= 1".to_string())
        );
        let e = check_len("out", 4, 3).unwrap_err();
        let msg = e.to_string();
        assert_eq!(e.into_parameter(), ("out", 3.0, msg));
        assert_eq!(
            ParamError::invalid("cutoff_hz", -1.0, "must be > 0").to_string(),
            "invalid parameter `cutoff_hz` = -1: must be > 0"
        );
    }
}
