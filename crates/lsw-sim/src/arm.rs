//! The arm: joint-space motion plans, the pose-dependent channel and the geometry of
//! self-detection.
//!
//! Joint angles are in radians, seven joints (Kinova Jaco Gen 2). A plan is a list of
//! keyframes; between two keyframes every joint follows a minimum-jerk profile, so
//! joint speeds are smooth and zero at each keyframe.

pub(crate) use lsw_core::ArmMotion;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::config::{ArmConfig, LinkConfig, JOINTS};
use crate::error::{Result, SimError};

/// The joints' names in a dataset's joint-state files (`j1` is the base, `j7` the
/// hand's rotation; `q[i]` is joint `i + 1`).
pub const JOINT_NAMES: [&str; JOINTS] = ["j1", "j2", "j3", "j4", "j5", "j6", "j7"];

/// A joint configuration, rad.
pub type Pose = [f64; JOINTS];

/// One keyframe of a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Keyframe {
    /// Time, s from the start of the recording.
    pub t: f64,
    /// The pose reached at `t`.
    pub pose: Pose,
}

/// A motion plan: keyframes in time order with minimum-jerk interpolation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmPlan {
    /// The kind of motion (ground truth).
    pub motion: ArmMotion,
    keyframes: Vec<Keyframe>,
}

/// The pose the arm holds in the micro-benchmarks (link horizontal, wrist away).
pub const HOME_POSE: Pose = [0.0, 2.9, 0.0, 1.3, 0.0, 3.1, 0.0];

impl ArmPlan {
    /// A plan from keyframes.
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] for no keyframe, times not increasing, or a
    /// non-finite value.
    pub fn new(motion: ArmMotion, keyframes: Vec<Keyframe>) -> Result<Self> {
        if keyframes.is_empty() {
            return Err(SimError::invalid(
                "arm.keyframes",
                0.0,
                "at least one keyframe",
            ));
        }
        for (i, k) in keyframes.iter().enumerate() {
            if !k.t.is_finite() || k.pose.iter().any(|q| !q.is_finite()) {
                return Err(SimError::invalid(
                    "arm.keyframes",
                    i as f64,
                    "non-finite keyframe",
                ));
            }
            if i > 0 && k.t <= keyframes[i - 1].t {
                return Err(SimError::invalid(
                    "arm.keyframes.t",
                    k.t,
                    "times must increase",
                ));
            }
        }
        Ok(ArmPlan { motion, keyframes })
    }

    /// Holding `pose` for the whole recording.
    pub fn still(pose: Pose) -> Self {
        ArmPlan {
            motion: ArmMotion::Still,
            keyframes: vec![Keyframe { t: 0.0, pose }],
        }
    }

    /// Random motion between joint targets for `duration_s`: each move changes every
    /// joint by up to 1.2 rad within the limits, takes as long as the speed limit needs,
    /// and is followed by a pause of 0-0.3 s.
    pub fn random<R: Rng>(cfg: &ArmConfig, start: Pose, duration_s: f64, rng: &mut R) -> Self {
        let mut keyframes = vec![Keyframe {
            t: 0.0,
            pose: start,
        }];
        let mut t = 0.0;
        let mut pose = start;
        while t < duration_s + 1.0 {
            let mut next = pose;
            let mut max_step: f64 = 0.0;
            for j in 0..JOINTS {
                let step = rng.random_range(-1.2..1.2);
                next[j] = (pose[j] + step).clamp(cfg.joint_min[j], cfg.joint_max[j]);
                max_step = max_step.max((next[j] - pose[j]).abs());
            }
            // Minimum jerk peaks at 1.875 times the mean speed.
            let dur = (1.875 * max_step / cfg.max_joint_speed_rad_s).max(0.4);
            t += dur;
            keyframes.push(Keyframe { t, pose: next });
            pose = next;
            let pause = rng.random_range(0.0..0.3);
            if pause > 0.05 {
                t += pause;
                keyframes.push(Keyframe { t, pose });
            }
        }
        ArmPlan {
            motion: ArmMotion::Random,
            keyframes,
        }
    }

    /// The keyframes.
    pub fn keyframes(&self) -> &[Keyframe] {
        &self.keyframes
    }

    /// Pose and joint velocities (rad/s) at time `t`.
    pub fn eval(&self, t: f64) -> (Pose, Pose) {
        let k = &self.keyframes;
        if t <= k[0].t {
            return (k[0].pose, [0.0; JOINTS]);
        }
        for w in k.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            if t <= b.t {
                let dur = b.t - a.t;
                let u = (t - a.t) / dur;
                let s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
                let ds = 30.0 * u * u * (1.0 - u) * (1.0 - u) / dur;
                let mut q = [0.0; JOINTS];
                let mut v = [0.0; JOINTS];
                for j in 0..JOINTS {
                    let dq = b.pose[j] - a.pose[j];
                    q[j] = a.pose[j] + dq * s;
                    v[j] = dq * ds;
                }
                return (q, v);
            }
        }
        (k[k.len() - 1].pose, [0.0; JOINTS])
    }
}

