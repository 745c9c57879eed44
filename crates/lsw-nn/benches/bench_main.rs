//! Per-window inference latency of the paper's CNN (7 x Conv1d 256 ch, kernel 7, stride 2,
//! 2 input channels x 960 samples), batch 1 and 10, on 1 and 2 CPU threads.
//!
//! Threads: candle's CPU matmul asks `candle_core::utils::get_num_threads()` (which reads
//! `RAYON_NUM_THREADS` on every call) and runs gemm on the current rayon pool; each
//! thread count therefore runs inside its own `rayon::ThreadPool` with the variable set to
//! match. Run: `cargo bench -p lsw-nn --bench bench_main`. Criterion reports time per call;
//! divide by the batch for per-window latency (the throughput line gives windows/s).
#![allow(clippy::unwrap_used, clippy::expect_used)]
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use lsw_nn::{CnnConfig, CnnModel, Device};

fn bench_cnn(c: &mut Criterion) {
    let cfg = CnnConfig::paper();
    let model = CnnModel::new(&cfg, 0, &Device::Cpu).expect("paper model");
    let wl = model.window_len();
    for threads in [1usize, 2] {
        std::env::set_var("RAYON_NUM_THREADS", threads.to_string());
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("rayon pool");
        let mut group = c.benchmark_group(format!("cnn_paper_threads{threads}"));
        group.sample_size(20);
        for batch in [1usize, 10] {
            let x: Vec<f32> = (0..batch * wl)
                .map(|i| ((i * 7919 % 1000) as f32 / 500.0) - 1.0)
                .collect();
            let mut out = vec![0.0f32; batch];
            group.throughput(Throughput::Elements(batch as u64));
            group.bench_with_input(BenchmarkId::new("batch", batch), &batch, |b, _| {
                pool.install(|| b.iter(|| model.score_windows_into(&x, &mut out).expect("forward")))
            });
        }
        group.finish();
    }
}

criterion_group!(benches, bench_cnn);
criterion_main!(benches);
