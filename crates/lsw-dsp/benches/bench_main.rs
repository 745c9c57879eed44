//! Criterion benchmarks of lsw-dsp (`cargo bench -p lsw-dsp --bench bench_main`).
//!
//! Only preallocated hot paths are timed. The real-time budget at 96 kHz is 960 samples
//! per 10 ms; one second of audio is 96 000 samples.

#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use criterion::{criterion_group, criterion_main};

mod filters;

criterion_group!(
    name = benches;
    config = filters::config();
    targets = filters::bench_filters
);
criterion_main!(benches);
