//! The [`Simulator`]: config plus seed; turns [`TrialSpec`]s into [`SimRecording`]s.

use crate::arm::self_reflector;
use crate::catalogue;
use crate::config::SimConfig;
use crate::error::Result;
use crate::spec::{Excitation, GroundTruth, SimRecording, Track, TrialSpec};
use crate::synth::{DayProfile, Synth};

/// The rig simulator: a validated config and a seed.
///
/// The same seed, config and spec always give the same samples, bit for bit; each
/// trial draws its noise from its own stream (`TrialSpec::trial_index`), each day its
/// levels from another, so a recording does not depend on which others are made.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulator {
    cfg: SimConfig,
    seed: u64,
}

impl Simulator {
    /// A simulator with `cfg` and `seed`.
    ///
    /// # Errors
    /// Any error of [`SimConfig::validate`].
    pub fn new(cfg: SimConfig, seed: u64) -> Result<Self> {
        cfg.validate()?;
        Ok(Simulator { cfg, seed })
    }

    /// The config.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// The seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The streaming engine for `spec` (for block-wise generation).
    ///
    /// # Errors
    /// Any error of [`TrialSpec::validate`].
    pub fn synth(&self, spec: &TrialSpec) -> Result<Synth> {
        Synth::new(&self.cfg, self.seed, spec)
    }

    /// The conditions of `day`.
    pub fn day_profile(&self, day: u32) -> DayProfile {
        DayProfile::new(&self.cfg, self.seed, day)
    }

    /// Simulates one recording with its ground truth.
    ///
    /// # Errors
    /// Any error of [`TrialSpec::validate`].
    pub fn simulate_recording(&self, spec: &TrialSpec) -> Result<SimRecording> {
        let mut synth = self.synth(spec)?;
        let mut samples = vec![0.0_f32; synth.len() as usize];
        synth.fill(&mut samples);
        Ok(SimRecording {
            samples,
            meta: self.ground_truth(spec)?,
            track: self.track(spec)?,
        })
    }

    /// The recording's ground truth (manifest fields).
    ///
    /// # Errors
    /// Any error of [`TrialSpec::validate`].
    pub fn ground_truth(&self, spec: &TrialSpec) -> Result<GroundTruth> {
        spec.validate(&self.cfg)?;
        let o = spec.obstacle.as_ref();
        Ok(GroundTruth {
            id: spec.id.clone(),
            scenario: spec.scenario.clone(),
            sample_rate: self.cfg.sample_rate,
            carrier_hz: spec.excitation.carrier_hz(),
            object: o.map(|o| o.object.clone()),
            material: spec.material.clone(),
            day: spec.day,
            arm_motion: spec.arm.motion,
            impact_time_s: o
                .and_then(|o| o.track.impact_time())
                .filter(|t| *t <= spec.duration_s),
            approach_angle_deg: o.map(|o| o.angle_deg),
            position_m: o.map(|o| o.position_m),
            speed_m_s: o.and_then(|o| o.track.impact_speed()),
            duration_s: spec.duration_s,
        })
    }

    /// Obstacle distance, self distance and joint speed at the config's track rate.
    ///
    /// # Errors
    /// Any error of [`TrialSpec::validate`].
    pub fn track(&self, spec: &TrialSpec) -> Result<Track> {
        spec.validate(&self.cfg)?;
        let robot = catalogue::material(&spec.material)?.is_robot;
        let n = (spec.duration_s * self.cfg.track_rate_hz).floor() as usize + 1;
        let mut tr = Track::default();
        for i in 0..n {
            let t = i as f64 / self.cfg.track_rate_hz;
            let (q, qd) = spec.arm.eval(t);
            tr.time_s.push(t);
            tr.obstacle_distance_m
                .push(spec.obstacle.as_ref().map(|o| o.track.distance(t)));
            tr.self_distance_m
                .push(robot.then(|| self_reflector(&self.cfg.link, &q).distance_m));
            tr.joint_speed_rad_s.push(qd.iter().map(|v| v.abs()).sum());
        }
        Ok(tr)
    }

    /// The excitation as the DAC plays it (unit amplitude, cosine phase), for
    /// transfer-function estimates from sweeps.
    ///
    /// # Errors
    /// Any error of [`TrialSpec::validate`].
    pub fn excitation(&self, spec: &TrialSpec) -> Result<Vec<f32>> {
        spec.validate(&self.cfg)?;
        let fs = f64::from(self.cfg.sample_rate);
        let n = (spec.duration_s * fs).round() as usize;
        let step = ((fs / self.cfg.control_rate_hz).round() as usize).max(1);
        let mut out = vec![0.0_f32; n];
        let (f0, f1) = match spec.excitation {
            Excitation::Tone { freq_hz } => (freq_hz, freq_hz),
            Excitation::Sweep { start_hz, end_hz } => (start_hz, end_hz),
            Excitation::Off => return Ok(out),
        };
        // The same stepped-phasor construction as the engine's carrier.
        let mut p = num_complex::Complex64::new(1.0, 0.0);
        let mut rot = p;
        for (i, o) in out.iter_mut().enumerate() {
            if i % step == 0 {
                let k = (i / step) as f64;
                let fa = f0 + (f1 - f0) * (k * step as f64 / fs / spec.duration_s).clamp(0.0, 1.0);
                let fb = f0
                    + (f1 - f0) * ((k + 1.0) * step as f64 / fs / spec.duration_s).clamp(0.0, 1.0);
                rot = num_complex::Complex64::from_polar(
                    1.0,
                    std::f64::consts::TAU * 0.5 * (fa + fb) / fs,
                );
                p /= p.norm();
            }
            p *= rot;
            *o = p.re as f32;
        }
        Ok(out)
    }
}
