//! How the arm moved, and what a window is.

use serde::{Deserialize, Serialize};

/// How the arm moved during a recording (a dataset's `arm_motion` field).
///
/// Serialised as `still`, `trajectory` or `random`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArmMotion {
    /// The arm held one pose.
    Still,
    /// The arm followed a repeatable, pre-programmed trajectory.
    Trajectory,
    /// The arm moved between random joint targets.
    Random,
}

impl ArmMotion {
    /// The name used in datasets: `still`, `trajectory` or `random`.
    pub fn as_str(self) -> &'static str {
        match self {
            ArmMotion::Still => "still",
            ArmMotion::Trajectory => "trajectory",
            ArmMotion::Random => "random",
        }
    }

    /// Whether the arm moved at all ([`Trajectory`](ArmMotion::Trajectory) or
    /// [`Random`](ArmMotion::Random)): the paper's evaluation splits by this alone.
    pub fn is_moving(self) -> bool {
        !matches!(self, ArmMotion::Still)
    }
}

impl std::fmt::Display for ArmMotion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The two classes of the paper's classifier and of its evaluation.
///
/// Serialised as `negative` or `positive`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Class {
    /// Nothing near the arm (the network's logit 0).
    Negative,
    /// An obstacle approaching (logit 1); in the paper's evaluation, the 0.3 s window
    /// from 0.5 s to 0.2 s before impact.
    Positive,
}

impl Class {
    /// The network's logit index: 0 for [`Negative`](Class::Negative), 1 for
    /// [`Positive`](Class::Positive).
    pub fn index(self) -> u32 {
        match self {
            Class::Negative => 0,
            Class::Positive => 1,
        }
    }
}

impl std::fmt::Display for Class {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Class::Positive => "positive",
            Class::Negative => "negative",
        })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_through_serde_and_display() {
        for m in [ArmMotion::Still, ArmMotion::Trajectory, ArmMotion::Random] {
            let json = serde_json::to_string(&m).unwrap();
            assert_eq!(json, format!("\"{m}\""));
            assert_eq!(serde_json::from_str::<ArmMotion>(&json).unwrap(), m);
        }
        for c in [Class::Negative, Class::Positive] {
            let json = serde_json::to_string(&c).unwrap();
            assert_eq!(json, format!("\"{c}\""));
        }
        assert!(!ArmMotion::Still.is_moving());
        assert!(ArmMotion::Trajectory.is_moving());
        assert_eq!(Class::Negative.index(), 0);
        assert_eq!(Class::Positive.index(), 1);
    }
}
