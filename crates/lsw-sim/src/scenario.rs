//! The named scenarios: the paper's micro-benchmarks and field studies as lists of
//! [`TrialSpec`]s.

use std::fmt;
use std::str::FromStr;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::arm::{ArmMotion, ArmPlan, Keyframe, Pose, HOME_POSE};
use crate::catalogue::{self, ALUMINIUM_PIPE, CARBON_FIBRE, CARDBOARD_BOX, HUMAN_HAND, WOODEN_ROD};
use crate::config::{check_frequency, SimConfig, JOINTS, PIPE_CARRIER_HZ};
use crate::error::{check_range, Result, SimError};
use crate::spec::{Excitation, ObstacleSpec, Transmitter, TrialSpec};
use crate::synth::rng_for;
use crate::track::{human_peak_rate, DistanceTrack, Profile, Segment};

/// A named scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scenario {
    /// A 4.5 cm wooden rod moves away from the aluminium pipe at 0.49 cm/s, from
    /// contact to 15 cm; 20 kHz carrier.
    RodRetreat,
    /// A hand approaches the aluminium pipe, touches it and retreats.
    HandTouch,
    /// The rod retreat with the transmitter hung 1 cm above the pipe (over the air only).
    DetachedControl,
    /// The stick approaches the arm's midpoint from 0, 60, ..., 300 deg.
    AngleSweep,
    /// The stick approaches at 0, 5, 10, 15 and 20 cm from the receiver.
    LocationSweep,
    /// The stick approaches the 17 dummy "robots".
    MaterialSweep,
    /// The arm holds, moves randomly, and holds again; no excitation.
    ArmNoise,
    /// A 0-48 kHz sweep at equal intensity, arm still.
    Sweep,
    /// Field study: static arm, hand-held moving objects.
    FieldStaticArm,
    /// Field study: the arm's repeatable trajectory hits a box on a string.
    FieldMovingArmStaticObject,
    /// Field study: random arm motion, hand-held moving objects.
    FieldMovingArm,
}

impl Scenario {
    /// Every scenario name, in the order of [`Scenario::ALL`].
    pub const NAMES: [&'static str; 11] = [
        "rod-retreat",
        "hand-touch",
        "detached-control",
        "angle-sweep",
        "location-sweep",
        "material-sweep",
        "arm-noise",
        "sweep",
        "field-static-arm",
        "field-moving-arm-static-object",
        "field-moving-arm",
    ];

    /// Every scenario.
    pub const ALL: [Scenario; 11] = [
        Scenario::RodRetreat,
        Scenario::HandTouch,
        Scenario::DetachedControl,
        Scenario::AngleSweep,
        Scenario::LocationSweep,
        Scenario::MaterialSweep,
        Scenario::ArmNoise,
        Scenario::Sweep,
        Scenario::FieldStaticArm,
        Scenario::FieldMovingArmStaticObject,
        Scenario::FieldMovingArm,
    ];

    /// The scenario's name.
    pub fn name(self) -> &'static str {
        let i = Scenario::ALL.iter().position(|s| *s == self).unwrap_or(0);
        Scenario::NAMES[i]
    }
}

impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Scenario {
    type Err = SimError;

    fn from_str(s: &str) -> Result<Self> {
        Scenario::NAMES
            .iter()
            .position(|n| *n == s)
            .map(|i| Scenario::ALL[i])
            .ok_or_else(|| SimError::UnknownScenario {
                name: s.to_string(),
                valid: Scenario::NAMES.join(", "),
            })
    }
}

