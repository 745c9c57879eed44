//! The field study's wave amplitude (`study::wave_at_datapoint_end`, the bins of the
//! "approaches by their standing wave" table) against the physics it claims to give:
//! on a noise-free still arm the analytic signal relative to its obstacle-free start is
//! `z(t) / z0 = (1 + c + G(t)) / (1 + c + G0)` (c the own link's constant term), so
//! `|z(t) / z0 - 1|` measures `|G(t)|` itself, whatever the fringe's phase. Over the 24
//! objects of seed 3 the measured / predicted ratio is 0.97 to 1.04.
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../examples/study/mod.rs"]
mod study;

use std::path::PathBuf;

/// Every noise source off and no per-trial gain: what is left is the link, the own
/// link's constant term and the obstacle's standing wave.
const QUIET: &str = "
[noise]
floor_rms = 0.0
electrical_amplitude = 0.0
mechanical_rms = 0.0
gear_line_amplitude = 0.0
channel_jitter = 0.0

[standing_wave]
trial_gain_spread = 0.0
";

#[test]
fn the_wave_at_the_datapoint_end_is_the_measured_ripple_of_a_quiet_recording() {
    let root = std::env::temp_dir().join(format!("aurasense-wave-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let config = root.join("quiet.toml");
    std::fs::write(&config, QUIET).unwrap();
    let data = root.join("data");
    let mut args: Vec<String> = "simulate --scenario field-static-arm --seed 3 --trials 1 \
        --days 1 --negatives 0 --no-progress"
        .split_whitespace()
        .map(String::from)
        .collect();
    for (flag, path) in [("--config", &config), ("--out", &data)] {
        args.extend([flag.to_string(), path.to_string_lossy().into_owned()]);
    }
    study::aurasense(&args).unwrap();
    let recs = aurasense_cli::data::recordings(&[PathBuf::from(&data)], &[1]).unwrap();
    assert_eq!(recs.len(), 24, "one approach per object");
    let cfg = aurasense_cli::data::sim_config(&data).unwrap().unwrap();
    let fe = lsw_dsp::frontend::FrontEndConfig::default();
    let mut ratios = Vec::new();
    for rec in &recs {
        let (wave, d, fringes) = study::wave_at_datapoint_end(rec, &cfg).unwrap();
        assert!(
            d > 0.0 && fringes > 0.0,
            "{}: {d} m, {fringes}",
            rec.meta.id
        );
        let mut wav = hound::WavReader::open(&rec.wav).unwrap();
        let x: Vec<f32> = wav.samples::<f32>().map(Result::unwrap).collect();
        let z = lsw_dsp::frontend::FrontEnd::analytic(&fe, &x).unwrap();
        let fs = f64::from(rec.meta.sample_rate);
        // output k describes input k + warm-up; the carrier taken off, at baseband
        let at = |t: f64| (t * fs).round() as usize - fe.warmup_samples();
        let base = |k: usize| {
            let t = (k + fe.warmup_samples()) as f64 / fs;
            let w =
                num_complex::Complex64::from_polar(1.0, -std::f64::consts::TAU * fe.carrier_hz * t);
            num_complex::Complex64::new(f64::from(z[k].re), f64::from(z[k].im)) * w
        };
        // the obstacle far away (tens of cm): its wave there is under 1 % of the one
        // at the end of the datapoint
        let z0 = (at(0.05)..at(0.15))
            .map(base)
            .sum::<num_complex::Complex64>()
            / (at(0.15) - at(0.05)) as f64;
        let t_end = rec.meta.impact_time_s.unwrap() - 0.2;
        let measured = (base(at(t_end)) / z0 - 1.0).norm();
        ratios.push((measured / wave, rec.meta.id.clone()));
    }
    for (r, id) in &ratios {
        assert!((0.9..1.1).contains(r), "{id}: measured / predicted = {r}");
    }
    std::fs::remove_dir_all(&root).unwrap();
}
