//! Helpers every subcommand shares: one-line error messages, atomic output files,
//! progress bars, thread counts.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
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

/// A temporary sibling of `path` (same folder, so the rename is atomic).
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = format!(".{name}.tmp-{}", std::process::id());
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.join(tmp),
        _ => PathBuf::from(tmp),
    }
}

/// Writes `path` atomically: `fill` writes a temporary sibling, which is synced and
/// renamed over `path` only when `fill` succeeds; on failure the temporary file is
/// removed and an existing `path` is left untouched.
pub fn write_atomic(path: &Path, fill: impl FnOnce(&mut dyn Write) -> Result<()>) -> Result<()> {
    let tmp = temp_path(path);
    let res = (|| -> Result<()> {
        let f = std::fs::File::create(&tmp)
            .with_context(|| format!("cannot create {}", tmp.display()))?;
        let mut w = std::io::BufWriter::new(f);
        fill(&mut w)?;
        let f = w
            .into_inner()
            .map_err(|e| anyhow::anyhow!("cannot write {}: {}", tmp.display(), e.error()))?;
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

/// Writes a whole string atomically (see [`write_atomic`]).
pub fn write_string_atomic(path: &Path, s: &str) -> Result<()> {
    write_atomic(path, |w| Ok(w.write_all(s.as_bytes())?))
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

/// Upper bound on `--threads`.
pub const MAX_THREADS: usize = 256;

/// The thread count to use: `requested`, or all cores when 0 / absent.
pub fn threads(requested: Option<usize>) -> Result<usize> {
    let all = std::thread::available_parallelism().map_or(1, |n| n.get());
    match requested {
        None | Some(0) => Ok(all),
        Some(n) if n <= MAX_THREADS => Ok(n),
        Some(n) => anyhow::bail!("--threads {n}: at most {MAX_THREADS}"),
    }
}