/// Knobs of a scenario; `None` takes the scenario's default (the paper's numbers).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScenarioOptions {
    /// Carrier, Hz (default: 20 kHz on the aluminium pipe, the config's carrier
    /// (19 kHz) on the arm and the dummies).
    pub carrier_hz: Option<f64>,
    /// Trials per condition (angle, position, material) or per object and day (field
    /// studies); per day for the moving-arm static-object study. Defaults: 1 for the
    /// single recordings, 13 for the sweeps, 24 per object, 60 per day.
    pub trials: Option<usize>,
    /// Recording days (default 2 for the field studies, 1 otherwise).
    pub days: Option<u32>,
    /// Negative recordings per day in the field studies (default: an eighth of the
    /// positives per day, at least 2); each holds ten 0.3 s windows.
    pub negatives_per_day: Option<usize>,
    /// Speed of the motorised stick in the angle, location and material sweeps, m/s.
    pub stick_speed_m_s: f64,
    /// Length of the arm-noise and sweep recordings, s.
    pub duration_s: Option<f64>,
    /// Recording session (default 0, the dataset a seed names). Another session of the
    /// same seed records new trials of the same rig on the same days: its trials draw
    /// their specs and noise from streams of their own (trial indices from
    /// `session << 32` on) and their ids carry `-s<session>` after the scenario's name.
    /// Use it to add recordings to a training day, e.g. more obstacle-free runs.
    #[serde(skip_serializing_if = "is_zero")]
    pub session: u32,
    /// Range `[lo, hi]` of the hand's peak approach speed in `field-static-arm` and
    /// `field-moving-arm`, m/s (default [`HAND_PEAK_M_S`]). Each approach draws its
    /// peak uniformly from it and is then sped up, where needed, to start at least
    /// 0.15 s into the 3 s recording, so a low range gives the slowest approaches the
    /// recording holds. `lo == hi` fixes the peak. Use it to record a session of slow
    /// (or fast) approaches for a training day.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hand_peak_m_s: Option<[f64; 2]>,
    /// The field-study objects `field-static-arm` and `field-moving-arm` approach
    /// (default: all 24, [`catalogue::field_objects`]). Each named object gets `trials`
    /// approaches a day, in the paper's order whatever the order given; the default
    /// negatives scale with the approaches. Use it to record a session of the weakest
    /// reflectors for a training day. Names must be field-study objects, each once.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub objects: Option<Vec<String>>,
}

fn is_zero(v: &u32) -> bool {
    *v == 0
}

impl Default for ScenarioOptions {
    fn default() -> Self {
        ScenarioOptions {
            carrier_hz: None,
            trials: None,
            days: None,
            negatives_per_day: None,
            stick_speed_m_s: 0.2,
            duration_s: None,
            session: 0,
            hand_peak_m_s: None,
            objects: None,
        }
    }
}

/// Default range of the hand's peak approach speed in the field studies, m/s (the
/// paper gives none; up to 45 cm/s, below the 122 cm/s its 150 ms detection allows).
pub const HAND_PEAK_M_S: [f64; 2] = [0.1, 0.45];
/// Slowest and fastest peak [`ScenarioOptions::hand_peak_m_s`] accepts, m/s.
pub const HAND_PEAK_RANGE_M_S: (f64, f64) = (0.01, 5.0);

/// Speed of the retreating rod, m/s (paper: 0.49 cm/s).
pub const ROD_RETREAT_SPEED_M_S: f64 = 0.0049;
/// Final distance of the rod retreat, m.
pub const ROD_RETREAT_END_M: f64 = 0.15;
/// Angles of the angle sweep, deg.
pub const SWEEP_ANGLES_DEG: [f64; 6] = [0.0, 60.0, 120.0, 180.0, 240.0, 300.0];
/// Positions of the location sweep, m from the receiver.
pub const SWEEP_POSITIONS_M: [f64; 5] = [0.0, 0.05, 0.10, 0.15, 0.20];
/// The midpoint between the piezos, m from the receiver.
pub const MIDPOINT_M: f64 = 0.10;
/// Where the box on a string meets the link in the moving-arm, static-object study:
/// on the far side (deg) near the transmitter end (m from the receiver), the geometry
/// with the weakest proximity signal (a chosen worst case; the paper does not say).
pub const BOX_ANGLE_DEG: f64 = 140.0;
/// See [`BOX_ANGLE_DEG`].
pub const BOX_POSITION_M: f64 = 0.21;
/// Length of a field-study recording, s.
pub const FIELD_DURATION_S: f64 = 3.0;

