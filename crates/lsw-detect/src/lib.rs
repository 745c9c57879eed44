//! # lsw-detect
//!
//! From per-window scores to stop decisions, and an honest measurement of them.
//!
//! ```text
//! CNN score per 0.01 s ─► MeanDetector (mean of the last N = 30, every 0.1 s, >= 0.717)
//! envelope samples     ─► CusumDetector (two-sided CUSUM, training-free)
//!                                  │  both implement `Detector`: push / process -> Stop, Clear
//!                                  ▼
//! per-trial score streams ─► evaluate(): the paper's datapoints (0.5 s .. 0.2 s before
//!     impact; 0.3 s windows with nothing near) ─► TPR, TNR, accuracy, confusion,
//!     per object / scenario / day, ROC, AUC, knee / Youden / TNR-target thresholds,
//!     lead time, false stops per minute ─► EvalReport (serde)
//! ```
//!
//! - The [`Detector`] trait, [`MeanDetector`], events and sinks.
//! - [`CusumDetector`] on the envelope (uses `lsw_dsp::cusum`).
//! - [`Roc`] and [`roc_auc`] with scikit-learn's conventions, [`Confusion`].
//! - [`ThresholdChoice`]: knee, Youden's J, lowest threshold for a TNR target.
//! - Evaluation (feature `eval`, default): [`Trial`], [`TrialScores`], [`evaluate`], [`EvalReport`], [`Split`].
//! - [`speed_limit`]: the approach-speed limit `v_max = D / t_d`.
//! - `plot` (feature `plots`, default): ROC and score-trace plots, PNG and SVG.
//!
//! Conventions: a score is a probability in `[0, 1]` (higher = obstacle); a decision is
//! positive when `value >= threshold`; times are seconds, of stream time for events and
//! of recording time for trials; bad input is a [`DetectError`], never a panic.
//!
//! ```
//! use lsw_detect::{roc_auc, speed_limit, Detector, DetectorConfig, MeanDetector};
//!
//! let mut det = MeanDetector::new(&DetectorConfig::default())?; // paper: N 30, hop 10, 0.717
//! let mut events = Vec::with_capacity(4);
//! det.process(&[0.9; 60], &mut events)?;
//! assert_eq!(events.len(), 1); // Stop at 0.3 s, when the first 0.3 s window is complete
//!
//! let auc = roc_auc(&[0.1, 0.4, 0.35, 0.8], &[false, false, true, true])?;
//! assert_eq!(auc, 0.75); // sklearn.metrics.roc_auc_score gives the same
//!
//! let v = speed_limit(0.183, 0.150)?; // 1.22 m/s
//! assert!((v - 1.22).abs() < 1e-12);
//! # Ok::<(), lsw_detect::DetectError>(())
//! ```

#![cfg_attr(not(test), warn(clippy::unwrap_used, clippy::expect_used))]
// The crate docs name the evaluation items, which exist only with the `eval` feature.
#![cfg_attr(not(feature = "eval"), allow(rustdoc::broken_intra_doc_links))]

mod config;
mod cusum;
mod detector;
mod error;
#[cfg(feature = "eval")]
mod eval;
#[cfg(feature = "plots")]
pub mod plot;
#[cfg(feature = "eval")]
mod roc;
mod speed;
#[cfg(feature = "eval")]
mod threshold;

pub use config::{
    DetectorConfig, OwnGuard, Rearm, MAX_DETECTOR_WINDOWS, MAX_GUARD_CLEARANCE_M,
    PAPER_HOP_WINDOWS, PAPER_N_WINDOWS, PAPER_RESPONSE_TIME_S, PAPER_THRESHOLD, PAPER_WINDOW_S,
};
pub use cusum::{CusumDetector, CusumDetectorConfig, Directions};
pub use detector::{
    run_mean_detector, window_mean, Decision, Detector, DetectorState, Event, EventCount,
    EventKind, EventSink, FnSink, MeanDetector,
};
pub use error::{DetectError, Result};
#[cfg(feature = "eval")]
pub use eval::{
    datapoints, evaluate, negative_windows, positive_window, Datapoint, EvalConfig, EvalReport,
    FalseStopSummary, GroupRates, LeadTimeSummary, Rates, Split, Trial, TrialOutcome, TrialScores,
    WindowBounds,
};
#[cfg(feature = "eval")]
pub use roc::{roc_auc, Confusion, Intermediate, Roc};
pub use speed::{
    required_detection_distance, speed_limit, SpeedLimitConfig, PAPER_DETECTION_DISTANCE_M,
    PAPER_WORST_DETECTION_DISTANCE_M,
};
#[cfg(feature = "eval")]
pub use threshold::{choose_guarded, GuardedChoice, ThresholdChoice, ThresholdMethod};
