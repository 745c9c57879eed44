//! Per-window latency of the paper's CNN (7 x Conv1d 256 ch, kernel 7, stride 2) with
//! 4 input channels x 960 samples (the pipeline's default features: envelope, phase,
//! context envelope, context phase): the candle-free engine (`lsw_nn::engine`, batch
//! norm folded, faer GEMMs) against candle's eval forward (`score_windows_into`), at
//! batch 1 and 10, on 1 and 2 threads.
//!
//! Threads: the engine runs its GEMMs on its own rayon pool of `EngineConfig::threads`
//! (none for 1); candle reads `RAYON_NUM_THREADS` on every matmul and runs on the current
//! rayon pool, so its figures run inside a pool of that size with the variable set to
//! match. Run: `cargo bench -p lsw-nn --bench engine`. Criterion reports time per call;
//! divide by the batch for per-window latency (the throughput line gives windows/s).
#![allow(clippy::unwrap_used, clippy::expect_used)]
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use lsw_nn::engine::{Engine, EngineConfig, Workspace};
use lsw_nn::{CnnConfig, CnnModel, Device, Feature};

fn bench_engine(c: &mut Criterion) {
    let cfg = CnnConfig {
        features: vec![
            Feature::Envelope,
            Feature::PhaseDeviation,
            Feature::ContextEnvelope,
            Feature::ContextPhase,
        ],
        ..CnnConfig::paper()
    };
    let model = CnnModel::new(&cfg, 0, &Device::Cpu).expect("paper model");
    let wl = model.window_len();
    for threads in [1usize, 2] {
        std::env::set_var("RAYON_NUM_THREADS", threads.to_string());
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("rayon pool");
        let engine = Engine::with_config(&model, EngineConfig { threads }).expect("engine");
        let mut ws = Workspace::new(&engine, 10);
        let mut group = c.benchmark_group(format!("paper_in4_threads{threads}"));
        group.sample_size(20);
        group.warm_up_time(Duration::from_secs(2));
        group.measurement_time(Duration::from_secs(4));
        for batch in [1usize, 10] {
            let x: Vec<f32> = (0..batch * wl)
                .map(|i| ((i * 7919 % 1000) as f32 / 500.0) - 1.0)
                .collect();
            let mut out = vec![0.0f32; batch];
            group.throughput(Throughput::Elements(batch as u64));
            group.bench_with_input(BenchmarkId::new("engine", batch), &batch, |b, &n| {
                b.iter(|| {
                    engine
                        .forward(&x, n, &mut ws, &mut out)
                        .expect("engine forward")
                })
            });
            group.bench_with_input(BenchmarkId::new("candle", batch), &batch, |b, _| {
                pool.install(|| b.iter(|| model.score_windows_into(&x, &mut out).expect("forward")))
            });
        }
        group.finish();
    }
}

criterion_group!(benches, bench_engine);
criterion_main!(benches);
