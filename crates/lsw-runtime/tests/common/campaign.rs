//! The fault-injection campaign on the simulator, shared by
//! `crates/lsw-runtime/tests/fault_injection.rs` (a reduced count in CI) and
//! `examples/reliability.rs` (the full count, which writes the table of
//! `docs/reliability.md`).
//!
//! For every fault kind and seed: a simulated recording (moving arm or static arm,
//! obstacle approaches and obstacle-free runs, the seed picks which), one fault at a
//! random time with a random length and severity, through the real `Pipeline` with an
//! untrained CNN whose detector never fires (threshold 1), so that every stop is the
//! watchdog's. The watchdog is calibrated once from healthy recordings of another
//! seed. Checked per injection: the first fault stop names the injected fault, it
//! comes within 50 ms of stream time of the first faulty sample, the pipeline does not
//! panic or fail, and no clear comes while the fault lasts or within the hold after it.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use lsw_detect::DetectorConfig;
use lsw_dsp::frontend::FrontEndConfig;
use lsw_hw::MemoryRecorder;
use lsw_nn::{CnnConfig, CnnModel, Device};
use lsw_runtime::inject::{FaultInjector, InjectedFault, Injection};
use lsw_runtime::{
    DetectorInfo, Event, EventKind, ManualClock, Model, NullSink, Output, Pipeline, PipelineConfig,
    Reason, ThresholdSource, WatchdogCalibrator, WatchdogConfig,
};
use lsw_sim::{Scenario, ScenarioOptions, SimConfig, Simulator, TrialSpec};

/// The response time every fault must meet, seconds of stream time.
pub const BOUND_S: f64 = 0.05;
/// Seed of the calibration recordings (never one of the injection seeds).
const CALIBRATION_SEED: u64 = 1_000_003;
/// The kinds, in table order.
pub const KINDS: [&str; 9] = [
    "carrier-loss",
    "disconnect",
    "clipping",
    "non-finite",
    "dc-drift",
    "dropped-blocks",
    "repeated-block",
    "stall",
    "deadline",
];

/// splitmix64: the campaign's random draws.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// What one kind's injections gave.
#[derive(Debug, Clone, Default)]
pub struct Outcome {
    /// The fault kind.
    pub kind: &'static str,
    /// Injections made.
    pub injections: usize,
    /// Stops with the right reason within the bound.
    pub in_time: usize,
    /// First fault stops with another reason.
    pub wrong_reason: usize,
    /// Injections with a clear while the fault or its hold lasted.
    pub early_clears: usize,
    /// Runs that returned an error.
    pub errors: usize,
    /// Injections that cleared again after the fault (recovery).
    pub recovered: usize,
    /// Injections whose recording went on long enough after the fault to clear (the
    /// hold and a decision whose 0.61 s input lies after the fault, plus one 0.1 s hop).
    pub with_room: usize,
    /// Stream-time latencies of the stops, ms.
    pub latencies_ms: Vec<f64>,
    /// What went wrong, for the report.
    pub failures: Vec<String>,
}

impl Outcome {
    /// The worst latency, ms.
    pub fn worst_ms(&self) -> f64 {
        self.latencies_ms.iter().copied().fold(0.0, f64::max)
    }

    /// The median latency, ms.
    pub fn median_ms(&self) -> f64 {
        let mut v = self.latencies_ms.clone();
        v.sort_by(f64::total_cmp);
        if v.is_empty() {
            return f64::NAN;
        }
        v[v.len() / 2]
    }
}

/// An untrained paper-rate CNN (2 layers of 4 channels: cheap) whose detector never
/// fires.
pub fn model() -> Model {
    let fe = FrontEndConfig::for_signal(96_000.0, 19_000.0);
    let cfg = CnnConfig {
        front_end: Some(fe),
        layers: 2,
        channels: 4,
        ..CnnConfig::paper()
    };
    let cnn = CnnModel::new(&cfg, 7, &Device::Cpu).unwrap();
    let det = DetectorInfo {
        detector: DetectorConfig {
            threshold: 1.0,
            ..DetectorConfig::default()
        },
        threshold_source: ThresholdSource::Given,
        ..DetectorInfo::default()
    };
    Model::new(cnn.weights().unwrap(), det).unwrap()
}

fn trials(seed: u64, scenario: Scenario) -> Vec<TrialSpec> {
    let opts = ScenarioOptions {
        trials: Some(1),
        days: Some(1),
        negatives_per_day: Some(2),
        ..ScenarioOptions::default()
    };
    lsw_sim::scenario_trials(&SimConfig::default(), scenario, seed, &opts).unwrap()
}

fn simulate(seed: u64, spec: &TrialSpec) -> Vec<f32> {
    let sim = Simulator::new(SimConfig::default(), seed).unwrap();
    sim.simulate_recording(spec).unwrap().samples
}

