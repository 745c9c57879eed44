//! Bad input for the model folder and the configs, generated: every file of a model
//! folder (the safetensors checkpoint, `config.json`, `training.json`,
//! `detector.json`, `watchdog.json`) truncated at every length class, with random
//! bytes flipped or inserted, or with its numbers replaced by extreme ones; and random
//! JSON for `PipelineConfig`, `FrontEndConfig` and `WatchdogConfig`. Nothing panics;
//! a truncated or corrupted checkpoint never loads; whatever does load is valid
//! (its configs pass their own validation and a pipeline can be built from it).
//! `PROPTEST_CASES` sets the case count (48 by default); CI runs this file under a 4 GiB
//! address-space limit (`.ci/run`), so a size from a file that drives an allocation
//! aborts it.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use lsw_dsp::frontend::FrontEndConfig;
use lsw_hw::MemoryRecorder;
use lsw_nn::checkpoint::TrainingMeta;
use lsw_nn::CnnConfig;
use lsw_runtime::{Model, NullSink, Pipeline, PipelineConfig, WatchdogConfig};
use proptest::prelude::*;

mod common;

use common::FS;
const FILES: [&str; 5] = [
    "model.safetensors",
    "config.json",
    "training.json",
    "detector.json",
    "watchdog.json",
];

fn model() -> Model {
    common::tiny_model(0.6, 2)
        .with_watchdog(WatchdogConfig::default())
        .unwrap()
}

/// `PROPTEST_CASES` from the environment, else `default`.
fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn folder(tag: &str) -> PathBuf {
    std::env::temp_dir().join(format!("lsw-fuzz-model-{}-{tag}", std::process::id()))
}

/// A saved model folder (made once per process).
fn original() -> &'static Path {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let d = folder("original");
        let _ = std::fs::remove_dir_all(&d);
        model().save(&d, &TrainingMeta::default(), None).unwrap();
        d
    })
}

fn copy_with(tag: &str, file: &str, bytes: &[u8]) -> PathBuf {
    let d = folder(tag);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    for f in std::fs::read_dir(original()).unwrap() {
        let f = f.unwrap();
        std::fs::copy(f.path(), d.join(f.file_name())).unwrap();
    }
    std::fs::write(d.join(file), bytes).unwrap();
    d
}

/// Loads `dir`; whatever loads must be usable.
fn load_is_valid_or_error(dir: &Path) -> bool {
    match Model::load(dir) {
        Ok(m) => {
            m.config().validate().unwrap();
            m.detector().detector.validate().unwrap();
            if let Some(w) = m.watchdog() {
                w.validate().unwrap();
            }
            let rec = MemoryRecorder::new(vec![0.0; 960], FS, 96).unwrap();
            Pipeline::new(rec, &m, &PipelineConfig::default(), NullSink).unwrap();
            true
        }
        Err(e) => {
            assert!(!e.to_string().is_empty());
            false
        }
    }
}

#[test]
fn every_truncation_of_every_file_is_refused() {
    for file in FILES {
        let bytes = std::fs::read(original().join(file)).unwrap();
        let n = bytes.len();
        let mut cuts: Vec<usize> = (0..n.min(64)).collect();
        cuts.extend((1..32).map(|k| n * k / 32));
        cuts.push(n - 1);
        for cut in cuts {
            let d = copy_with("truncated", file, &bytes[..cut]);
            assert!(
                !load_is_valid_or_error(&d),
                "{file} truncated to {cut} of {n} bytes loaded"
            );
        }
    }
    let _ = std::fs::remove_dir_all(folder("truncated"));
}

fn mutate(bytes: &[u8], flips: &[(usize, u8)], insert: Option<(usize, Vec<u8>)>) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for &(i, x) in flips {
        if !b.is_empty() {
            let i = i % b.len();
            b[i] ^= x.max(1);
        }
    }
    if let Some((at, extra)) = insert {
        let at = at % (b.len() + 1);
        b.splice(at..at, extra);
    }
    b
}

const EXTREMES: [&str; 8] = [
    "0",
    "-1",
    "1e300",
    "-1e300",
    "18446744073709551616",
    "4294967296",
    "0.0",
    "1e-320",
];