/// The arm's own nearest link as a reflector for the sensorised link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelfReflector {
    /// Surface-to-surface distance, m (never below the configured minimum clearance).
    pub distance_m: f64,
    /// Where along the link it faces, m from the receiver.
    pub position_m: f64,
    /// From which side, deg (0 = the piezos' side).
    pub angle_deg: f64,
}

/// The wrist and hand seen from the sensorised forearm.
///
/// The forearm lies on the x axis from 0 to `link_length_m`; the elbow (joint 4,
/// `q[3]`) sits `elbow_offset_m` beside the axis at the forearm's end and bends the
/// wrist by `q[3]` away from straight (towards folded back at pi) in a plane rotated by
/// the forearm roll (joint 5, `q[4]`); joint 6 (`q[5]`, straight at pi) bends the hand.
/// The nearest of 16 points on wrist and hand gives the distance.
pub fn self_reflector(link: &LinkConfig, q: &Pose) -> SelfReflector {
    let l = link.link_length_m;
    let e = link.elbow_offset_m;
    let theta = q[3];
    let (ct, st) = (theta.cos(), theta.sin());
    let wx = l + link.wrist_length_m * ct;
    let wy = e + link.wrist_length_m * st;
    let phi = theta + (q[5] - std::f64::consts::PI);
    let tx = wx + link.hand_length_m * phi.cos();
    let ty = wy + link.hand_length_m * phi.sin();
    let mut best = (f64::INFINITY, 0.0, 0.0);
    let mut consider = |x: f64, y: f64| {
        let dx = if x < 0.0 {
            -x
        } else if x > l {
            x - l
        } else {
            0.0
        };
        let axis = (dx * dx + y * y).sqrt();
        if axis < best.0 {
            best = (axis, x.clamp(0.0, l), y);
        }
    };
    for i in 0..8 {
        // The wrist beyond the elbow housing (the first fifth), then the hand.
        let s = 0.2 + 0.8 * f64::from(i) / 7.0;
        consider(l + s * (wx - l), e + s * (wy - e));
        let s = f64::from(i + 1) / 8.0;
        consider(wx + s * (tx - wx), wy + s * (ty - wy));
    }
    let (axis, x, y) = best;
    // Both the forearm and the wrist have radius `link_radius_m`.
    let surface = (axis - 2.0 * link.link_radius_m).max(link.min_self_clearance_m);
    let roll_deg = q[4].to_degrees();
    let side = if y >= 0.0 { 0.0 } else { 180.0 };
    SelfReflector {
        distance_m: surface,
        position_m: x - link.receiver_at_m,
        angle_deg: (roll_deg + side).rem_euclid(360.0),
    }
}

/// The simulated arm's self geometry as an [`lsw_hw::SelfModel`]: the clearance of
/// [`self_reflector`] (wrist and hand against the sensorised forearm) for a link
/// configuration, for the seven joints of [`JOINT_NAMES`].
///
/// ```
/// use lsw_hw::SelfModel;
/// use lsw_sim::arm::{SelfGeometry, HOME_POSE};
/// use lsw_sim::LinkConfig;
/// let model = SelfGeometry::new(LinkConfig::default());
/// let d = model.clearance_m(&HOME_POSE);
/// assert!(d > 0.0);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SelfGeometry {
    link: LinkConfig,
}

impl SelfGeometry {
    /// The geometry of `link` (a dataset's `simulation.json` holds the one it was
    /// simulated with).
    pub fn new(link: LinkConfig) -> Self {
        SelfGeometry { link }
    }
}

impl lsw_hw::SelfModel for SelfGeometry {
    fn joint_count(&self) -> usize {
        JOINTS
    }

    /// The clearance of [`self_reflector`]; joints missing from a short `q` are taken
    /// as 0 and extra ones ignored (the trait's callers pass `joint_count()` values).
    fn clearance_m(&self, q: &[f64]) -> f64 {
        let mut pose = [0.0; JOINTS];
        for (p, x) in pose.iter_mut().zip(q) {
            *p = *x;
        }
        self_reflector(&self.link, &pose).distance_m
    }
}
