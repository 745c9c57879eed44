//! The simulator's configuration: every physical constant of the model, with the
//! paper's value (or the documented choice where the paper gives none) as default.
//!
//! Units: frequencies in hertz, times in seconds, distances in metres, speeds in metres
//! per second, joint speeds in radians per second, amplitudes in full-scale units of
//! the recorder (a sample of 1.0 is full scale). Amplitudes named `*_rms` are standard
//! deviations; `ripple` and `depth` values are relative to the carrier (dimensionless).

use serde::{Deserialize, Serialize};

use lsw_core::{PAPER_CARRIER_HZ, PAPER_SAMPLE_RATE_HZ};

use crate::error::{check_range, Result, SimError};

/// The carrier the paper used on the aluminium test pipe, 20 kHz.
pub const PIPE_CARRIER_HZ: f64 = 20_000.0;
/// Speed of sound in air at room temperature, m/s.
pub const SPEED_OF_SOUND_M_S: f64 = 343.0;
/// Distance between the two piezo discs on the link, 20 cm.
pub const PIEZO_SPACING_M: f64 = 0.20;

/// One damped resonance of the link's modal frequency response.
///
/// Its contribution to the transfer function at frequency `f` is
/// `gain * (j f / (q f0)) / (1 - (f / f0)^2 + j f / (q f0))`, a band-pass resonance
/// whose value at `f0` is exactly `gain`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Mode {
    /// Resonance frequency `f0`, Hz.
    pub freq_hz: f64,
    /// Quality factor `q` (bandwidth `f0 / q`).
    pub q: f64,
    /// Peak gain, relative to the strongest mode.
    pub gain: f64,
}

impl Default for Mode {
    fn default() -> Self {
        Mode {
            freq_hz: 18_600.0,
            q: 6.0,
            gain: 1.0,
        }
    }
}

/// The sensorised robot link: its modal response, its pose dependence and the
/// geometry used for self-detection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LinkConfig {
    /// The link's damped resonances (broadband view). The default has its strongest,
    /// broad mode at 18.6 kHz, which makes 18-19 kHz the pass region of the paper's
    /// sweep (Fig. "frequency response").
    pub modes: Vec<Mode>,
    /// Group delay of the surface path between the piezos, s (20 cm of carbon fibre at
    /// about 2000 m/s).
    pub group_delay_s: f64,
    /// Peak log-amplitude swing of the pose-dependent channel per joint (the channel
    /// `H_link` is `exp(sum_j c_j cos(q_j + psi_j))` with `|c_j|` of this size).
    pub pose_depth: f64,
    /// Log-amplitude of the gear-arrangement term, which varies `gear_teeth` times per
    /// joint revolution.
    pub gear_depth: f64,
    /// Teeth per revolution of the gear-arrangement term.
    pub gear_teeth: f64,
    /// Length of the sensorised link (forearm), m.
    pub link_length_m: f64,
    /// Radius of the links, m (surface-to-axis).
    pub link_radius_m: f64,
    /// Position of the receiver piezo along the link from its proximal joint, m.
    pub receiver_at_m: f64,
    /// Offset of the elbow joint from the forearm's axis, m: the wrist starts beside
    /// the forearm, so a folded elbow lays the wrist parallel to it at this distance.
    pub elbow_offset_m: f64,
    /// Length of the next link (wrist), m.
    pub wrist_length_m: f64,
    /// Length of the hand / gripper, m.
    pub hand_length_m: f64,
    /// Smallest clearance the joint limits allow between the hand and the link, m.
    pub min_self_clearance_m: f64,
    /// Reflectivity times cross-section factor of the arm's own hand as a reflector.
    pub self_reflectivity: f64,
}

