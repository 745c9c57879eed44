//! Helpers every subcommand shares: one-line error messages, atomic output files,
//! refusing to overwrite an input, flag ranges, progress bars, thread counts.

use std::fmt::Display;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// `what (cause: cause ...)` on one line, each distinct message once (a `Display` that
/// already includes its source is not repeated).
pub fn one_line(e: &anyhow::Error) -> String {
    let mut parts: Vec<String> = Vec::new();
    for c in e.chain() {
        let s = c.to_string().replace('\n', " ");
        if parts.last().is_some_and(|p| p.contains(&s)) {
            continue;
        }
        parts.push(s);
    }
    match parts.split_first() {
        Some((first, rest)) if !rest.is_empty() => format!("{first} ({})", rest.join(": ")),
        Some((first, _)) => first.clone(),
        None => "unknown error".into(),
    }
}

/// Median of `x`, `None` when empty.
pub fn median(x: &[f64]) -> Option<f64> {
    let mut v = x.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(v[n / 2]),
        _ => Some(0.5 * (v[n / 2 - 1] + v[n / 2])),
    }
}

/// `.NAME.TAG-PID` beside `path` (same folder, so a rename between them is atomic).
pub fn sibling(path: &Path, tag: &str) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let s = format!(".{name}.{tag}-{}", std::process::id());
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.join(s),
        _ => PathBuf::from(s),
    }
}

/// A temporary sibling of `path` (same folder, so the rename is atomic).
pub fn temp_path(path: &Path) -> PathBuf {
    sibling(path, "tmp")
}

/// Moves the finished folder `tmp` to `out` (`what` names it in messages): a rename
/// when nothing is at `out`; otherwise the old `out` is renamed aside first (put back
/// if the rename fails) and removed last. The new folder is in place by then, so a
/// failure to remove the old one is a warning, not an error.
///
/// # Errors
/// A rename that fails (`out` is then as it was).
pub fn replace_dir(tmp: &Path, out: &Path, what: &str) -> Result<()> {
    let shown = out.display();
    if std::fs::symlink_metadata(out).is_err() {
        return std::fs::rename(tmp, out)
            .with_context(|| format!("cannot rename {} to {shown}", tmp.display()));
    }
    let aside = sibling(out, "old");
    if std::fs::symlink_metadata(&aside).is_ok() {
        std::fs::remove_dir_all(&aside)
            .with_context(|| format!("cannot remove stale {}", aside.display()))?;
    }
    std::fs::rename(out, &aside)
        .with_context(|| format!("cannot move the old {shown} aside to {}", aside.display()))?;
    if let Err(e) = std::fs::rename(tmp, out) {
        let _ = std::fs::rename(&aside, out);
        return Err(e).with_context(|| format!("cannot rename {} to {shown}", tmp.display()));
    }
    if let Err(e) = std::fs::remove_dir_all(&aside) {
        eprintln!(
            "warning: the new {what} is in {shown}, but the old one could not be removed from {} ({e})",
            aside.display()
        );
    }
    Ok(())
}

/// A temporary sibling of `path` that keeps its extension last (`.NAME.tmp-PID.EXT`),
/// for writers that pick the format from the extension (the plot backends).
pub fn temp_path_keeping_extension(path: &Path) -> PathBuf {
    let tmp = temp_path(path);
    match path.extension() {
        Some(ext) => {
            let mut s = tmp.into_os_string();
            s.push(".");
            s.push(ext);
            PathBuf::from(s)
        }
        None => tmp,
    }
}

/// Writes `path` atomically through a file-writing `draw` (a plot backend, a library
/// that takes a path): `draw` writes a temporary sibling with the same extension
/// ([`temp_path_keeping_extension`]), which is synced and renamed over `path` only when
/// `draw` succeeds; on failure the temporary file is removed and an existing `path` is
/// left untouched.
pub fn write_file_atomic(path: &Path, draw: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = temp_path_keeping_extension(path);
    let res = (|| -> Result<()> {
        draw(&tmp)?;
        let f =
            std::fs::File::open(&tmp).with_context(|| format!("cannot write {}", tmp.display()))?;
        f.sync_all()
            .with_context(|| format!("cannot write {}", tmp.display()))?;
        std::fs::rename(&tmp, path)
            .with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))
    })();
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res
}

/// Writes `path` atomically: `fill` writes a temporary sibling, which is synced and
/// renamed over `path` only when `fill` succeeds; on failure the temporary file is
/// removed and an existing `path` is left untouched.
pub fn write_atomic(path: &Path, fill: impl FnOnce(&mut dyn Write) -> Result<()>) -> Result<()> {
    write_file_atomic(path, |tmp| {
        let f = std::fs::File::create(tmp)
            .with_context(|| format!("cannot create {}", tmp.display()))?;
        let mut w = std::io::BufWriter::new(f);
        fill(&mut w)?;
        w.into_inner()
            .map_err(|e| anyhow::anyhow!("cannot write {}: {}", tmp.display(), e.error()))?;
        Ok(())
    })
}

