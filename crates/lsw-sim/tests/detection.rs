//! Detection distances of the micro-benchmarks, measured with one CUSUM setting on the
//! lsw-dsp envelope, against the paper's table (lsw-physics.md).
//!
//! "Max detection distance" of a condition: for each of its 13 approaches, the
//! obstacle's distance at the first CUSUM alarm (0 if the first alarm comes at or after
//! contact); the condition's figure is the median over the 13 approaches.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::*;
use lsw_sim::{scenario_trials, Scenario, ScenarioOptions, SimConfig, Simulator};

/// Median detection distance (m) per condition label, in scenario order.
fn sweep(scenario: Scenario) -> Vec<(String, f64)> {
    let cfg = SimConfig::default();
    let carrier = cfg.carrier_hz;
    let specs = scenario_trials(&cfg, scenario, 11, &ScenarioOptions::default()).unwrap();
    let sim = Simulator::new(cfg, 11).unwrap();
    let mut out: Vec<(String, Vec<f64>)> = Vec::new();
    for spec in &specs {
        // ids are "<scenario>-<condition>-<k>"
        let label = spec.id[scenario.name().len() + 1..spec.id.len() - 4].to_string();
        let rec = sim.simulate_recording(spec).unwrap();
        let d = detection_distance(&rec, carrier);
        match out.last_mut() {
            Some((l, v)) if *l == label => v.push(d),
            _ => out.push((label, vec![d])),
        }
    }
    out.into_iter()
        .map(|(l, v)| {
            assert_eq!(v.len(), 13, "{l}: 13 approaches");
            (l, median(&v))
        })
        .collect()
}

fn get(table: &[(String, f64)], label: &str) -> f64 {
    table
        .iter()
        .find(|(l, _)| l == label)
        .map(|(_, d)| *d)
        .unwrap()
}

fn within(sim: f64, paper: f64) -> bool {
    (sim / paper - 1.0).abs() <= 0.2
}

#[test]
fn angle_sweep_matches_the_paper() {
    let t = sweep(Scenario::AngleSweep);
    for (l, d) in &t {
        println!("angle {l}: {:.1} cm", d * 100.0);
    }
    let d0 = get(&t, "0deg");
    let d120 = get(&t, "120deg");
    assert!(within(d0, 0.183), "0 deg: {d0} m vs 18.3 cm");
    assert!(within(d120, 0.109), "120 deg: {d120} m vs 10.9 cm");
    for (l, d) in &t {
        assert!(*d >= d120, "{l} ({d} m) shorter than 120 deg ({d120} m)");
        assert!(*d <= d0 * 1.001, "{l} ({d} m) longer than 0 deg ({d0} m)");
        assert!(*d > 0.0, "{l} not detected");
    }
}

#[test]
fn location_sweep_matches_the_paper() {
    let t = sweep(Scenario::LocationSweep);
    for (l, d) in &t {
        println!("position {l}: {:.1} cm", d * 100.0);
    }
    let rx = get(&t, "0cm");
    let tx = get(&t, "20cm");
    assert!(within(rx, 0.183), "over the receiver: {rx} m vs 18.3 cm");
    assert!(within(tx, 0.129), "near the transmitter: {tx} m vs 12.9 cm");
    for (l, d) in &t {
        assert!(
            *d >= tx,
            "{l} ({d} m) shorter than at the transmitter ({tx} m)"
        );
    }
}

#[test]
fn material_sweep_matches_the_paper() {
    let t = sweep(Scenario::MaterialSweep);
    for (l, d) in &t {
        println!("material {l}: {:.1} cm", d * 100.0);
    }
    let plate = get(&t, "thin-aluminium-plate");
    let pvc = get(&t, "pvc-pipe");
    assert!(
        within(plate, 0.373),
        "thin aluminium plate: {plate} m vs 37.3 cm"
    );
    assert!(within(pvc, 0.065), "PVC: {pvc} m vs 6.5 cm");
    for dead in ["floppy-thin-foil", "stick", "wooden-plate"] {
        assert_eq!(get(&t, dead), 0.0, "{dead} must not be detected");
    }
    for (l, d) in &t {
        assert!(
            *d <= plate,
            "{l} ({d} m) longer than the thin aluminium plate"
        );
        if !["floppy-thin-foil", "stick", "wooden-plate"].contains(&l.as_str()) {
            assert!(*d >= pvc, "{l} ({d} m) shorter than PVC ({pvc} m)");
        }
    }
}
