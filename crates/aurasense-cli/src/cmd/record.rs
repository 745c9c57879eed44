//! `aurasense record`: copies a source (a WAV file, the simulator or a sound card) into
//! a mono 32-bit float WAV file, losing no sample when it is stopped.
//!
//! ```text
//! aurasense record --out FILE.wav [--duration S] [--source wav:FILE|sim[:SCENARIO]|device]
//!     [--block N] [--realtime] [--seed N]
//! ```
//!
//! Blocks of `--block` samples are copied with lsw-hw's [`lsw_hw::record`] driver into
//! a [`WavSink`], which writes `FILE.wav.partial` and renames it to `FILE.wav` when the
//! recording is complete (the header then matches the data). The recording ends at the
//! end of the source, after `--duration` seconds of stream time, at the most samples a
//! WAV file holds, or on SIGINT (Ctrl-C) or SIGTERM: both are caught (signal-hook) and
//! checked between blocks, so the block being copied is written, the file is finished
//! and renamed, and the summary is printed; the exit status is then 0. A second signal
//! while the file is finished terminates at once (leaving `FILE.wav.partial`, which
//! `lsw_hw::wav::recover_partial` repairs).
//!
//! The summary goes to stderr: samples and seconds in the file, blocks, samples the
//! source dropped and in how many blocks (zero-filled in the file, so its times stay
//! true), and why it stopped. Stdout stays empty.
//!
//! Errors (exit 1, one line): a flag out of range, an `--out` that is a folder, the
//! source file itself, or whose `.partial` exists already (an unfinished recording is
//! never overwritten), an unreadable source, and a recording of zero samples. When a
//! replayable source (`wav:`, `sim`) fails, the `.partial` file is removed and an
//! existing `--out` is left as it was; when a device fails, the samples recorded so far
//! stay in `FILE.wav.partial` and the message says so.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use lsw_hw::{
    BlockInfo, BlockSink, ErrorType, HwError, RecordEnd, RecordOptions, Recorder, WavSink,
};

use crate::util;

/// Shortest and longest `--duration`, s (a day).
pub const DURATION_RANGE_S: (f64, f64) = (0.001, 86_400.0);
/// Default `--block`, samples (10 ms at 96 kHz).
pub const DEFAULT_BLOCK: usize = 960;
/// Longest sleep between checks of the signal flags while pacing `--realtime`.
const PACE_SLICE: Duration = Duration::from_millis(20);

/// Output, stopping and errors, for `--help`.
const AFTER_HELP: &str = "\
Output: FILE.wav, mono 32-bit float at the source's rate, written as FILE.wav.partial and
renamed when complete (its header then matches its data). Samples the source drops are
zero-filled, so times in the file stay true. An existing FILE.wav is replaced only when the
new recording is complete.

Stopping: at the end of the source, after --duration, at the most samples a WAV holds (about
3.1 h at 96 kHz), or on SIGINT (Ctrl-C) or SIGTERM: the signal is checked between blocks,
the file is finished and renamed, the summary printed, and the exit status is 0. A second
signal terminates at once.

Summary (stderr): samples and seconds in the file, blocks, dropped samples and blocks, and why
the recording stopped.

Errors (exit 1, one line): a flag out of range; --out a folder, the source file, or with a
FILE.wav.partial left by an unfinished recording; an unreadable source; zero samples
recorded (nothing is written then).";

/// Options of `aurasense record`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = AFTER_HELP)]
pub struct Args {
    /// The WAV file to write (mono 32-bit float; via FILE.wav.partial, renamed when
    /// complete). Never the source file.
    #[arg(long, value_name = "FILE.wav")]
    pub out: PathBuf,

    /// Stop after this many seconds of stream time, 0.001..=86400 s (and at most what
    /// a WAV holds at the source's rate: about 3.1 h at 96 kHz). Default: the end of
    /// the source, or SIGINT / SIGTERM.
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,

    /// Where samples come from: `wav:FILE` (a mono WAV), `sim` or `sim:SCENARIO` (the
    /// simulator's recordings of a scenario one after another; default scenario
    /// field-moving-arm-static-object, day 2) or `device` (the default input at 96 kHz;
    /// needs the live-audio feature).
    #[arg(long, value_name = "SOURCE", default_value = "sim")]
    pub source: String,

