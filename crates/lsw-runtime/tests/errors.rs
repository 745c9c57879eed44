//! Every error that wraps a cause says it once: its message includes the cause's text
//! and `source()` does not return the cause again (so a chain printer such as
//! anyhow's `{:#}` never repeats it). Checked for the runtime's, the heartbeat's,
//! lsw-nn's, lsw-detect's and lsw-dsp's errors.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use lsw_runtime::{HeartbeatError, RuntimeError};

/// No message in the chain contains the next one's text.
fn says_each_cause_once(e: &(dyn std::error::Error + 'static)) {
    let mut cur: &(dyn std::error::Error + 'static) = e;
    while let Some(next) = cur.source() {
        let (a, b) = (cur.to_string(), next.to_string());
        assert!(!a.contains(&b), "{a:?} repeats its source {b:?}");
        cur = next;
    }
}

fn io() -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::PermissionDenied, "disk says no")
}

fn json() -> serde_json::Error {
    serde_json::from_str::<u32>("{").unwrap_err()
}

#[test]
fn wrapped_causes_are_said_once() {
    let dsp = lsw_dsp::DspError::NonFinite {
        index: 3,
        value: f32::NAN,
    };
    let nn_io = lsw_nn::NnError::io("model/config.json", io());
    let detect = lsw_detect::DetectError::InTrial {
        trial: "t1".into(),
        cause: Box::new(lsw_detect::DetectError::ThresholdOutOfRange { value: 2.0 }),
    };
    let errors: Vec<(Box<dyn std::error::Error>, &str)> = vec![
        (
            Box::new(RuntimeError::Io {
                path: "events.jsonl".into(),
                cause: io(),
            }),
            "disk says no",
        ),
        (Box::new(RuntimeError::from(dsp.clone())), "non-finite"),
        (Box::new(RuntimeError::from(nn_io)), "disk says no"),
        (Box::new(RuntimeError::from(detect)), "outside [0, 1]"),
        (
            Box::new(lsw_nn::NnError::Json {
                path: "config.json".into(),
                cause: json(),
            }),
            "expected u32",
        ),
        (
            Box::new(lsw_detect::DetectError::from(dsp)),
            "non-finite input sample",
        ),
        (
            Box::new(HeartbeatError::Json { cause: json() }),
            "expected u32",
        ),
    ];
    for (e, cause_text) in &errors {
        let msg = e.to_string();
        assert!(
            msg.contains(cause_text),
            "{msg:?} lacks its cause {cause_text:?}"
        );
        assert!(e.source().is_none(), "{msg:?} also returns its cause");
        says_each_cause_once(e.as_ref());
    }
}