/// Writes a whole string atomically (see [`write_atomic`]).
pub fn write_string_atomic(path: &Path, s: &str) -> Result<()> {
    write_atomic(path, |w| Ok(w.write_all(s.as_bytes())?))
}

/// Fails, before anything is read, when the output `path` cannot be created because
/// the nearest existing ancestor of it is not a folder (a file is in the way).
///
/// # Errors
/// That ancestor, named with `flag`.
pub fn check_out_parent(flag: &str, path: &Path) -> Result<()> {
    for a in path.ancestors().skip(1) {
        if a.as_os_str().is_empty() {
            break;
        }
        if let Ok(m) = std::fs::metadata(a) {
            if !m.is_dir() {
                bail!("{flag} {}: {} is not a folder", path.display(), a.display());
            }
            break;
        }
    }
    Ok(())
}

/// Creates the parent folder of `path` if it is missing.
pub fn ensure_parent(path: &Path) -> Result<()> {
    if let Some(p) = path.parent() {
        if !p.as_os_str().is_empty() {
            std::fs::create_dir_all(p).with_context(|| format!("cannot create {}", p.display()))?;
        }
    }
    Ok(())
}

/// A progress bar of `len` steps on stderr, hidden when `hidden` (`--no-progress`) or
/// when stderr is not a terminal (indicatif's own check).
pub fn progress(len: u64, msg: &str, hidden: bool) -> ProgressBar {
    let pb = if hidden {
        ProgressBar::hidden()
    } else {
        ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr())
    };
    if let Ok(style) =
        ProgressStyle::with_template("{msg:>12} [{bar:30}] {pos}/{len} {elapsed_precise} eta {eta}")
    {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(msg.to_string());
    pb
}

/// Training progress on stderr: one bar per epoch (`epoch N [====>   ] step/steps loss
/// .. acc .. (elapsed)`), left on screen with the epoch's training and validation
/// metrics. Hidden when `hidden` (`--no-progress`) or when stderr is not a terminal
/// (indicatif's own check).
#[derive(Debug)]
pub struct EpochBars {
    hidden: bool,
    bar: Option<ProgressBar>,
}

impl EpochBars {
    /// Bars on stderr, or none at all when `hidden`.
    pub fn new(hidden: bool) -> Self {
        Self { hidden, bar: None }
    }
}

impl lsw_nn::Progress for EpochBars {
    fn start_epoch(&mut self, epoch: usize, steps: usize) {
        let bar = if self.hidden {
            ProgressBar::hidden()
        } else {
            ProgressBar::new(steps as u64)
        };
        if let Ok(style) =
            ProgressStyle::with_template("epoch {prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
        {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_prefix(epoch.to_string());
        self.bar = Some(bar);
    }

    fn step(&mut self, _step: usize, mean_loss: f64, mean_accuracy: f64) {
        if let Some(bar) = &self.bar {
            bar.set_message(format!("loss {mean_loss:.4} acc {mean_accuracy:.3}"));
            bar.inc(1);
        }
    }

    fn finish_epoch(&mut self, m: &lsw_nn::checkpoint::EpochMetrics) {
        if let Some(bar) = self.bar.take() {
            bar.finish_with_message(format!(
                "loss {:.4} acc {:.3} | val loss {} acc {}",
                m.train_loss,
                m.train_accuracy,
                m.val_loss.map_or("-".into(), |v| format!("{v:.4}")),
                m.val_accuracy.map_or("-".into(), |v| format!("{v:.3}")),
            ));
        }
    }
}

/// Parses `--precision`: `f32` or `int8`.
pub fn parse_precision(s: &str) -> std::result::Result<lsw_runtime::Precision, String> {
    s.parse().map_err(|e: lsw_nn::NnError| e.to_string())
}

/// Upper bound on `--threads`.
pub const MAX_THREADS: usize = 256;

/// The thread count to use: `requested`, or all cores when 0 / absent.
///
/// # Errors
/// More than [`MAX_THREADS`].
pub fn threads(requested: Option<usize>) -> Result<usize> {
    let all = std::thread::available_parallelism().map_or(1, |n| n.get());
    match requested {
        None | Some(0) => Ok(all),
        Some(n) if n <= MAX_THREADS => Ok(n),
        Some(n) => bail!("--threads {n}: must be between 0 and {MAX_THREADS} (0: all cores)"),
    }
}

/// Parses a count or size flag: a whole number, also in exponent notation (`1e4`).
/// Values beyond `u64` saturate, so that the range check that follows reports them
/// with the flag's range (exit 1) instead of a parse error.
///
/// # Errors
/// Text that is not a non-negative whole number.
pub fn parse_count(s: &str) -> std::result::Result<u64, String> {
    if let Ok(v) = s.parse::<u64>() {
        return Ok(v);
    }
    if !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()) {
        return Ok(u64::MAX);
    }
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 && v.fract() == 0.0 => Ok(if v >= u64::MAX as f64 {
            u64::MAX
        } else {
            v as u64
        }),
        _ => Err("not a non-negative whole number".into()),
    }
}