    /// Samples per block read from the source, 1..=960000 (10 s at 96 kHz).
    #[arg(long, value_name = "N", default_value_t = DEFAULT_BLOCK, value_parser = util::parse_size)]
    pub block: usize,

    /// Pace a file or the simulator at real time (a device is real time anyway).
    #[arg(long)]
    pub realtime: bool,

    /// Seed of the simulator source.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub seed: u64,
}

/// Where samples come from.
enum Source {
    Wav(PathBuf),
    Sim(String),
    Device,
}

impl Source {
    fn parse(s: &str) -> Result<Self> {
        if let Some(f) = s.strip_prefix("wav:") {
            if f.is_empty() {
                bail!("--source {s:?}: expected wav:FILE");
            }
            Ok(Source::Wav(PathBuf::from(f)))
        } else if s == "sim" || s.starts_with("sim:") {
            Ok(Source::Sim(s.to_string()))
        } else if s == "device" {
            Ok(Source::Device)
        } else {
            bail!("--source {s:?}: expected wav:FILE, sim, sim:SCENARIO or device")
        }
    }
}

/// The process's SIGINT / SIGTERM flags (registered once, for the process).
///
/// Each signal first runs its default action (terminate) when no recording is running
/// (`idle`) or when it has been received already (a second Ctrl-C), and otherwise only
/// sets its flag, which the recording checks between blocks.
struct Signals {
    int: Arc<AtomicBool>,
    term: Arc<AtomicBool>,
    idle: Arc<AtomicBool>,
}

impl Signals {
    /// The signal that asked the recording to stop, if any.
    fn received(&self) -> Option<&'static str> {
        if self.int.load(Ordering::SeqCst) {
            Some("SIGINT")
        } else if self.term.load(Ordering::SeqCst) {
            Some("SIGTERM")
        } else {
            None
        }
    }

    /// A recording starts: signals now only set the flags.
    fn start(&self) {
        self.int.store(false, Ordering::SeqCst);
        self.term.store(false, Ordering::SeqCst);
        self.idle.store(false, Ordering::SeqCst);
    }

    /// The recording is over: signals terminate the process again.
    fn finish(&self) {
        self.idle.store(true, Ordering::SeqCst);
    }
}

/// Registers the signal handlers (once) and returns the flags.
fn signals() -> Result<&'static Signals> {
    static SIGNALS: OnceLock<std::result::Result<Signals, String>> = OnceLock::new();
    SIGNALS
        .get_or_init(|| {
            use signal_hook::consts::{SIGINT, SIGTERM};
            use signal_hook::flag;
            let s = Signals {
                int: Arc::new(AtomicBool::new(false)),
                term: Arc::new(AtomicBool::new(false)),
                idle: Arc::new(AtomicBool::new(true)),
            };
            for (sig, name, received) in [(SIGINT, "SIGINT", &s.int), (SIGTERM, "SIGTERM", &s.term)]
            {
                let register = || -> std::io::Result<()> {
                    // Actions run in the order registered: terminate when idle or on
                    // the second signal, else only raise the flag.
                    flag::register_conditional_default(sig, Arc::clone(&s.idle))?;
                    flag::register_conditional_default(sig, Arc::clone(received))?;
                    flag::register(sig, Arc::clone(received))?;
                    Ok(())
                };
                register().map_err(|e| format!("cannot watch {name}: {e}"))?;
            }
            Ok(s)
        })
        .as_ref()
        .map_err(|e| anyhow!("{e}"))
}

/// A recorder that ends its stream when a stop signal has arrived (checked before
/// every read) and, with `pace`, delivers each block no earlier than its end time on
/// the wall clock.
struct Controlled<'s, R> {
    inner: R,
    signals: &'s Signals,
    pace: bool,
    start: Option<Instant>,
    /// The signal that ended the stream.
    stopped_by: Option<&'static str>,
    next_sequence: u64,
    next_sample: u64,
}

