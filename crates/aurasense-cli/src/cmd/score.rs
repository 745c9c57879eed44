//! `aurasense score`: p(obstacle) of every 0.01 s window of a recording, as CSV
//! `time_s,probability` (`time_s` the end of the window on the recording's clock),
//! through the same streaming pipeline as `detect` and `run`.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use lsw_runtime::{offline, Model, PipelineConfig, Precision};

use crate::util;

/// Options of `aurasense score`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The recording (mono WAV at the model's sample rate).
    #[arg(value_name = "REC.wav")]
    pub recording: PathBuf,
    /// The model folder.
    #[arg(long, value_name = "MODEL_DIR")]
    pub model: PathBuf,
    /// The CNN's forward pass: `f32` (default) or `int8` (needs the model's
    /// `int8.json`, see `aurasense quantize`).
    #[arg(long, value_name = "P", default_value = "f32", value_parser = util::parse_precision)]
    pub precision: Precision,
    /// The CSV to write (via a temporary sibling renamed into place; never the
    /// recording or a file of the model).
    #[arg(long, value_name = "S.csv")]
    pub out: PathBuf,
    /// CPU threads of the CNN, 0..=256 (default, or 0: all cores).
    #[arg(long, value_name = "N", value_parser = util::parse_size)]
    pub threads: Option<usize>,
    /// Hide the progress bar.
    #[arg(long)]
    pub no_progress: bool,
}

/// Runs `aurasense score`.
pub fn run(a: Args) -> Result<()> {
    let threads = util::threads(a.threads)?;
    let mut inputs = vec![("the recording", a.recording.as_path())];
    let model_files = util::folder_files(&a.model);
    inputs.extend(model_files.iter().map(|f| ("--model", f.as_path())));
    util::check_not_input("--out", &a.out, &inputs)?;
    util::check_out_parent("--out", &a.out)?;
    lsw_nn::set_cpu_threads(threads);
    let model = Model::load(&a.model)?;
    let cfg = PipelineConfig {
        block_len: 32 * model.config().window,
        precision: a.precision,
        ..PipelineConfig::default()
    };
    let bar = util::progress(0, "scoring", a.no_progress);
    let run = offline::run_wav_with_progress(&a.recording, &model, &cfg, &mut |done, total| {
        bar.set_length(total);
        bar.set_position(done);
    })
    .with_context(|| format!("cannot score {}", a.recording.display()))?;
    bar.finish_and_clear();
    if run.windows.is_empty() {
        bail!(
            "cannot score {}: {} samples gave no window score: nothing was processed",
            a.recording.display(),
            run.stats.samples
        );
    }
    util::ensure_parent(&a.out)?;
    util::write_atomic(&a.out, |w| {
        writeln!(w, "time_s,probability")?;
        for win in &run.windows {
            writeln!(w, "{:.6},{}", win.end.seconds(), win.score)?;
        }
        Ok(())
    })?;
    eprintln!(
        "score: {} windows of {} written to {}",
        run.windows.len(),
        a.recording.display(),
        a.out.display()
    );
    Ok(())
}
