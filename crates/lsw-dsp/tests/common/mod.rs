//! Helpers shared by the integration tests: loading the reference fixtures in
//! `fixtures/dsp/` (written by the committed generators there) and reading their
//! JSON arrays.

#![allow(dead_code, clippy::unwrap_used)]

use serde_json::Value;

/// The JSON fixture `fixtures/dsp/{name}`; panics naming the path if it is missing.
pub fn fixture(name: &str) -> Value {
    let path = format!("{}/../../fixtures/dsp/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap()
}

/// A JSON array of numbers as `f64`s.
pub fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// A JSON array of numbers as `f32`s (rounded from `f64`).
pub fn f32s(v: &Value) -> Vec<f32> {
    f64s(v).iter().map(|&x| x as f32).collect()
}

/// A JSON array of non-negative integers as `usize`s.
pub fn usizes(v: &Value) -> Vec<usize> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap() as usize)
        .collect()
}