impl<R: Recorder> ErrorType for Controlled<'_, R> {
    type Error = R::Error;
}

impl<R: Recorder> Recorder for Controlled<'_, R> {
    fn sample_rate(&self) -> u32 {
        self.inner.sample_rate()
    }

    fn read(&mut self, buf: &mut [f32]) -> std::result::Result<BlockInfo, R::Error> {
        let rate = self.inner.sample_rate();
        if let Some(sig) = self.signals.received() {
            self.stopped_by = Some(sig);
            return Ok(BlockInfo {
                sample_rate: rate,
                sequence: self.next_sequence,
                first_sample: self.next_sample,
                len: 0,
                timestamp: BlockInfo::clock_time(self.next_sample, rate),
                dropped: 0,
            });
        }
        let start = *self.start.get_or_insert_with(Instant::now);
        let info = self.inner.read(buf)?;
        if !info.is_end() {
            self.next_sequence = info.sequence + 1;
            self.next_sample = info.end_sample();
            if self.pace {
                let due = start + BlockInfo::clock_time(info.end_sample(), rate);
                loop {
                    let now = Instant::now();
                    if now >= due || self.signals.received().is_some() {
                        break;
                    }
                    std::thread::sleep((due - now).min(PACE_SLICE));
                }
            }
        }
        Ok(info)
    }
}

/// A block sink that counts the blocks after a gap.
struct GapCounter<'a> {
    sink: &'a mut WavSink,
    gap_blocks: u64,
}

impl ErrorType for GapCounter<'_> {
    type Error = HwError;
}

impl BlockSink for GapCounter<'_> {
    fn write_block(&mut self, samples: &[f32], info: &BlockInfo) -> lsw_hw::Result<()> {
        self.sink.write_block(samples, info)?;
        if info.dropped > 0 {
            self.gap_blocks += 1;
        }
        Ok(())
    }
}

/// Runs `aurasense record`.
pub fn run(a: Args) -> Result<()> {
    util::check_count(
        "--block",
        a.block,
        1,
        lsw_runtime::MAX_BLOCK_LEN,
        " samples",
    )?;
    if let Some(d) = a.duration {
        let (lo, hi) = DURATION_RANGE_S;
        util::check_number("--duration", d, lo, hi, " s")?;
    }
    let source = Source::parse(&a.source)?;
    check_out(&a.out, &source)?;
    match &source {
        Source::Wav(file) => {
            let rec = lsw_hw::WavRecorder::open(file, None)
                .with_context(|| format!("--source {}: cannot open the WAV", a.source))?;
            record_from(rec, &a, true)
        }
        Source::Sim(spec) => {
            let rec = super::run::sim_playlist(spec, a.seed, None)?;
            record_from(rec, &a, true)
        }
        Source::Device => device(&a),
    }
}

/// Refuses an `--out` that has no file name, is a folder, is the source file, or has a
/// `.partial` left by an unfinished recording.
fn check_out(out: &Path, source: &Source) -> Result<()> {
    let shown = out.display();
    if out.file_name().is_none() {
        bail!("--out {shown}: must name a file");
    }
    if out.is_dir() {
        bail!("--out {shown}: is a folder");
    }
    util::check_out_parent("--out", out)?;
    if let Source::Wav(file) = source {
        util::check_not_input("--out", out, &[("the --source file", file)])?;
    }
    let partial = lsw_hw::wav::partial_path(out);
    if std::fs::symlink_metadata(&partial).is_ok() {
        bail!(
            "--out {shown}: {} exists (an unfinished recording?): recover it with lsw_hw::wav::recover_partial or remove it",
            partial.display()
        );
    }
    Ok(())
}

