//! Criterion benchmarks of lsw-hw (`cargo bench -p lsw-hw --bench bench_main`).
//!
//! Only the per-block hot paths are timed, one 10 ms block of 960 samples at 96 kHz
//! each: the real-time budget per block is 10 ms.

#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use lsw_hw::{
    BlockInfo, BlockSink, ChirpConfig, ChirpSource, Generator, MemoryRecorder, Recorder, SweepLaw,
    ToneConfig, ToneSource, WavRecorder, WavSink,
};

const BLOCK: usize = 960;

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(30)
}

fn bench_generators(c: &mut Criterion) {
    let mut g = c.benchmark_group("generator_960");
    g.throughput(Throughput::Elements(BLOCK as u64));
    let mut out = vec![0.0f32; BLOCK];
    let mut tone = ToneSource::new(&ToneConfig::default()).unwrap();
    g.bench_function("tone", |b| b.iter(|| tone.fill(black_box(&mut out))));
    let mut lin = ChirpSource::new(&ChirpConfig::default()).unwrap();
    g.bench_function("chirp_linear", |b| b.iter(|| lin.fill(black_box(&mut out))));
    let mut log = ChirpSource::new(&ChirpConfig {
        law: SweepLaw::Logarithmic,
        start_hz: 20.0,
        ..ChirpConfig::default()
    })
    .unwrap();
    g.bench_function("chirp_log", |b| b.iter(|| log.fill(black_box(&mut out))));
    g.finish();
}

fn bench_io(c: &mut Criterion) {
    let dir = std::env::temp_dir().join("lsw-hw-bench");
    std::fs::create_dir_all(&dir).unwrap();
    let mut g = c.benchmark_group("io_960");
    g.throughput(Throughput::Elements(BLOCK as u64));
    let block = vec![0.25f32; BLOCK];
    let info = BlockInfo {
        sample_rate: 96_000,
        len: BLOCK,
        ..BlockInfo::default()
    };
    // about 10 minutes of audio at most per file; restart the file when it grows
    let path = dir.join("sink.wav");
    let mut sink = WavSink::create(&path, 96_000).unwrap();
    g.bench_function("wav_sink_write_block", |b| {
        b.iter(|| {
            if sink.samples_written() > 96_000 * 600 {
                sink = WavSink::create(&path, 96_000).unwrap();
            }
            sink.write_block(black_box(&block), &info).unwrap()
        })
    });
    let src = dir.join("src.wav");
    lsw_hw::wav::write_mono(&src, &vec![0.1f32; 96_000 * 10], 96_000).unwrap();
    let mut rec = WavRecorder::open(&src, None).unwrap();
    let mut buf = vec![0.0f32; BLOCK];
    g.bench_function("wav_recorder_read", |b| {
        b.iter(|| {
            let info = rec.read(black_box(&mut buf)).unwrap();
            if info.is_end() {
                rec = WavRecorder::open(&src, None).unwrap();
            }
        })
    });
    let mut mem = MemoryRecorder::new(vec![0.1f32; 96_000 * 10], 96_000, BLOCK).unwrap();
    g.bench_function("memory_recorder_read", |b| {
        b.iter(|| {
            if mem.read(black_box(&mut buf)).unwrap().is_end() {
                mem.reset();
            }
        })
    });
    g.finish();
}

criterion_group!(
    name = benches;
    config = config();
    targets = bench_generators, bench_io
);
criterion_main!(benches);
