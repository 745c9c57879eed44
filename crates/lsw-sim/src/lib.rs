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
mod config;
mod dataset;
mod error;
mod spec;
pub mod synth;
pub mod track;

pub use config::{
    check_frequency, ArmConfig, ContactConfig, DayConfig, LinkConfig, Mode, NoiseConfig, SimConfig,
    StandingWaveConfig, JOINTS, PIEZO_SPACING_M, PIPE_CARRIER_HZ, SPEED_OF_SOUND_M_S,
};
pub use error::{Result, SimError};
mod recorder;
mod scenario;
mod sim;

pub use dataset::{
    joint_track, recording_meta, track_points, write_dataset, write_specs, SIMULATION_FILE,
};
pub use recorder::SimRecorder;
pub use scenario::{
    human_approach, random_pose, scenario_trials, stick_approach, stick_start_m, Scenario,
    ScenarioOptions, BOX_ANGLE_DEG, BOX_POSITION_M, FIELD_DURATION_S, HAND_PEAK_M_S,
    HAND_PEAK_RANGE_M_S, MIDPOINT_M, ROD_RETREAT_END_M, ROD_RETREAT_SPEED_M_S, SWEEP_ANGLES_DEG,
    SWEEP_POSITIONS_M,
};
pub use sim::Simulator;
pub use spec::{
    Excitation, GroundTruth, ObstacleSpec, SimRecording, Track, Transmitter, TrialSpec,
};