/// Copies `rec` into `--out` (see the module docs). `replayable`: the source can be
/// recorded again (a file, the simulator), so a failed recording's `.partial` is
/// removed; a device's is kept.
fn record_from<R: Recorder>(rec: R, a: &Args, replayable: bool) -> Result<()> {
    let rate = rec.sample_rate();
    let fs = f64::from(rate);
    let wav_max = lsw_hw::wav::MAX_WAV_SAMPLES;
    let limit = match a.duration {
        Some(d) => {
            let n = (d * fs).round() as u64;
            if n == 0 {
                bail!("--duration {d}: less than one sample at {rate} Hz");
            }
            if n > wav_max {
                bail!(
                    "--duration {d}: a WAV file at {rate} Hz holds at most {:.0} s",
                    wav_max as f64 / fs
                );
            }
            n
        }
        None => wav_max,
    };
    let opts = RecordOptions {
        duration: Some(Duration::from_secs_f64(limit as f64 / fs)),
        ..RecordOptions::default()
    };
    let signals = signals()?;
    util::ensure_parent(&a.out)?;
    signals.start();
    let res = copy(rec, a, signals, &opts, replayable);
    signals.finish();
    res
}

fn copy<R: Recorder>(
    rec: R,
    a: &Args,
    signals: &Signals,
    opts: &RecordOptions,
    replayable: bool,
) -> Result<()> {
    let rate = rec.sample_rate();
    let fs = f64::from(rate);
    let out = &a.out;
    let mut sink = WavSink::create(out, rate)
        .with_context(|| format!("cannot record to {}", out.display()))?;
    let partial = sink.partial_path().to_path_buf();
    // On failure: drop the sink (its header is patched) and remove the `.partial` of a
    // replayable source, or name the one a device leaves.
    let fail = |sink: Option<WavSink>, e: anyhow::Error| -> anyhow::Error {
        drop(sink);
        if replayable {
            let _ = std::fs::remove_file(&partial);
            e
        } else {
            e.context(format!(
                "the samples recorded so far are in {} (lsw_hw::wav::recover_partial finishes it)",
                partial.display()
            ))
        }
    };
    let mut src = Controlled {
        inner: rec,
        signals,
        pace: a.realtime,
        start: None,
        stopped_by: None,
        next_sequence: 0,
        next_sample: 0,
    };
    let mut counter = GapCounter {
        sink: &mut sink,
        gap_blocks: 0,
    };
    let mut buf = vec![0.0_f32; a.block];
    let res = lsw_hw::record(&mut src, &mut counter, &mut buf, opts);
    let gap_blocks = counter.gap_blocks;
    let stats = match res {
        Ok(stats) => stats,
        Err(e) => {
            let e = anyhow!("{e}").context(format!("cannot record to {}", out.display()));
            return Err(fail(Some(sink), e));
        }
    };
    let in_file = stats.samples + stats.dropped;
    if in_file == 0 {
        let why = match src.stopped_by {
            Some(sig) => format!("stopped by {sig} before the first sample"),
            None => format!("--source {} gave no sample", a.source),
        };
        // nothing was recorded: nothing to keep, whatever the source
        drop(sink);
        let _ = std::fs::remove_file(&partial);
        bail!("nothing was recorded to {}: {why}", out.display());
    }
    if let Err(e) = sink.finish() {
        let e = anyhow!("{e}").context(format!("cannot finish {}", out.display()));
        return Err(fail(None, e));
    }
    let why = match (src.stopped_by, stats.end) {
        (Some(sig), _) => format!("stopped by {sig}"),
        (None, RecordEnd::Duration) if a.duration.is_some() => "--duration reached".into(),
        (None, RecordEnd::Duration) => "stopped at the most samples a WAV file holds".into(),
        (None, _) => "end of the source".into(),
    };
    eprintln!(
        "record: {in_file} samples ({:.3} s at {rate} Hz) in {} blocks to {}; dropped {} samples in {gap_blocks} blocks; {why}",
        in_file as f64 / fs,
        stats.blocks,
        out.display(),
        stats.dropped,
    );
    Ok(())
}

#[cfg(feature = "live-audio")]
fn device(a: &Args) -> Result<()> {
    let cfg = lsw_hw::live::LiveConfig::default();
    let rec = lsw_hw::live::LiveRecorder::open(&cfg)
        .context("--source device: cannot open the input device")?;
    record_from(rec, a, false)
}

#[cfg(not(feature = "live-audio"))]
fn device(_a: &Args) -> Result<()> {
    bail!("--source device: this aurasense was built without the live-audio feature (cargo build -p aurasense-cli --features live-audio)")
}