/// Start distance of the stick in the sweeps, m: 30 cm on the arm, 50 cm on the
/// dummies (beyond the longest range, 37.3 cm).
pub fn stick_start_m(scenario: Scenario) -> f64 {
    if scenario == Scenario::MaterialSweep {
        0.5
    } else {
        0.3
    }
}

/// Collects the trials of one scenario, numbering them in order.
struct Builder {
    scenario: Scenario,
    /// The scenario's carrier tone.
    tone: Excitation,
    /// The arm of the bench recordings: still at [`HOME_POSE`].
    bench: ArmPlan,
    /// The scenario's name, with `-s<session>` for a session other than 0: the ids'
    /// prefix.
    prefix: String,
    next_index: u64,
    out: Vec<TrialSpec>,
}

impl Builder {
    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        id: String,
        day: u32,
        duration_s: f64,
        excitation: Excitation,
        material: &str,
        transmitter: Transmitter,
        arm: ArmPlan,
        obstacle: Option<ObstacleSpec>,
    ) {
        self.out.push(TrialSpec {
            id,
            scenario: self.scenario.name().to_string(),
            trial_index: self.next_index,
            day,
            duration_s,
            excitation,
            material: material.to_string(),
            transmitter,
            arm,
            obstacle,
        });
        self.next_index += 1;
    }

    /// A bench trial: day 1, the arm still at [`HOME_POSE`].
    fn push_bench(
        &mut self,
        id: String,
        duration_s: f64,
        excitation: Excitation,
        material: &str,
        transmitter: Transmitter,
        obstacle: Option<ObstacleSpec>,
    ) {
        let arm = self.bench.clone();
        self.push(
            id,
            1,
            duration_s,
            excitation,
            material,
            transmitter,
            arm,
            obstacle,
        );
    }

    /// A field-study trial: [`FIELD_DURATION_S`] of the scenario's tone on the
    /// carbon-fibre link with the transmitter on the surface.
    fn push_field(&mut self, id: String, day: u32, arm: ArmPlan, obstacle: Option<ObstacleSpec>) {
        self.push(
            id,
            day,
            FIELD_DURATION_S,
            self.tone,
            CARBON_FIBRE,
            Transmitter::OnSurface,
            arm,
            obstacle,
        );
    }

    /// The `k`-th negative field-study trial of `day` (no obstacle).
    fn push_negative(&mut self, day: u32, k: usize, arm: ArmPlan) {
        let name = &self.prefix;
        self.push_field(format!("{name}-d{day}-negative-{k:03}"), day, arm, None);
    }
}

/// An obstacle `object` at `angle_deg` around the link and `position_m` from the
/// receiver, moving along `track`.
fn obstacle_spec(
    object: &str,
    angle_deg: f64,
    position_m: f64,
    track: DistanceTrack,
) -> ObstacleSpec {
    ObstacleSpec {
        object: object.into(),
        angle_deg,
        position_m,
        track,
    }
}

/// Random arm motion over a field-study recording, from `pose`.
fn field_random_arm(cfg: &SimConfig, pose: Pose, rng: &mut ChaCha8Rng) -> ArmPlan {
    ArmPlan::random(&cfg.arm, pose, FIELD_DURATION_S, rng)
}

/// `segs` followed by a hold of `hold_s` at contact from `t` (none if `hold_s <= 0`).
fn hold_at_contact(mut segs: Vec<Segment>, t: f64, hold_s: f64) -> Vec<Segment> {
    if hold_s > 0.0 {
        segs.push(seg(t, t + hold_s, 0.0, 0.0, Profile::Linear));
    }
    segs
}

fn seg(t0: f64, t1: f64, d0: f64, d1: f64, profile: Profile) -> Segment {
    Segment {
        t0,
        t1,
        d0,
        d1,
        profile,
    }
}

/// A random pose within the joint limits, with the elbow open enough that the hand
/// is not folded onto the link.
pub fn random_pose<R: Rng>(cfg: &SimConfig, rng: &mut R) -> Pose {
    let mut q = [0.0; JOINTS];
    for (j, v) in q.iter_mut().enumerate() {
        *v = rng.random_range(cfg.arm.joint_min[j]..=cfg.arm.joint_max[j]);
    }
    q[3] = q[3].min(2.2);
    q
}

