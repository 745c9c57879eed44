//! What `aurasense analyze` and `aurasense calibrate` share: flag checks, reading a
//! recording, printing the report, running two jobs side by side, and the PNG plots.

use std::io::Write as _;
use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
use plotters::prelude::*;
use serde::Serialize;

use crate::util;

/// Checks that `v` is finite and within `[lo, hi]`, naming `flag`.
pub(crate) fn check_flag(flag: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
    util::check_number(flag, v, lo, hi, "").map(|_| ())
}

/// Reads a mono WAV file of any rate: its samples and rate. Rejects a missing file, a
/// file that is not a WAV, a header that claims more samples than the file holds, an
/// empty and an all-silent recording, each with a message naming the file.
pub(crate) fn read_recording(path: &Path) -> Result<(Vec<f32>, u32)> {
    let shown = path.display();
    let meta = std::fs::metadata(path).with_context(|| format!("{shown}: cannot read"))?;
    if !meta.is_file() {
        bail!("{shown}: not a file");
    }
    // only for the message: lsw-hw refuses a header that declares more than the file
    // holds (or more than a WAV can), before it allocates
    hound::WavReader::open(path).map_err(|e| anyhow!("{shown}: not a readable WAV file ({e})"))?;
    let (x, rate) = lsw_hw::wav::read_mono_with_rate(path)
        .map_err(|e| anyhow!("{}", e).context(format!("{shown}: cannot read the recording")))?;
    if x.is_empty() {
        bail!("{shown}: the recording is empty (0 samples)");
    }
    if x.iter().all(|v| *v == 0.0) {
        bail!(
            "{shown}: the recording is silent (all {} samples are 0)",
            x.len()
        );
    }
    Ok((x, rate))
}

/// The file name of `path` for titles.
pub(crate) fn file_label(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// Fails unless `path` ends in `.png` (any case).
pub(crate) fn check_png_path(flag: &str, path: &Path) -> Result<()> {
    let ok = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if !ok || path.file_name().is_none() {
        bail!("{flag} {}: must be a .png file", path.display());
    }
    Ok(())
}

/// The drawing area plots are drawn on.
pub(crate) type Png<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// Plot size, pixels.
pub(crate) const PLOT_SIZE: (u32, u32) = (1200, 900);

/// Draws a PNG into a temporary sibling of `path`, syncs it and renames it into place
/// ([`util::write_file_atomic`]: nothing is left behind on failure, an existing `path`
/// is untouched): a white canvas with `title` on top, and `draw` below it.
pub(crate) fn write_png(
    path: &Path,
    title: &str,
    draw: impl FnOnce(&Png<'_>) -> Result<()>,
) -> Result<()> {
    lsw_detect::plot::register_bundled_font().context("plot font")?;
    util::ensure_parent(path)?;
    util::write_file_atomic(path, |tmp| {
        let root = BitMapBackend::new(tmp, PLOT_SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        draw(&root.titled(title, ("sans-serif", 22)).map_err(draw_err)?)?;
        root.present()
            .map_err(|e| anyhow!("cannot write {}: {e}", path.display()))
    })
}

/// Converts a plotters error to anyhow.
pub(crate) fn draw_err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing the plot: {e}")
}

/// `(lo, hi)` padded by 5 %, or a unit range around a constant.
pub(crate) fn padded(lo: f64, hi: f64) -> (f64, f64) {
    if lo.is_finite() && hi.is_finite() && hi > lo {
        let pad = 0.05 * (hi - lo);
        (lo - pad, hi + pad)
    } else if lo.is_finite() {
        let d = lo.abs().max(1e-12) * 1e-3;
        (lo - d, lo + d)
    } else {
        (0.0, 1.0)
    }
}

/// The least and greatest of `values` (`(inf, -inf)` when there are none).
pub(crate) fn min_max<'v>(values: impl IntoIterator<Item = &'v f64>) -> (f64, f64) {
    values
        .into_iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        })
}

/// Runs `first` and `second`: side by side when `parallel` (`first` on a thread of its
/// own, whose panic becomes the error "`what` thread panicked"), else one after the
/// other.
pub(crate) fn in_parallel<A: Send, B>(
    parallel: bool,
    what: &str,
    first: impl FnOnce() -> Result<A> + Send,
    second: impl FnOnce() -> Result<B>,
) -> (Result<A>, Result<B>) {
    if parallel {
        std::thread::scope(|s| {
            let h = s.spawn(first);
            let b = second();
            let a = h
                .join()
                .unwrap_or_else(|_| Err(anyhow!("{what} thread panicked")));
            (a, b)
        })
    } else {
        (first(), second())
    }
}

/// Prints `report` on stdout: one line of JSON when `json`, else `summary(report)`.
pub(crate) fn print_report<R: Serialize>(
    json: bool,
    report: &R,
    summary: impl FnOnce(&R) -> String,
) -> Result<()> {
    let mut out = std::io::stdout().lock();
    if json {
        let text = serde_json::to_string(report).context("JSON report")?;
        writeln!(out, "{text}").context("writing stdout")?;
    } else {
        out.write_all(summary(report).as_bytes())
            .context("writing stdout")?;
    }
    Ok(())
}
