//! Scalogram of a recording's carrier envelope as a PNG heat map.
//!
//! ```text
//! cargo run --release --example scalogram -- IN.wav OUT.png [--carrier HZ] [--rate HZ]
//!     [--f-min HZ] [--f-max HZ] [--rows N] [--range DB] [--norm amplitude|pywt]
//! ```
//!
//! The mono WAV goes through `lsw_dsp::envelope::extract` (band-pass at the carrier,
//! the paper's block analytic signal, `|z|`), is decimated (boxcar mean) to about
//! `--rate` samples per second (default 2000), has its mean removed, and its magnitude
//! scalogram (`lsw_dsp::scalogram`, complex Morlet `cmor1.5-1.0`) is drawn: time left
//! to right, frequency bottom (f-min) to top (f-max) on a log axis, colour = magnitude
//! in dB below the image's maximum over `--range` dB (dark blue to yellow). No text is
//! drawn (so no system font is needed); a one-line JSON summary goes to stdout.

mod common;

use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use common::value;
use lsw_dsp::envelope::decimate;
use lsw_dsp::scalogram::{Normalisation, Scalogram, ScalogramConfig};
use plotters::prelude::*;
use serde_json::json;

const USAGE: &str = "\
usage: scalogram IN.wav OUT.png [options]

Envelope -> decimate -> Morlet scalogram -> PNG heat map (time across, log frequency up).

