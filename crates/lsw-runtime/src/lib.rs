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
//! `examples/robot_loop.rs` of the workspace, there with the simulator as recorder and a
//! trained model from `Model::load("model/")`; here an untrained tiny network and one
//! second of the bare carrier stand in for them):
//!
//! ```
//! use lsw_nn::{CnnConfig, CnnWeights};
//! use lsw_runtime::{
//!     CallbackSink, DetectorInfo, FrontEndConfig, Model, Output, Pipeline, PipelineConfig,
//!     StopCommand,
//! };
//! let cfg = CnnConfig {
//!     channels: 4,
//!     layers: 3,
//!     front_end: Some(FrontEndConfig::default()), // what a trained checkpoint records
//!     ..CnnConfig::fast()
//! };
//! let model = Model::new(CnnWeights::init(&cfg, 1)?, DetectorInfo::default())?;
//! let carrier: Vec<f32> = (0..96_000)
//!     .map(|n| 0.3 * (std::f32::consts::TAU * 19_000.0 * n as f32 / 96_000.0).sin())
//!     .collect();
//! let recorder = lsw_hw::MemoryRecorder::new(carrier, 96_000, 960)?;
//! let sink = CallbackSink(|cmd: StopCommand<'_>| match cmd {
//!     StopCommand::Stop { reason, .. } => { /* robot.stop(), reason.message */ }
//!     StopCommand::Clear { .. } => { /* robot may move */ }
//! });
//! let mut pipeline = Pipeline::new(recorder, &model, &PipelineConfig::default(), sink)?;
//! let mut decisions = 0;
//! while !pipeline.step(&mut |out| match out {
//!     Output::Decision(_) => decisions += 1,
//!     Output::Event(e) => println!("{:?} at {:.2} s ({})", e.kind, e.time_s(), e.reason),
//!     Output::Window(_) => {}
//! })?.is_end() {}
//! // the first decision comes at 0.61 s, then one every 0.1 s
//! assert_eq!(decisions, 4);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! - [`Model`]: a model folder (CNN checkpoint with its [`FrontEndConfig`], detector and
//!   threshold); [`Pipeline`]: the streaming chain; [`Event`], [`Output`],
//!   [`StreamTime`](lsw_core::StreamTime): what it reports, on the recorder's sample clock.
//! - Sinks: [`CallbackSink`], [`NullSink`], [`JsonLines`] (events), and the
//!   [`UdpHeartbeat`] link with its robot-side [`HeartbeatMonitor`] (fail-safe by
//!   absence).
//! - [`Watchdog`]: the signal-health checks beside the scorer (carrier loss,
//!   disconnect, clipping, NaN, DC drift, dropped blocks, stalls, deadlines), each a
//!   latched stop with its own reason.
//! - [`spawn_capture`]: a capture thread and wait-free ring between a device and the
//!   pipeline (overruns counted, stalls noticed); [`inject`]: fault injection for tests.
//! - [`offline`]: whole recordings through the same pipeline (scores, events).
//! - [`own`]: the arm's own-link clearance as the pipeline's second input
//!   ([`Pipeline::with_own`]), for a model with own-link channels against
//!   self-detection: [`OwnTrack`] from a recorded joint track, [`LiveOwn`] from a live
//!   joint source, each through the robot's [`SelfModel`](lsw_hw::SelfModel).
#![deny(missing_docs)]

mod capture;
mod error;
mod event;
mod heartbeat;
pub mod inject;
mod model;
pub mod offline;
pub mod own;
mod pipeline;
mod sink;
mod watchdog;

pub use capture::{
    spawn_capture, CaptureConfig, CaptureError, CaptureStats, CaptureThread, Paced, RingRecorder,
    MAX_RING_BLOCKS,
};
pub use error::{Result, RuntimeError};
pub use event::{
    DecisionInfo, Event, EventKind, Fault, Output, Reason, State, WindowScore, ALL_FAULTS,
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
pub use own::{LiveOwn, OwnClearance, OwnTrack};
pub use pipeline::{
    Pipeline, PipelineConfig, PipelineStats, Step, DEFAULT_BLOCK_LEN, MAX_BATCH, MAX_BLOCK_LEN,
};
pub use sink::{CallbackSink, JsonLines, NullSink, StopCommand};
pub use watchdog::{
    Clock, FaultCounts, HealthStats, ManualClock, MonotonicClock, Watchdog, WatchdogCalibrator,
    WatchdogConfig,
};
