//! Envelope and phase of a recording.
//!
//! ```text
//! cargo run --release --example envelope -- IN.wav OUT.csv [--carrier HZ] [--bandwidth HZ]
//!     [--order N] [--block L] [--mode block|stream] [--no-bandpass] [--sample-rate HZ]
//! ```
//!
//! Reads a mono WAV (its rate must equal `--sample-rate`, default 96 000 Hz), runs
//! `lsw_dsp::envelope::EnvelopeExtractor` over it and writes `time_s,envelope,phase`, one
//! row per input sample. `time_s` is the time of the input sample the row describes: the
//! analytic stage's latency is removed (so the last `latency` samples have no row); the
//! band-pass group delay (0.415 ms for the default design) is not. `phase` is the
//! unwrapped phase deviation from the nominal carrier in radians.

mod common;

use std::fmt::Write as _;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use common::value;
use lsw_dsp::envelope::{AnalyticMode, EnvelopeConfig, EnvelopeExtractor};

const USAGE: &str = "\
usage: envelope IN.wav OUT.csv [options]

Computes the carrier envelope and phase deviation of a mono WAV recording and writes
`time_s,envelope,phase` per sample as CSV.

options:
  --carrier HZ       carrier / band-pass centre in Hz (default 19000)
  --bandwidth HZ     band-pass bandwidth in Hz (default 2000)
  --order N          Butterworth prototype order (default 4)
  --block L          analytic-signal block length in samples (default 300, block mode)
  --mode MODE        block (the paper's per-block FFT Hilbert) or stream (FIR Hilbert,
                     no block edges); default block
  --no-bandpass      skip the band-pass
  --sample-rate HZ   required sample rate of the file (default 96000)
  -h, --help         this text";

struct Args {
    input: String,
    output: String,
    config: EnvelopeConfig,
    sample_rate: u32,
}

/// `Ok(None)` means `--help` was asked for.
fn parse(args: impl Iterator<Item = String>) -> Result<Option<Args>> {
    let mut cfg = EnvelopeConfig::default();
    let mut block = 300usize;
    let mut stream = false;
    let mut sample_rate = 96_000u32;
    let mut positional = Vec::new();
    let mut it = args;
    while let Some(a) = it.next() {
        match a.as_str() {
            "-h" | "--help" => return Ok(None),
            "--carrier" => cfg.carrier_hz = value(&a, it.next())?,
            "--bandwidth" => cfg.bandwidth_hz = value(&a, it.next())?,
            "--order" => cfg.order = value(&a, it.next())?,
            "--block" => block = value(&a, it.next())?,
            "--sample-rate" => sample_rate = value(&a, it.next())?,
            "--no-bandpass" => cfg.bandpass = false,
            "--mode" => match it.next().as_deref() {
                Some("block") => stream = false,
                Some("stream") => stream = true,
                Some(other) => bail!("--mode must be block or stream, not {other:?}"),
                None => bail!("--mode needs a value (block or stream)"),
            },
            s if s.starts_with('-') => bail!("unknown option {s}"),
            _ => positional.push(a),
        }
    }
    if positional.len() != 2 {
        bail!(
            "expected IN.wav and OUT.csv, got {} positional argument(s)",
            positional.len()
        );
    }
    cfg.mode = if stream {
        AnalyticMode::Stream
    } else {
        AnalyticMode::Block { len: block }
    };
    cfg.sample_rate = f64::from(sample_rate);
    let output = positional.pop().unwrap_or_default();
    let input = positional.pop().unwrap_or_default();
    Ok(Some(Args {
        input,
        output,
        config: cfg,
        sample_rate,
    }))
}

fn run(args: Args) -> Result<()> {
    // writing over the recording would destroy it
    aurasense_cli::util::check_not_input(
        "OUT.csv",
        args.output.as_ref(),
        &[("IN.wav", args.input.as_ref())],
    )?;
    let mut ex = EnvelopeExtractor::new(&args.config).context("invalid configuration")?;
    let x = lsw_hw::wav::read_mono(&args.input, Some(args.sample_rate))
        .with_context(|| format!("reading {}", args.input))?;
    let mut env = vec![0.0f32; x.len()];
    let mut phase = vec![0.0f32; x.len()];
    ex.process(&x, &mut env, &mut phase)
        .with_context(|| format!("processing {}", args.input))?;
    let latency = ex.latency_samples();
    let fs = args.config.sample_rate;
    let mut csv = String::with_capacity(40 * x.len());
    csv.push_str("time_s,envelope,phase\n");
    for (k, (e, p)) in env.iter().zip(&phase).enumerate().skip(latency) {
        let t = (k - latency) as f64 / fs;
        writeln!(csv, "{t:.8},{e:.7e},{p:.6}")?;
    }
    if let Some(dir) = std::path::Path::new(&args.output).parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
    }
    // atomically: a temporary sibling, renamed over OUT.csv only when complete
    aurasense_cli::util::write_atomic(args.output.as_ref(), |w| {
        w.write_all(csv.as_bytes())?;
        Ok(())
    })
    .with_context(|| format!("writing {}", args.output))?;
    let tail = &env[latency.min(env.len())..];
    let (lo, hi) = tail
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    eprintln!(
        "{}: {} samples ({:.3} s) -> {}: {} rows; mode {:?}, band-pass {}, analytic latency {} samples, band-pass group delay {:.2} samples; envelope range {lo:.5}..{hi:.5}",
        args.input,
        x.len(),
        x.len() as f64 / fs,
        args.output,
        tail.len(),
        args.config.mode,
        if args.config.bandpass { "on" } else { "off" },
        latency,
        ex.group_delay_samples(),
    );
    Ok(())
}

/// The error and its causes, skipping a cause whose text the previous one already shows.
fn chain(e: &anyhow::Error) -> String {
    let mut out = String::new();
    let mut prev = String::new();
    for cause in e.chain() {
        let msg = cause.to_string();
        if !prev.contains(&msg) {
            if !out.is_empty() {
                out.push_str(": ");
            }
            out.push_str(&msg);
        }
        prev = msg;
    }
    out
}

fn main() -> ExitCode {
    common::exit_code(USAGE, parse(std::env::args().skip(1)), run, chain)
}
