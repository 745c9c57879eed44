//! Per-window latency of the paper's CNN (7 x Conv1d 256 ch, kernel 7, stride 2) with
//! 2 input channels x 960 samples (envelope, phase deviation) on the int8 path
//! (`lsw_nn::engine::Int8Engine`), for every GEMM kernel this machine runs, at batch 1
//! and 10, on 1 and 2 threads; the f32 engine alongside as the baseline.
//!
//! Run: `cargo bench -p lsw-nn --bench int8`. Criterion reports time per call; divide by
//! the batch for per-window latency (the throughput line gives windows/s). The paper
//! network is 217 M multiply-adds (436 MFLOP) per window.
//!
//! The group `qgemm_paper_layers` times the int8 GEMM alone (`engine::qgemm`, weights
//! prepacked and hot in cache) on the seven layer shapes of that network at batch 1
//! (`m` rows x `kdim` x 256 columns), per kernel, on 1 and 2 threads:
//! `cargo bench -p lsw-nn --bench int8 -- qgemm`.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use lsw_nn::engine::{
    qgemm, Engine, EngineConfig, Int8Calibration, Int8Engine, Int8Workspace, Kernel, PackedB,
    Workspace,
};
use lsw_nn::{CnnConfig, CnnModel, Device, Feature};

fn inputs(n: usize, wl: usize, salt: usize) -> Vec<f32> {
    (0..n * wl)
        .map(|i| (((i + salt) * 7919 % 1000) as f32 / 500.0) - 1.0)
        .collect()
}

fn bench_int8(c: &mut Criterion) {
    let cfg = CnnConfig {
        features: vec![Feature::Envelope, Feature::PhaseDeviation],
        ..CnnConfig::paper()
    };
    let model = CnnModel::new(&cfg, 0, &Device::Cpu).expect("paper model");
    let f32_engine = Engine::from_model(&model).expect("engine");
    let wl = f32_engine.window_len();
    let calib =
        Int8Calibration::from_windows(&f32_engine, &inputs(16, wl, 17), 16).expect("calibration");
    let kernels = Kernel::available();
    eprintln!(
        "int8 kernels on this machine: {}",
        kernels
            .iter()
            .map(|k| k.name())
            .collect::<Vec<_>>()
            .join(", ")
    );
    for threads in [1usize, 2] {
        let config = EngineConfig { threads };
        let f32e = Engine::with_config(&model, config).expect("engine");
        let mut fws = Workspace::new(&f32e, 10);
        let mut group = c.benchmark_group(format!("int8_paper_in2_threads{threads}"));
        group.sample_size(20);
        group.warm_up_time(Duration::from_secs(1));
        group.measurement_time(Duration::from_secs(3));
        for batch in [1usize, 10] {
            let x = inputs(batch, wl, 0);
            let mut out = vec![0.0f32; batch];
            group.throughput(Throughput::Elements(batch as u64));
            for &kernel in &kernels {
                let q = Int8Engine::with_kernel(&f32_engine, &calib, config, kernel).expect("int8");
                let mut ws = Int8Workspace::new(&q, 10);
                // The portable reference is ~100x slower: fewer samples.
                group.sample_size(if kernel == Kernel::Portable { 10 } else { 20 });
                group.bench_with_input(BenchmarkId::new(kernel.name(), batch), &batch, |b, &n| {
                    b.iter(|| q.forward(&x, n, &mut ws, &mut out).expect("int8 forward"))
                });
            }
            group.bench_with_input(BenchmarkId::new("f32-engine", batch), &batch, |b, &n| {
                b.iter(|| {
                    f32e.forward(&x, n, &mut fws, &mut out)
                        .expect("f32 forward")
                })
            });
        }
        group.finish();
    }
}

/// The paper network's GEMMs at batch 1 with 2 input channels: `(m, kdim, lda)`, `n`
/// = 256 (layer 1: kdim 7 x 2, rows 2 x 2 apart; layers 2-7: kdim 7 x 256, rows 2 x 256
/// apart).
const LAYERS: [(usize, usize, usize); 7] = [
    (480, 14, 4),
    (240, 1792, 512),
    (120, 1792, 512),
    (60, 1792, 512),
    (30, 1792, 512),
    (15, 1792, 512),
    (8, 1792, 512),
];

fn bench_qgemm(c: &mut Criterion) {
    const N: usize = 256;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("rayon pool");
    let mut group = c.benchmark_group("qgemm_paper_layers");
    group.warm_up_time(Duration::from_millis(500));
    group.measurement_time(Duration::from_secs(1));
    for &(m, kdim, lda) in &LAYERS {
        let a: Vec<u8> = (0..(m - 1) * lda + kdim + 64)
            .map(|i| (i * 7919 % 251) as u8)
            .collect();
        let w: Vec<i8> = (0..kdim * N)
            .map(|i| ((i * 104_729 % 255) as i32 - 127) as i8)
            .collect();
        let b = PackedB::new(&w, kdim, N).expect("packed weights");
        let mut out = vec![0i32; m * N];
        group.throughput(Throughput::Elements((2 * m * kdim * N) as u64));
        for kernel in Kernel::available() {
            for threads in [1usize, 2] {
                if kernel == Kernel::Portable && threads == 2 {
                    continue;
                }
                group.sample_size(if kernel == Kernel::Portable { 10 } else { 30 });
                let p = (threads == 2).then_some(&pool);
                let id = BenchmarkId::new(
                    format!("{}/threads{threads}", kernel.name()),
                    format!("m{m}_k{kdim}"),
                );
                group.bench_function(id, |bench| {
                    bench.iter(|| qgemm(kernel, &a, m, lda, &b, &mut out, p).expect("qgemm"))
                });
            }
        }
    }
    group.finish();
}

criterion_group!(benches, bench_int8, bench_qgemm);
criterion_main!(benches);
