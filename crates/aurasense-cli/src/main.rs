//! `aurasense`: the AuraSense command line.
//!
//! Every subcommand prints its options with `--help`. Exit codes: 0 success, 1 a failed
//! run (bad input file, unreadable model, ...), 2 a bad command line (clap's own).
//! Errors are one line on stderr, `error: <what> (<cause>: <cause>...)`.

mod cmd;
mod data;
mod util;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// AuraSense: whole-surface proximity sensing for robot arms with a leaky surface wave.
#[derive(Debug, Parser)]
#[command(name = "aurasense", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Write a simulated dataset (WAVs, manifest, tracks) for one scenario.
    Simulate(cmd::simulate::Args),
    /// Carrier level, SNR, CUSUM alarms and plots of one recording.
    Analyze(cmd::analyze::Args),
    /// Choose the carrier from a sweep and a noise recording.
    Calibrate(cmd::calibrate::Args),
    /// Train the CNN on datasets; writes a model folder.
    Train(cmd::train::Args),
    /// Evaluate a model on datasets with the paper's protocol (Table I / II).
    Eval(cmd::eval::Args),
    /// Score every 0.01 s window of a recording (CSV).
    Score(cmd::score::Args),
    /// Stop and clear events of a recording as JSON lines.
    Detect(cmd::detect::Args),
    /// Run the live pipeline on the simulator, a WAV file or a device.
    Run(cmd::run::Args),
    /// Time the CNN forward pass on this machine.
    Bench(cmd::bench::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate(a) => cmd::simulate::run(a),
        Command::Analyze(a) => cmd::analyze::run(a),
        Command::Calibrate(a) => cmd::calibrate::run(a),
        Command::Train(a) => cmd::train::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Score(a) => cmd::score::run(a),
        Command::Detect(a) => cmd::detect::run(a),
        Command::Run(a) => cmd::run::run(a),
        Command::Bench(a) => cmd::bench::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", util::one_line(&e));
            ExitCode::FAILURE
        }
    }
}