/// A human-like approach: rest at `start_m`, approach to contact at `impact_s` with a
/// peak speed of `peak_m_s`, hold for `hold_s`, retreat in `retreat_s`.
///
/// # Errors
/// [`SimError::InvalidParameter`] for a non-positive speed or distance;
/// [`SimError::InvalidTrack`] when the approach would have to start before 0 s.
pub fn human_approach(
    start_m: f64,
    peak_m_s: f64,
    impact_s: f64,
    hold_s: f64,
    retreat_s: f64,
) -> Result<DistanceTrack> {
    check_range("start_m", start_m, 1e-4, 10.0)?;
    check_range("peak_m_s", peak_m_s, 1e-4, 20.0)?;
    check_range("impact_s", impact_s, 0.0, 3600.0)?;
    let dur = start_m * human_peak_rate() / peak_m_s;
    let t0 = impact_s - dur;
    if t0 < 0.0 {
        return Err(SimError::InvalidTrack {
            reason: format!(
                "an approach from {start_m} m at {peak_m_s} m/s takes {dur:.3} s, the impact at {impact_s} s would need it to start before the recording"
            ),
        });
    }
    let approach = seg(t0, impact_s, start_m, 0.0, Profile::HumanApproach);
    let mut segs = hold_at_contact(vec![approach], impact_s, hold_s);
    if retreat_s > 0.0 {
        let t = impact_s + hold_s.max(0.0);
        segs.push(seg(t, t + retreat_s, 0.0, start_m, Profile::MinimumJerk));
    }
    DistanceTrack::new(segs)
}

/// A constant-speed approach (the motorised stick) from `start_m` beginning at
/// `t0_s`, then `hold_s` at contact.
///
/// # Errors
/// [`SimError::InvalidParameter`] for a non-positive speed or distance, or a negative
/// start time.
pub fn stick_approach(
    start_m: f64,
    speed_m_s: f64,
    t0_s: f64,
    hold_s: f64,
) -> Result<DistanceTrack> {
    check_range("stick_speed_m_s", speed_m_s, 1e-4, 20.0)?;
    check_range("start_m", start_m, 1e-4, 10.0)?;
    check_range("t0_s", t0_s, 0.0, 3600.0)?;
    let t1 = t0_s + start_m / speed_m_s;
    let approach = seg(t0_s, t1, start_m, 0.0, Profile::Linear);
    DistanceTrack::new(hold_at_contact(vec![approach], t1, hold_s))
}

/// The field-study objects to approach: all 24, or those of `names` in the paper's order.
fn field_objects(names: Option<&[String]>) -> Result<Vec<&'static str>> {
    let all: Vec<&'static str> = catalogue::field_objects().map(|o| o.name).collect();
    let Some(names) = names else {
        return Ok(all);
    };
    if names.is_empty() {
        return Err(SimError::invalid("objects", 0.0, "at least one object"));
    }
    for (i, n) in names.iter().enumerate() {
        if !all.contains(&n.as_str()) {
            return Err(SimError::UnknownObject {
                name: n.clone(),
                valid: all.join(", "),
            });
        }
        if names[..i].contains(n) {
            return Err(SimError::invalid(
                "objects",
                names.len() as f64,
                format!("`{n}` is named twice"),
            ));
        }
    }
    Ok(all
        .into_iter()
        .filter(|o| names.iter().any(|n| n == o))
        .collect())
}

