//! The standing-wave pattern: rod retreat and the detached-transmitter control.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::*;
use lsw_sim::{scenario_trials, Scenario, ScenarioOptions, SimConfig, SimRecording, Simulator};

fn rod(scenario: Scenario, carrier: f64) -> SimRecording {
    let cfg = SimConfig::default();
    let opt = ScenarioOptions {
        carrier_hz: Some(carrier),
        ..ScenarioOptions::default()
    };
    let specs = scenario_trials(&cfg, scenario, 3, &opt).unwrap();
    Simulator::new(cfg, 3)
        .unwrap()
        .simulate_recording(&specs[0])
        .unwrap()
}

/// Envelope peaks (in distance) between 0.5 and 8 cm of a rod retreat.
fn peaks_in_distance(rec: &SimRecording, carrier: f64) -> Vec<f64> {
    let env = block_envelope(&rec.samples, rec.meta.sample_rate, carrier);
    let rel = relative(&env, 0.1, 0.4);
    let d: Vec<f64> = env.time_s.iter().map(|t| distance_at(rec, *t)).collect();
    // Smooth over +-15 blocks (about 0.7 mm of travel).
    let w = 15;
    let sm: Vec<f64> = (0..rel.len())
        .map(|i| {
            let a = i.saturating_sub(w);
            let b = (i + w + 1).min(rel.len());
            rel[a..b].iter().sum::<f64>() / (b - a) as f64
        })
        .collect();
    // Local maxima over +-0.3 cm.
    let mut peaks = Vec::new();
    for i in 0..sm.len() {
        if d[i] < 0.005 || d[i] > 0.08 {
            continue;
        }
        let is_max = (0..sm.len())
            .filter(|j| (d[*j] - d[i]).abs() < 0.003)
            .all(|j| sm[j] <= sm[i]);
        if is_max {
            peaks.push(d[i]);
        }
    }
    peaks
}

#[test]
fn rod_retreat_peaks_are_half_a_wavelength_apart() {
    for carrier in [19_000.0, 20_000.0] {
        let rec = rod(Scenario::RodRetreat, carrier);
        let peaks = peaks_in_distance(&rec, carrier);
        assert!(
            peaks.len() >= 6,
            "only {} peaks at {carrier} Hz: {peaks:?}",
            peaks.len()
        );
        let spacing = (peaks[peaks.len() - 1] - peaks[0]) / (peaks.len() - 1) as f64;
        let expected = 343.0 / (2.0 * carrier);
        println!(
            "{carrier} Hz: {} peaks, spacing {:.4} cm, expected {:.4} cm",
            peaks.len(),
            spacing * 100.0,
            expected * 100.0
        );
        assert!(
            (spacing / expected - 1.0).abs() < 0.05,
            "spacing {spacing} m vs c/2f = {expected} m at {carrier} Hz"
        );
    }
}

/// Fraction of the relative envelope's variance (0.5-8 cm) explained by the
/// standing-wave pattern `decay(d) (cos 2kd, sin 2kd)`.
fn pattern_r2(rec: &SimRecording, carrier: f64) -> f64 {
    let env = block_envelope(&rec.samples, rec.meta.sample_rate, carrier);
    let rel = relative(&env, 0.1, 0.4);
    let k = 2.0 * std::f64::consts::PI * carrier / 343.0;
    let mut rows = Vec::new();
    for (i, t) in env.time_s.iter().enumerate() {
        let d = distance_at(rec, *t);
        if (0.005..0.08).contains(&d) {
            let w = (0.02 / (0.02 + d)).powi(2);
            rows.push((w * (2.0 * k * d).cos(), w * (2.0 * k * d).sin(), rel[i]));
        }
    }
    let n = rows.len() as f64;
    let my = rows.iter().map(|r| r.2).sum::<f64>() / n;
    // Least squares on [1, c, s] via the normal equations (3x3).
    let mut a = [[0.0; 3]; 3];
    let mut b = [0.0; 3];
    for (c, s, y) in &rows {
        let x = [1.0, *c, *s];
        for i in 0..3 {
            for j in 0..3 {
                a[i][j] += x[i] * x[j];
            }
            b[i] += x[i] * y;
        }
    }
    let coef = solve3(a, b);
    let (mut ss_res, mut ss_tot) = (0.0, 0.0);
    for (c, s, y) in &rows {
        let f = coef[0] + coef[1] * c + coef[2] * s;
        ss_res += (y - f).powi(2);
        ss_tot += (y - my).powi(2);
    }
    1.0 - ss_res / ss_tot
}

