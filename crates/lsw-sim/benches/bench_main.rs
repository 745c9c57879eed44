//! Simulation speed against the real-time budget: seconds of 96 kHz audio simulated per
//! second of wall clock, on one core.
//!
//! ```text
//! cargo bench -p lsw-sim --bench bench_main
//! ```
//!
//! Each benchmark fills a preallocated buffer with one 10 ms block (960 samples) at a
//! time, as `SimRecorder` does; criterion's throughput in elements/s divided by 96 000
//! is the real-time factor.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use lsw_sim::{scenario_trials, Scenario, ScenarioOptions, SimConfig, Simulator};

const SECONDS: f64 = 1.0;

fn bench(c: &mut Criterion) {
    let cfg = SimConfig::default();
    let mut group = c.benchmark_group("simulate_1s_96k");
    let n = (SECONDS * 96_000.0) as u64;
    group.throughput(Throughput::Elements(n));
    let cases = [
        ("static-arm-approach", Scenario::FieldStaticArm),
        ("moving-arm-approach", Scenario::FieldMovingArm),
        ("arm-noise", Scenario::ArmNoise),
    ];
    for (name, scenario) in cases {
        let opt = ScenarioOptions {
            trials: Some(1),
            days: Some(1),
            negatives_per_day: Some(1),
            duration_s: Some(SECONDS),
            ..ScenarioOptions::default()
        };
        let mut spec = scenario_trials(&cfg, scenario, 1, &opt).unwrap().remove(0);
        spec.duration_s = SECONDS;
        let sim = Simulator::new(cfg.clone(), 1).unwrap();
        let mut buf = vec![0.0_f32; 960];
        group.bench_function(name, |b| {
            b.iter(|| {
                let mut s = sim.synth(&spec).unwrap();
                while s.fill(&mut buf) > 0 {}
                std::hint::black_box(buf[0])
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