/// [`parse_count`] for `usize` flags (saturating).
///
/// # Errors
/// As [`parse_count`].
pub fn parse_size(s: &str) -> std::result::Result<usize, String> {
    parse_count(s).map(|v| usize::try_from(v).unwrap_or(usize::MAX))
}

/// Checks that the count `v` of `flag` lies in `lo..=hi`; the error names the flag,
/// the value and the range (`unit`, e.g. `" samples"`, follows the range).
///
/// # Errors
/// A value outside the range.
pub fn check_count<T: PartialOrd + Display + Copy>(
    flag: &str,
    v: T,
    lo: T,
    hi: T,
    unit: &str,
) -> Result<T> {
    if v < lo || v > hi {
        bail!("{flag} {v}: must be between {lo} and {hi}{unit}");
    }
    Ok(v)
}

/// [`check_count`] for an optional flag.
///
/// # Errors
/// As [`check_count`].
pub fn check_count_opt<T: PartialOrd + Display + Copy>(
    flag: &str,
    v: Option<T>,
    lo: T,
    hi: T,
    unit: &str,
) -> Result<Option<T>> {
    v.map(|v| check_count(flag, v, lo, hi, unit)).transpose()
}

/// Checks that the number `v` of `flag` is finite and lies in `[lo, hi]`; the error
/// names the flag, the value and the range.
///
/// # Errors
/// A value outside the range, NaN or infinite.
pub fn check_number(flag: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<f64> {
    if !(v.is_finite() && v >= lo && v <= hi) {
        bail!("{flag} {v}: must be between {lo} and {hi}{unit}");
    }
    Ok(v)
}

/// Whether `a` and `b` name the same existing file or folder: the same canonical path
/// or, on unix, the same device and inode (a hard link, a symbolic link). A path that
/// does not exist is the same as nothing.
pub fn same_file(a: &Path, b: &Path) -> bool {
    let (Ok(ma), Ok(mb)) = (std::fs::metadata(a), std::fs::metadata(b)) else {
        return false;
    };
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if ma.dev() == mb.dev() && ma.ino() == mb.ino() {
            return true;
        }
    }
    #[cfg(not(unix))]
    let _ = (ma, mb);
    matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y)
}

/// Whether the existing `inner` is `outer` or lies inside the existing folder `outer`
/// (canonical paths).
pub fn is_within(inner: &Path, outer: &Path) -> bool {
    if same_file(inner, outer) {
        return true;
    }
    match (inner.canonicalize(), outer.canonicalize()) {
        (Ok(i), Ok(o)) => o.is_dir() && i.starts_with(&o),
        _ => false,
    }
}

/// Refuses an output that is the same file as one of the inputs (see [`same_file`]),
/// before anything is read: writing it would destroy the input. `out_flag` and the
/// inputs' labels name them in the message.
///
/// # Errors
/// The output is one of the inputs.
pub fn check_not_input(out_flag: &str, out: &Path, inputs: &[(&str, &Path)]) -> Result<()> {
    for (what, input) in inputs {
        if same_file(out, input) {
            bail!(
                "{out_flag} {} is the same file as {what} {}: refusing to overwrite an input",
                out.display(),
                input.display()
            );
        }
    }
    Ok(())
}

/// Most entries of an input folder [`folder_files`] lists.
const MAX_FOLDER_FILES: usize = 1024;

/// An input folder and the files directly inside it (at most 1024), for
/// [`check_not_input`]: a command that reads a model folder reads its files, and whatever
/// files a model folder holds (checkpoint, detector, report, ...) are inputs. A folder
/// that cannot be listed gives itself alone (the command reports it when it reads it).
pub fn folder_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = vec![dir.to_path_buf()];
    if let Ok(entries) = std::fs::read_dir(dir) {
        out.extend(
            entries
                .take(MAX_FOLDER_FILES)
                .filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| p.is_file()),
        );
    }
    out
}

/// The largest small text file (`simulation.json`) [`read_small`] reads, bytes.
pub const MAX_SMALL_FILE_BYTES: u64 = 16 << 20;

/// Reads a small text file, refusing one over [`MAX_SMALL_FILE_BYTES`] before reading
/// it.
///
/// # Errors
/// A file that cannot be read, is not UTF-8 or is too large.
pub fn read_small(path: &Path) -> Result<String> {
    use std::io::Read as _;
    let shown = path.display();
    let f = std::fs::File::open(path).with_context(|| format!("cannot open {shown}"))?;
    let len = f
        .metadata()
        .with_context(|| format!("cannot read {shown}"))?
        .len();
    if len > MAX_SMALL_FILE_BYTES {
        bail!("{shown}: {len} bytes, at most {MAX_SMALL_FILE_BYTES}");
    }
    let mut text = String::new();
    f.take(MAX_SMALL_FILE_BYTES + 1)
        .read_to_string(&mut text)
        .with_context(|| format!("cannot read {shown}"))?;
    if text.len() as u64 > MAX_SMALL_FILE_BYTES {
        bail!("{shown}: grew past {MAX_SMALL_FILE_BYTES} bytes while read");
    }
    Ok(text)
}
