//! `aurasense score`: p(obstacle) of every 0.01 s window of a recording, as CSV
//! `time_s,probability` (`time_s` the end of the window on the recording's clock),
//! through the same streaming pipeline as `detect` and `run`.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use lsw_runtime::{offline, Model};

use super::detect::{Input, Running};
use crate::util;

/// Options of `aurasense score`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The recording, the model and the forward pass.
    #[command(flatten)]
    pub input: Input,
    /// The CSV to write (via a temporary sibling renamed into place; never the
    /// recording or a file of the model).
    #[arg(long, value_name = "S.csv")]
    pub out: PathBuf,
    /// Threads and progress bar.
    #[command(flatten)]
    pub running: Running,
}

/// Runs `aurasense score`.
pub fn run(a: Args) -> Result<()> {
    super::svm::refuse(&a.input.model, "score")?;
    let threads = util::threads(a.running.threads)?;
    let recording = &a.input.recording;
    let mut inputs = vec![("the recording", recording.as_path())];
    let model_files = util::folder_files(&a.input.model);
    inputs.extend(model_files.iter().map(|f| ("--model", f.as_path())));
    util::check_not_input("--out", &a.out, &inputs)?;
    util::check_out_parent("--out", &a.out)?;
    lsw_nn::set_cpu_threads(threads);
    // window scores do not depend on the detector: an own-link guard, which would
    // need the arm's joint states, is left out
    let model = Model::load(&a.input.model)?.with_own_guard(None)?;
    let cfg = a.input.pipeline_config(&model);
    let bar = util::progress(0, "scoring", a.running.no_progress);
    let run = offline::run_wav_with_progress(recording, &model, &cfg, &mut |done, total| {
        bar.set_length(total);
        bar.set_position(done);
    })
    .with_context(|| format!("cannot score {}", recording.display()))?;
    bar.finish_and_clear();
    if run.windows.is_empty() {
        bail!(
            "cannot score {}: {} samples gave no window score: nothing was processed",
            recording.display(),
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
        recording.display(),
        a.out.display()
    );
    Ok(())
}
