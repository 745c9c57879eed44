//! # lsw-runtime
//!
//! What a robot stack depends on: the streaming [`Pipeline`] that turns a recorder's
//! samples into stop decisions, and the stop transports.
//!
//! ```text
//! Recorder ─► FrontEnd ─► StreamScorer (CNN) ─► MeanDetector ─► State ─► StopSink
//!  (lsw-hw)   (lsw-dsp)      (lsw-nn)            (lsw-detect)            (callback, UDP heartbeat)
//! ```
//!
//! A downstream control loop composes it in a few lines (this is
//! `examples/robot_loop.rs` of the workspace, there with the simulator as recorder):
//!
//! ```no_run
//! use lsw_runtime::{CallbackSink, Model, Output, Pipeline, PipelineConfig, StopCommand};
//! # fn recorder() -> lsw_hw::MemoryRecorder {
//! #     lsw_hw::MemoryRecorder::new(vec![0.0; 96_000], 96_000, 960).expect("recorder")
//! # }
//! let model = Model::load("model/".as_ref())?;
//! let sink = CallbackSink(|cmd: StopCommand<'_>| match cmd {
//!     StopCommand::Stop { reason, .. } => { /* robot.stop(), reason.message */ }
//!     StopCommand::Clear { .. } => { /* robot may move */ }
//! });
//! let mut pipeline = Pipeline::new(recorder(), &model, &PipelineConfig::default(), sink)?;
//! while !pipeline.step(&mut |out| {
//!     if let Output::Event(e) = out {
//!         println!("{:?} at {:.2} s ({})", e.kind, e.time_s(), e.reason);
//!     }
//! })?.is_end() {}
//! # Ok::<(), lsw_runtime::RuntimeError>(())
//! ```
//!
//! - [`Model`]: a model folder (CNN checkpoint with its [`FrontEndConfig`], detector and
//!   threshold); [`Pipeline`]: the streaming chain; [`Event`], [`Output`],
//!   [`StreamTime`]: what it reports, on the recorder's sample clock.
//! - Sinks: [`CallbackSink`], [`NullSink`], [`JsonLines`] (events), and the
//!   [`UdpHeartbeat`] link with its robot-side [`HeartbeatMonitor`] (fail-safe by
//!   absence).
//! - [`watchdog`]: the signal-health checks beside the scorer (carrier loss,
//!   disconnect, clipping, NaN, DC drift, dropped blocks, stalls, deadlines), each a
//!   latched stop with its own reason.
//! - [`capture`]: a capture thread and wait-free ring between a device and the
//!   pipeline (overruns counted, stalls noticed); [`inject`]: fault injection for tests.
//! - [`offline`]: whole recordings through the same pipeline (scores, events).
#![deny(missing_docs)]

pub mod capture;
mod error;
mod event;
mod heartbeat;
pub mod inject;
mod model;
pub mod offline;
mod pipeline;
mod sink;
pub mod watchdog;

pub use capture::{spawn_capture, CaptureConfig, CaptureThread, Paced, RingRecorder};
pub use error::{Result, RuntimeError};
pub use event::{
    DecisionInfo, Event, EventKind, Fault, Output, Reason, State, StreamTime, WindowScore,
    ALL_FAULTS,
};
pub use heartbeat::{
    HeartbeatConfig, HeartbeatDatagram, HeartbeatError, HeartbeatMonitor, HeartbeatState,
    MonitorConfig, MonitorCounters, MonitorStatus, UdpHeartbeat,
};
pub use lsw_dsp::frontend::{FrontEnd, FrontEndConfig};
pub use lsw_nn::engine::Precision;
pub use model::{
    DetectorInfo, Model, ThresholdSource, DETECTOR_FILE, DETECTOR_FORMAT_VERSION, INT8_FILE,
    MAX_CALIBRATION_WINDOWS, REPORT_FILE, WATCHDOG_FILE,
};
pub use pipeline::{
    Pipeline, PipelineConfig, PipelineStats, Step, DEFAULT_BLOCK_LEN, MAX_BATCH, MAX_BLOCK_LEN,
};
pub use sink::{CallbackSink, JsonLines, NullSink, StopCommand};
pub use watchdog::{
    Clock, FaultCounts, HealthStats, ManualClock, MonotonicClock, Watchdog, WatchdogCalibrator,
    WatchdogConfig,
};