options:
  --carrier HZ     carrier frequency in Hz (default 19000)
  --rate HZ        envelope rate after decimation, approximately (default 2000)
  --f-min HZ       lowest frequency (default 1)
  --f-max HZ       highest frequency (default 500, at most half the envelope rate)
  --rows N         number of frequencies (default 96)
  --range DB       colour range below the maximum in dB (default 40)
  --norm NORM      amplitude (a tone of amplitude A reads A on every row, default) or
                   pywt (pywt.cwt's scaling, sqrt(scale) growth to low frequencies)
  --width PX       image width in pixels (default: min(samples, 1600))
  -h, --help       this text";

struct Args {
    input: String,
    output: String,
    carrier_hz: f64,
    rate: f64,
    f_min: f64,
    f_max: f64,
    rows: usize,
    range_db: f64,
    norm: Normalisation,
    width: Option<u32>,
}

/// `Ok(None)` means `--help` was asked for.
fn parse(args: impl Iterator<Item = String>) -> Result<Option<Args>> {
    let mut a = Args {
        input: String::new(),
        output: String::new(),
        carrier_hz: lsw_core::PAPER_CARRIER_HZ,
        rate: 2000.0,
        f_min: 1.0,
        f_max: 500.0,
        rows: 96,
        range_db: 40.0,
        norm: Normalisation::Amplitude,
        width: None,
    };
    let mut positional = Vec::new();
    let mut it = args;
    while let Some(s) = it.next() {
        match s.as_str() {
            "-h" | "--help" => return Ok(None),
            "--carrier" => a.carrier_hz = value(&s, it.next())?,
            "--rate" => a.rate = value(&s, it.next())?,
            "--f-min" => a.f_min = value(&s, it.next())?,
            "--f-max" => a.f_max = value(&s, it.next())?,
            "--rows" => a.rows = value(&s, it.next())?,
            "--range" => a.range_db = value(&s, it.next())?,
            "--width" => a.width = Some(value(&s, it.next())?),
            "--norm" => {
                a.norm = match it.next().as_deref() {
                    Some("amplitude") => Normalisation::Amplitude,
                    Some("pywt") => Normalisation::Pywt { precision: 12 },
                    Some(o) => bail!("--norm must be amplitude or pywt, not {o:?}"),
                    None => bail!("--norm needs a value (amplitude or pywt)"),
                }
            }
            o if o.starts_with('-') && o.len() > 1 => bail!("unknown option {o}"),
            _ => positional.push(s),
        }
    }
    match positional.as_slice() {
        [i, o] => {
            a.input = i.clone();
            a.output = o.clone();
        }
        _ => bail!(
            "expected IN.wav OUT.png, got {} arguments",
            positional.len()
        ),
    }
    if !(a.rate.is_finite() && a.rate > 0.0) {
        bail!("--rate must be positive, got {}", a.rate);
    }
    if !(a.range_db.is_finite() && a.range_db > 0.0) {
        bail!("--range must be positive, got {}", a.range_db);
    }
    if a.width == Some(0) {
        bail!("--width must be at least 1");
    }
    Ok(Some(a))
}

/// A perceptual dark-blue -> green -> yellow map (viridis control points), `t` in [0, 1].
fn colour(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

fn run(a: Args) -> Result<()> {
    if !a.input.to_ascii_lowercase().ends_with(".wav") {
        bail!("{}: expected a .wav file", a.input);
    }
    aurasense_cli::util::check_not_input(
        "OUT.png",
        a.output.as_ref(),
        &[("IN.wav", a.input.as_ref())],
    )?;
    let (samples, rate) = common::read_wav(&a.input)?;
    let fs = f64::from(rate);
    let env = common::carrier_envelope(&samples, rate, a.carrier_hz)?;
    let factor = ((fs / a.rate).round() as usize).max(1);
    let mut x = decimate(&env.envelope, factor).context("decimation")?;
    let fs_env = fs / factor as f64;
    if x.len() < 2 {
        bail!(
            "{}: too short ({} samples) for a scalogram",
            a.input,
            samples.len()
        );
    }
    let mean = x.iter().map(|&v| f64::from(v)).sum::<f64>() / x.len() as f64;
    x.iter_mut().for_each(|v| *v -= mean as f32);

    let cfg = ScalogramConfig {
        sample_rate: fs_env,
        f_min: a.f_min,
        f_max: a.f_max.min(fs_env / 2.0),
        n_freqs: a.rows,
        normalisation: a.norm,
        ..ScalogramConfig::default()
    };
    let t0 = Instant::now();
    let mut cwt = Scalogram::new(&cfg, x.len()).context("scalogram configuration")?;
    let planned = t0.elapsed();
    let mut s = cwt.make_output();
    cwt.process(&x, &mut s).context("scalogram")?;
    let computed = t0.elapsed() - planned;

    // Pixel columns: max over each group of samples; pixel rows: frequencies.
    let (rows, cols) = s.shape();
    let width = a.width.unwrap_or_else(|| cols.min(1600) as u32) as usize;
    let row_px = (480 / rows).max(1);
    let height = rows * row_px;
    let peak = s.as_slice().iter().fold(0.0f32, |m, &v| m.max(v));
    if peak <= 0.0 {
        bail!("the envelope is constant: the scalogram is zero everywhere");
    }
    // atomically: drawn to a temporary sibling, renamed over OUT.png when complete
    aurasense_cli::util::write_file_atomic(a.output.as_ref(), |tmp| {
        let root = BitMapBackend::new(tmp, (width as u32, height as u32)).into_drawing_area();
        for px in 0..width {
            let c0 = px * cols / width;
            let c1 = ((px + 1) * cols / width).max(c0 + 1).min(cols);
            for r in 0..rows {
                let v = s.row(r)[c0..c1].iter().fold(0.0f32, |m, &v| m.max(v));
                let db = 20.0 * (f64::from(v) / f64::from(peak)).max(1e-12).log10();
                let c = colour(1.0 + db / a.range_db);
                let y0 = (rows - 1 - r) * row_px; // low frequencies at the bottom
                for dy in 0..row_px {
                    root.draw_pixel((px as i32, (y0 + dy) as i32), &c)
                        .map_err(|e| anyhow::anyhow!("drawing: {e}"))?;
                }
            }
        }
        root.present()
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", a.output))?;
        Ok(())
    })?;
    let summary = json!({
        "input": a.input, "output": a.output, "sample_rate": rate,
        "samples": samples.len(), "decimate": factor, "envelope_rate": fs_env,
        "rows": rows, "cols": cols, "f_min": cfg.f_min, "f_max": cfg.f_max,
        "fft_len": cwt.fft_len(), "image": [width, height],
        "plan_ms": planned.as_secs_f64() * 1e3, "scalogram_ms": computed.as_secs_f64() * 1e3,
    });
    println!("{summary}");
    Ok(())
}

fn main() -> ExitCode {
    common::exit_code(USAGE, parse(std::env::args().skip(1)), run, common::causes)
}
