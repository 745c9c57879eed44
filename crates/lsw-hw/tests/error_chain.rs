//! Every error that wraps a cause says it once: the message includes the cause's
//! text, and `source()` does not return it again (a chain printer such as anyhow's
//! `{:#}` would show it twice).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::convert::Infallible;
use std::error::Error as _;
use std::path::PathBuf;

use lsw_hw::{DriverError, HwError};

/// The message of `e` followed by every `source()` below it, as a chain printer
/// shows it.
fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cur = c.source();
    }
    s
}

fn assert_said_once(e: &dyn std::error::Error, cause: &str) {
    assert!(
        e.source().is_none(),
        "{e}: has a source besides its message"
    );
    let msg = e.to_string();
    assert!(msg.contains(cause), "`{msg}` lacks its cause `{cause}`");
    assert_eq!(chain(e).matches(cause).count(), 1, "{}", chain(e));
}

#[test]
fn hw_errors_with_a_cause_say_it_once() {
    let io = || std::io::Error::new(std::io::ErrorKind::PermissionDenied, "no entry here");
    let json = || serde_json::from_str::<serde_json::Value>("{oops").unwrap_err();
    let path = PathBuf::from("/data/x");
    let cases: Vec<(HwError, String)> = vec![
        (HwError::io(&path, io()), io().to_string()),
        (
            HwError::Io {
                path: path.clone(),
                cause: io(),
            },
            io().to_string(),
        ),
        (
            HwError::wav(&path, hound::Error::FormatError("no RIFF tag found")),
            "no RIFF tag found".into(),
        ),
        (
            HwError::Wav {
                path: path.clone(),
                cause: hound::Error::Unsupported,
            },
            hound::Error::Unsupported.to_string(),
        ),
        // hound's I/O errors become HwError::Io, still with one copy of the text
        (
            HwError::wav(&path, hound::Error::IoError(io())),
            io().to_string(),
        ),
        (
            HwError::Manifest {
                path: path.clone(),
                cause: json(),
            },
            json().to_string(),
        ),
    ];
    for (e, cause) in &cases {
        assert_said_once(e, cause);
        assert!(e.to_string().contains("/data/x"), "{e}");
    }
}

#[test]
fn driver_errors_say_their_cause_once() {
    let inner = || HwError::Disconnected {
        detail: "unplugged".into(),
    };
    let src: DriverError<HwError, Infallible> = DriverError::Source(inner());
    assert_said_once(&src, &inner().to_string());
    assert!(src.to_string().starts_with("source: "));
    let sink: DriverError<Infallible, HwError> = DriverError::Sink(inner());
    assert_said_once(&sink, &inner().to_string());
    // nested: a driver error over an I/O error is one line with each part once
    let io = std::io::Error::other("disk full");
    let nested: DriverError<Infallible, HwError> = DriverError::Sink(HwError::io("/d/rec.wav", io));
    assert_said_once(&nested, "disk full");
    assert_eq!(nested.to_string(), "sink: /d/rec.wav: disk full");
}

/// Errors met through the real code paths are complete on their own too.
#[test]
fn errors_from_real_failures_have_no_second_copy() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("error-chain");
    std::fs::create_dir_all(&dir).unwrap();
    let missing = dir.join("missing.wav");
    let _ = std::fs::remove_file(&missing);
    let e = lsw_hw::wav::read_mono(&missing, None).unwrap_err();
    assert!(e.source().is_none());
    assert!(e.to_string().contains("missing.wav"));
    let junk = dir.join("junk.wav");
    std::fs::write(&junk, b"RIFF....WAVEjunk").unwrap();
    let e = lsw_hw::wav::read_mono(&junk, None).unwrap_err();
    assert!(e.source().is_none(), "{e:?}");
    std::fs::write(dir.join("manifest.json"), b"{\"recordings\": [").unwrap();
    let e = lsw_hw::Dataset::open(&dir).unwrap_err();
    assert!(matches!(e, HwError::Manifest { .. }), "{e:?}");
    assert!(e.source().is_none());
    assert!(e.to_string().contains("line 1"), "{e}");
}