impl Default for LinkConfig {
    fn default() -> Self {
        let m = |freq_hz, q, gain| Mode { freq_hz, q, gain };
        LinkConfig {
            modes: vec![
                m(2_300.0, 5.0, 0.30),
                m(5_400.0, 7.0, 0.35),
                m(9_800.0, 9.0, 0.45),
                m(13_600.0, 10.0, 0.40),
                m(18_600.0, 6.0, 1.00),
                m(24_800.0, 9.0, 0.40),
                m(31_500.0, 11.0, 0.22),
                m(38_200.0, 9.0, 0.28),
                m(44_500.0, 8.0, 0.12),
            ],
            group_delay_s: 1.0e-4,
            pose_depth: 0.12,
            gear_depth: 0.004,
            gear_teeth: 200.0,
            link_length_m: 0.42,
            link_radius_m: 0.04,
            receiver_at_m: 0.11,
            elbow_offset_m: 0.10,
            wrist_length_m: 0.26,
            hand_length_m: 0.14,
            min_self_clearance_m: 0.02,
            self_reflectivity: 0.8,
        }
    }
}

/// The standing-wave (proximity) term `G(d) = a exp(j (2 k d + phi)) decay(d)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StandingWaveConfig {
    /// `|G(0)|` for the reference reflector (the 4.5 cm rod) approaching the reference
    /// link (carbon fibre) at 0 deg over the receiver: the relative ripple at contact.
    pub contact_ripple: f64,
    /// Spreading length `d0` of `decay(d) = (d0 / (d0 + d))^2`, m: the leaked wave and
    /// its echo both spread, so the echo amplitude falls as the square of distance far
    /// from the surface.
    pub decay_length_m: f64,
    /// Log-normal spread (sigma of the natural log) of the reflector amplitude between
    /// trials: how the same approach differs from one repetition to the next.
    pub trial_gain_spread: f64,
}

impl Default for StandingWaveConfig {
    fn default() -> Self {
        StandingWaveConfig {
            contact_ripple: 0.054,
            decay_length_m: 0.02,
            trial_gain_spread: 0.08,
        }
    }
}

impl StandingWaveConfig {
    /// `decay(d) = (d0 / (d0 + d))^2` for `d >= 0` (1 at contact).
    pub fn decay(&self, d: f64) -> f64 {
        let d0 = self.decay_length_m;
        let r = d0 / (d0 + d.max(0.0));
        r * r
    }
}

/// Contact (`d <= 0`): the obstacle damps the link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactConfig {
    /// Time constant of the damping onset and release, s.
    pub onset_s: f64,
    /// Relative RMS fluctuation of the damping while touching (pressure changes).
    pub fluctuation: f64,
    /// Correlation time of that fluctuation, s.
    pub fluctuation_time_s: f64,
    /// RMS of the impact burst (broadband click) per m/s of impact speed, full scale,
    /// for an object of hardness 1.
    pub impact_burst_rms: f64,
    /// Decay time of the impact burst, s.
    pub burst_decay_s: f64,
}

impl Default for ContactConfig {
    fn default() -> Self {
        ContactConfig {
            onset_s: 0.004,
            fluctuation: 0.08,
            fluctuation_time_s: 0.04,
            impact_burst_rms: 0.15,
            burst_decay_s: 0.012,
        }
    }
}

/// Noise: recorder floor, robot electrical line, mechanical noise, channel jitter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseConfig {
    /// RMS of the white recorder floor, full scale.
    pub floor_rms: f64,
    /// Frequency of the motor power supply's electrical line, Hz (paper: 30 kHz).
    pub electrical_hz: f64,
    /// Amplitude of that line, full scale; present whenever the robot is powered.
    pub electrical_amplitude: f64,
    /// RMS of the mechanical (motor and gear) noise at the reference joint speed.
    pub mechanical_rms: f64,
    /// Summed joint speed at which the mechanical noise has `mechanical_rms`, rad/s.
    pub reference_joint_speed_rad_s: f64,
    /// Cut-off of the mechanical noise's 10th-order low-pass, Hz (paper: mostly below
    /// 15 kHz).
    pub mechanical_cutoff_hz: f64,
    /// Amplitude of each gear-mesh line at the reference joint speed, full scale.
    pub gear_line_amplitude: f64,
    /// Gear-mesh line frequency per unit joint speed, Hz per rad/s, one per joint.
    pub gear_hz_per_rad_s: Vec<f64>,
    /// Relative RMS of the slow random jitter of the channel (thermal, air, cable).
    pub channel_jitter: f64,
    /// Correlation time of the channel jitter, s.
    pub channel_jitter_time_s: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        NoiseConfig {
            floor_rms: 2.0e-4,
            electrical_hz: 30_000.0,
            electrical_amplitude: 4.0e-3,
            mechanical_rms: 0.02,
            reference_joint_speed_rad_s: 0.5,
            mechanical_cutoff_hz: 11_500.0,
            gear_line_amplitude: 2.0e-3,
            gear_hz_per_rad_s: vec![5200.0, 6100.0, 4300.0, 7300.0, 8900.0, 9700.0, 11_000.0],
            channel_jitter: 2.0e-5,
            channel_jitter_time_s: 0.05,
        }
    }
}

