//! The fault-injection campaign of `docs/reliability.md`: every watchdog fault at
//! random times, lengths and severities on simulated recordings, through the real
//! pipeline, and the false faults of healthy recordings.
//!
//! ```text
//! cargo run --release --example reliability -- --seeds 100 [--healthy-seeds 10]
//! ```
//!
//! It prints the markdown table of `docs/reliability.md` and exits non-zero if any
//! injection missed its bound, stopped for another reason, cleared too early or
//! failed. The same campaign runs in the test suite with 3 seeds per fault
//! (`crates/lsw-runtime/tests/fault_injection.rs`).

#[path = "../crates/lsw-runtime/tests/common/campaign.rs"]
mod campaign;

fn main() -> std::process::ExitCode {
    let mut seeds = 100u64;
    let mut healthy_seeds = 10u64;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let v = args.next().and_then(|v| v.parse::<u64>().ok());
        match (a.as_str(), v) {
            ("--seeds", Some(n)) if (1..=10_000).contains(&n) => seeds = n,
            ("--healthy-seeds", Some(n)) if (1..=10_000).contains(&n) => healthy_seeds = n,
            _ => {
                eprintln!("usage: reliability [--seeds 1..=10000] [--healthy-seeds 1..=10000]");
                return std::process::ExitCode::from(2);
            }
        }
    }
    let t0 = std::time::Instant::now();
    let outcomes = campaign::run(seeds);
    let (faults, hours, what) = campaign::healthy(healthy_seeds);
    println!("{}", campaign::table(&outcomes, (faults, hours)));
    println!(
        "{} injections per fault, healthy audio from {healthy_seeds} seeds; {:.0} s",
        seeds,
        t0.elapsed().as_secs_f64()
    );
    let mut bad = false;
    for o in &outcomes {
        for f in &o.failures {
            eprintln!("FAIL {f}");
            bad = true;
        }
    }
    for w in &what {
        eprintln!("FALSE FAULT {w}");
    }
    if bad || faults > 0 {
        std::process::ExitCode::FAILURE
    } else {
        std::process::ExitCode::SUCCESS
    }
}
