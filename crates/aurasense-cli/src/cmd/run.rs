//! `aurasense run`: the live pipeline on the simulator, a WAV file or a sound card,
//! with its events as JSON lines on stdout (the format of `detect`) and, with
//! `--sink udp:HOST:PORT`, the UDP heartbeat a robot listens to (one datagram per
//! 20 ms while the pipeline runs; silence means stop).
//!
//! Sources: `sim` or `sim:SCENARIO` streams the simulator's recordings of a scenario
//! one after another (default `field-moving-arm-static-object`, day 2 of the seed);
//! `wav:FILE` replays a mono WAV; `device` records the default input at the model's
//! rate (needs the `live-audio` feature).
//!
//! The watchdog (lsw-runtime) runs on every source with the model's calibrated
//! thresholds. Its wall-clock checks run where the stream is live: on a device, and
//! with `--realtime`, where a capture thread paces the file or the simulator and hands
//! its blocks over through lsw-runtime's wait-free capture ring, exactly as a device
//! would; a block later than `--stall-ms` (default 40) is a `fault:stall` stop, a block
//! whose processing takes longer than `--deadline-ms` (default 50) a `fault:deadline`
//! stop, and ring overruns become `fault:dropped-blocks`. Without `--realtime` a file
//! or the simulator runs as fast as it can, and these checks would measure this
//! machine's load, not the sensor: they are off.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use lsw_hw::{Recorder, StopSink};
use lsw_runtime::{
    spawn_capture, CaptureConfig, HeartbeatConfig, JsonLines, Model, NullSink, Output, Paced,
    Pipeline, PipelineConfig, Precision, Step, ThresholdSource, UdpHeartbeat, WatchdogConfig,
};

use crate::util;

/// Longest `--duration`, seconds (one day).
const MAX_DURATION_S: f64 = 86_400.0;
/// Heartbeat periods `--period-ms` accepts.
const PERIOD_MS_RANGE: (u64, u64) = (1, 1000);
/// `--stall-ms` and `--deadline-ms` accept.
const WALL_MS_RANGE: (u64, u64) = (1, 10_000);

/// Options of `aurasense run`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Where samples come from: `sim[:SCENARIO]`, `wav:FILE` or `device`.
    #[arg(long, default_value = "sim")]
    pub source: String,
    /// The model folder.
    #[arg(long, value_name = "MODEL_DIR")]
    pub model: PathBuf,
    /// The CNN's forward pass: `f32` (default) or `int8` (needs the model's
    /// `int8.json`, see `aurasense quantize`).
    #[arg(long, value_name = "P", default_value = "f32", value_parser = util::parse_precision)]
    pub precision: Precision,
    /// Send the heartbeat to `udp:HOST:PORT` (e.g. udp:127.0.0.1:9870).
    #[arg(long)]
    pub sink: Option<String>,
    /// Pace the source to real time (a WAV or the simulator otherwise runs as fast as
    /// it can).
    #[arg(long)]
    pub realtime: bool,
    /// Stop after this many seconds of stream time, (0, 86400] (default: the end of
    /// the source). Too short for one window score is an error.
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Seed of the simulator source.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Decision threshold on the 0.3 s mean score, 0..=1 (default: the model's).
    #[arg(long)]
    pub threshold: Option<f64>,
    /// Heartbeat period, ms, 1..=1000.
    #[arg(long, value_name = "MS", default_value_t = 20, value_parser = util::parse_count)]
    pub period_ms: u64,
    /// Longest wall-clock gap between blocks of a live stream (a device, or
    /// `--realtime`) before a `fault:stall` stop, ms, 1..=10000 (default: the model's
    /// watchdog, 40).
    #[arg(long, value_name = "MS", value_parser = util::parse_count)]
    pub stall_ms: Option<u64>,
    /// Longest wall-clock processing time of a block of a live stream before a
    /// `fault:deadline` stop, ms, 1..=10000 (default: the model's watchdog, 50).
    #[arg(long, value_name = "MS", value_parser = util::parse_count)]
    pub deadline_ms: Option<u64>,
    /// CPU threads of the CNN, 0..=256 (default, or 0: all cores).
    #[arg(long, value_name = "N", value_parser = util::parse_size)]
    pub threads: Option<usize>,
}

/// Parses `udp:HOST:PORT`.
fn udp_target(s: &str) -> Result<std::net::SocketAddr> {
    let Some(addr) = s.strip_prefix("udp:") else {
        bail!("--sink {s:?}: expected udp:HOST:PORT");
    };
    use std::net::ToSocketAddrs;
    addr.to_socket_addrs()
        .with_context(|| format!("--sink {s:?}: not a HOST:PORT"))?
        .next()
        .with_context(|| format!("--sink {s:?}: no address"))
}

