//! `aurasense run`: the live pipeline on the simulator, a WAV file or a sound card,
//! with its events as JSON lines on stdout (the format of `detect`) and, with
//! `--sink udp:HOST:PORT`, the UDP heartbeat a robot listens to (one datagram per
//! 20 ms while the pipeline runs; silence means stop).
//!
//! Sources: `sim` or `sim:SCENARIO` streams the simulator's recordings of a scenario
//! one after another (default `field-moving-arm-static-object`, day 2 of the seed);
//! `wav:FILE` replays a mono WAV; `device` records the default input at the model's
//! rate (needs the `live-audio` feature).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use lsw_hw::{Recorder, StopSink};
use lsw_runtime::{
    HeartbeatConfig, JsonLines, Model, NullSink, Output, Pipeline, PipelineConfig, ThresholdSource,
    UdpHeartbeat,
};

use crate::util;

/// Longest `--duration`, seconds (one day).
const MAX_DURATION_S: f64 = 86_400.0;

/// Options of `aurasense run`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Where samples come from: `sim[:SCENARIO]`, `wav:FILE` or `device`.
    #[arg(long, default_value = "sim")]
    pub source: String,
    /// The model folder.
    #[arg(long, value_name = "MODEL_DIR")]
    pub model: PathBuf,
    /// Send the heartbeat to `udp:HOST:PORT` (e.g. udp:127.0.0.1:9870).
    #[arg(long)]
    pub sink: Option<String>,
    /// Pace the source to real time (a WAV or the simulator otherwise runs as fast as
    /// it can).
    #[arg(long)]
    pub realtime: bool,
    /// Stop after this many seconds of stream time (default: the end of the source).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Seed of the simulator source.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Decision threshold on the 0.3 s mean score (default: the model's).
    #[arg(long)]
    pub threshold: Option<f64>,
    /// Heartbeat period, ms.
    #[arg(long, default_value_t = 20)]
    pub period_ms: u64,
    /// CPU threads of the CNN (all cores by default).
    #[arg(long)]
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
    realtime: bool,
    max_samples: Option<u64>,
}

fn drive<R: Recorder, S: StopSink>(
    rec: R,
    model: &Model,
    sink: S,
    limits: &Limits,
) -> Result<lsw_runtime::PipelineStats> {
    let mut p = Pipeline::new(rec, model, &PipelineConfig::default(), sink)?;
    let fs = f64::from(p.sample_rate());
    let mut out = JsonLines::new(std::io::stdout().lock());
    let mut write_err = None;
    let start = Instant::now();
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
        let Some(info) = block else { break };
        let done = info.end_sample();
        if limits.realtime {
            let due = Duration::from_secs_f64(done as f64 / fs);
            if let Some(wait) = due.checked_sub(start.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        if limits.max_samples.is_some_and(|m| done >= m) {
            break;
        }
    }
    Ok(p.stats())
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
    let name = spec
        .strip_prefix("sim:")
        .unwrap_or(crate::data::STATIC_OBJECT_SCENARIO);
    let scenario: lsw_sim::Scenario = name.parse().with_context(|| format!("--source {spec}"))?;
    let cfg = lsw_sim::SimConfig::default();
    if f64::from(cfg.sample_rate) != model.front_end().sample_rate {
        bail!(
            "the simulator runs at {} Hz but the model expects {} Hz",
            cfg.sample_rate,
            model.front_end().sample_rate
        );
    }
    let opts = lsw_sim::ScenarioOptions {
        carrier_hz: Some(model.front_end().carrier_hz),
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
    lsw_nn::set_cpu_threads(util::threads(a.threads)?);
    if !(1..=1000).contains(&a.period_ms) {
        bail!("--period-ms {}: must lie in 1..=1000", a.period_ms);
    }
    let mut model = Model::load(&a.model)?;
    if let Some(t) = a.threshold {
        if !(t.is_finite() && (0.0..=1.0).contains(&t)) {
            bail!("--threshold {t}: must lie in [0, 1]");
        }
        model = model.with_threshold(t, ThresholdSource::Given)?;
    }
    let fs = model.front_end().sample_rate;
    let max_samples = match a.duration {
        None => None,
        Some(d) if d.is_finite() && d > 0.0 && d <= MAX_DURATION_S => Some((d * fs).ceil() as u64),
        Some(d) => bail!("--duration {d}: must lie in (0, {MAX_DURATION_S}] s"),
    };
    let limits = Limits {
        realtime: a.realtime,
        max_samples,
    };
    let stats = if a.source == "sim" || a.source.starts_with("sim:") {
        with_sink(sim_source(&a.source, &model, a.seed)?, &model, &a, &limits)?
    } else if let Some(file) = a.source.strip_prefix("wav:") {
        let rec = lsw_hw::WavRecorder::open(file, None)
            .with_context(|| format!("--source {}: cannot open the WAV", a.source))?;
        with_sink(rec, &model, &a, &limits)?
    } else if a.source == "device" {
        device(&model, &a, &limits)?
    } else {
        bail!(
            "--source {:?}: expected sim, sim:SCENARIO, wav:FILE or device",
            a.source
        );
    };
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
        ..lsw_hw::live::LiveConfig::default()
    };
    let rec = lsw_hw::live::LiveRecorder::open(&cfg).context("cannot open the input device")?;
    with_sink(rec, model, a, limits)
}

#[cfg(not(feature = "live-audio"))]
fn device(_model: &Model, _a: &Args, _limits: &Limits) -> Result<lsw_runtime::PipelineStats> {
    bail!("--source device: this aurasense was built without the live-audio feature (cargo build --features live-audio)")
}
