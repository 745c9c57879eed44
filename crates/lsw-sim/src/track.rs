//! Obstacle distance over time: a chain of segments, each moving the obstacle from
//! one distance to another with a speed profile.
//!
//! Distances are from the link's surface, m; `d <= 0` means contact. Before the first
//! segment the obstacle rests at the first segment's start distance, after the last at
//! its end distance.

use serde::{Deserialize, Serialize};

use crate::error::{Result, SimError};

/// How a segment moves between its end distances.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Profile {
    /// Constant speed (the motorised stick).
    Linear,
    /// Human-like: accelerates, slows down, and still moves at the end (a tap):
    /// `s(u) = (1 - cos(pi alpha u)) / (1 - cos(pi alpha))`, `alpha` = 0.92
    /// (the speed at contact is a quarter of the peak: a tap, not a punch).
    HumanApproach,
    /// Starts and ends at rest (minimum jerk): retreats, arm-driven approaches.
    MinimumJerk,
}

/// `alpha` of [`Profile::HumanApproach`].
pub const HUMAN_ALPHA: f64 = 0.92;

/// Peak of `ds/du` for [`Profile::HumanApproach`]: an approach over distance `D` with
/// peak speed `v` takes `human_peak_rate() * D / v` seconds.
pub fn human_peak_rate() -> f64 {
    let pa = std::f64::consts::PI * HUMAN_ALPHA;
    pa / (1.0 - pa.cos())
}

impl Profile {
    /// Progress `s(u)` in [0, 1] for normalised time `u` in [0, 1].
    pub fn progress(self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        match self {
            Profile::Linear => u,
            Profile::HumanApproach => {
                let pa = std::f64::consts::PI * HUMAN_ALPHA;
                (1.0 - (pa * u).cos()) / (1.0 - pa.cos())
            }
            Profile::MinimumJerk => u * u * u * (10.0 - 15.0 * u + 6.0 * u * u),
        }
    }

    /// `ds/du` at normalised time `u`.
    pub fn rate(self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        match self {
            Profile::Linear => 1.0,
            Profile::HumanApproach => {
                let pa = std::f64::consts::PI * HUMAN_ALPHA;
                pa * (pa * u).sin() / (1.0 - pa.cos())
            }
            Profile::MinimumJerk => 30.0 * u * u * (1.0 - u) * (1.0 - u),
        }
    }
}

/// One movement of the obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// Start time, s from the start of the recording.
    pub t0: f64,
    /// End time, s.
    pub t1: f64,
    /// Distance at `t0`, m.
    pub d0: f64,
    /// Distance at `t1`, m.
    pub d1: f64,
    /// Speed profile.
    pub profile: Profile,
}

/// The obstacle's distance from the surface over time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DistanceTrack {
    segments: Vec<Segment>,
}

impl DistanceTrack {
    /// Builds a track from segments in time order.
    ///
    /// # Errors
    /// [`SimError::InvalidTrack`] for no segment, a segment with `t1 <= t0` or a start
    /// before 0, overlapping segments, a jump between segments, or non-finite values.
    pub fn new(segments: Vec<Segment>) -> Result<Self> {
        if segments.is_empty() {
            return Err(SimError::InvalidTrack {
                reason: "no segment".into(),
            });
        }
        for (i, s) in segments.iter().enumerate() {
            if ![s.t0, s.t1, s.d0, s.d1].iter().all(|v| v.is_finite()) {
                return Err(SimError::InvalidTrack {
                    reason: format!("segment {i} has a non-finite value"),
                });
            }
            if s.t0 < 0.0 {
                return Err(SimError::InvalidTrack {
                    reason: format!("segment {i} starts at {} s, before the recording", s.t0),
                });
            }
            if s.t1 <= s.t0 {
                return Err(SimError::InvalidTrack {
                    reason: format!(
                        "segment {i} ends ({} s) before it starts ({} s)",
                        s.t1, s.t0
                    ),
                });
            }
            if i > 0 {
                let p = &segments[i - 1];
                if s.t0 < p.t1 - 1e-12 {
                    return Err(SimError::InvalidTrack {
                        reason: format!("segment {i} overlaps segment {}", i - 1),
                    });
                }
                if (s.d0 - p.d1).abs() > 1e-9 {
                    return Err(SimError::InvalidTrack {
                        reason: format!(
                            "segment {i} starts at {} m, segment {} ended at {} m",
                            s.d0,
                            i - 1,
                            p.d1
                        ),
                    });
                }
            }
        }
        Ok(DistanceTrack { segments })
    }

    /// A constant distance.
    pub fn constant(d: f64) -> Self {
        DistanceTrack {
            segments: vec![Segment {
                t0: 0.0,
                t1: 1.0,
                d0: d,
                d1: d,
                profile: Profile::Linear,
            }],
        }
    }

    /// The segments.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Distance at time `t`, m.
    pub fn distance(&self, t: f64) -> f64 {
        self.eval(t).0
    }

    /// Distance (m) and its rate (m/s) at time `t`.
    pub fn eval(&self, t: f64) -> (f64, f64) {
        let first = &self.segments[0];
        if t <= first.t0 {
            return (first.d0, 0.0);
        }
        for (i, s) in self.segments.iter().enumerate() {
            if t <= s.t1 {
                let dur = s.t1 - s.t0;
                let u = (t - s.t0) / dur;
                let d = s.d0 + (s.d1 - s.d0) * s.profile.progress(u);
                let v = (s.d1 - s.d0) * s.profile.rate(u) / dur;
                return (d, v);
            }
            if let Some(n) = self.segments.get(i + 1) {
                if t < n.t0 {
                    return (s.d1, 0.0);
                }
            }
        }
        let last = &self.segments[self.segments.len() - 1];
        (last.d1, 0.0)
    }

    /// The first time the distance reaches 0 (contact), if it does.
    pub fn impact_time(&self) -> Option<f64> {
        let first = &self.segments[0];
        if first.d0 <= 0.0 {
            return Some(0.0);
        }
        for s in &self.segments {
            if s.d1 <= 0.0 && s.d0 > 0.0 {
                // Bisection on the monotonic profile.
                let (mut lo, mut hi) = (s.t0, s.t1);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if self.distance(mid) > 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                return Some(hi);
            }
        }
        None
    }

    /// Closing speed (m/s, positive when approaching) at the impact, if there is one.
    pub fn impact_speed(&self) -> Option<f64> {
        let t = self.impact_time()?;
        Some((-self.eval((t - 1e-6).max(0.0)).1).max(0.0))
    }
}