struct Limits {
    /// The stream is live (a device, or a file or the simulator paced through the
    /// capture ring): the watchdog's wall-clock checks apply.
    live: bool,
    max_samples: Option<u64>,
    /// The watchdog with the wall-clock limits of the flags.
    watchdog: WatchdogConfig,
    precision: Precision,
}

fn drive<R: Recorder, S: StopSink>(
    rec: R,
    model: &Model,
    sink: S,
    limits: &Limits,
) -> Result<lsw_runtime::PipelineStats> {
    let cfg = PipelineConfig {
        watchdog: Some(if limits.live {
            limits.watchdog.clone()
        } else {
            // as fast as it can: the wall-clock checks would measure this machine
            limits.watchdog.clone().without_wall_clock()
        }),
        precision: limits.precision,
        ..PipelineConfig::default()
    };
    let mut p = Pipeline::new(rec, model, &cfg, sink)?;
    let mut out = JsonLines::new(std::io::stdout().lock());
    let mut write_err = None;
    loop {
        let block = p.step(&mut |o| {
            if let Output::Event(e) = o {
                if let Err(err) = out.write(e) {
                    write_err.get_or_insert(err);
                }
            }
        })?;
        if let Some(e) = write_err.take() {
            return Err(e.into());
        }
        let info = match block {
            Step::Block(info) => info,
            Step::Missed => continue,
            Step::End => break,
        };
        if limits.max_samples.is_some_and(|m| info.end_sample() >= m) {
            break;
        }
    }
    let f = p.fault_counts();
    if f.total() > 0 {
        eprintln!("run: watchdog faults seen: {f:?}");
    }
    Ok(p.stats())
}

/// A file or the simulator: paced through the capture ring with `--realtime`, else
/// read directly as fast as it can.
fn file_like<R: Recorder + Send + 'static>(
    rec: R,
    model: &Model,
    a: &Args,
    limits: &Limits,
) -> Result<lsw_runtime::PipelineStats> {
    if !a.realtime {
        return with_sink(rec, model, a, limits);
    }
    let timeout = limits.watchdog.stall_s.unwrap_or(0.04);
    let cap = CaptureConfig {
        read_timeout: Duration::from_secs_f64(timeout),
        ..CaptureConfig::default()
    };
    let (ring, thread) = spawn_capture(Paced::new(rec), &cap)?;
    let live = Limits {
        live: true,
        max_samples: limits.max_samples,
        watchdog: limits.watchdog.clone(),
        precision: limits.precision,
    };
    let res = with_sink(ring, model, a, &live);
    let c = thread.stop();
    if c.overrun_blocks > 0 {
        eprintln!(
            "run: the capture ring overran: {} blocks ({} samples) lost",
            c.overrun_blocks, c.overrun_samples
        );
    }
    res
}

fn with_sink<R: Recorder>(
    rec: R,
    model: &Model,
    a: &Args,
    limits: &Limits,
) -> Result<lsw_runtime::PipelineStats> {
    match &a.sink {
        None => drive(rec, model, NullSink, limits),
        Some(s) => {
            let cfg = HeartbeatConfig {
                target: udp_target(s)?,
                period: Duration::from_millis(a.period_ms),
                ..HeartbeatConfig::default()
            };
            let hb = UdpHeartbeat::new(&cfg).context("cannot open the heartbeat socket")?;
            drive(rec, model, hb, limits)
        }
    }
}

fn sim_source(spec: &str, model: &Model, seed: u64) -> Result<lsw_sim::SimRecorder> {
    let cfg = lsw_sim::SimConfig::default();
    if f64::from(cfg.sample_rate) != model.front_end().sample_rate {
        bail!(
            "the simulator runs at {} Hz but the model expects {} Hz",
            cfg.sample_rate,
            model.front_end().sample_rate
        );
    }
    sim_playlist(spec, seed, Some(model.front_end().carrier_hz))
}

