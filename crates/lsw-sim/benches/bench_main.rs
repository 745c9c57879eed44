//! Benchmarks of the rig simulator.
fn main() {}
