//! `aurasense detect`: stop and clear events of a recording as JSON lines on stdout,
//! `{"event":"stop"|"clear","time_s":T,"reason":"...","score":S}`, through the same
//! streaming pipeline as `run`.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use lsw_runtime::{
    JsonLines, Model, NullSink, Output, Pipeline, PipelineConfig, Precision, ThresholdSource,
};

use crate::util;

/// The recording and the model that `detect` and `score` read, and the CNN's
/// forward pass.
#[derive(Debug, clap::Args)]
pub struct Input {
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
}

impl Input {
    /// The pipeline settings for `model`: blocks of 32 windows, this forward pass.
    pub fn pipeline_config(&self, model: &Model) -> PipelineConfig {
        PipelineConfig {
            block_len: 32 * model.config().window,
            precision: self.precision,
            ..PipelineConfig::default()
        }
    }
}

/// How `detect` and `score` run: the CNN's threads and the progress bar.
#[derive(Debug, clap::Args)]
pub struct Running {
    /// CPU threads of the CNN, 0..=256 (default, or 0: all cores).
    #[arg(long, value_name = "N", value_parser = util::parse_size)]
    pub threads: Option<usize>,
    /// Hide the progress bar.
    #[arg(long)]
    pub no_progress: bool,
}

/// Options of `aurasense detect`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The recording, the model and the forward pass.
    #[command(flatten)]
    pub input: Input,
    /// Decision threshold on the 0.3 s mean score, 0..=1 (default: the model's).
    #[arg(long)]
    pub threshold: Option<f64>,
    /// Threads and progress bar.
    #[command(flatten)]
    pub running: Running,
}

/// Runs `aurasense detect`.
pub fn run(a: Args) -> Result<()> {
    super::svm::refuse(&a.input.model, "detect")?;
    let threads = util::threads(a.running.threads)?;
    if let Some(t) = a.threshold {
        util::check_number("--threshold", t, 0.0, 1.0, "")?;
    }
    lsw_nn::set_cpu_threads(threads);
    let mut model = Model::load(&a.input.model)?;
    if let Some(t) = a.threshold {
        model = model.with_threshold(t, ThresholdSource::Given)?;
    }
    let recording = &a.input.recording;
    let rec = lsw_hw::WavRecorder::open(recording, None)
        .with_context(|| format!("cannot open {}", recording.display()))?;
    // a file: the watchdog's wall-clock checks would measure this machine's load
    let cfg = a.input.pipeline_config(&model).for_files(&model);
    let bar = util::progress(rec.len(), "detecting", a.running.no_progress);
    let mut p = Pipeline::new(rec, &model, &cfg, NullSink)
        .with_context(|| format!("cannot run {}", recording.display()))?;
    let mut out = JsonLines::new(std::io::stdout().lock());
    let mut write_err = None;
    let mut on_output = |o: Output<'_>| {
        if let Output::Event(e) = o {
            if let Err(err) = out.write(e) {
                write_err.get_or_insert(err);
            }
        }
    };
    while !p
        .step(&mut on_output)
        .with_context(|| format!("cannot process {}", recording.display()))?
        .is_end()
    {
        bar.set_position(p.stats().samples);
    }
    bar.finish_and_clear();
    let stats = p.stats();
    if let Some(e) = write_err {
        return Err(e.into());
    }
    if stats.windows == 0 {
        bail!(
            "cannot process {}: {} samples gave no window score: nothing was monitored",
            recording.display(),
            stats.samples
        );
    }
    eprintln!(
        "detect: {} windows, {} decisions, {} stops, {} clears",
        stats.windows, stats.decisions, stats.stops, stats.clears
    );
    Ok(())
}
