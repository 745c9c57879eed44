//! # aurasense-cli
//!
//! The AuraSense command line (`aurasense`, see `docs/cli.md`), also usable as a
//! library: [`Cli`] parses a command line, [`execute`] runs it, and the subcommands'
//! building blocks (for example [`cmd::eval::evaluate`]) serve the workspace's
//! examples.
//!
//! ```
//! use aurasense_cli::{Cli, Command};
//! use clap::Parser;
//! let cli = Cli::try_parse_from(["aurasense", "bench", "--preset", "fast", "--json"])?;
//! assert!(matches!(cli.command, Command::Bench(_)));
//! // a bad command line is clap's error, never a panic
//! assert!(Cli::try_parse_from(["aurasense", "bench", "--threads", "many"]).is_err());
//! # Ok::<(), clap::Error>(())
//! ```
//!
//! Every subcommand prints its options with `--help`. Exit codes: 0 success, 1 a failed
//! run (bad input file, unreadable model, ...), 2 a bad command line (clap's own).
//! Errors are one line on stderr, `error: <what> (<cause>: <cause>...)`.

pub mod cmd;
pub mod data;
pub mod util;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// AuraSense: whole-surface proximity sensing for robot arms with a leaky surface wave.
#[derive(Debug, Parser)]
#[command(name = "aurasense", version, about, long_about = None)]
pub struct Cli {
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Write a simulated dataset (WAVs, manifest, tracks) for one scenario.
    Simulate(cmd::simulate::Args),
    /// Carrier level, SNR, CUSUM alarms and plots of one recording.
    Analyze(cmd::analyze::Args),
    /// Choose the carrier from a sweep and a noise recording.
    Calibrate(cmd::calibrate::Args),
    /// Train the CNN (or, with `--classifier svm`, the static-arm SVM) on datasets;
    /// writes a model folder.
    Train(cmd::train::Args),
    /// Evaluate a model on datasets with the paper's protocol (Table I / II).
    Eval(cmd::eval::Args),
    /// Score every 0.01 s window of a recording (CSV).
    Score(cmd::score::Args),
    /// Stop and clear events of a recording as JSON lines.
    Detect(cmd::detect::Args),
    /// Run the live pipeline on the simulator, a WAV file or a device.
    Run(cmd::run::Args),
    /// Record the simulator, a WAV file or a device into a WAV file (safe to stop with
    /// Ctrl-C).
    Record(cmd::record::Args),
    /// Time the CNN forward pass on this machine.
    Bench(cmd::bench::Args),
    /// Calibrate a model's int8 path on recordings (writes its int8.json).
    Quantize(cmd::quantize::Args),
    /// Choose a trained model's detector threshold again on its validation recordings
    /// (the knee, or the lowest with a given TNR), without training.
    Threshold(cmd::threshold::Args),
}

/// Runs one parsed subcommand.
///
/// # Errors
/// Whatever the subcommand reports.
pub fn execute(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Simulate(a) => cmd::simulate::run(a),
        Command::Analyze(a) => cmd::analyze::run(a),
        Command::Calibrate(a) => cmd::calibrate::run(a),
        Command::Train(a) => cmd::train::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Score(a) => cmd::score::run(a),
        Command::Detect(a) => cmd::detect::run(a),
        Command::Run(a) => cmd::run::run(a),
        Command::Record(a) => cmd::record::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Quantize(a) => cmd::quantize::run(a),
        Command::Threshold(a) => cmd::threshold::run(a),
    }
}

/// Parses `args` (program name first) and runs it, as the `aurasense` binary does.
///
/// # Errors
/// A malformed command line (clap's error, with its exit code 2 when printed through
/// [`clap::Error::exit`]) or the subcommand's error.
pub fn run_args<I, T>(args: I) -> anyhow::Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    execute(Cli::try_parse_from(args)?.command)
}

/// The binary's `main`: parse the process's arguments, run, print a one-line error.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match execute(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", util::one_line(&e));
            ExitCode::FAILURE
        }
    }
}