/// The watchdog calibrated from healthy recordings of [`CALIBRATION_SEED`] (moving
/// and static arm).
pub fn calibrated(model: &Model) -> WatchdogConfig {
    let mut cal = WatchdogCalibrator::new(model.front_end(), 0.005).unwrap();
    for scenario in [Scenario::FieldMovingArm, Scenario::FieldStaticArm] {
        for spec in trials(CALIBRATION_SEED, scenario) {
            cal.add(&simulate(CALIBRATION_SEED, &spec)).unwrap();
        }
    }
    cal.finish().unwrap().1
}

fn fault_of(kind: &str, rng: &mut Rng) -> InjectedFault {
    match kind {
        "carrier-loss" => InjectedFault::CarrierLoss {
            factor: rng.uniform(30.0, 200.0),
            noise_rms: 2e-4,
        },
        "disconnect" => InjectedFault::Disconnect,
        "clipping" => InjectedFault::Clipping {
            gain: rng.uniform(5.0, 20.0),
        },
        "non-finite" => InjectedFault::NonFinite,
        "dc-drift" => InjectedFault::DcDrift {
            offset: rng.uniform(0.1, 0.4)
                * if rng.next().is_multiple_of(2) {
                    1.0
                } else {
                    -1.0
                },
        },
        "dropped-blocks" => InjectedFault::DroppedBlocks,
        "repeated-block" => InjectedFault::RepeatedBlock,
        "stall" => InjectedFault::Stall {
            delay: Duration::from_millis(50 + rng.next() % 450),
        },
        _ => InjectedFault::Deadline {
            delay: Duration::from_millis(60 + rng.next() % 200),
        },
    }
}

/// One injection of `kind` with `seed`; adds its result to `out`.
fn inject_one(
    model: &Model,
    watchdog: &WatchdogConfig,
    kind: &'static str,
    seed: u64,
    out: &mut Outcome,
) {
    let mut rng = Rng(seed
        .wrapping_mul(31)
        .wrapping_add(KINDS.iter().position(|k| *k == kind).unwrap_or(0) as u64));
    let scenario = if seed.is_multiple_of(2) {
        Scenario::FieldMovingArm
    } else {
        Scenario::FieldStaticArm
    };
    let specs = trials(seed, scenario);
    let spec = &specs[(rng.next() % specs.len() as u64) as usize];
    let x = simulate(seed, spec);
    let fs = 96_000.0;
    // an excerpt: 1.2-2.0 s before the fault (the first decision comes at 0.61 s), the
    // fault of 0.05-0.5 s, and 1.6 s after it (hold 0.5 s + a clean decision's 0.61 s)
    let pre = rng.uniform(1.2, 2.0);
    let len_s = rng.uniform(0.05, 0.5);
    let post = 1.6;
    let total = ((pre + len_s + post) * fs) as usize;
    let offset = if x.len() > total {
        (rng.next() % (x.len() - total) as u64) as usize
    } else {
        0
    };
    let excerpt = x[offset..(offset + total).min(x.len())].to_vec();
    let fault = fault_of(kind, &mut rng);
    let inj = Injection {
        fault,
        start: (pre * fs) as u64,
        len: (len_s * fs) as u64,
    };
    out.injections += 1;
    let clock = ManualClock::new();
    let rec = MemoryRecorder::new(excerpt, 96_000, 960).unwrap();
    let injector = FaultInjector::new(rec, inj, clock.clone(), seed);
    let sink = injector.sink(NullSink);
    let config = PipelineConfig {
        watchdog: Some(watchdog.clone()),
        ..PipelineConfig::default()
    };
    let mut p = Pipeline::new(injector, model, &config, sink)
        .unwrap()
        .with_clock(clock);
    let mut events: Vec<Event> = Vec::new();
    let res = p.run(&mut |o| {
        if let Output::Event(e) = o {
            events.push(*e);
        }
    });
    if let Err(e) = res {
        out.errors += 1;
        out.failures.push(format!("{kind} seed {seed}: {e}"));
        return;
    }
    let Some(stop) = events
        .iter()
        .find(|e| e.kind == EventKind::Stop && matches!(e.reason, Reason::Fault(_)))
    else {
        out.failures
            .push(format!("{kind} seed {seed}: no fault stop"));
        return;
    };
    if stop.reason != Reason::Fault(fault.expected()) {
        out.wrong_reason += 1;
        out.failures
            .push(format!("{kind} seed {seed}: stopped for {}", stop.reason));
        return;
    }
    // the first faulty sample: lost blocks exist only as the gap before the next block
    let first = if fault == InjectedFault::DroppedBlocks {
        inj.end().div_ceil(960) * 960
    } else {
        inj.start
    };
    let latency_ms = (stop.at.sample as f64 - first as f64) / fs * 1e3;
    out.latencies_ms.push(latency_ms);
    if latency_ms <= BOUND_S * 1e3 && stop.at.sample >= inj.start {
        out.in_time += 1;
    } else {
        out.failures
            .push(format!("{kind} seed {seed}: stop after {latency_ms:.1} ms"));
    }
    // a repeated or late block is one event, over when it is seen; the others last
    // their span
    let fault_end = match fault {
        InjectedFault::RepeatedBlock | InjectedFault::Stall { .. } => stop.at.sample,
        _ => inj.end().max(stop.at.sample),
    };
    let hold = (watchdog.clear_after_s * fs) as u64;
    let early = events
        .iter()
        .any(|e| e.kind == EventKind::Clear && e.at >= stop.at && e.at.sample < fault_end + hold);
    if early {
        out.early_clears += 1;
        out.failures
            .push(format!("{kind} seed {seed}: cleared during the fault"));
    }
    if events
        .iter()
        .any(|e| e.kind == EventKind::Clear && e.at > stop.at)
    {
        out.recovered += 1;
    }
    // room to clear: the hold and a decision whose input (0.61 s) is all after the
    // fault, plus one 0.1 s hop
    let after_s = (p.stats().samples as f64 - fault_end as f64) / fs;
    if after_s >= watchdog.clear_after_s.max(0.61) + 0.1 {
        out.with_room += 1;
    }
}

