//! What one simulated recording contains: the [`TrialSpec`], and what comes back: the
//! samples with their ground truth ([`SimRecording`], [`GroundTruth`], [`Track`]).

use serde::{Deserialize, Serialize};

use crate::arm::{ArmMotion, ArmPlan};
use crate::catalogue;
use crate::config::{check_frequency, SimConfig};
use crate::error::{check_range, Result, SimError};
use crate::track::DistanceTrack;

/// The signal sent to the transmitter piezo.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Excitation {
    /// A continuous sine at `freq_hz`.
    Tone {
        /// Frequency, Hz.
        freq_hz: f64,
    },
    /// A linear sweep from `start_hz` to `end_hz` over the whole recording, at equal
    /// intensity (equal time per hertz).
    Sweep {
        /// Start frequency, Hz.
        start_hz: f64,
        /// End frequency, Hz.
        end_hz: f64,
    },
    /// No excitation (noise recordings).
    Off,
}

impl Excitation {
    /// The carrier frequency for the dataset's `carrier_hz` field (0 for a sweep or off).
    pub fn carrier_hz(&self) -> f64 {
        match *self {
            Excitation::Tone { freq_hz } => freq_hz,
            _ => 0.0,
        }
    }
}

/// Where the transmitter is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Transmitter {
    /// Glued to the link (the normal case): the surface wave carries the signal.
    OnSurface,
    /// Hung on a string `height_m` above the surface (the paper's control): only the
    /// over-the-air path reaches the receiver.
    Detached {
        /// Height above the surface, m.
        height_m: f64,
    },
}

/// An obstacle and how it moves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObstacleSpec {
    /// Object name (see [`catalogue::objects`]).
    pub object: String,
    /// Approach angle, deg (0 = perpendicular to the piezo plane, on the piezos' side).
    pub angle_deg: f64,
    /// Position along the link, m from the receiver towards the transmitter.
    pub position_m: f64,
    /// Distance from the surface over time.
    pub track: DistanceTrack,
}

/// Everything that defines one recording (besides the simulator's seed and config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialSpec {
    /// Recording identifier, unique within a dataset.
    pub id: String,
    /// The scenario's name (ground truth).
    pub scenario: String,
    /// Index of the trial; selects the noise stream, so the same index always gives the
    /// same recording for a seed.
    pub trial_index: u64,
    /// Recording day (1-based, as in the dataset format): selects the day's noise
    /// levels and coupling.
    pub day: u32,
    /// Length of the recording, s.
    pub duration_s: f64,
    /// The transmitted signal.
    pub excitation: Excitation,
    /// The link material (see [`catalogue::materials`]).
    pub material: String,
    /// Where the transmitter sits.
    pub transmitter: Transmitter,
    /// The arm's motion (a still plan for bench "robots").
    pub arm: ArmPlan,
    /// The obstacle, if any (`None` for negatives, noise and sweep recordings).
    pub obstacle: Option<ObstacleSpec>,
}

impl TrialSpec {
    /// Checks the spec against the config.
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] for a non-positive duration or height, day 0
    /// (days are 1-based), or an obstacle position far off the link;
    /// [`SimError::AboveNyquist`] for an excitation above half the sample rate;
    /// [`SimError::UnknownObject`] / [`SimError::UnknownMaterial`] for names not in
    /// the catalogue.
    pub fn validate(&self, cfg: &SimConfig) -> Result<()> {
        check_range("duration_s", self.duration_s, 1e-3, 3600.0)?;
        if self.day == 0 {
            return Err(SimError::invalid("day", 0.0, "days are 1-based"));
        }
        match self.excitation {
            Excitation::Tone { freq_hz } => {
                check_range("excitation.freq_hz", freq_hz, 1.0, 1e6)?;
                check_frequency(freq_hz, cfg.sample_rate)?;
            }
            Excitation::Sweep { start_hz, end_hz } => {
                check_range("excitation.start_hz", start_hz, 0.0, 1e6)?;
                check_range("excitation.end_hz", end_hz, 0.0, 1e6)?;
                // A sweep may end exactly at Nyquist (the paper's 0-48 kHz at 96 kHz).
                let nyq = f64::from(cfg.sample_rate) / 2.0;
                for f in [start_hz, end_hz] {
                    if f > nyq {
                        return Err(SimError::AboveNyquist {
                            frequency_hz: f,
                            sample_rate: cfg.sample_rate,
                            needed: 2.0 * f,
                        });
                    }
                }
            }
            Excitation::Off => {}
        }
        catalogue::material(&self.material)?;
        if let Transmitter::Detached { height_m } = self.transmitter {
            check_range("transmitter.height_m", height_m, 1e-4, 1.0)?;
        }
        if let Some(o) = &self.obstacle {
            catalogue::object(&o.object)?;
            check_range("obstacle.angle_deg", o.angle_deg, -720.0, 720.0)?;
            check_range("obstacle.position_m", o.position_m, -1.0, 1.5)?;
        }
        Ok(())
    }

    /// The arm's motion kind.
    pub fn arm_motion(&self) -> ArmMotion {
        self.arm.motion
    }
}

/// The obstacle's and the arm's state over time, sampled at the config's track rate.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Track {
    /// Sample times, s.
    pub time_s: Vec<f64>,
    /// Obstacle distance from the surface, m (`None` without an obstacle; 0 or less at
    /// contact).
    pub obstacle_distance_m: Vec<Option<f64>>,
    /// Distance of the arm's own nearest link (self-detection reflector), m (`None` for
    /// bench "robots").
    pub self_distance_m: Vec<Option<f64>>,
    /// Summed absolute joint speed, rad/s.
    pub joint_speed_rad_s: Vec<f64>,
}

/// Ground truth of one recording (the dataset manifest's fields).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    /// Recording identifier.
    pub id: String,
    /// Scenario name.
    pub scenario: String,
    /// Sample rate, samples per second.
    pub sample_rate: u32,
    /// Carrier, Hz (0 for sweeps and noise recordings).
    pub carrier_hz: f64,
    /// Object name (`None` without an obstacle).
    pub object: Option<String>,
    /// Link material.
    pub material: String,
    /// Recording day (1-based).
    pub day: u32,
    /// Arm motion.
    pub arm_motion: ArmMotion,
    /// Time of the first contact, s (`None` for negatives).
    pub impact_time_s: Option<f64>,
    /// Approach angle, deg.
    pub approach_angle_deg: Option<f64>,
    /// Position along the link, m from the receiver.
    pub position_m: Option<f64>,
    /// Closing speed at impact, m/s.
    pub speed_m_s: Option<f64>,
    /// Duration, s.
    pub duration_s: f64,
}

/// One simulated recording: samples (full scale +-1) and ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct SimRecording {
    /// The recorder's samples.
    pub samples: Vec<f32>,
    /// Ground truth.
    pub meta: GroundTruth,
    /// Distances and joint speed over time.
    pub track: Track,
}
