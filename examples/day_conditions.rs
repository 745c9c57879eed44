//! How alike two recording days are, measured on their obstacle-free recordings: the
//! carrier level, and how much the arm's own motion modulates the carrier in the band
//! where an approaching object's fringes live. `docs/results.md` quotes it for the
//! field study's two days.
//!
//! ```text
//! cargo run --release --example day_conditions -- DATASET [DATASET...] [--band LO,HI]
//! ```
//!
//! For every obstacle-free recording of the datasets (manifest entries without an
//! impact), the recording goes through lsw-dsp's envelope extractor (the 18 to 20 kHz
//! band-pass around the manifest's carrier, the streaming analytic signal), the first
//! 0.05 s and the analytic latency are left out, and the envelope and the phase
//! deviation are averaged to 1 kHz (lsw-dsp's boxcar decimator). The relative envelope
//! is the envelope over its mean. Their Welch PSDs (Hann, 256 samples, half overlap)
//! summed over `[LO, HI]` Hz (default 5 to 40 Hz: fringe rates `2v/λ` of hands at 4.5
//! to 36 cm/s at 19 kHz) give each recording's band RMS: an obstacle's standing wave of
//! relative amplitude `a` crossing fringes in that band adds `a/√2` to both.
//!
//! It prints, per dataset, day and arm motion, the number of recordings and the medians
//! of the carrier level (dBFS of `√2 ×` the band-passed RMS), the relative envelope's
//! band RMS, the phase's band RMS (rad), and the band RMS of the recorder floor alone,
//! from the Welch PSD of the raw recording at 96 kHz far from the carrier (the median
//! density over 17 to 18 kHz and 20 to 21 kHz, times the band's width, over the
//! carrier power): what the floor alone would add.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use aurasense_cli::{data, util};
use lsw_dsp::envelope::{self, AnalyticMode, EnvelopeConfig};
use lsw_dsp::spectra::{welch, WelchConfig};

/// The command line.
const USAGE: &str = "usage: day_conditions DATASET [DATASET...] [--band LO,HI]";
/// Seconds left out at the start (the band-pass start-up).
const SKIP_S: f64 = 0.05;
/// Rate the envelope and phase are averaged to, Hz.
const LOW_RATE_HZ: f64 = 1000.0;
/// Welch segment at the low rate, samples.
const SEGMENT: usize = 256;
/// Welch segment of the floor estimate at the recording's rate, samples.
const FLOOR_SEGMENT: usize = 8192;

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("day_conditions: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The measures of one recording.
struct Measures {
    carrier_dbfs: f64,
    envelope_rms: f64,
    phase_rms: f64,
    floor_rms: f64,
}

fn run() -> Result<()> {
    let mut dirs = Vec::new();
    let mut band = (5.0, 40.0);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--help" || a == "-h" {
            println!("{USAGE}");
            return Ok(());
        }
        if a == "--band" {
            let v = args.next().context("--band needs LO,HI")?;
            band = parse_band(&v)?;
        } else if a.starts_with("--") {
            bail!("{USAGE}");
        } else {
            dirs.push(PathBuf::from(a));
        }
    }
    if dirs.is_empty() {
        bail!("{USAGE}");
    }
    println!(
        "| dataset | day | arm | recordings | carrier (dBFS) | envelope {}-{} Hz (relative RMS) | phase {}-{} Hz (rad RMS) | recorder floor in that band (relative RMS) |",
        band.0, band.1, band.0, band.1
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    let every_day = data::every_day();
    for dir in &dirs {
        let recs = data::recordings(std::slice::from_ref(dir), &every_day)?;
        let mut groups: std::collections::BTreeMap<(u32, &str), Vec<Measures>> = Default::default();
        for r in recs.iter().filter(|r| r.meta.impact_time_s.is_none()) {
            let m = measure(r, band).with_context(|| r.meta.id.clone())?;
            groups
                .entry((r.meta.day, r.meta.arm_motion.as_str()))
                .or_default()
                .push(m);
        }
        if groups.is_empty() {
            bail!("{}: no obstacle-free recording", dir.display());
        }
        for ((day, motion), ms) in &groups {
            // a group holds at least the recording that made it
            let med = |f: fn(&Measures) -> f64| {
                util::median(&ms.iter().map(f).collect::<Vec<_>>()).unwrap_or(f64::NAN)
            };
            println!(
                "| {} | {day} | {motion} | {} | {:.2} | {:.2e} | {:.2e} | {:.1e} |",
                data::shown(dir),
                ms.len(),
                med(|m| m.carrier_dbfs),
                med(|m| m.envelope_rms),
                med(|m| m.phase_rms),
                med(|m| m.floor_rms),
            );
        }
    }
    Ok(())
}