/// Every kind over seeds `1..=seeds`.
pub fn run(seeds: u64) -> Vec<Outcome> {
    let model = model();
    let watchdog = calibrated(&model);
    KINDS
        .iter()
        .map(|&kind| {
            let mut out = Outcome {
                kind,
                ..Outcome::default()
            };
            for seed in 1..=seeds {
                inject_one(&model, &watchdog, kind, seed, &mut out);
            }
            out
        })
        .collect()
}

/// Healthy recordings of seeds `1..=seeds` (moving arm, with approaches and
/// obstacle-free runs, and the static arm) through the calibrated pipeline: fault
/// stops and hours of audio.
pub fn healthy(seeds: u64) -> (u64, f64, Vec<String>) {
    let model = model();
    let watchdog = calibrated(&model);
    let mut faults = 0;
    let mut samples = 0u64;
    let mut what = Vec::new();
    for seed in 1..=seeds {
        for scenario in [Scenario::FieldMovingArm, Scenario::FieldStaticArm] {
            for spec in trials(seed, scenario) {
                let x = simulate(seed, &spec);
                samples += x.len() as u64;
                let clock = ManualClock::new();
                let rec = MemoryRecorder::new(x, 96_000, 960).unwrap();
                let config = PipelineConfig {
                    watchdog: Some(watchdog.clone()),
                    ..PipelineConfig::default()
                };
                let mut p = Pipeline::new(rec, &model, &config, NullSink)
                    .unwrap()
                    .with_clock(clock);
                let mut events = Vec::new();
                p.run(&mut |o| {
                    if let Output::Event(e) = o {
                        events.push(*e);
                    }
                })
                .unwrap();
                for e in events
                    .iter()
                    .filter(|e| matches!(e.reason, Reason::Fault(_)) && e.kind == EventKind::Stop)
                {
                    faults += 1;
                    what.push(format!(
                        "{} seed {seed}: {} at {:.3} s",
                        spec.id,
                        e.reason,
                        e.time_s()
                    ));
                }
            }
        }
    }
    (faults, samples as f64 / 96_000.0 / 3600.0, what)
}

/// The markdown table of `docs/reliability.md`.
pub fn table(outcomes: &[Outcome], healthy: (u64, f64)) -> String {
    let mut s = String::from(
        "| fault | injections | stops in time (≤ 50 ms, right reason) | worst latency | median latency | clears during the fault | cleared after it (of those with room to) |\n|---|---|---|---|---|---|---|\n",
    );
    for o in outcomes {
        s.push_str(&format!(
            "| {} | {} | {} | {:.1} ms | {:.1} ms | {} | {} ({}) |\n",
            if o.kind == "repeated-block" {
                "`fault:dropped-blocks` (a repeated block)".to_string()
            } else {
                format!("`fault:{}`", o.kind)
            },
            o.injections,
            o.in_time,
            o.worst_ms(),
            o.median_ms(),
            o.early_clears,
            o.recovered,
            o.with_room
        ));
    }
    let (faults, hours) = healthy;
    s.push_str(&format!(
        "\nHealthy recordings: {faults} fault stops in {hours:.3} h of audio ({:.1} false faults per hour).\n",
        if hours > 0.0 { faults as f64 / hours } else { f64::NAN }
    ));
    s
}
