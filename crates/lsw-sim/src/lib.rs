//! # lsw-sim
//!
//! The physics-grounded rig simulator of AuraSense: a piezo pair on a robot link, a
//! carrier through a pose-dependent channel, a standing wave per reflector near the
//! surface (obstacles and the arm's own links), contact damping, motor and gear noise,
//! the 30 kHz electrical line, a recorder floor, the link's modal response for sweeps,
//! and day-to-day variation (docs/simulator.md has the model and its numbers).
//!
//! ```text
//! Scenario + seed ─► scenario_trials ─► TrialSpec ─► Simulator ─► SimRecording
//!                                                     │            (samples, meta, track)
//!                                                     ├► SimRecorder (lsw-hw Recorder)
//!                                                     └► write_dataset (lsw-hw format)
//! ```
//!
//! Everything is deterministic for a seed: the same seed, config and spec give the
//! same samples bit for bit, and each trial has its own random stream.
//!
//! ```
//! use lsw_sim::{scenario_trials, Scenario, ScenarioOptions, SimConfig, Simulator};
//!
//! let cfg = SimConfig::default();
//! let opt = ScenarioOptions { trials: Some(1), ..ScenarioOptions::default() };
//! let specs = scenario_trials(&cfg, "angle-sweep".parse()?, 7, &opt)?;
//! assert_eq!(specs.len(), 6); // one approach per angle
//! let rec = Simulator::new(cfg, 7)?.simulate_recording(&specs[0])?;
//! assert_eq!(rec.samples.len(), (rec.meta.duration_s * 96_000.0).round() as usize);
//! assert!(rec.meta.impact_time_s.is_some());
//! # Ok::<(), lsw_sim::SimError>(())
//! ```
//!
//! Units: seconds, metres, hertz, radians (joint angles), degrees (approach angles);
//! samples are `f32` full scale.

pub mod arm;
pub mod catalogue;
pub mod config;
pub mod dataset;
pub mod error;
pub mod spec;
pub mod synth;
pub mod track;

pub use config::SimConfig;
pub use error::{Result, SimError};
pub mod recorder;
pub mod scenario;
pub mod sim;

pub use dataset::{write_dataset, write_specs};
pub use recorder::SimRecorder;
pub use scenario::{scenario_trials, Scenario, ScenarioOptions};
pub use sim::Simulator;
pub use spec::{GroundTruth, SimRecording, TrialSpec};