/// The specs of every recording of `scenario`.
///
/// `seed` draws the trial-to-trial randomness of the specs (angles, speeds, poses,
/// arm paths); the same seed and options always give the same list.
///
/// # Errors
/// [`SimError::InvalidParameter`] for bad options (zero trials outside the field
/// studies, options that give no recording at all, a non-positive speed or duration),
/// [`SimError::AboveNyquist`] for a carrier the config's sample rate cannot carry.
/// In the field studies zero trials with negatives give the obstacle-free recordings
/// alone.
pub fn scenario_trials(
    cfg: &SimConfig,
    scenario: Scenario,
    seed: u64,
    opt: &ScenarioOptions,
) -> Result<Vec<TrialSpec>> {
    cfg.validate()?;
    check_range("stick_speed_m_s", opt.stick_speed_m_s, 1e-3, 5.0)?;
    let [peak_lo, peak_hi] = opt.hand_peak_m_s.unwrap_or(HAND_PEAK_M_S);
    let (lo, hi) = HAND_PEAK_RANGE_M_S;
    check_range("hand_peak_m_s[0]", peak_lo, lo, hi)?;
    check_range("hand_peak_m_s[1]", peak_hi, peak_lo, hi)?;
    let field = matches!(
        scenario,
        Scenario::FieldStaticArm | Scenario::FieldMovingArm | Scenario::FieldMovingArmStaticObject
    );
    if opt.trials == Some(0) && !field {
        return Err(SimError::invalid(
            "trials",
            0.0,
            "at least one trial (zero only in the field studies, for negatives alone)",
        ));
    }
    if opt.objects.is_some()
        && !matches!(
            scenario,
            Scenario::FieldStaticArm | Scenario::FieldMovingArm
        )
    {
        return Err(SimError::invalid(
            "objects",
            opt.objects.as_ref().map_or(0, Vec::len) as f64,
            "only field-static-arm and field-moving-arm approach the field-study objects",
        ));
    }
    if let Some(d) = opt.days {
        if d == 0 {
            return Err(SimError::invalid("days", 0.0, "at least one day"));
        }
    }
    if let Some(d) = opt.duration_s {
        check_range("duration_s", d, 0.01, 3600.0)?;
    }
    let on_pipe = matches!(
        scenario,
        Scenario::RodRetreat | Scenario::HandTouch | Scenario::DetachedControl
    );
    let carrier = opt.carrier_hz.unwrap_or(if on_pipe {
        PIPE_CARRIER_HZ
    } else {
        cfg.carrier_hz
    });
    check_range("carrier_hz", carrier, 1.0, 1e6)?;
    check_frequency(carrier, cfg.sample_rate)?;
    let tone = Excitation::Tone { freq_hz: carrier };
    let session = u64::from(opt.session);
    let mut rng = rng_for(
        seed ^ 0x5ce9_a210_0000_0000,
        scenario as u64 + (session << 16),
    );
    let prefix = if session == 0 {
        scenario.name().to_string()
    } else {
        format!("{}-s{session}", scenario.name())
    };
    let mut b = Builder {
        scenario,
        tone,
        bench: ArmPlan::still(HOME_POSE),
        prefix: prefix.clone(),
        next_index: session << 32,
        out: Vec::new(),
    };
    let name = prefix.as_str();
    match scenario {
        Scenario::RodRetreat | Scenario::DetachedControl => {
            let n = opt.trials.unwrap_or(1);
            let hold = 0.5;
            let t_end = hold + ROD_RETREAT_END_M / ROD_RETREAT_SPEED_M_S;
            let tx = if scenario == Scenario::DetachedControl {
                Transmitter::Detached { height_m: 0.01 }
            } else {
                Transmitter::OnSurface
            };
            for k in 0..n {
                let track = DistanceTrack::new(vec![
                    seg(0.0, hold, 0.0, 0.0, Profile::Linear),
                    seg(hold, t_end, 0.0, ROD_RETREAT_END_M, Profile::Linear),
                ])?;
                let obstacle = obstacle_spec(WOODEN_ROD, 0.0, MIDPOINT_M, track);
                let id = format!("{name}-{k:03}");
                b.push_bench(id, t_end + 0.5, tone, ALUMINIUM_PIPE, tx, Some(obstacle));
            }
        }
        Scenario::HandTouch => {
            let n = opt.trials.unwrap_or(1);
            for k in 0..n {
                let peak = rng.random_range(0.25..0.45);
                let track = human_approach(0.25, peak, 2.2, 0.8, 0.8)?;
                let angle = rng.random_range(-20.0..20.0);
                let obstacle =
                    obstacle_spec(HUMAN_HAND, angle, rng.random_range(0.05..0.15), track);
                let id = format!("{name}-{k:03}");
                let tx = Transmitter::OnSurface;
                b.push_bench(id, 4.5, tone, ALUMINIUM_PIPE, tx, Some(obstacle));
            }
        }
        Scenario::AngleSweep | Scenario::LocationSweep | Scenario::MaterialSweep => {
            let n = opt.trials.unwrap_or(13);
            let start = stick_start_m(scenario);
            let lead = 0.3;
            let hold = 0.2;
            let dur = lead + start / opt.stick_speed_m_s + hold;
            let conditions: Vec<(String, &str, f64, f64)> = match scenario {
                Scenario::AngleSweep => SWEEP_ANGLES_DEG
                    .iter()
                    .map(|a| (format!("{a:.0}deg"), CARBON_FIBRE, *a, MIDPOINT_M))
                    .collect(),
                Scenario::LocationSweep => SWEEP_POSITIONS_M
                    .iter()
                    .map(|p| (format!("{:.0}cm", p * 100.0), CARBON_FIBRE, 0.0, *p))
                    .collect(),
                _ => catalogue::materials()
                    .iter()
                    .filter(|m| !m.is_robot)
                    .map(|m| (m.name.to_string(), m.name, 0.0, MIDPOINT_M))
                    .collect(),
            };
            for (label, material, angle, pos) in conditions {
                for k in 0..n {
                    let track = stick_approach(start, opt.stick_speed_m_s, lead, hold)?;
                    let obstacle = obstacle_spec(WOODEN_ROD, angle, pos, track);
                    let id = format!("{name}-{label}-{k:03}");
                    let tx = Transmitter::OnSurface;
                    b.push_bench(id, dur, tone, material, tx, Some(obstacle));
                }
            }
        }
        Scenario::ArmNoise => {
            let n = opt.trials.unwrap_or(1);
            let dur = opt.duration_s.unwrap_or(8.0);
            for k in 0..n {
                let plan = still_random_still(cfg, dur, &mut rng)?;
                b.push(
                    format!("{name}-{k:03}"),
                    1,
                    dur,
                    Excitation::Off,
                    CARBON_FIBRE,
                    Transmitter::OnSurface,
                    plan,
                    None,
                );
            }
        }
        Scenario::Sweep => {
            let n = opt.trials.unwrap_or(1);
            let dur = opt.duration_s.unwrap_or(4.0);
            let nyq = f64::from(cfg.sample_rate) / 2.0;
            let sweep = Excitation::Sweep {
                start_hz: 0.0,
                end_hz: nyq.min(48_000.0),
            };
            for k in 0..n {
                let id = format!("{name}-{k:03}");
                b.push_bench(id, dur, sweep, CARBON_FIBRE, Transmitter::OnSurface, None);
            }
        }
        Scenario::FieldStaticArm | Scenario::FieldMovingArm => {
            let moving = scenario == Scenario::FieldMovingArm;
            let per_object = opt.trials.unwrap_or(24);
            let days = opt.days.unwrap_or(2);
            let objects = field_objects(opt.objects.as_deref())?;
            let negatives = opt
                .negatives_per_day
                .unwrap_or(((objects.len() * per_object) / 8).max(2));
            for day in 1..=days {
                for obj in &objects {
                    for k in 0..per_object {
                        let start = rng.random_range(0.25..0.5);
                        let impact = rng.random_range(1.8..2.4);
                        // At least fast enough to start after 0.15 s.
                        let peak = if peak_hi > peak_lo {
                            rng.random_range(peak_lo..peak_hi)
                        } else {
                            peak_lo
                        };
                        let peak = peak.max(start * human_peak_rate() / (impact - 0.15));
                        let hold = rng.random_range(0.1..0.4);
                        let retreat = rng.random_range(0.3..0.6);
                        let track = human_approach(start, peak, impact, hold, retreat)?;
                        let angle = rng.random_range(0.0..360.0);
                        let obstacle =
                            obstacle_spec(obj, angle, rng.random_range(0.0..0.30), track);
                        let pose = random_pose(cfg, &mut rng);
                        let arm = if moving {
                            field_random_arm(cfg, pose, &mut rng)
                        } else {
                            ArmPlan::still(pose)
                        };
                        let id = format!("{name}-d{day}-{obj}-{k:03}");
                        b.push_field(id, day, arm, Some(obstacle));
                    }
                }
                for k in 0..negatives {
                    let pose = random_pose(cfg, &mut rng);
                    // Moving-arm study: three quarters move randomly, a quarter hold.
                    let arm = if moving && k % 4 != 3 {
                        field_random_arm(cfg, pose, &mut rng)
                    } else {
                        ArmPlan::still(pose)
                    };
                    b.push_negative(day, k, arm);
                }
            }
        }
        Scenario::FieldMovingArmStaticObject => {
            let per_day = opt.trials.unwrap_or(60);
            let days = opt.days.unwrap_or(2);
            let negatives = opt.negatives_per_day.unwrap_or((per_day / 4).max(2));
            for day in 1..=days {
                for k in 0..per_day {
                    let jitter = rng.random_range(-0.03..0.03);
                    let (arm, track) = box_trajectory(jitter)?;
                    let angle = BOX_ANGLE_DEG + rng.random_range(-8.0..8.0);
                    let pos = BOX_POSITION_M + rng.random_range(-0.01..0.01);
                    let obstacle = obstacle_spec(CARDBOARD_BOX, angle, pos, track);
                    let id = format!("{name}-d{day}-{CARDBOARD_BOX}-{k:03}");
                    b.push_field(id, day, arm, Some(obstacle));
                }
                for k in 0..negatives {
                    // Half run the same trajectory without the box, half move randomly.
                    let arm = if k % 2 == 0 {
                        box_trajectory(rng.random_range(-0.03..0.03))?.0
                    } else {
                        let pose = random_pose(cfg, &mut rng);
                        field_random_arm(cfg, pose, &mut rng)
                    };
                    b.push_negative(day, k, arm);
                }
            }
        }
    }
    if b.out.is_empty() {
        return Err(SimError::invalid(
            "trials",
            0.0,
            "these options give no recording (zero trials and zero negatives)",
        ));
    }
    Ok(b.out)
}

