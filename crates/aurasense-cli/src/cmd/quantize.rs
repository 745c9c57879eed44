//! `aurasense quantize`: calibrates a model's int8 path on recordings and writes the
//! model folder's `int8.json`.
//!
//! ```text
//! aurasense quantize --model MODEL_DIR --data DIR [--data DIR ...] [--days 1]
//!     [--recordings 32] [--windows 2048] [--json]
//! ```
//!
//! Up to `--recordings` recordings of the given days (spread evenly over the datasets'
//! recordings of those days, both classes), the model's front end and features, every
//! 4th window after the first 0.3 s, up to `--windows` in all; lsw-nn's
//! `Int8Calibration` takes the largest `|x|` entering every layer of the folded f32
//! network over them. Calibrate on the **training** day (the default, day 1) so that
//! nothing of a held-out day is used. `aurasense train` does this itself; the command is
//! for models trained before, or another choice of recordings. Then `--precision int8`
//! on `score`, `detect`, `eval` and `run` runs the int8 path.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use lsw_nn::engine::Int8Calibration;
use lsw_runtime::{Model, INT8_FILE, MAX_CALIBRATION_WINDOWS};

use crate::data::{self, Rec};
use crate::util;

/// Most recordings `--recordings` takes.
pub const MAX_RECORDINGS: usize = 1024;
/// Calibration windows taken by default.
pub const DEFAULT_WINDOWS: usize = 2048;
/// Default recordings.
pub const DEFAULT_RECORDINGS: usize = 32;
/// One window in this many is taken (neighbouring windows are alike).
const WINDOW_STRIDE: usize = 4;

/// Options of `aurasense quantize`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The model folder (its `int8.json` is written, replacing any).
    #[arg(long, value_name = "MODEL_DIR")]
    pub model: PathBuf,
    /// A dataset folder to calibrate on (repeatable).
    #[arg(long = "data", required = true, value_name = "DIR")]
    pub data: Vec<PathBuf>,
    /// The days to take recordings from (the training day: never a test day).
    #[arg(long, default_value = "1", value_parser = data::parse_days)]
    pub days: data::Days,
    /// Recordings to use, 1..=1024.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_RECORDINGS, value_parser = util::parse_size)]
    pub recordings: usize,
    /// Calibration windows, 1..=65536.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_WINDOWS, value_parser = util::parse_size)]
    pub windows: usize,
    /// Print the calibration summary as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Calibrates `model`'s int8 path on up to `recordings` of `recs` (spread evenly) and
/// `windows` windows; returns the calibration and the recordings used.
///
/// # Errors
/// Unreadable recordings, a sample rate or carrier that is not the model's, no window.
pub fn calibrate(
    model: &Model,
    recs: &[Rec],
    recordings: usize,
    windows: usize,
) -> Result<(Int8Calibration, usize)> {
    let step = recs.len().div_ceil(recordings.max(1)).max(1);
    let mut signals = Vec::new();
    for rec in recs.iter().step_by(step) {
        model
            .check_signal(f64::from(rec.meta.sample_rate), Some(rec.meta.carrier_hz))
            .with_context(|| format!("recording {}", rec.meta.id))?;
        signals.push(data::load(rec)?);
    }
    let used = signals.len();
    let calib = model
        .calibrate_int8(signals.iter().map(Vec::as_slice), WINDOW_STRIDE, windows)
        .context("int8 calibration")?;
    Ok((calib, used))
}

/// Runs `aurasense quantize`.
pub fn run(a: Args) -> Result<()> {
    super::svm::refuse(&a.model, "quantize")?;
    util::check_count("--recordings", a.recordings, 1, MAX_RECORDINGS, "")?;
    util::check_count("--windows", a.windows, 1, MAX_CALIBRATION_WINDOWS, "")?;
    let model = Model::load(&a.model)?;
    let recs = data::recordings(&a.data, &a.days.0)?;
    if recs.is_empty() {
        bail!(
            "no recordings of day(s) {:?} in the --data folders: nothing to calibrate on",
            a.days.0
        );
    }
    let (calib, used) = calibrate(&model, &recs, a.recordings, a.windows)?;
    // check it against the network before writing
    let model = model.with_int8(calib)?;
    let calib = model.int8().context("the calibration was not kept")?;
    let path = a.model.join(INT8_FILE);
    util::write_string_atomic(&path, &calib.to_json()?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "int8": path.display().to_string(),
                "recordings": used,
                "windows": calib.windows(),
                "input_range": calib.input_range(),
            })
        );
    } else {
        eprintln!(
            "quantize: {} windows of {used} recordings; ranges per layer {:?}; written to {}",
            calib.windows(),
            calib.input_range(),
            path.display()
        );
    }
    Ok(())
}