#[allow(clippy::needless_range_loop)]
fn solve3(mut a: [[f64; 3]; 3], mut b: [f64; 3]) -> [f64; 3] {
    for i in 0..3 {
        let p = a[i][i];
        for j in i + 1..3 {
            let f = a[j][i] / p;
            for k in i..3 {
                a[j][k] -= f * a[i][k];
            }
            b[j] -= f * b[i];
        }
    }
    let mut x = [0.0; 3];
    for i in (0..3).rev() {
        let s: f64 = (i + 1..3).map(|k| a[i][k] * x[k]).sum();
        x[i] = (b[i] - s) / a[i][i];
    }
    x
}

/// Pearson correlation of the relative envelope with distance over 0.5-10 cm.
fn distance_correlation(rec: &SimRecording, carrier: f64) -> f64 {
    let env = block_envelope(&rec.samples, rec.meta.sample_rate, carrier);
    let rel = relative(&env, 0.1, 0.4);
    let pts: Vec<(f64, f64)> = env
        .time_s
        .iter()
        .enumerate()
        .map(|(i, t)| (distance_at(rec, *t), rel[i]))
        .filter(|(d, _)| (0.005..0.10).contains(d))
        .collect();
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let syy: f64 = pts.iter().map(|p| (p.1 - my).powi(2)).sum();
    sxy / (sxx * syy).sqrt()
}

#[test]
fn detached_transmitter_is_weak_and_shows_no_distance_pattern() {
    let carrier = 20_000.0;
    let on = rod(Scenario::RodRetreat, carrier);
    let off = rod(Scenario::DetachedControl, carrier);
    let level = |r: &SimRecording| {
        let e = block_envelope(&r.samples, r.meta.sample_rate, carrier);
        median(&e.value)
    };
    let ratio = level(&on) / level(&off);
    let r2_on = pattern_r2(&on, carrier);
    let r2_off = pattern_r2(&off, carrier);
    let corr_off = distance_correlation(&off, carrier);
    println!("amplitude ratio {ratio:.1}, pattern R2 attached {r2_on:.3} detached {r2_off:.3}, detached corr with distance {corr_off:.3}");
    assert!(ratio >= 30.0, "attached / detached amplitude only {ratio}");
    assert!(
        r2_on > 0.8,
        "attached pattern explains only {r2_on} of the variance"
    );
    assert!(
        r2_off < 0.2,
        "detached pattern explains {r2_off} of the variance"
    );
    assert!(
        corr_off.abs() < 0.3,
        "detached envelope correlates with distance: {corr_off}"
    );
}

#[test]
fn touch_is_far_larger_than_the_proximity_ripple() {
    let carrier = 20_000.0;
    let rec = rod(Scenario::HandTouch, carrier);
    let impact = rec.meta.impact_time_s.unwrap();
    let env = block_envelope(&rec.samples, rec.meta.sample_rate, carrier);
    let rel = relative(&env, 0.1, 0.5);
    let pick = |t0: f64, t1: f64| -> Vec<f64> {
        env.time_s
            .iter()
            .zip(&rel)
            .filter(|(t, _)| (t0..t1).contains(*t))
            .map(|(_, v)| *v)
            .collect()
    };
    // The last 0.3 s before contact (the ripple is largest there) and the touch itself.
    let approach = pick(impact - 0.3, impact - 0.01);
    let touch = pick(impact + 0.05, impact + 0.7);
    let ripple = approach.iter().map(|v| (v - 1.0).abs()).fold(0.0, f64::max);
    let drop = 1.0 - median(&touch);
    println!("hand touch: ripple before contact {ripple:.2e}, drop during touch {drop:.3}");
    assert!(ripple > 1e-3, "the approach leaves no ripple: {ripple}");
    assert!(drop > 0.2, "touch drops the carrier by only {drop}");
    assert!(drop > 10.0 * ripple);
}