/// The `sim` / `sim:SCENARIO` source: the scenario's recordings (its held-out day 2,
/// when it has one) one after another, at the default simulator configuration, with
/// `carrier_hz` (the scenario's default when `None`).
pub(crate) fn sim_playlist(
    spec: &str,
    seed: u64,
    carrier_hz: Option<f64>,
) -> Result<lsw_sim::SimRecorder> {
    let name = spec
        .strip_prefix("sim:")
        .unwrap_or(crate::data::STATIC_OBJECT_SCENARIO);
    let scenario: lsw_sim::Scenario = name.parse().with_context(|| format!("--source {spec}"))?;
    let cfg = lsw_sim::SimConfig::default();
    let opts = lsw_sim::ScenarioOptions {
        carrier_hz,
        ..lsw_sim::ScenarioOptions::default()
    };
    let mut specs = lsw_sim::scenario_trials(&cfg, scenario, seed, &opts)?;
    // the held-out day of the field studies, when there is one
    if specs.iter().any(|s| s.day == 2) {
        specs.retain(|s| s.day == 2);
    }
    let sim = lsw_sim::Simulator::new(cfg, seed)?;
    Ok(lsw_sim::SimRecorder::playlist(&sim, &specs)?)
}

/// Runs `aurasense run`.
pub fn run(a: Args) -> Result<()> {
    super::svm::refuse(&a.model, "run")?;
    let threads = util::threads(a.threads)?;
    let (plo, phi) = PERIOD_MS_RANGE;
    util::check_count("--period-ms", a.period_ms, plo, phi, " ms")?;
    if let Some(t) = a.threshold {
        util::check_number("--threshold", t, 0.0, 1.0, "")?;
    }
    if let Some(d) = a.duration {
        if !(d.is_finite() && d > 0.0 && d <= MAX_DURATION_S) {
            bail!("--duration {d}: must be above 0 and at most {MAX_DURATION_S} s");
        }
    }
    lsw_nn::set_cpu_threads(threads);
    let mut model = Model::load(&a.model)?;
    if let Some(t) = a.threshold {
        model = model.with_threshold(t, ThresholdSource::Given)?;
    }
    let fs = model.front_end().sample_rate;
    let max_samples = a.duration.map(|d| (d * fs).ceil() as u64);
    let mut watchdog = model.watchdog().cloned().unwrap_or_default();
    let (wlo, whi) = WALL_MS_RANGE;
    if let Some(ms) = a.stall_ms {
        util::check_count("--stall-ms", ms, wlo, whi, " ms")?;
        watchdog.stall_s = Some(ms as f64 / 1e3);
    }
    if let Some(ms) = a.deadline_ms {
        util::check_count("--deadline-ms", ms, wlo, whi, " ms")?;
        watchdog.deadline_s = Some(ms as f64 / 1e3);
    }
    let limits = Limits {
        live: a.source == "device",
        max_samples,
        watchdog,
        precision: a.precision,
    };
    let stats = if a.source == "sim" || a.source.starts_with("sim:") {
        file_like(sim_source(&a.source, &model, a.seed)?, &model, &a, &limits)
            .with_context(|| format!("--source {}", a.source))?
    } else if let Some(file) = a.source.strip_prefix("wav:") {
        let rec = lsw_hw::WavRecorder::open(file, None)
            .with_context(|| format!("--source {}: cannot open the WAV", a.source))?;
        file_like(rec, &model, &a, &limits).with_context(|| format!("--source {}", a.source))?
    } else if a.source == "device" {
        device(&model, &a, &limits)?
    } else {
        bail!(
            "--source {:?}: expected sim, sim:SCENARIO, wav:FILE or device",
            a.source
        );
    };
    if stats.windows == 0 {
        bail!(
            "--source {}: {} samples ({:.3} s) gave no window score: nothing was monitored",
            a.source,
            stats.samples,
            stats.samples as f64 / fs
        );
    }
    eprintln!(
        "run: {} samples ({:.1} s), {} windows, {} stops, {} clears",
        stats.samples,
        stats.samples as f64 / fs,
        stats.windows,
        stats.stops,
        stats.clears
    );
    Ok(())
}

#[cfg(feature = "live-audio")]
fn device(model: &Model, a: &Args, limits: &Limits) -> Result<lsw_runtime::PipelineStats> {
    let cfg = lsw_hw::live::LiveConfig {
        sample_rate: model.front_end().sample_rate as u32,
        // a device that delivers nothing for the stall limit makes read time out: a
        // `fault:stall` stop while the pipeline keeps waiting
        read_timeout_s: limits.watchdog.stall_s.unwrap_or(0.04),
        ..lsw_hw::live::LiveConfig::default()
    };
    let rec = lsw_hw::live::LiveRecorder::open(&cfg).context("cannot open the input device")?;
    with_sink(rec, model, a, limits)
}

#[cfg(not(feature = "live-audio"))]
fn device(_model: &Model, _a: &Args, _limits: &Limits) -> Result<lsw_runtime::PipelineStats> {
    bail!("--source device: this aurasense was built without the live-audio feature (cargo build --features live-audio)")
}