fn parse_band(v: &str) -> Result<(f64, f64)> {
    let (lo, hi) = v.split_once(',').context("--band is LO,HI")?;
    let (lo, hi): (f64, f64) = (lo.trim().parse()?, hi.trim().parse()?);
    if !(lo > 0.0 && hi > lo && hi < LOW_RATE_HZ / 2.0) {
        bail!("--band {v}: need 0 < LO < HI < {}", LOW_RATE_HZ / 2.0);
    }
    Ok((lo, hi))
}

/// Band power of `x` (rate `fs`) over `[lo, hi]` Hz from its Welch PSD.
fn band_power(x: &[f32], fs: f64, segment: usize, (lo, hi): (f64, f64)) -> Result<f64> {
    let cfg = WelchConfig {
        sample_rate: fs,
        segment_len: segment,
        overlap: segment / 2,
    };
    let s = welch(x, &cfg)?;
    let df = fs / segment as f64;
    Ok(s.frequencies_hz
        .iter()
        .zip(&s.values)
        .filter(|(f, _)| (lo..=hi).contains(*f))
        .map(|(_, p)| p * df)
        .sum())
}

fn measure(r: &data::Rec, band: (f64, f64)) -> Result<Measures> {
    let x = data::load_nonempty(r, "day_conditions")?;
    let fs = f64::from(r.meta.sample_rate);
    let cfg = EnvelopeConfig {
        sample_rate: fs,
        carrier_hz: r.meta.carrier_hz,
        mode: AnalyticMode::Stream,
        ..EnvelopeConfig::default()
    };
    let e = envelope::extract(&x, &cfg)?;
    let skip = (SKIP_S * fs).round() as usize + e.latency_samples;
    let factor = (fs / LOW_RATE_HZ).round() as usize;
    if e.envelope.len() < skip + factor * SEGMENT {
        bail!("too short: {} samples", x.len());
    }
    let env = envelope::decimate(&e.envelope[skip..], factor)?;
    let phase = envelope::decimate(&e.phase[skip..], factor)?;
    let low = fs / factor as f64;
    let mean = env.iter().map(|&v| f64::from(v)).sum::<f64>() / env.len() as f64;
    if mean <= 0.0 {
        bail!("no carrier");
    }
    let rel: Vec<f32> = env.iter().map(|&v| (f64::from(v) / mean) as f32).collect();
    let band_rms = |v: &[f32]| band_power(v, low, SEGMENT, band).map(f64::sqrt);
    // the floor: the raw recording's density beside the carrier's band
    let raw = &x[skip.min(x.len())..];
    let cfg = WelchConfig {
        sample_rate: fs,
        segment_len: FLOOR_SEGMENT,
        overlap: FLOOR_SEGMENT / 2,
    };
    let s = welch(raw, &cfg)?;
    let fc = r.meta.carrier_hz;
    let mut beside: Vec<f64> = s
        .frequencies_hz
        .iter()
        .zip(&s.values)
        .filter(|(f, _)| {
            let d = (**f - fc).abs();
            (1000.0..=2000.0).contains(&d)
        })
        .map(|(_, p)| *p)
        .collect();
    if beside.is_empty() {
        bail!("no bins beside the carrier");
    }
    beside.sort_by(f64::total_cmp);
    let n0 = beside[beside.len() / 2];
    // band-passed RMS of the carrier: the mean envelope over √2 is its RMS
    let carrier_rms = mean / std::f64::consts::SQRT_2;
    // a floor of one-sided density n0 around a carrier of amplitude A = √2·rms gives
    // its in-phase part the baseband density 2·n0, so the relative envelope (and the
    // phase) n0·B/rms² in a band of width B
    let floor_rms = (n0 * (band.1 - band.0)).sqrt() / carrier_rms;
    Ok(Measures {
        carrier_dbfs: 20.0 * (mean).log10(),
        envelope_rms: band_rms(&rel)?,
        phase_rms: band_rms(&phase)?,
        floor_rms,
    })
}
