//! The live pipeline at 96 kHz with the paper's network (7 x Conv1d 256 ch, kernel 7,
//! stride 2; the pipeline's four feature channels), on one core, f32 and int8.
//!
//! - `pipeline_96k/<precision>/1s_in_10ms_blocks`: criterion's time to process one
//!   second of audio in 0.01 s blocks (100 windows, 10 decisions), after the 0.3 s
//!   context has filled. Time per second of audio = the CPU share of real time (one
//!   thread: wall time is CPU time).
//! - After the criterion groups, a latency run per precision: 60 s of audio in 0.01 s
//!   blocks, the wall time of every `step` whose block completes a decision (its last
//!   sample is the last sample of the decision's 0.1 s hop, so that time is the
//!   decision's latency), printed as p50 / p99 / max over the 600 decisions.
//! - Then what `aurasense detect` does with a long recording: 60 s through
//!   `offline::run_samples` (blocks of 32 windows), printed as the real-time factor.
//!
//! The weights are random (`CnnWeights::init`): the forward pass costs the same for any
//! values. int8 is calibrated on the benchmark signal itself. Run:
//! `cargo bench -p lsw-runtime --bench pipeline`.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]
use std::time::{Duration, Instant};

use criterion::{criterion_group, BatchSize, Criterion};
use lsw_detect::DetectorConfig;
use lsw_dsp::frontend::FrontEndConfig;
use lsw_hw::MemoryRecorder;
use lsw_nn::{CnnConfig, CnnWeights, Feature};
use lsw_runtime::{
    offline, DetectorInfo, Model, NullSink, Output, Pipeline, PipelineConfig, Precision, Step,
    ThresholdSource,
};

#[path = "../tests/common/signal.rs"]
mod signal;

const FS: u32 = 96_000;
const CARRIER: f64 = 19_000.0;
/// 0.01 s.
const BLOCK: usize = 960;

fn model() -> Model {
    let cfg = CnnConfig {
        front_end: Some(FrontEndConfig::for_signal(f64::from(FS), CARRIER)),
        features: vec![
            Feature::Envelope,
            Feature::PhaseDeviation,
            Feature::ContextEnvelope,
            Feature::ContextPhase,
        ],
        ..CnnConfig::paper()
    };
    let det = DetectorInfo {
        detector: DetectorConfig::default(),
        threshold_source: ThresholdSource::Paper,
        ..DetectorInfo::default()
    };
    let m = Model::new(CnnWeights::init(&cfg, 1).unwrap(), det).unwrap();
    let x = signal(2 * FS as usize, 9);
    let q = m.calibrate_int8([x.as_slice()], 2, 256).unwrap();
    m.with_int8(q).unwrap()
}

/// The tests' signal (`tests/common/signal.rs`) at 96 kHz and 19 kHz.
fn signal(n: usize, seed: u64) -> Vec<f32> {
    signal::wobbling_carrier(n, seed, FS, CARRIER)
}

fn live_config(precision: Precision) -> PipelineConfig {
    PipelineConfig {
        block_len: BLOCK,
        precision,
        ..PipelineConfig::default()
    }
    .for_files(&model_cache())
}

/// The model, built once (calibration runs the f32 network).
fn model_cache() -> Model {
    use std::sync::OnceLock;
    static M: OnceLock<Model> = OnceLock::new();
    M.get_or_init(model).clone()
}

/// A pipeline over `seconds` of audio whose first `preroll_s` have been processed.
fn primed(
    precision: Precision,
    seconds: f64,
    preroll_s: f64,
) -> Pipeline<MemoryRecorder, NullSink> {
    let m = model_cache();
    let x = signal((seconds * f64::from(FS)) as usize, 1);
    let rec = MemoryRecorder::new(x, FS, BLOCK).unwrap();
    let mut p = Pipeline::new(rec, &m, &live_config(precision), NullSink).unwrap();
    for _ in 0..(preroll_s * f64::from(FS)) as usize / BLOCK {
        p.step(&mut |_| {}).unwrap();
    }
    p
}

fn bench_pipeline(c: &mut Criterion) {
    let mut group = c.benchmark_group("pipeline_96k");
    group.sample_size(10);
    group.warm_up_time(Duration::from_secs(2));
    group.measurement_time(Duration::from_secs(8));
    for precision in [Precision::F32, Precision::Int8] {
        group.bench_function(format!("{precision}/1s_in_10ms_blocks"), |b| {
            b.iter_batched_ref(
                || primed(precision, 1.4, 0.35),
                |p| {
                    for _ in 0..100 {
                        p.step(&mut |_| {}).unwrap();
                    }
                },
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn latency_and_offline() {
    for precision in [Precision::F32, Precision::Int8] {
        let mut p = primed(precision, 61.0, 0.0);
        let mut lat = Vec::new();
        let t_all = Instant::now();
        loop {
            let mut decided = false;
            let t = Instant::now();
            let s = p
                .step(&mut |o| decided |= matches!(o, Output::Decision(_)))
                .unwrap();
            let dt = t.elapsed().as_secs_f64();
            if matches!(s, Step::End) {
                break;
            }
            if decided {
                lat.push(dt * 1e3);
            }
        }
        let total = t_all.elapsed().as_secs_f64();
        lat.sort_by(f64::total_cmp);
        println!(
            "pipeline_96k/{precision} decision latency over {} decisions: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; {:.1} % of real time over 61 s ({})",
            lat.len(),
            percentile(&lat, 0.5),
            percentile(&lat, 0.99),
            lat.last().copied().unwrap_or(f64::NAN),
            100.0 * total / 61.0,
            p.kernel(),
        );
        let m = model_cache();
        let x = signal(60 * FS as usize, 2);
        let cfg = PipelineConfig {
            block_len: 32 * BLOCK,
            precision,
            ..PipelineConfig::default()
        }
        .for_files(&m);
        let t = Instant::now();
        let run = offline::run_samples(x, FS, &m, &cfg).unwrap();
        let secs = t.elapsed().as_secs_f64();
        println!(
            "offline_96k/{precision} (what `aurasense detect` runs): 60 s of audio, {} windows in {secs:.2} s: {:.2}x real time",
            run.windows.len(),
            60.0 / secs
        );
    }
}

criterion_group!(benches, bench_pipeline);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    // `cargo test --benches` runs this binary with `--bench` absent: skip the long runs
    if std::env::args().any(|a| a == "--bench") {
        latency_and_offline();
    }
}
