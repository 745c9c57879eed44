//! # lsw-core
//!
//! The vocabulary every AuraSense crate speaks, defined once:
//!
//! | item | what it is |
//! | --- | --- |
//! | [`PAPER_SAMPLE_RATE_HZ`], [`PAPER_CARRIER_HZ`] | the paper's 96 kHz sample rate and 19 kHz carrier |
//! | [`StreamTime`] | a sample index on the recorder's clock, with its time in seconds and as a [`Duration`](std::time::Duration) |
//! | [`ArmMotion`] | how the arm moved during a recording: still, a trajectory, random |
//! | [`Class`] | what a window or datapoint is: an approaching obstacle or nothing near |
//! | [`ParamError`] and [`check_finite`], [`check_finite_f64`], [`check_len`], [`check_range`] | a bad parameter or buffer, found before any work is done |
//! | [`ErrorKind`] | the one question every crate's error answers: can retrying help, is the input bad, or is it fatal |
//!
//! Each crate keeps its own error enum (`DspError`, `HwError`, `NnError`, ...). Each
//! converts from [`ParamError`] and has a `kind()` method that returns an
//! [`ErrorKind`].
//!
//! ```
//! use lsw_core::{check_len, ArmMotion, Class, ErrorKind, StreamTime, PAPER_SAMPLE_RATE_HZ};
//!
//! // 0.61 s into a 96 kHz stream: the detector's first decision.
//! let t = StreamTime::new(58_560, PAPER_SAMPLE_RATE_HZ);
//! assert_eq!(t.seconds(), 0.61);
//! assert_eq!(t.duration().as_millis(), 610);
//!
//! assert!(ArmMotion::Random.is_moving());
//! assert_eq!(Class::Positive.to_string(), "positive");
//!
//! let e = check_len("window", 960, 959).unwrap_err();
//! assert_eq!(e.kind(), ErrorKind::InvalidInput);
//! assert!(!e.kind().is_retryable());
//! # Ok::<(), lsw_core::ParamError>(())
//! ```

#![cfg_attr(not(test), warn(clippy::unwrap_used, clippy::expect_used))]

mod error;
mod time;
mod vocab;

pub use error::{check_finite, check_finite_f64, check_len, check_range, ErrorKind, ParamError};
pub use time::StreamTime;
pub use vocab::{ArmMotion, Class};

/// The paper's sample rate, 96 kHz.
pub const PAPER_SAMPLE_RATE_HZ: u32 = 96_000;

/// The paper's carrier on the robot arm, 19 kHz (it used 20 kHz on the aluminium pipe).
pub const PAPER_CARRIER_HZ: f64 = 19_000.0;
