//! The fault-injection campaign on the simulator (see `common/campaign.rs`): every
//! fault kind at random times, lengths and severities, over `AURASENSE_FAULT_SEEDS`
//! seeds each (3 in CI; the table of `docs/reliability.md` comes from
//! `cargo run --release --example reliability -- --seeds 100`). Every injection must
//! stop with its own reason within 50 ms of stream time, never panic or fail, and never
//! clear while the fault or its hold lasts; healthy recordings must raise no fault.
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "common/campaign.rs"]
mod campaign;

fn seeds() -> u64 {
    std::env::var("AURASENSE_FAULT_SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3)
}

#[test]
fn every_fault_kind_stops_in_time_and_stays_stopped() {
    let outcomes = campaign::run(seeds());
    let mut failures = Vec::new();
    for o in &outcomes {
        assert_eq!(o.injections as u64, seeds());
        if o.in_time != o.injections || o.early_clears > 0 || o.errors > 0 {
            failures.extend(o.failures.iter().cloned());
        }
        assert!(
            o.worst_ms() <= campaign::BOUND_S * 1e3,
            "{}: {:?}",
            o.kind,
            o.latencies_ms
        );
    }
    assert!(failures.is_empty(), "{failures:#?}");
    println!("{}", campaign::table(&outcomes, (0, 0.0)));
}

#[test]
fn healthy_recordings_raise_no_fault() {
    let (faults, hours, what) = campaign::healthy(1);
    assert!(hours > 0.0);
    assert_eq!(faults, 0, "{what:#?}");
}
