//! Criterion benches of the hot paths: the streaming detector and the ROC.
//!
//! Run with `cargo bench -p lsw-detect`; results are recorded in docs/detection.md.

#![allow(clippy::expect_used)]

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use lsw_detect::{Detector, DetectorConfig, EventCount, Intermediate, MeanDetector, Roc};

/// A deterministic score sequence in [0, 1] (a linear congruential generator).
fn scores(n: usize) -> Vec<f32> {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    (0..n)
        .map(|_| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        })
        .collect()
}

fn bench_detector(c: &mut Criterion) {
    // One minute of 0.01 s windows, fed in 0.1 s blocks (one hop per block).
    let x = scores(6000);
    let mut det = MeanDetector::new(&DetectorConfig::default()).expect("paper config is valid");
    let mut g = c.benchmark_group("mean_detector");
    g.throughput(Throughput::Elements(x.len() as u64));
    g.bench_function("one_minute_in_hops", |b| {
        b.iter(|| {
            det.reset();
            let mut sink = EventCount::default();
            for block in x.chunks(10) {
                det.process(black_box(block), &mut sink)
                    .expect("valid scores");
            }
            black_box(sink)
        })
    });
    g.finish();
}

fn bench_roc(c: &mut Criterion) {
    let s: Vec<f64> = scores(10_000).into_iter().map(f64::from).collect();
    let labels: Vec<bool> = (0..s.len()).map(|i| i % 3 == 0).collect();
    let mut g = c.benchmark_group("roc");
    g.throughput(Throughput::Elements(s.len() as u64));
    g.bench_function("roc_10k_drop", |b| {
        b.iter(|| Roc::new(black_box(&s), &labels, Intermediate::Drop).expect("valid"))
    });
    g.finish();
}

criterion_group!(benches, bench_detector, bench_roc);
criterion_main!(benches);
