//! Band-pass + analytic signal (streaming FIR and per-block FFT) and the envelope
//! extractor, per 300-sample block and per second of audio.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput};
use lsw_dsp::analytic::{BlockAnalytic, StreamingAnalytic, StreamingAnalyticConfig};
use lsw_dsp::bandpass::{Bandpass, BandpassConfig};
use lsw_dsp::envelope::{AnalyticMode, EnvelopeConfig, EnvelopeExtractor};
use lsw_dsp::{Complex32, PAPER_BLOCK_LEN};

const SECOND: usize = 96_000;

pub fn config() -> Criterion {
    Criterion::default()
        .sample_size(30)
        .warm_up_time(Duration::from_millis(700))
        .measurement_time(Duration::from_secs(3))
}

/// A carrier with noise, deterministic (no RNG needed for timing).
fn test_signal(n: usize) -> Vec<f32> {
    (0..n)
        .map(|i| {
            let t = i as f32 / 96_000.0;
            0.5 * (std::f32::consts::TAU * 19_000.0 * t).cos()
                + 0.1 * (std::f32::consts::TAU * 30_000.0 * t).sin()
                + 0.01 * (((i * 2_654_435_761) % 1_000) as f32 / 500.0 - 1.0)
        })
        .collect()
}

pub fn bench_filters(c: &mut Criterion) {
    let x = test_signal(SECOND);
    let bp_cfg = BandpassConfig::default();
    let mut g = c.benchmark_group("bandpass_only");
    {
        let mut bp = Bandpass::new(&bp_cfg).unwrap();
        let mut y = vec![0.0f32; SECOND];
        g.throughput(Throughput::Elements(SECOND as u64));
        g.bench_function("second", |b| {
            b.iter(|| {
                bp.process(&x, &mut y).unwrap();
                black_box(&y);
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("bandpass+stream_analytic");
    for (name, len) in [("block300", PAPER_BLOCK_LEN), ("second", SECOND)] {
        let mut bp = Bandpass::new(&bp_cfg).unwrap();
        let mut h = StreamingAnalytic::new(&StreamingAnalyticConfig::default()).unwrap();
        let mut y = vec![0.0f32; len];
        let mut z = vec![Complex32::default(); len];
        g.throughput(Throughput::Elements(len as u64));
        g.bench_function(name, |b| {
            b.iter(|| {
                if len == SECOND {
                    // a streaming loop over 300-sample blocks, as the recorder delivers them
                    for ((xi, yi), zi) in x
                        .chunks(PAPER_BLOCK_LEN)
                        .zip(y.chunks_mut(PAPER_BLOCK_LEN))
                        .zip(z.chunks_mut(PAPER_BLOCK_LEN))
                    {
                        bp.process(xi, yi).unwrap();
                        h.process(yi, zi).unwrap();
                    }
                } else {
                    bp.process(&x[..len], &mut y).unwrap();
                    h.process(&y, &mut z).unwrap();
                }
                black_box(&z);
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("bandpass+block_analytic");
    for (name, len) in [("block300", PAPER_BLOCK_LEN), ("second", SECOND)] {
        let mut bp = Bandpass::new(&bp_cfg).unwrap();
        let mut h = BlockAnalytic::new(PAPER_BLOCK_LEN).unwrap();
        let mut y = vec![0.0f32; len];
        let mut z = vec![Complex32::default(); len];
        g.throughput(Throughput::Elements(len as u64));
        g.bench_function(name, |b| {
            b.iter(|| {
                for ((xi, yi), zi) in x[..len]
                    .chunks(PAPER_BLOCK_LEN)
                    .zip(y.chunks_mut(PAPER_BLOCK_LEN))
                    .zip(z.chunks_mut(PAPER_BLOCK_LEN))
                {
                    bp.process(xi, yi).unwrap();
                    h.process_block(yi, zi).unwrap();
                }
                black_box(&z);
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("envelope_extractor");
    for (mode_name, mode) in [
        ("stream", AnalyticMode::Stream),
        ("block300", AnalyticMode::Block { len: 300 }),
    ] {
        let cfg = EnvelopeConfig {
            mode,
            ..Default::default()
        };
        for (name, len) in [("10ms", 960usize), ("second", SECOND)] {
            let mut ex = EnvelopeExtractor::new(&cfg).unwrap();
            let mut env = vec![0.0f32; len];
            let mut ph = vec![0.0f32; len];
            g.throughput(Throughput::Elements(len as u64));
            g.bench_function(format!("{mode_name}/{name}"), |b| {
                b.iter(|| {
                    ex.process(&x[..len], &mut env, &mut ph).unwrap();
                    black_box((&env, &ph));
                })
            });
        }
    }
    g.finish();
}
