//! The declared minimum Rust version (`rust-version` in the workspace manifest, stated
//! in the README) is honest: no package in the locked dependency graph (normal, build or
//! dev, optional ones and every platform's included: all of Cargo.lock) declares a newer
//! one, some dependency needs exactly it, and the README states that same version.
//! Reads `cargo metadata --all-features` of the locked graph. Not offline: it needs every
//! package's manifest, other platforms' too (e.g. `anstyle-wincon`), which a build on
//! this one never downloads, so on a fresh machine cargo fetches them first.
//!
//! Packages that declare no `rust-version` (about a third of the graph) cannot be checked
//! here; clippy's `incompatible_msrv` lint covers the workspace's own use of std.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::cmp::Ordering;
use std::io::Read;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// `major.minor[.patch]`, numerically; a missing patch is 0, so "1.89" == "1.89.0".
fn version(s: &str) -> [u64; 3] {
    let mut v = [0; 3];
    let mut parts = s.trim().split('.');
    for slot in &mut v {
        if let Some(p) = parts.next() {
            *slot = p
                .parse()
                .unwrap_or_else(|_| panic!("rust-version {s:?} is not major.minor[.patch]"));
        }
    }
    assert!(
        parts.next().is_none(),
        "rust-version {s:?} has more than three parts"
    );
    v
}

fn cmp(a: &str, b: &str) -> Ordering {
    version(a).cmp(&version(b))
}

/// Every `X.Y[.Z] or newer` in the text: the minimum versions it states.
fn stated_minimums(text: &str) -> Vec<String> {
    let mut found = Vec::new();
    let mut rest = text;
    while let Some(at) = rest.find(" or newer") {
        let before = &rest[..at];
        let start = before
            .rfind(|c: char| !(c.is_ascii_digit() || c == '.'))
            .map_or(0, |i| i + 1);
        let v = before[start..].trim_matches('.');
        if v.contains('.') && v.split('.').all(|p| !p.is_empty()) {
            found.push(v.to_string());
        }
        rest = &rest[at + " or newer".len()..];
    }
    found
}

/// `cargo metadata` of the whole locked graph; bounded, so that a cargo waiting for a
/// lock cannot hang the suite.
fn metadata() -> serde_json::Value {
    let mut child = Command::new(env!("CARGO"))
        .args([
            "metadata",
            "--format-version",
            "1",
            "--all-features",
            "--locked",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let drain = |mut pipe: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut s = String::new();
            pipe.read_to_string(&mut s).unwrap();
            s
        })
    };
    let stdout = drain(Box::new(child.stdout.take().unwrap()));
    let stderr = drain(Box::new(child.stderr.take().unwrap()));
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if start.elapsed() > Duration::from_secs(300) {
            let _ = child.kill();
            panic!("cargo metadata did not finish in 300 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let (stdout, stderr) = (stdout.join().unwrap(), stderr.join().unwrap());
    assert!(
        status.success(),
        "cargo metadata failed ({status}):\n{stderr}"
    );
    serde_json::from_str(&stdout).unwrap()
}

#[test]
fn version_parsing_and_readme_scan() {
    assert_eq!(cmp("1.89", "1.89.0"), Ordering::Equal);
    assert_eq!(cmp("1.89.1", "1.89"), Ordering::Greater);
    assert_eq!(cmp("1.100", "1.89"), Ordering::Greater);
    assert_eq!(cmp("1.9", "1.89"), Ordering::Less);
    assert_eq!(
        stated_minimums("toolchain (1.89 or newer: zip), Rust 1.90.1 or newer. 2 or newer"),
        ["1.89", "1.90.1"]
    );
}

#[test]
fn no_dependency_needs_a_newer_rust_than_the_workspace_declares() {
    let meta = metadata();
    let packages = meta["packages"].as_array().unwrap();
    let members: Vec<&str> = meta["workspace_members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|id| id.as_str().unwrap())
        .collect();
    let declared = packages
        .iter()
        .find(|p| p["name"] == "aurasense")
        .and_then(|p| p["rust_version"].as_str())
        .expect("the root package declares a rust-version")
        .to_string();

    // cargo metadata must report every package of Cargo.lock, or some went unchecked
    let lock = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.lock")).unwrap();
    let mut unreported = Vec::new();
    let mut name = None;
    for line in lock.lines() {
        if let Some(n) = line.strip_prefix("name = ") {
            name = Some(n.trim_matches('"'));
        } else if let (Some(v), Some(n)) = (line.strip_prefix("version = "), name.take()) {
            let v = v.trim_matches('"');
            if !packages.iter().any(|p| p["name"] == n && p["version"] == v) {
                unreported.push(format!("{n} {v}"));
            }
        }
    }
    // every problem at once, each offender by name
    let mut problems = Vec::new();
    if !unreported.is_empty() {
        problems.push(format!(
            "Cargo.lock lists packages that cargo metadata did not report, so their \
             rust-version went unchecked: {}",
            unreported.join(", ")
        ));
    }

    let dependencies = || {
        packages
            .iter()
            .filter(|p| !members.contains(&p["id"].as_str().unwrap()))
            .filter_map(|p| Some((p, p["rust_version"].as_str()?)))
    };
    let named = |p: &serde_json::Value| {
        format!(
            "{} {}",
            p["name"].as_str().unwrap(),
            p["version"].as_str().unwrap()
        )
    };
    let too_new: Vec<String> = dependencies()
        .filter(|(_, rv)| cmp(rv, &declared) == Ordering::Greater)
        .map(|(p, rv)| format!("{} needs {rv}", named(p)))
        .collect();
    if !too_new.is_empty() {
        problems.push(format!(
            "the workspace declares rust-version {declared}, but {}: raise it (Cargo.toml \
             and README) or hold these back",
            too_new.join(", ")
        ));
    }

    // and the declared version is the real minimum: some dependency needs exactly it
    let (most, needs_most) = dependencies()
        .max_by(|a, b| cmp(a.1, b.1))
        .map(|(p, rv)| (rv, named(p)))
        .unwrap();
    if cmp(most, &declared) == Ordering::Less {
        problems.push(format!(
            "the workspace declares rust-version {declared}, but no dependency needs more \
             than {most} ({needs_most}): lower it (Cargo.toml and README)"
        ));
    }

    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let stated = stated_minimums(&readme);
    if stated.is_empty() {
        problems.push(format!(
            "README.md states no minimum Rust version (\"{declared} or newer\")"
        ));
    }
    let wrong: Vec<&str> = stated
        .iter()
        .map(String::as_str)
        .filter(|v| cmp(v, &declared) != Ordering::Equal)
        .collect();
    if !wrong.is_empty() {
        problems.push(format!(
            "README.md states the minimum Rust version as {} \"or newer\", but the \
             workspace declares rust-version {declared}",
            wrong.join(", ")
        ));
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}