/// Replaces the `k`-th number of a JSON text by an extreme value.
fn replace_number(text: &str, k: usize, with: &str) -> String {
    let bytes = text.as_bytes();
    let mut spans = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i].is_ascii_digit()
            || (bytes[i] == b'-' && bytes.get(i + 1).is_some_and(u8::is_ascii_digit))
        {
            let s = i;
            i += 1;
            while i < bytes.len() && (bytes[i].is_ascii_digit() || b".eE+-".contains(&bytes[i])) {
                i += 1;
            }
            spans.push((s, i));
        } else {
            i += 1;
        }
    }
    if spans.is_empty() {
        return text.to_string();
    }
    let (s, e) = spans[k % spans.len()];
    format!("{}{with}{}", &text[..s], &text[e..])
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(48), .. ProptestConfig::default() })]

    #[test]
    fn corrupted_files_never_load_as_valid(
        file in 0usize..FILES.len(),
        flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..4),
        insert in proptest::option::of((any::<usize>(), proptest::collection::vec(any::<u8>(), 1..16))),
    ) {
        let name = FILES[file];
        let bytes = std::fs::read(original().join(name)).unwrap();
        let bad = mutate(&bytes, &flips, insert);
        let d = copy_with("mutated", name, &bad);
        let loaded = load_is_valid_or_error(&d);
        if name == "model.safetensors" && bad != bytes {
            // the checksum in training.json catches any change of the weights file
            prop_assert!(!loaded, "a corrupted checkpoint loaded");
        }
    }

    #[test]
    fn extreme_numbers_in_the_json_files_are_refused_or_valid(
        file in 1usize..FILES.len(),
        k in 0usize..200,
        v in 0usize..EXTREMES.len(),
    ) {
        let name = FILES[file];
        let text = std::fs::read_to_string(original().join(name)).unwrap();
        let bad = replace_number(&text, k, EXTREMES[v]);
        let d = copy_with("numbers", name, bad.as_bytes());
        load_is_valid_or_error(&d);
    }

    #[test]
    fn random_config_json_is_refused_or_valid(
        keys in proptest::collection::vec((0usize..12, 0usize..EXTREMES.len()), 0..6),
    ) {
        const NAMES: [&str; 12] = [
            "block_len", "max_batch", "check_s", "carrier_min_rms", "carrier_max_rms",
            "disconnect_rms", "clip_samples", "dc_max", "stall_s", "clear_after_s",
            "max_gap_s", "warmup_s",
        ];
        let mut pipeline = serde_json::Map::new();
        let mut watchdog = serde_json::Map::new();
        let mut front = serde_json::to_value(FrontEndConfig::for_signal(96_000.0, 19_000.0)).unwrap();
        for (n, v) in keys {
            let value: serde_json::Value = serde_json::from_str(EXTREMES[v]).unwrap_or(serde_json::Value::Null);
            match n {
                0 | 1 => { pipeline.insert(NAMES[n].into(), value); }
                11 => { front[NAMES[n]] = value; }
                _ => { watchdog.insert(NAMES[n].into(), value); }
            }
        }
        pipeline.insert("watchdog".into(), serde_json::Value::Object(watchdog));
        if let Ok(c) = serde_json::from_value::<PipelineConfig>(serde_json::Value::Object(pipeline)) {
            if c.validate().is_ok() {
                prop_assert!(c.block_len <= lsw_runtime::MAX_BLOCK_LEN);
                let w = c.watchdog.unwrap();
                prop_assert!(w.check_s > 0.0 && w.check_s <= 0.05);
            }
        }
        if let Ok(f) = serde_json::from_value::<FrontEndConfig>(front) {
            if f.validate().is_ok() {
                prop_assert!(lsw_dsp::frontend::FrontEnd::new(&f).is_ok());
            }
        }
    }
}

#[test]
fn sizes_that_would_drive_huge_allocations_are_refused() {
    // each of these once made `Model::load` or `Pipeline::new` allocate gigabytes
    let base = model().config().clone();
    for bad in [
        CnnConfig {
            context: 1 << 32,
            ..base.clone()
        },
        CnnConfig {
            layers: 1 << 32,
            ..base.clone()
        },
        CnnConfig {
            channels: 4096,
            layers: 64,
            ..base.clone()
        },
        CnnConfig {
            window: 1 << 31,
            context: 1 << 31,
            ..base.clone()
        },
    ] {
        assert!(bad.validate().is_err(), "{bad:?}");
    }
    for n in [lsw_detect::MAX_DETECTOR_WINDOWS + 1, 1 << 34] {
        let d = lsw_detect::DetectorConfig {
            n_windows: n,
            ..lsw_detect::DetectorConfig::default()
        };
        assert!(d.validate().is_err());
        let d = lsw_detect::DetectorConfig {
            hop_windows: n,
            ..lsw_detect::DetectorConfig::default()
        };
        assert!(d.validate().is_err());
    }
}
