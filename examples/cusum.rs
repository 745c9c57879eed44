//! CUSUM change detection on a signal, alarms as JSON.
//!
//! ```text
//! cargo run --release --example cusum -- IN.csv|IN.wav --threshold T --drift D [--ending]
//!     [--sample-rate HZ] [--carrier HZ] [--decimate N]
//! ```
//!
//! A `.csv` input is one value per line (blank lines and lines starting with `#` are
//! skipped) and is monitored as is. A `.wav` input (mono, any rate) first goes through
//! `lsw_dsp::envelope::extract` (band-pass at the carrier, the paper's block analytic
//! signal, `|z|`), optionally decimated, and the envelope is monitored. The JSON on
//! stdout lists each alarm with its sample indices (in the monitored signal) and, when
//! the sample rate is known, times in seconds of the input (for a WAV, the analytic
//! stage's latency is removed). The first `--skip` seconds of a WAV's envelope (default
//! 0.05 s) hold the band-pass and analytic-signal start-up transient and are not
//! monitored; indices count from the first monitored sample.

mod common;

use std::io::Write as _;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use common::value;
use lsw_dsp::cusum::{cusum, CusumConfig};
use lsw_dsp::envelope::decimate;
use serde_json::json;

const USAGE: &str = "\
usage: cusum IN.csv|IN.wav --threshold T --drift D [options]

Runs the two-sided CUSUM (detecta's detect_cusum) and prints the alarms as JSON.
A CSV holds one value per line; a WAV (mono) is reduced to its carrier envelope first.

options:
  --threshold T      alarm threshold, in the signal's units (required, >= 0)
  --drift D          drift subtracted per sample, in the signal's units (required, >= 0)
  --ending           also estimate each change's end and amplitude
  --sample-rate HZ   sample rate of a CSV, to report times in seconds
  --carrier HZ       WAV only: carrier frequency in Hz (default 19000)
  --decimate N       WAV only: average the envelope over N samples first (default 1)
  --skip S           WAV only: leave out the first S seconds of the envelope, the
                     filters' start-up transient (default 0.05)
  -h, --help         this text";

struct Args {
    input: String,
    cusum: CusumConfig,
    sample_rate: Option<f64>,
    carrier_hz: f64,
    decimate: usize,
    skip_s: f64,
}

/// `Ok(None)` means `--help` was asked for.
fn parse(args: impl Iterator<Item = String>) -> Result<Option<Args>> {
    let mut threshold = None;
    let mut drift = None;
    let mut ending = false;
    let mut sample_rate = None;
    let mut carrier_hz = lsw_core::PAPER_CARRIER_HZ;
    let mut decimate = 1usize;
    let mut skip_s = 0.05f64;
    let mut positional = Vec::new();
    let mut it = args;
    while let Some(a) = it.next() {
        match a.as_str() {
            "-h" | "--help" => return Ok(None),
            "--threshold" => threshold = Some(value::<f64>(&a, it.next())?),
            "--drift" => drift = Some(value::<f64>(&a, it.next())?),
            "--ending" => ending = true,
            "--sample-rate" => sample_rate = Some(value::<f64>(&a, it.next())?),
            "--carrier" => carrier_hz = value(&a, it.next())?,
            "--decimate" => decimate = value(&a, it.next())?,
            "--skip" => skip_s = value(&a, it.next())?,
            s if s.starts_with('-') && s.len() > 1 => bail!("unknown option {s}"),
            _ => positional.push(a),
        }
    }
    let input = match positional.as_slice() {
        [one] => one.clone(),
        [] => bail!("missing input file"),
        _ => bail!("expected one input file, got {}", positional.len()),
    };
    let threshold = threshold.context("--threshold is required")?;
    let drift = drift.context("--drift is required")?;
    let cusum = CusumConfig {
        threshold,
        drift,
        ending,
    };
    cusum.validate()?;
    if decimate == 0 {
        bail!("--decimate must be at least 1");
    }
    if !(skip_s.is_finite() && skip_s >= 0.0) {
        bail!("--skip must be a non-negative number of seconds, got {skip_s}");
    }
    Ok(Some(Args {
        input,
        cusum,
        sample_rate,
        carrier_hz,
        decimate,
        skip_s,
    }))
}

fn read_csv(path: &str) -> Result<Vec<f64>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {path}"))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let v: f64 = line
            .parse()
            .map_err(|e| anyhow::anyhow!("{path}:{}: {line:?} is not a number: {e}", i + 1))?;
        if !v.is_finite() {
            bail!("{path}:{}: value {v} is not finite", i + 1);
        }
        out.push(v);
    }
    Ok(out)
}

fn run(args: Args) -> Result<()> {
    let lower = args.input.to_ascii_lowercase();
    // (signal, seconds per monitored sample, seconds to subtract from i·dt, source)
    let (signal, dt, offset_s, source) = if lower.ends_with(".wav") {
        let (samples, rate) = common::read_wav(&args.input)?;
        let env = common::carrier_envelope(&samples, rate, args.carrier_hz)?;
        let monitored = decimate(&env.envelope, args.decimate).context("decimation")?;
        let fs = f64::from(rate);
        let dt = args.decimate as f64 / fs;
        let skip = ((args.skip_s / dt).ceil() as usize).min(monitored.len());
        (
            monitored[skip..]
                .iter()
                .map(|&v| f64::from(v))
                .collect::<Vec<f64>>(),
            Some(dt),
            env.latency_samples as f64 / fs - skip as f64 * dt,
            json!({
                "kind": "wav", "sample_rate": rate, "samples": samples.len(),
                "carrier_hz": args.carrier_hz, "decimate": args.decimate,
                "latency_samples": env.latency_samples, "skipped_envelope_samples": skip,
            }),
        )
    } else if lower.ends_with(".csv") || lower.ends_with(".txt") {
        let x = read_csv(&args.input)?;
        if let Some(fs) = args.sample_rate {
            if !(fs.is_finite() && fs > 0.0) {
                bail!("--sample-rate must be positive, got {fs}");
            }
        }
        let n = x.len();
        (
            x,
            args.sample_rate.map(|fs| 1.0 / fs),
            0.0,
            json!({ "kind": "csv", "samples": n, "sample_rate": args.sample_rate }),
        )
    } else {
        bail!("{}: expected a .csv or .wav file", args.input);
    };
    let result = cusum(&signal, &args.cusum).context("CUSUM")?;
    let time = |i: usize| dt.map(|dt| i as f64 * dt - offset_s);
    let alarms: Vec<_> = result
        .alarms
        .iter()
        .map(|a| {
            json!({
                "alarm": a.alarm, "start": a.start, "end": a.end,
                "amplitude": a.amplitude, "direction": a.direction,
                "alarm_s": time(a.alarm), "start_s": time(a.start),
                "end_s": a.end.and_then(time),
            })
        })
        .collect();
    let out = json!({
        "input": args.input,
        "source": source,
        "monitored_samples": signal.len(),
        "config": args.cusum,
        "alarms": alarms,
    });
    let mut stdout = std::io::stdout().lock();
    writeln!(stdout, "{}", serde_json::to_string_pretty(&out)?).context("writing stdout")?;
    Ok(())
}

fn main() -> ExitCode {
    common::exit_code(USAGE, parse(std::env::args().skip(1)), run, common::causes)
}
