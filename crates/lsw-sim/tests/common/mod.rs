//! Measurement helpers shared by the integration tests: everything measured with
//! lsw-dsp (envelope, CUSUM, spectra).
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use lsw_dsp::cusum::{cusum, CusumConfig};
use lsw_dsp::envelope::{extract, AnalyticMode, EnvelopeConfig};
use lsw_sim::SimRecording;

/// The block length of the paper's analytic signal, and of our envelope averaging.
pub const BLOCK: usize = 300;

/// The one CUSUM setting of every detection-distance test, on the relative envelope
/// (envelope block means divided by their median over the first 0.2 s): an alarm when
/// the envelope rises or falls by 0.1 % more than the drift allows.
pub fn detection_cusum() -> CusumConfig {
    CusumConfig {
        threshold: 1.0e-3,
        drift: 1.0e-5,
        ending: false,
    }
}

/// The envelope as block means (one per 300 samples) and the input time each block
/// describes, s.
pub struct BlockEnvelope {
    /// Block means of the envelope, full scale.
    pub value: Vec<f64>,
    /// Time of each block's centre in the input, s (latency and group delay removed).
    pub time_s: Vec<f64>,
}

/// Envelope of `samples` around `carrier_hz` with lsw-dsp's default band-pass and the
/// streaming analytic signal, averaged per block of 300 samples (the paper's block
/// length). The streaming Hilbert transformer is used because the paper's per-block FFT
/// Hilbert leaves an edge artefact of about 1e-3 of the carrier that repeats every few
/// blocks (300 samples hold a non-integer number of carrier cycles), as large as the
/// proximity ripple at the detection range.
pub fn block_envelope(samples: &[f32], sample_rate: u32, carrier_hz: f64) -> BlockEnvelope {
    let cfg = EnvelopeConfig {
        sample_rate: f64::from(sample_rate),
        carrier_hz,
        mode: AnalyticMode::Stream,
        ..EnvelopeConfig::default()
    };
    let env = extract(samples, &cfg).expect("envelope");
    let delay = env.latency_samples as f64 + env.group_delay_samples;
    let fs = f64::from(sample_rate);
    let mut value = Vec::new();
    let mut time_s = Vec::new();
    for (b, chunk) in env.envelope.chunks_exact(BLOCK).enumerate() {
        let m = chunk.iter().map(|v| f64::from(*v)).sum::<f64>() / BLOCK as f64;
        value.push(m);
        time_s.push(((b * BLOCK) as f64 + BLOCK as f64 / 2.0 - delay) / fs);
    }
    BlockEnvelope { value, time_s }
}

/// Median of a slice.
pub fn median(x: &[f64]) -> f64 {
    let mut v = x.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        return f64::NAN;
    }
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The envelope divided by its median over `[t0, t1]`.
pub fn relative(env: &BlockEnvelope, t0: f64, t1: f64) -> Vec<f64> {
    let base: Vec<f64> = env
        .value
        .iter()
        .zip(&env.time_s)
        .filter(|(_, t)| **t >= t0 && **t <= t1)
        .map(|(v, _)| *v)
        .collect();
    let m = median(&base);
    env.value.iter().map(|v| v / m).collect()
}

/// Obstacle distance at time `t` from the recording's track (linear interpolation).
pub fn distance_at(rec: &SimRecording, t: f64) -> f64 {
    let tr = &rec.track;
    let rate = 1.0 / (tr.time_s[1] - tr.time_s[0]);
    let x = (t * rate).clamp(0.0, (tr.time_s.len() - 1) as f64);
    let i = x.floor() as usize;
    let j = (i + 1).min(tr.time_s.len() - 1);
    let f = x - i as f64;
    let a = tr.obstacle_distance_m[i].expect("obstacle");
    let b = tr.obstacle_distance_m[j].expect("obstacle");
    a + f * (b - a)
}

/// Detection distance of one approach: the obstacle's distance at the first CUSUM
/// alarm after the baseline (first 0.25 s) on the relative envelope; 0 when the first
/// alarm comes at contact or later (not detected before contact), also 0 when nothing
/// fires at all.
pub fn detection_distance(rec: &SimRecording, carrier_hz: f64) -> f64 {
    let env = block_envelope(&rec.samples, rec.meta.sample_rate, carrier_hz);
    let start = env.time_s.iter().position(|t| *t >= 0.05).unwrap_or(0);
    let rel = relative(&env, 0.05, 0.25);
    let res = cusum(&rel[start..], &detection_cusum()).expect("cusum");
    match res.alarms.first() {
        Some(a) => {
            let t = env.time_s[start + a.alarm];
            distance_at(rec, t).max(0.0)
        }
        None => 0.0,
    }
}
