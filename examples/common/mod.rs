//! Pieces the command-line examples share: reading option values, the WAV front end
//! (read a mono file, take its carrier envelope) and the exit-code convention
//! (0 success or `--help`, 1 a failed run, 2 a bad command line).
//!
//! Each example includes this file with `mod common;`; Cargo does not build
//! `examples/common/` as an example of its own (it has no `main.rs`).

#![allow(dead_code)]

use std::fmt::Display;
use std::process::ExitCode;
use std::str::FromStr;

use anyhow::{Context, Result};
use lsw_dsp::envelope::{extract, Envelope, EnvelopeConfig};

/// The value following `flag` on the command line.
///
/// # Errors
/// `"{flag} needs a value"` when there is none.
pub fn next_value(flag: &str, v: Option<String>) -> Result<String> {
    v.with_context(|| format!("{flag} needs a value"))
}

/// The value following `flag`, parsed as a `T`.
///
/// # Errors
/// `"{flag} needs a value"` when there is none, `"{flag} {v}: {parse error}"` when it
/// does not parse.
pub fn value<T: FromStr>(flag: &str, v: Option<String>) -> Result<T>
where
    T::Err: Display,
{
    let v = next_value(flag, v)?;
    v.parse::<T>()
        .map_err(|e| anyhow::anyhow!("{flag} {v}: {e}"))
}

/// The value following `flag`, parsed as a `T`, the parse error kept as the cause.
///
/// # Errors
/// `"{flag} needs a value"` when there is none; `"{flag} {v}: {what}"` caused by the
/// parse error when it does not parse.
pub fn value_or<T: FromStr>(flag: &str, v: Option<String>, what: &str) -> Result<T>
where
    T::Err: std::error::Error + Send + Sync + 'static,
{
    let v = next_value(flag, v)?;
    v.parse::<T>()
        .with_context(|| format!("{flag} {v}: {what}"))
}

/// A mono WAV file of any rate: its samples and its sample rate in Hz.
///
/// # Errors
/// `"reading {path}"` caused by the reader's error.
pub fn read_wav(path: &str) -> Result<(Vec<f32>, u32)> {
    lsw_hw::wav::read_mono_with_rate(path).with_context(|| format!("reading {path}"))
}

/// The carrier envelope of `samples` (sampled at `rate` Hz) by
/// [`lsw_dsp::envelope::extract`] with the default design around `carrier_hz`.
///
/// # Errors
/// `"envelope extraction"` caused by the extractor's error.
pub fn carrier_envelope(samples: &[f32], rate: u32, carrier_hz: f64) -> Result<Envelope> {
    let cfg = EnvelopeConfig {
        sample_rate: f64::from(rate),
        carrier_hz,
        ..EnvelopeConfig::default()
    };
    extract(samples, &cfg).context("envelope extraction")
}

/// An error with all its causes, `{e:#}`.
pub fn causes(e: &anyhow::Error) -> String {
    format!("{e:#}")
}

/// The examples' `main`: `parsed` is `Ok(None)` for `--help` (prints `usage`, exit 0);
/// a parse error prints `error: {e:#}` and `usage` to stderr (exit 2); otherwise `run`
/// is run and its error printed as `error: {report(e)}` (exit 1).
pub fn exit_code<A>(
    usage: &str,
    parsed: Result<Option<A>>,
    run: impl FnOnce(A) -> Result<()>,
    report: impl Fn(&anyhow::Error) -> String,
) -> ExitCode {
    match parsed {
        Ok(None) => {
            println!("{usage}");
            ExitCode::SUCCESS
        }
        Ok(Some(args)) => match run(args) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {}", report(&e));
                ExitCode::FAILURE
            }
        },
        Err(e) => {
            eprintln!("error: {e:#}\n\n{usage}");
            ExitCode::from(2)
        }
    }
}
