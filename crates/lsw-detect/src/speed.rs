//! The approach-speed limit `v_max = D / t_d`.
//!
//! An obstacle first detected at distance `D` from the surface, by a system that needs
//! `t_d` from that moment to a full stop (processing plus mechanical delay), is avoided
//! only if the relative speed is at most `D / t_d`. Paper: `D` = 18.3 cm (perpendicular,
//! over the receiver), `t_d` about 150 ms, so `v_max` = 122 cm/s; the worst approach
//! measured (10.9 cm at 120 degrees) gives 72.7 cm/s, which the paper quotes as 72 cm/s.
//!
//! Units: SI throughout (metres, seconds, metres per second).

use serde::{Deserialize, Serialize};

use crate::config::PAPER_RESPONSE_TIME_S;
use crate::error::{DetectError, Result};

/// The paper's longest detection distance on the Kinova Jaco, 18.3 cm.
pub const PAPER_DETECTION_DISTANCE_M: f64 = 0.183;
/// The paper's shortest maximum detection distance (120 degrees, far side), 10.9 cm.
pub const PAPER_WORST_DETECTION_DISTANCE_M: f64 = 0.109;

/// A measured detection distance and response time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpeedLimitConfig {
    /// Distance at which the obstacle is first detected, in metres (paper: 0.183).
    pub detection_distance_m: f64,
    /// Time from detection to a full stop, in seconds (paper: about 0.150).
    pub response_time_s: f64,
}

impl Default for SpeedLimitConfig {
    fn default() -> Self {
        Self {
            detection_distance_m: PAPER_DETECTION_DISTANCE_M,
            response_time_s: PAPER_RESPONSE_TIME_S,
        }
    }
}

impl SpeedLimitConfig {
    /// Checks both fields.
    ///
    /// # Errors
    /// [`DetectError::InvalidParameter`] unless the distance is finite and `>= 0` and
    /// the response time finite and `> 0`.
    pub fn validate(&self) -> Result<()> {
        if !(self.detection_distance_m.is_finite() && self.detection_distance_m >= 0.0) {
            return Err(DetectError::invalid(
                "detection_distance_m",
                self.detection_distance_m,
                "must be finite and >= 0",
            ));
        }
        if !(self.response_time_s.is_finite() && self.response_time_s > 0.0) {
            return Err(DetectError::invalid(
                "response_time_s",
                self.response_time_s,
                "must be finite and > 0",
            ));
        }
        Ok(())
    }

    /// `v_max = D / t_d` in metres per second.
    ///
    /// ```
    /// use lsw_detect::SpeedLimitConfig;
    /// let v = SpeedLimitConfig::default().v_max_m_per_s()?;
    /// assert!((v - 1.22).abs() < 1e-12); // 18.3 cm / 150 ms = 122 cm/s
    /// # Ok::<(), lsw_detect::DetectError>(())
    /// ```
    ///
    /// # Errors
    /// As [`SpeedLimitConfig::validate`].
    pub fn v_max_m_per_s(&self) -> Result<f64> {
        self.validate()?;
        Ok(self.detection_distance_m / self.response_time_s)
    }
}

/// `v_max = D / t_d` in metres per second from a detection distance in metres and a
/// response time in seconds.
///
/// # Errors
/// As [`SpeedLimitConfig::validate`].
pub fn speed_limit(detection_distance_m: f64, response_time_s: f64) -> Result<f64> {
    SpeedLimitConfig {
        detection_distance_m,
        response_time_s,
    }
    .v_max_m_per_s()
}

/// The detection distance in metres needed to stop in time for an approach at
/// `speed_m_per_s`, the inverse of [`speed_limit`]: `D = v * t_d`.
///
/// # Errors
/// [`DetectError::InvalidParameter`] for a negative or non-finite speed or a
/// non-positive or non-finite response time.
pub fn required_detection_distance(speed_m_per_s: f64, response_time_s: f64) -> Result<f64> {
    if !(speed_m_per_s.is_finite() && speed_m_per_s >= 0.0) {
        return Err(DetectError::invalid(
            "speed_m_per_s",
            speed_m_per_s,
            "must be finite and >= 0",
        ));
    }
    SpeedLimitConfig {
        detection_distance_m: 0.0,
        response_time_s,
    }
    .validate()?;
    Ok(speed_m_per_s * response_time_s)
}
