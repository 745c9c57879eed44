//! The signal engine: turns a [`TrialSpec`] into samples, block by block.
//!
//! ```text
//! r(t) = Re{ H(t) e^{j phi_c(t)} } + mech(t) + gear lines + 30 kHz line + floor + burst
//! H(t) = A coupling_day H_link(f, pose) (1 + G_obstacle + G_self) damping_contact (1 + jitter)
//!        + H_air
//! G(d) = a exp(j (2 k d + phi)) decay(d),   k = 2 pi f / c
//! ```
//!
//! `H(t)` and the noise gains are computed at the control rate (2 kHz by default) and
//! interpolated linearly in between; the carrier (and every line) is a phasor rotated by
//! a fixed complex factor per sample instead of a `sin` call; the mechanical noise is
//! Gaussian noise through a bank of biquads. No allocation per block.

// Parallel per-joint arrays read best with an index.
#![allow(clippy::needless_range_loop)]

use num_complex::Complex64;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::arm::{self_reflector, ArmPlan};
use crate::catalogue::{self, angle_factor, position_factor, Material};
use crate::config::{SimConfig, JOINTS};
use crate::error::Result;
use crate::spec::{Excitation, ObstacleSpec, Transmitter, TrialSpec};
use crate::track::DistanceTrack;

const TAU: f64 = std::f64::consts::TAU;

/// Stream numbers of the seeded generators (one seed, independent streams).
pub(crate) mod streams {
    /// The rig itself (pose-channel phases).
    pub const RIG: u64 = 1 << 62;
    /// Day profiles: `DAY + day`.
    pub const DAY: u64 = 1 << 61;
    /// Trial noise: `TRIAL + trial_index`.
    pub const TRIAL: u64 = 0;
}