/// Day-to-day variation: every day draws its own noise levels and coupling.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DayConfig {
    /// Log-normal spread (sigma of ln) of the noise levels between days.
    pub noise_spread: f64,
    /// Log-normal spread of the coupling (carrier level) between days.
    pub coupling_spread: f64,
    /// Spread of the pose-channel phases between days, rad (re-glued piezos, temperature).
    pub pose_phase_spread: f64,
}

impl Default for DayConfig {
    fn default() -> Self {
        DayConfig {
            noise_spread: 0.3,
            coupling_spread: 0.15,
            pose_phase_spread: 1.0,
        }
    }
}

/// The arm: joint limits and speeds for the random and repeatable motions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ArmConfig {
    /// Lower joint limits, rad (7 joints).
    pub joint_min: Vec<f64>,
    /// Upper joint limits, rad (7 joints).
    pub joint_max: Vec<f64>,
    /// Largest joint speed of a motion, rad/s (keeps the end effector below the
    /// Jaco's 20 cm/s).
    pub max_joint_speed_rad_s: f64,
}

impl Default for ArmConfig {
    fn default() -> Self {
        ArmConfig {
            joint_min: vec![-3.1, 0.9, -3.1, 0.6, -3.1, 1.0, -3.1],
            joint_max: vec![3.1, 5.3, 3.1, 2.95, 3.1, 5.2, 3.1],
            max_joint_speed_rad_s: 0.6,
        }
    }
}

/// The complete simulator configuration.
///
/// `Default` is the paper's rig: 96 kHz, a 19 kHz carrier, the Jaco link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Sample rate of the recorder, samples per second (paper: 96 kHz).
    pub sample_rate: u32,
    /// Carrier frequency, Hz (paper: 19 kHz on the arm; scenarios on the aluminium
    /// pipe use 20 kHz unless told otherwise).
    pub carrier_hz: f64,
    /// Speed of sound in air, m/s.
    pub speed_of_sound_m_s: f64,
    /// Rate at which the slowly varying channel `H(t)` is computed, Hz; the sample
    /// loop interpolates between control points.
    pub control_rate_hz: f64,
    /// Received amplitude of the surface-guided carrier on the reference link, full
    /// scale.
    pub carrier_amplitude: f64,
    /// Amplitude of the over-the-air path relative to the surface path (paper: about
    /// 1/60 with the transmitter hung 1 cm above the pipe).
    pub air_path_ratio: f64,
    /// Relative RMS fluctuation of the over-the-air path (transmitter swinging on its
    /// string, air movement).
    pub air_path_fluctuation: f64,
    /// Rate of the ground-truth track, Hz.
    pub track_rate_hz: f64,
    /// The link.
    pub link: LinkConfig,
    /// The standing-wave term.
    pub standing_wave: StandingWaveConfig,
    /// Contact.
    pub contact: ContactConfig,
    /// Noise.
    pub noise: NoiseConfig,
    /// Day-to-day variation.
    pub day: DayConfig,
    /// The arm.
    pub arm: ArmConfig,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            sample_rate: PAPER_SAMPLE_RATE_HZ,
            carrier_hz: PAPER_CARRIER_HZ,
            speed_of_sound_m_s: SPEED_OF_SOUND_M_S,
            control_rate_hz: 2_000.0,
            carrier_amplitude: 0.25,
            air_path_ratio: 1.0 / 60.0,
            air_path_fluctuation: 0.1,
            track_rate_hz: 100.0,
            link: LinkConfig::default(),
            standing_wave: StandingWaveConfig::default(),
            contact: ContactConfig::default(),
            noise: NoiseConfig::default(),
            day: DayConfig::default(),
            arm: ArmConfig::default(),
        }
    }
}

