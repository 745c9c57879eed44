//! The declared minimum Rust version (`rust-version` in the workspace manifest, stated
//! in the README) is honest: no package in the locked dependency graph, normal or dev,
//! declares a newer one. Reads `cargo metadata` of the locked graph, offline.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn version(s: &str) -> Vec<u64> {
    s.split('.').map(|p| p.parse().unwrap_or(0)).collect()
}

#[test]
fn no_dependency_needs_a_newer_rust_than_the_workspace_declares() {
    let mut child = Command::new(env!("CARGO"))
        .args(["metadata", "--format-version", "1", "--locked", "--offline"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // bounded: a cargo that waits for a lock must not hang the suite
    let start = Instant::now();
    let mut stdout = child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut stdout, &mut s).unwrap();
        s
    });
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            assert!(status.success(), "cargo metadata failed");
            break;
        }
        if start.elapsed() > Duration::from_secs(300) {
            let _ = child.kill();
            panic!("cargo metadata did not finish in 300 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let meta: serde_json::Value = serde_json::from_str(&reader.join().unwrap()).unwrap();
    let packages = meta["packages"].as_array().unwrap();
    let declared = packages
        .iter()
        .find(|p| p["name"] == "aurasense")
        .and_then(|p| p["rust_version"].as_str())
        .unwrap()
        .to_string();
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let short = declared.trim_end_matches(".0");
    assert!(
        readme.contains(&format!("{short} or newer")),
        "README must state the MSRV {short}"
    );
    let too_new: Vec<String> = packages
        .iter()
        .filter_map(|p| {
            let rv = p["rust_version"].as_str()?;
            (version(rv) > version(&declared))
                .then(|| format!("{} {} needs {rv}", p["name"], p["version"]))
        })
        .collect();
    assert!(
        too_new.is_empty(),
        "declared rust-version {declared}, but: {too_new:?}"
    );
    // and the declared version is the real minimum: some dependency needs exactly it
    assert!(
        packages.iter().any(|p| p["rust_version"]
            .as_str()
            .is_some_and(|rv| version(rv) == version(&declared))),
        "no package needs {declared}: lower the declared rust-version"
    );
}