/// A generator seeded from `seed` on stream `stream`.
pub(crate) fn rng_for(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// One day's conditions.
#[derive(Debug, Clone, PartialEq)]
pub struct DayProfile {
    /// Factor on the recorder floor.
    pub floor: f64,
    /// Factor on the mechanical noise and gear lines.
    pub mechanical: f64,
    /// Factor on the electrical line.
    pub electrical: f64,
    /// Complex coupling of the piezos (level and phase).
    pub coupling: Complex64,
    /// Offsets of the pose-channel phases, rad.
    pub pose_phase: [f64; JOINTS],
}

impl DayProfile {
    /// The profile of `day` for a simulator seeded with `seed`.
    pub fn new(cfg: &SimConfig, seed: u64, day: u32) -> Self {
        let mut r = rng_for(seed, streams::DAY + u64::from(day));
        let ln = |s: f64, r: &mut ChaCha8Rng| (s * r.sample::<f64, _>(StandardNormal)).exp();
        let d = &cfg.day;
        let floor = ln(d.noise_spread, &mut r);
        let mechanical = ln(d.noise_spread, &mut r);
        let electrical = ln(d.noise_spread, &mut r);
        let level = ln(d.coupling_spread, &mut r);
        let phase = r.random_range(0.0..TAU);
        let mut pose_phase = [0.0; JOINTS];
        for p in &mut pose_phase {
            *p = d.pose_phase_spread * r.sample::<f64, _>(StandardNormal);
        }
        DayProfile {
            floor,
            mechanical,
            electrical,
            coupling: Complex64::from_polar(level, phase),
            pose_phase,
        }
    }
}

/// Transposed direct form II biquad, f64.
#[derive(Debug, Clone, Copy)]
struct Biquad {
    b0: f64,
    b1: f64,
    b2: f64,
    a1: f64,
    a2: f64,
    z1: f64,
    z2: f64,
}

impl Biquad {
    /// RBJ cookbook low-pass.
    fn lowpass(fs: f64, f0: f64, q: f64) -> Self {
        let w = TAU * f0 / fs;
        let (s, c) = w.sin_cos();
        let alpha = s / (2.0 * q);
        let a0 = 1.0 + alpha;
        Biquad {
            b0: (1.0 - c) / 2.0 / a0,
            b1: (1.0 - c) / a0,
            b2: (1.0 - c) / 2.0 / a0,
            a1: -2.0 * c / a0,
            a2: (1.0 - alpha) / a0,
            z1: 0.0,
            z2: 0.0,
        }
    }

    /// RBJ cookbook band-pass, 0 dB peak.
    fn bandpass(fs: f64, f0: f64, q: f64) -> Self {
        let w = TAU * f0 / fs;
        let (s, c) = w.sin_cos();
        let alpha = s / (2.0 * q);
        let a0 = 1.0 + alpha;
        Biquad {
            b0: alpha / a0,
            b1: 0.0,
            b2: -alpha / a0,
            a1: -2.0 * c / a0,
            a2: (1.0 - alpha) / a0,
            z1: 0.0,
            z2: 0.0,
        }
    }

    #[inline(always)]
    fn run(&mut self, x: f64) -> f64 {
        let y = self.b0 * x + self.z1;
        self.z1 = self.b1 * x - self.a1 * y + self.z2;
        self.z2 = self.b2 * x - self.a2 * y;
        y
    }
}

/// Motor and gear noise: white noise shaped by three resonances plus a flat part, then
/// a 10th-order Butterworth low-pass; unit RMS.
#[derive(Debug, Clone)]
struct MechFilter {
    res: [Biquad; 3],
    res_gain: [f64; 3],
    lp: [Biquad; 5],
    norm: f64,
}

impl MechFilter {
    fn new(fs: f64, cutoff: f64) -> Self {
        let cutoff = cutoff.min(0.45 * fs);
        let res = [
            Biquad::bandpass(fs, 1_200.0_f64.min(0.4 * fs), 1.5),
            Biquad::bandpass(fs, 4_500.0_f64.min(0.4 * fs), 3.0),
            Biquad::bandpass(fs, 8_500.0_f64.min(0.4 * fs), 4.0),
        ];
        // Butterworth 10th order: Q of section k = 1 / (2 cos((2k+1) pi / 20)).
        let lp = std::array::from_fn(|k| {
            let q = 1.0 / (2.0 * ((2.0 * k as f64 + 1.0) * std::f64::consts::PI / 20.0).cos());
            Biquad::lowpass(fs, cutoff, q)
        });
        let mut f = MechFilter {
            res,
            res_gain: [1.0, 0.8, 0.6],
            lp,
            norm: 1.0,
        };
        // Unit RMS for unit white input: sqrt of the impulse response's energy.
        let mut e = 0.0;
        for i in 0..16_384 {
            let y = f.run(if i == 0 { 1.0 } else { 0.0 });
            e += y * y;
        }
        f.reset();
        f.norm = if e > 0.0 { 1.0 / e.sqrt() } else { 0.0 };
        f
    }

    fn reset(&mut self) {
        for b in self.res.iter_mut().chain(self.lp.iter_mut()) {
            b.z1 = 0.0;
            b.z2 = 0.0;
        }
    }

    #[inline(always)]
    fn run(&mut self, x: f64) -> f64 {
        let mut y = 0.35 * x;
        for (b, g) in self.res.iter_mut().zip(self.res_gain) {
            y += g * b.run(x);
        }
        for b in &mut self.lp {
            y = b.run(y);
        }
        y * self.norm
    }
}

/// A unit-variance Ornstein-Uhlenbeck process advanced at the control rate.
#[derive(Debug, Clone, Copy)]
struct Ou {
    x: f64,
    rho: f64,
    innov: f64,
}

impl Ou {
    fn new(dt: f64, tau: f64) -> Self {
        let rho = (-dt / tau).exp();
        Ou {
            x: 0.0,
            rho,
            innov: (1.0 - rho * rho).sqrt(),
        }
    }

    fn step(&mut self, r: &mut ChaCha8Rng) -> f64 {
        self.x = self.rho * self.x + self.innov * r.sample::<f64, _>(StandardNormal);
        self.x
    }
}

/// The slowly varying quantities at one control point.
#[derive(Debug, Clone, Copy, Default)]
struct Ctrl {
    h: Complex64,
    mech: f64,
    gear_amp: [f64; JOINTS],
    gear_hz: [f64; JOINTS],
    freq_hz: f64,
}

/// The pose-dependent channel: `exp(sum_j c_j cos(q_j + psi_j) + g_j cos(n q_j + chi_j))`.
#[derive(Debug, Clone)]
struct PoseChannel {
    c: [Complex64; JOINTS],
    psi: [f64; JOINTS],
    g: [Complex64; JOINTS],
    chi: [f64; JOINTS],
    teeth: f64,
}

impl PoseChannel {
    fn new(cfg: &SimConfig, seed: u64, day: &DayProfile) -> Self {
        let mut r = rng_for(seed, streams::RIG);
        // How strongly each joint's angle changes the link's boundary conditions.
        const WEIGHT: [f64; JOINTS] = [0.3, 0.8, 0.5, 1.0, 0.6, 0.8, 0.3];
        let mut pc = PoseChannel {
            c: [Complex64::new(0.0, 0.0); JOINTS],
            psi: [0.0; JOINTS],
            g: [Complex64::new(0.0, 0.0); JOINTS],
            chi: [0.0; JOINTS],
            teeth: cfg.link.gear_teeth,
        };
        for j in 0..JOINTS {
            pc.c[j] =
                Complex64::from_polar(cfg.link.pose_depth * WEIGHT[j], r.random_range(0.0..TAU));
            pc.psi[j] = r.random_range(0.0..TAU) + day.pose_phase[j];
            pc.g[j] =
                Complex64::from_polar(cfg.link.gear_depth * WEIGHT[j], r.random_range(0.0..TAU));
            pc.chi[j] = r.random_range(0.0..TAU);
        }
        pc
    }

    fn eval(&self, q: &[f64; JOINTS]) -> Complex64 {
        let mut p = Complex64::new(0.0, 0.0);
        for j in 0..JOINTS {
            p += self.c[j] * (q[j] + self.psi[j]).cos();
            p += self.g[j] * (self.teeth * q[j] + self.chi[j]).cos();
        }
        p.exp()
    }
}

/// The modal frequency response of the arm's link, normalised to 1 at 19 kHz.
pub fn link_response(cfg: &SimConfig, freq_hz: f64) -> Complex64 {
    let raw = |f: f64| -> Complex64 {
        let mut h = Complex64::new(0.0, 0.0);
        for m in &cfg.link.modes {
            let r = f / m.freq_hz;
            let jb = Complex64::new(0.0, r / m.q);
            h += m.gain * jb / (Complex64::new(1.0 - r * r, 0.0) + jb);
        }
        h * Complex64::from_polar(1.0, -TAU * f * cfg.link.group_delay_s)
    };
    let n = raw(lsw_core::PAPER_CARRIER_HZ).norm();
    if n > 0.0 {
        raw(freq_hz) / n
    } else {
        raw(freq_hz)
    }
}

/// A reflector's amplitude `a` (without the per-trial phase and gain).
pub fn reflector_amplitude(
    cfg: &SimConfig,
    material: &Material,
    echo_factor: f64,
    angle_deg: f64,
    position_m: f64,
) -> f64 {
    cfg.standing_wave.contact_ripple
        * material.leakage
        * echo_factor
        * angle_factor(angle_deg)
        * position_factor(position_m)
}

struct Obstacle {
    a: Complex64,
    track: DistanceTrack,
    damping: f64,
    hardness: f64,
}

/// The streaming signal engine for one [`TrialSpec`].
pub struct Synth {
    cfg: SimConfig,
    fs: f64,
    step: usize,
    total: u64,
    n: u64,
    pos_in_block: usize,
    k_ctrl: u64,
    excitation: Excitation,
    duration_s: f64,
    material: &'static Material,
    detached: bool,
    arm: ArmPlan,
    pose: Option<PoseChannel>,
    day: DayProfile,
    obstacle: Option<Obstacle>,
    self_phase: f64,
    self_gain: f64,
    base: Complex64,
    air: Complex64,
    rng: ChaCha8Rng,
    jitter: [Ou; 2],
    air_ou: Ou,
    contact_ou: Ou,
    contact: f64,
    in_contact: bool,
    burst: f64,
    burst_decay: f64,
    mech: MechFilter,
    // Interpolation state.
    cur: Ctrl,
    h: Complex64,
    dh: Complex64,
    mech_gain: f64,
    dmech: f64,
    gear_amp: [f64; JOINTS],
    dgear: [f64; JOINTS],
    // Phasors.
    carrier: Complex64,
    carrier_rot: Complex64,
    elec: Complex64,
    elec_rot: Complex64,
    elec_amp: f64,
    gear: [Complex64; JOINTS],
    gear_rot: [Complex64; JOINTS],
    floor: f64,
    /// The link response at the last frequency asked for.
    response: (f64, Complex64),
}

impl Synth {
    /// Builds the engine for `spec` with the simulator's `cfg` and `seed`.
    ///
    /// # Errors
    /// Any error of [`SimConfig::validate`] or [`TrialSpec::validate`].
    pub fn new(cfg: &SimConfig, seed: u64, spec: &TrialSpec) -> Result<Self> {
        cfg.validate()?;
        spec.validate(cfg)?;
        let fs = f64::from(cfg.sample_rate);
        let step = ((fs / cfg.control_rate_hz).round() as usize).max(1);
        let dt = step as f64 / fs;
        let total = (spec.duration_s * fs).round() as u64;
        let material = catalogue::material(&spec.material)?;
        let day = DayProfile::new(cfg, seed, spec.day);
        let mut rng = rng_for(seed, streams::TRIAL + spec.trial_index);
        let trial_gain = |rng: &mut ChaCha8Rng| {
            (cfg.standing_wave.trial_gain_spread * rng.sample::<f64, _>(StandardNormal)).exp()
        };
        let obstacle = match &spec.obstacle {
            Some(ObstacleSpec {
                object,
                angle_deg,
                position_m,
                track,
            }) => {
                let o = catalogue::object(object)?;
                let amp =
                    reflector_amplitude(cfg, material, o.echo_factor(), *angle_deg, *position_m)
                        * trial_gain(&mut rng);
                Some(Obstacle {
                    a: Complex64::from_polar(amp, rng.random_range(0.0..TAU)),
                    track: track.clone(),
                    damping: o.contact_damping,
                    hardness: o.hardness,
                })
            }
            None => None,
        };
        let self_phase = rng.random_range(0.0..TAU);
        let self_gain = trial_gain(&mut rng);
        let pose = material.is_robot.then(|| PoseChannel::new(cfg, seed, &day));
        let base = day.coupling * cfg.carrier_amplitude * material.carrier_gain;
        let air = Complex64::from_polar(cfg.air_path_ratio, rng.random_range(0.0..TAU));
        let elec_rot = Complex64::from_polar(1.0, TAU * cfg.noise.electrical_hz / fs);
        let elec = Complex64::from_polar(1.0, rng.random_range(0.0..TAU));
        let elec_amp = if material.is_robot {
            cfg.noise.electrical_amplitude * day.electrical
        } else {
            0.0
        };
        let mut s = Synth {
            cfg: cfg.clone(),
            fs,
            step,
            total,
            n: 0,
            pos_in_block: 0,
            k_ctrl: 0,
            excitation: spec.excitation,
            duration_s: spec.duration_s,
            material,
            detached: matches!(spec.transmitter, Transmitter::Detached { .. }),
            arm: spec.arm.clone(),
            pose,
            day: day.clone(),
            obstacle,
            self_phase,
            self_gain,
            base,
            air,
            rng,
            jitter: [Ou::new(dt, cfg.noise.channel_jitter_time_s); 2],
            air_ou: Ou::new(dt, 0.3),
            contact_ou: Ou::new(dt, cfg.contact.fluctuation_time_s),
            contact: 0.0,
            in_contact: false,
            burst: 0.0,
            burst_decay: (-1.0 / (cfg.contact.burst_decay_s * fs)).exp(),
            mech: MechFilter::new(fs, cfg.noise.mechanical_cutoff_hz),
            cur: Ctrl::default(),
            h: Complex64::new(0.0, 0.0),
            dh: Complex64::new(0.0, 0.0),
            mech_gain: 0.0,
            dmech: 0.0,
            gear_amp: [0.0; JOINTS],
            dgear: [0.0; JOINTS],
            carrier: Complex64::new(1.0, 0.0),
            carrier_rot: Complex64::new(1.0, 0.0),
            elec,
            elec_rot,
            elec_amp,
            gear: [Complex64::new(1.0, 0.0); JOINTS],
            gear_rot: [Complex64::new(1.0, 0.0); JOINTS],
            floor: cfg.noise.floor_rms * day.floor,
            response: (f64::NAN, Complex64::new(0.0, 0.0)),
        };
        s.cur = s.control(0.0);
        Ok(s)
    }

    /// Total number of samples of the recording.
    pub fn len(&self) -> u64 {
        self.total
    }

    /// `true` for a zero-length recording.
    pub fn is_empty(&self) -> bool {
        self.total == 0
    }

    /// Samples produced so far.
    pub fn position(&self) -> u64 {
        self.n
    }

    /// The day's profile.
    pub fn day(&self) -> &DayProfile {
        &self.day
    }

    fn excitation_freq(&self, t: f64) -> f64 {
        match self.excitation {
            Excitation::Tone { freq_hz } => freq_hz,
            Excitation::Sweep { start_hz, end_hz } => {
                start_hz + (end_hz - start_hz) * (t / self.duration_s).clamp(0.0, 1.0)
            }
            Excitation::Off => 0.0,
        }
    }

    /// Computes the slowly varying state at time `t` (advancing the control-rate
    /// random processes; call once per control point, in time order).
    fn control(&mut self, t: f64) -> Ctrl {
        let cfg = &self.cfg;
        let dt = self.step as f64 / self.fs;
        let (q, qd) = self.arm.eval(t);
        let f = self.excitation_freq(t);
        let k = cfg.wavenumber(f);
        let mut link = self.base;
        if let Some(p) = &self.pose {
            if self.response.0 != f {
                self.response = (f, link_response(cfg, f));
            }
            link *= self.response.1 * p.eval(&q);
        }
        // Standing-wave terms.
        let mut g = Complex64::new(0.0, 0.0);
        let mut target_contact = 0.0;
        let mut damping = 0.0;
        if let Some(o) = &self.obstacle {
            let (d, v) = o.track.eval(t);
            let dd = d.max(0.0);
            g += o.a * cfg.standing_wave.decay(dd) * Complex64::from_polar(1.0, 2.0 * k * dd);
            if d <= 0.0 {
                target_contact = 1.0;
                damping = o.damping;
                if !self.in_contact {
                    self.in_contact = true;
                    self.burst = cfg.contact.impact_burst_rms * o.hardness * v.abs().max(0.02);
                }
            } else {
                self.in_contact = false;
            }
        }
        if self.pose.is_some() {
            let sr = self_reflector(&cfg.link, &q);
            let a = reflector_amplitude(
                cfg,
                self.material,
                cfg.link.self_reflectivity,
                sr.angle_deg,
                sr.position_m,
            ) * self.self_gain;
            g += a
                * cfg.standing_wave.decay(sr.distance_m)
                * Complex64::from_polar(1.0, 2.0 * k * sr.distance_m + self.self_phase);
        }
        self.contact += (target_contact - self.contact) * (1.0 - (-dt / cfg.contact.onset_s).exp());
        let fluct = self.contact_ou.step(&mut self.rng);
        let damp = 1.0 - damping.max(0.0) * self.contact * (1.0 + cfg.contact.fluctuation * fluct);
        let j = Complex64::new(
            self.jitter[0].step(&mut self.rng),
            self.jitter[1].step(&mut self.rng),
        ) * cfg.noise.channel_jitter;
        let air_f = 1.0 + cfg.air_path_fluctuation * self.air_ou.step(&mut self.rng);
        let h = match self.excitation {
            Excitation::Off => Complex64::new(0.0, 0.0),
            _ if self.detached => self.base * self.air * air_f,
            _ => link * (1.0 + g) * damp * (1.0 + j) + self.base * self.air,
        };
        let mut c = Ctrl {
            h,
            freq_hz: f,
            ..Ctrl::default()
        };
        if self.pose.is_some() {
            let n = &cfg.noise;
            let speed: f64 = qd.iter().map(|v| v.abs()).sum();
            c.mech = n.mechanical_rms * self.day.mechanical * speed / n.reference_joint_speed_rad_s;
            for jn in 0..JOINTS {
                let s = qd[jn].abs();
                let fz = n.gear_hz_per_rad_s[jn] * s;
                if fz > 20.0 && fz < 0.45 * self.fs {
                    c.gear_hz[jn] = fz;
                    c.gear_amp[jn] = n.gear_line_amplitude * self.day.mechanical * s
                        / n.reference_joint_speed_rad_s;
                }
            }
        }
        c
    }

    fn start_block(&mut self) {
        let t_next = (self.k_ctrl + 1) as f64 * self.step as f64 / self.fs;
        let next = self.control(t_next);
        let inv = 1.0 / self.step as f64;
        self.h = self.cur.h;
        self.dh = (next.h - self.cur.h) * inv;
        self.mech_gain = self.cur.mech;
        self.dmech = (next.mech - self.cur.mech) * inv;
        for j in 0..JOINTS {
            self.gear_amp[j] = self.cur.gear_amp[j];
            self.dgear[j] = (next.gear_amp[j] - self.cur.gear_amp[j]) * inv;
            let f = 0.5 * (self.cur.gear_hz[j] + next.gear_hz[j]);
            self.gear_rot[j] = Complex64::from_polar(1.0, TAU * f / self.fs);
            self.gear[j] /= self.gear[j].norm();
        }
        let f = 0.5 * (self.cur.freq_hz + next.freq_hz);
        self.carrier_rot = Complex64::from_polar(1.0, TAU * f / self.fs);
        self.carrier /= self.carrier.norm();
        self.elec /= self.elec.norm();
        self.cur = next;
        self.k_ctrl += 1;
    }

    /// Fills `out` with the next samples; returns how many were written (fewer than
    /// `out.len()` only at the end of the recording, 0 after it).
    pub fn fill(&mut self, out: &mut [f32]) -> usize {
        let remaining = self.total - self.n;
        let len = (out.len() as u64).min(remaining) as usize;
        let mut i = 0;
        while i < len {
            if self.pos_in_block == 0 {
                self.start_block();
            }
            let run = (self.step - self.pos_in_block).min(len - i);
            self.render(&mut out[i..i + run]);
            self.pos_in_block = (self.pos_in_block + run) % self.step;
            i += run;
        }
        self.n += len as u64;
        len
    }

    fn render(&mut self, out: &mut [f32]) {
        let moving = self.mech_gain > 0.0 || self.dmech != 0.0;
        let gears_on = self
            .gear_amp
            .iter()
            .zip(&self.dgear)
            .any(|(a, d)| *a > 0.0 || *d != 0.0);
        for o in out.iter_mut() {
            self.carrier *= self.carrier_rot;
            let mut s = self.h.re * self.carrier.re - self.h.im * self.carrier.im;
            self.h += self.dh;
            s += self.floor * self.rng.sample::<f64, _>(StandardNormal);
            self.elec *= self.elec_rot;
            s += self.elec_amp * self.elec.re;
            if moving {
                let x: f64 = self.rng.sample(StandardNormal);
                s += self.mech_gain * self.mech.run(x);
                self.mech_gain += self.dmech;
            }
            if gears_on {
                for j in 0..JOINTS {
                    if self.gear_amp[j] > 0.0 || self.dgear[j] != 0.0 {
                        self.gear[j] *= self.gear_rot[j];
                        s += self.gear_amp[j] * self.gear[j].re;
                        self.gear_amp[j] = (self.gear_amp[j] + self.dgear[j]).max(0.0);
                    }
                }
            }
            if self.burst > 1e-7 {
                s += self.burst * self.rng.sample::<f64, _>(StandardNormal);
                self.burst *= self.burst_decay;
            }
            *o = s.clamp(-1.0, 1.0) as f32;
        }
    }
}