/// Number of joints of the simulated arm (Kinova Jaco Gen 2).
pub const JOINTS: usize = 7;

impl SimConfig {
    /// Checks every field.
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] for the first field out of range;
    /// [`SimError::AboveNyquist`] when the carrier cannot be sampled.
    pub fn validate(&self) -> Result<()> {
        let fs = f64::from(self.sample_rate);
        check_range("sample_rate", fs, 1_000.0, 1.0e6)?;
        check_frequency(self.carrier_hz, self.sample_rate)?;
        check_range("carrier_hz", self.carrier_hz, 1.0, fs)?;
        check_range("speed_of_sound_m_s", self.speed_of_sound_m_s, 100.0, 2000.0)?;
        check_range("control_rate_hz", self.control_rate_hz, 50.0, fs / 2.0)?;
        check_range("carrier_amplitude", self.carrier_amplitude, 1e-6, 1.0)?;
        check_range("air_path_ratio", self.air_path_ratio, 0.0, 1.0)?;
        check_range("air_path_fluctuation", self.air_path_fluctuation, 0.0, 1.0)?;
        check_range("track_rate_hz", self.track_rate_hz, 1.0, fs)?;
        let l = &self.link;
        if l.modes.is_empty() {
            return Err(SimError::invalid(
                "link.modes",
                0.0,
                "at least one mode needed",
            ));
        }
        for m in &l.modes {
            check_range("link.modes.freq_hz", m.freq_hz, 1.0, 1.0e6)?;
            check_range("link.modes.q", m.q, 0.1, 1.0e4)?;
            check_range("link.modes.gain", m.gain, 0.0, 100.0)?;
        }
        check_range("link.group_delay_s", l.group_delay_s, 0.0, 0.1)?;
        check_range("link.pose_depth", l.pose_depth, 0.0, 2.0)?;
        check_range("link.gear_depth", l.gear_depth, 0.0, 1.0)?;
        check_range("link.gear_teeth", l.gear_teeth, 1.0, 1000.0)?;
        check_range("link.link_length_m", l.link_length_m, 0.05, 5.0)?;
        check_range("link.link_radius_m", l.link_radius_m, 0.0, 0.5)?;
        check_range("link.receiver_at_m", l.receiver_at_m, 0.0, l.link_length_m)?;
        check_range("link.elbow_offset_m", l.elbow_offset_m, 0.0, 1.0)?;
        check_range("link.wrist_length_m", l.wrist_length_m, 0.01, 5.0)?;
        check_range("link.hand_length_m", l.hand_length_m, 0.0, 5.0)?;
        check_range(
            "link.min_self_clearance_m",
            l.min_self_clearance_m,
            0.001,
            1.0,
        )?;
        check_range("link.self_reflectivity", l.self_reflectivity, 0.0, 10.0)?;
        let s = &self.standing_wave;
        check_range("standing_wave.contact_ripple", s.contact_ripple, 0.0, 0.5)?;
        check_range("standing_wave.decay_length_m", s.decay_length_m, 1e-4, 10.0)?;
        check_range(
            "standing_wave.trial_gain_spread",
            s.trial_gain_spread,
            0.0,
            2.0,
        )?;
        let c = &self.contact;
        check_range("contact.onset_s", c.onset_s, 1e-5, 1.0)?;
        check_range("contact.fluctuation", c.fluctuation, 0.0, 1.0)?;
        check_range(
            "contact.fluctuation_time_s",
            c.fluctuation_time_s,
            1e-4,
            10.0,
        )?;
        check_range("contact.impact_burst_rms", c.impact_burst_rms, 0.0, 10.0)?;
        check_range("contact.burst_decay_s", c.burst_decay_s, 1e-5, 1.0)?;
        let n = &self.noise;
        check_range("noise.floor_rms", n.floor_rms, 0.0, 1.0)?;
        check_range("noise.electrical_hz", n.electrical_hz, 1.0, fs / 2.0)?;
        check_range(
            "noise.electrical_amplitude",
            n.electrical_amplitude,
            0.0,
            1.0,
        )?;
        check_range("noise.mechanical_rms", n.mechanical_rms, 0.0, 1.0)?;
        check_range(
            "noise.reference_joint_speed_rad_s",
            n.reference_joint_speed_rad_s,
            1e-3,
            100.0,
        )?;
        check_range(
            "noise.mechanical_cutoff_hz",
            n.mechanical_cutoff_hz,
            100.0,
            fs / 2.0 * 0.99,
        )?;
        check_range("noise.gear_line_amplitude", n.gear_line_amplitude, 0.0, 1.0)?;
        if n.gear_hz_per_rad_s.len() != JOINTS {
            return Err(SimError::invalid(
                "noise.gear_hz_per_rad_s",
                n.gear_hz_per_rad_s.len() as f64,
                format!("needs one value per joint ({JOINTS})"),
            ));
        }
        for &g in &n.gear_hz_per_rad_s {
            check_range("noise.gear_hz_per_rad_s", g, 0.0, 1.0e6)?;
        }
        check_range("noise.channel_jitter", n.channel_jitter, 0.0, 0.5)?;
        check_range(
            "noise.channel_jitter_time_s",
            n.channel_jitter_time_s,
            1e-4,
            100.0,
        )?;
        let d = &self.day;
        check_range("day.noise_spread", d.noise_spread, 0.0, 3.0)?;
        check_range("day.coupling_spread", d.coupling_spread, 0.0, 3.0)?;
        check_range("day.pose_phase_spread", d.pose_phase_spread, 0.0, 10.0)?;
        let a = &self.arm;
        if a.joint_min.len() != JOINTS || a.joint_max.len() != JOINTS {
            return Err(SimError::invalid(
                "arm.joint_min/joint_max",
                a.joint_min.len().min(a.joint_max.len()) as f64,
                format!("need one limit per joint ({JOINTS})"),
            ));
        }
        for (lo, hi) in a.joint_min.iter().zip(&a.joint_max) {
            check_range("arm.joint_min", *lo, -10.0, 10.0)?;
            check_range("arm.joint_max", *hi, *lo, 10.0)?;
        }
        check_range(
            "arm.max_joint_speed_rad_s",
            a.max_joint_speed_rad_s,
            1e-3,
            20.0,
        )?;
        Ok(())
    }

    /// Wavenumber `k = 2 pi f / c` of the carrier in air, rad/m.
    pub fn wavenumber(&self, freq_hz: f64) -> f64 {
        2.0 * std::f64::consts::PI * freq_hz / self.speed_of_sound_m_s
    }

    /// Half the carrier's wavelength in air, `c / (2 f)`, m: the period of the
    /// standing-wave pattern in distance.
    pub fn half_wavelength_m(&self) -> f64 {
        self.speed_of_sound_m_s / (2.0 * self.carrier_hz)
    }
}

/// Checks that `frequency_hz` lies strictly below half the sample rate.
///
/// # Errors
/// [`SimError::AboveNyquist`] otherwise (also for a non-finite frequency).
pub fn check_frequency(frequency_hz: f64, sample_rate: u32) -> Result<()> {
    let fs = f64::from(sample_rate);
    if !frequency_hz.is_finite() || frequency_hz >= fs / 2.0 {
        return Err(SimError::AboveNyquist {
            frequency_hz,
            sample_rate,
            needed: 2.0 * frequency_hz,
        });
    }
    Ok(())
}
