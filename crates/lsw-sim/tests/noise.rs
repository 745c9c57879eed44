//! Robot noise and the link's frequency response, measured with lsw-dsp's spectra.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lsw_dsp::spectra::{
    select_carrier, transfer_function, welch, Spectrum, WelchConfig, DEFAULT_CARRIER_BAND,
};
use lsw_sim::{scenario_trials, Scenario, ScenarioOptions, SimConfig, SimRecording, Simulator};

fn one(
    scenario: Scenario,
    seed: u64,
    duration_s: f64,
) -> (Simulator, lsw_sim::TrialSpec, SimRecording) {
    let cfg = SimConfig::default();
    let opt = ScenarioOptions {
        duration_s: Some(duration_s),
        ..ScenarioOptions::default()
    };
    let spec = scenario_trials(&cfg, scenario, seed, &opt)
        .unwrap()
        .remove(0);
    let sim = Simulator::new(cfg, seed).unwrap();
    let rec = sim.simulate_recording(&spec).unwrap();
    (sim, spec, rec)
}

fn psd(x: &[f32]) -> Spectrum {
    welch(x, &WelchConfig::default()).unwrap()
}

/// Mean PSD over `[f0, f1]`.
fn band(s: &Spectrum, f0: f64, f1: f64) -> f64 {
    let v: Vec<f64> = s
        .frequencies_hz
        .iter()
        .zip(&s.values)
        .filter(|(f, _)| **f >= f0 && **f <= f1)
        .map(|(_, v)| *v)
        .collect();
    v.iter().sum::<f64>() / v.len() as f64
}

fn db(x: f64) -> f64 {
    10.0 * x.log10()
}

#[test]
fn mechanical_noise_only_while_moving_and_the_30_khz_line_always() {
    let (_, _, rec) = one(Scenario::ArmNoise, 5, 6.0);
    let fs = 96_000usize;
    let joint = &rec.track.joint_speed_rad_s;
    let rate = rec.track.time_s.len() as f64 / rec.meta.duration_s;
    // Still: the first second (the arm holds); moving: 0.5 s windows where the joints
    // move fast throughout.
    let still = &rec.samples[fs / 10..9 * fs / 10];
    let mut moving_start = None;
    for i in (0..joint.len()).rev() {
        let t = i as f64 / rate;
        if !(1.2..=4.0).contains(&t) {
            continue;
        }
        let j1 = (i + (0.5 * rate) as usize).min(joint.len() - 1);
        if joint[i..=j1].iter().all(|v| *v > 0.3) {
            moving_start = Some(t);
        }
    }
    let t0 = moving_start.expect("a 0.5 s stretch of motion");
    let a = (t0 * fs as f64) as usize;
    let moving = &rec.samples[a..a + fs / 2];
    let (ps, pm) = (psd(still), psd(moving));
    let floor_s = band(&ps, 40_000.0, 46_000.0);
    let floor_m = band(&pm, 40_000.0, 46_000.0);
    let mech_s = band(&ps, 500.0, 15_000.0);
    let mech_m = band(&pm, 500.0, 15_000.0);
    let line = |s: &Spectrum| band(s, 29_950.0, 30_050.0) / band(s, 27_000.0, 28_000.0);
    println!(
        "below 15 kHz above floor: still {:.1} dB, moving {:.1} dB; 30 kHz line above neighbours: still {:.1} dB, moving {:.1} dB",
        db(mech_s / floor_s),
        db(mech_m / floor_m),
        db(line(&ps)),
        db(line(&pm))
    );
    assert!(
        db(mech_m / floor_m) >= 20.0,
        "moving: mechanical band only {} dB above the floor",
        db(mech_m / floor_m)
    );
    assert!(
        db(mech_s / floor_s) < 3.0,
        "still: {} dB above the floor below 15 kHz",
        db(mech_s / floor_s)
    );
    assert!(
        db(line(&ps)) > 20.0 && db(line(&pm)) > 20.0,
        "30 kHz line missing"
    );
    // Mostly below 15 kHz: the band 15-25 kHz stays far below it while moving.
    assert!(band(&pm, 16_000.0, 25_000.0) < mech_m / 100.0);
}

#[test]
fn sweep_and_arm_noise_select_a_carrier_at_18_to_19_khz() {
    let (sim, spec, sweep) = one(Scenario::Sweep, 9, 4.0);
    let x = sim.excitation(&spec).unwrap();
    let cfg = WelchConfig::default();
    let h = transfer_function(&x, &sweep.samples, &cfg).unwrap();
    let (_, _, noise) = one(Scenario::ArmNoise, 9, 4.0);
    let n = psd(&noise.samples);
    for band in [DEFAULT_CARRIER_BAND, (500.0, 47_000.0)] {
        let choice = select_carrier(&h.gain(), &n, band).unwrap();
        println!(
            "band {band:?}: carrier {:.0} Hz, {:.1} dB",
            choice.frequency_hz, choice.response_to_noise_db
        );
        assert!(
            (18_000.0..=19_000.0).contains(&choice.frequency_hz),
            "selected {} Hz in {band:?}",
            choice.frequency_hz
        );
    }
}