/// The repeatable trajectory of the moving-arm, static-object study, shifted in time
/// by `jitter_s`: the arm folds its elbow (a self-detection event) while the link
/// closes on the box at up to 20 cm/s; the box swings away after the hit.
fn box_trajectory(jitter_s: f64) -> Result<(ArmPlan, DistanceTrack)> {
    const P0: Pose = [0.0, 2.6, 0.0, 1.9, 0.0, 3.1, 0.0];
    const P1: Pose = [0.7, 3.2, 0.3, 2.75, 0.5, 3.6, 0.2];
    let t0 = 0.2 + jitter_s;
    let impact = 2.3 + jitter_s;
    let arm = ArmPlan::new(
        ArmMotion::Trajectory,
        vec![
            Keyframe { t: 0.0, pose: P0 },
            Keyframe { t: t0, pose: P0 },
            Keyframe {
                t: impact + 0.5,
                pose: P1,
            },
        ],
    )?;
    let start = 0.30;
    let peak = start * human_peak_rate() / (impact - t0);
    let track = human_approach(start, peak, impact, 0.05, 0.6)?;
    Ok((arm, track))
}

/// Holds for 1 s, moves randomly, and holds for the last second.
fn still_random_still(cfg: &SimConfig, dur: f64, rng: &mut ChaCha8Rng) -> Result<ArmPlan> {
    let start = HOME_POSE;
    let moving_until = (dur - 1.0).max(1.0);
    let random = ArmPlan::random(&cfg.arm, start, moving_until, rng);
    let mut keys = vec![
        Keyframe {
            t: 0.0,
            pose: start,
        },
        Keyframe {
            t: 1.0,
            pose: start,
        },
    ];
    for k in random.keyframes().iter().skip(1) {
        let t = k.t + 1.0;
        if t > moving_until {
            break;
        }
        keys.push(Keyframe { t, pose: k.pose });
    }
    ArmPlan::new(ArmMotion::Random, keys)
}
