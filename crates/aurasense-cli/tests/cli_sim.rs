//! End-to-end tests of `aurasense simulate`, `analyze` and `calibrate`: the binary is
//! run on tiny simulated datasets and on WAVs written here, and its files, JSON and
//! error messages are checked against independent computations.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use serde_json::Value;

const BIN: &str = env!("CARGO_BIN_EXE_aurasense");
const FS: u32 = 96_000;

/// A fresh, empty folder for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("cli_sim")
        .join(name);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).unwrap();
    }
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .output()
        .expect("run the aurasense binary")
}

fn run_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run the aurasense binary")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Asserts success and returns stdout.
fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "exit {:?}\nstderr: {}\nstdout: {}",
        o.status.code(),
        stderr(o),
        stdout(o)
    );
    stdout(o)
}

/// The single JSON object on stdout.
fn json(o: &Output) -> Value {
    let out = ok(o);
    let lines: Vec<&str> = out.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "expected one JSON line, got: {out}");
    let v: Value = serde_json::from_str(lines[0]).expect("valid JSON");
    assert!(v.is_object(), "not an object: {v}");
    v
}

fn f(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("`{key}` is not a number in {v}"))
}

/// Every file below `dir` (relative paths), folders included.
fn listing(dir: &Path) -> BTreeSet<PathBuf> {
    let mut out = BTreeSet::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            out.insert(p.strip_prefix(dir).unwrap().to_path_buf());
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
    out
}

fn simulate(out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["simulate", "--out", out.to_str().unwrap(), "--no-progress"];
    args.extend_from_slice(extra);
    run(&args)
}

/// One angle-sweep trial per angle (6 × 2 s, seed 7), simulated once for all tests.
fn angle_dataset() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = scratch("shared").join("angle");
        ok(&simulate(
            &dir,
            &["--scenario", "angle-sweep", "--seed", "7", "--trials", "1"],
        ));
        dir
    })
}

/// A 1 s sweep and a 2 s noise recording (seed 9), simulated once.
fn sweep_and_noise() -> &'static (PathBuf, PathBuf) {
    static FILES: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    FILES.get_or_init(|| {
        let base = scratch("shared-cal");
        let sweep = base.join("sweep");
        let noise = base.join("noise");
        ok(&simulate(
            &sweep,
            &["--scenario", "sweep", "--seed", "9", "--duration", "1"],
        ));
        ok(&simulate(
            &noise,
            &["--scenario", "arm-noise", "--seed", "9", "--duration", "2"],
        ));
        (sweep.join("sweep-000.wav"), noise.join("arm-noise-000.wav"))
    })
}

/// `aurasense analyze WAV EXTRA... --json`: its one JSON object.
fn analyze_json(wav: &Path, extra: &[&str]) -> Value {
    let mut args = vec!["analyze", wav.to_str().unwrap()];
    args.extend_from_slice(extra);
    args.push("--json");
    json(&run(&args))
}

/// `aurasense calibrate --sweep SWEEP --noise NOISE EXTRA...`.
fn calibrate(sweep: &Path, noise: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "calibrate",
        "--sweep",
        sweep.to_str().unwrap(),
        "--noise",
        noise.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    run(&args)
}

fn tone(amplitude: f32, freq: f64, seconds: f64, rate: u32) -> Vec<f32> {
    let n = (seconds * f64::from(rate)).round() as usize;
    (0..n)
        .map(|i| {
            amplitude * (std::f64::consts::TAU * freq * i as f64 / f64::from(rate)).sin() as f32
        })
        .collect()
}

#[test]
fn simulate_writes_a_dataset_that_lsw_hw_opens() {
    let dir = scratch("dataset");
    let out = dir.join("field");
    let o = simulate(
        &out,
        &[
            "--scenario",
            "field-static-arm",
            "--seed",
            "3",
            "--trials",
            "1",
            "--negatives",
            "1",
            "--days",
            "1",
        ],
    );
    ok(&o);
    assert!(stdout(&o).is_empty(), "stdout: {}", stdout(&o));
    let err = stderr(&o);
    assert_eq!(err.trim().lines().count(), 1, "stderr: {err}");
    assert!(
        err.contains("wrote 25 recordings (24 with an impact, 1 negatives or noise)")
            && err.contains("field"),
        "{err}"
    );
    let ds = lsw_hw::Dataset::open(&out).expect("a valid dataset");
    assert_eq!(ds.len(), 25);
    assert_eq!(
        ds.recordings().iter().filter(|m| m.is_positive()).count(),
        24
    );
    for m in ds.recordings() {
        assert_eq!(m.sample_rate, FS);
        assert_eq!(ds.sample_count(m), Some(3 * u64::from(FS)));
    }
    let sim: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("simulation.json")).unwrap())
            .unwrap();
    assert_eq!(sim["scenario"], "field-static-arm");
    assert_eq!(sim["seed"], 3);
    assert_eq!(sim["options"]["trials"], 1);
    assert_eq!(sim["config"]["carrier_hz"], 19_000.0);
    // The library reads the same file: the seed, and the config it was made with.
    assert_eq!(aurasense_cli::data::sim_seed(&out).unwrap(), Some(3));
    let cfg = aurasense_cli::data::sim_config(&out).unwrap().unwrap();
    assert_eq!(cfg.carrier_hz, 19_000.0);
    assert_eq!(
        aurasense_cli::data::sim_seed(&dir).unwrap(),
        None,
        "no dataset there"
    );
    // Nothing but the dataset is left beside it.
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("field")]);
}

#[test]
fn a_session_adds_obstacle_free_runs_and_bad_counts_are_refused() {
    let dir = scratch("session");
    let out = dir.join("negatives");
    let args = [
        "--scenario",
        "field-moving-arm",
        "--seed",
        "3",
        "--trials",
        "0",
        "--negatives",
        "2",
        "--days",
        "1",
        "--session",
        "2",
    ];
    let o = simulate(&out, &args);
    ok(&o);
    assert!(
        stderr(&o).contains("wrote 2 recordings (0 with an impact, 2 negatives or noise)"),
        "{}",
        stderr(&o)
    );
    let ds = lsw_hw::Dataset::open(&out).expect("a valid dataset");
    let ids: Vec<&str> = ds.recordings().iter().map(|m| m.id.as_str()).collect();
    assert_eq!(
        ids,
        [
            "field-moving-arm-s2-d1-negative-000",
            "field-moving-arm-s2-d1-negative-001"
        ]
    );
    assert!(ds
        .recordings()
        .iter()
        .all(|m| !m.is_positive() && m.day == 1));
    let sim: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("simulation.json")).unwrap())
            .unwrap();
    assert_eq!(sim["options"]["session"], 2);
    assert!(sim["options"].get("hand_peak_m_s").is_none());

    // A fixed hand speed: every human-like approach peaks at 1 m/s, so it touches at
    // sin(0.92 pi) of that (the profile's rate at contact over its peak rate).
    let fixed = dir.join("fixed");
    let flags = "--scenario field-moving-arm --seed 3 --trials 1 --negatives 0 --days 1";
    let mut args: Vec<&str> = flags.split(' ').collect();
    args.extend(["--hand-speed", "1,1"]);
    let o = simulate(&fixed, &args);
    ok(&o);
    let ds = lsw_hw::Dataset::open(&fixed).expect("a valid dataset");
    let contact = (0.92 * std::f64::consts::PI).sin();
    assert_eq!(ds.recordings().len(), 24);
    for m in ds.recordings() {
        let v = m.speed_m_s.expect("an approach has a speed");
        assert!((v - contact).abs() < 1e-3, "{}: {v} m/s at contact", m.id);
    }
    let sim: Value =
        serde_json::from_str(&std::fs::read_to_string(fixed.join("simulation.json")).unwrap())
            .unwrap();
    assert_eq!(
        sim["options"]["hand_peak_m_s"],
        serde_json::json!([1.0, 1.0])
    );

    // Two objects named out of the paper's order: two approaches a day of each, in
    // the paper's order (sound absorber is its 8th object, paper towels its 15th), and
    // the options say which.
    let weak = dir.join("weak");
    let flags = "--scenario field-moving-arm --seed 3 --trials 2 --negatives 0 --days 1";
    let mut args: Vec<&str> = flags.split(' ').collect();
    args.extend(["--objects", "paper-towels,sound-absorber"]);
    let o = simulate(&weak, &args);
    ok(&o);
    let ds = lsw_hw::Dataset::open(&weak).expect("a valid dataset");
    let objects: Vec<&str> = ds
        .recordings()
        .iter()
        .map(|m| m.object.as_deref().unwrap_or("none"))
        .collect();
    assert_eq!(
        objects,
        [
            "sound-absorber",
            "sound-absorber",
            "paper-towels",
            "paper-towels"
        ]
    );
    let sim: Value =
        serde_json::from_str(&std::fs::read_to_string(weak.join("simulation.json")).unwrap())
            .unwrap();
    assert_eq!(
        sim["options"]["objects"],
        serde_json::json!(["paper-towels", "sound-absorber"])
    );
    assert!(ds.recordings().iter().all(|m| m.speed_m_s.is_some()));

    // Zero trials outside a field study, a session past the bound, nothing at all,
    // hand speeds out of order, unbounded, or for a scenario without a hand.
    for (extra, needle) in [
        (
            &["--scenario", "angle-sweep", "--trials", "0"][..],
            "--trials 0: must be between 1 and",
        ),
        (
            &["--scenario", "field-moving-arm", "--session", "1001"][..],
            "--session 1001",
        ),
        (
            &[
                "--scenario",
                "field-moving-arm",
                "--trials",
                "0",
                "--negatives",
                "0",
            ][..],
            "no recording",
        ),
        (
            &["--scenario", "field-moving-arm", "--hand-speed", "0.3,0.2"][..],
            "need 0.01 <= LO <= HI <= 5",
        ),
        (
            &["--scenario", "field-static-arm", "--hand-speed", "0.1,inf"][..],
            "need 0.01 <= LO <= HI <= 5",
        ),
        (
            &["--scenario", "field-moving-arm", "--hand-speed", "0.2"][..],
            "expected LO,HI",
        ),
        (
            &["--scenario", "angle-sweep", "--hand-speed", "0.1,0.2"][..],
            "--hand-speed: only field-static-arm and field-moving-arm",
        ),
        (
            &["--scenario", "field-moving-arm", "--objects", "wooden-rod"][..],
            "unknown object `wooden-rod`",
        ),
        (
            &["--scenario", "field-static-arm", "--objects", "stick,stick"][..],
            "`stick` is named twice",
        ),
        (
            &[
                "--scenario",
                "field-moving-arm-static-object",
                "--objects",
                "stick",
            ][..],
            "only field-static-arm and field-moving-arm approach",
        ),
    ] {
        let bad = dir.join("bad");
        let mut with_seed = vec!["--seed", "1"];
        with_seed.extend_from_slice(extra);
        let o = simulate(&bad, &with_seed);
        assert!(!o.status.success(), "{extra:?} was accepted");
        assert!(stderr(&o).contains(needle), "{extra:?}: {}", stderr(&o));
        assert!(!bad.exists(), "{extra:?} left {}", bad.display());
    }
}

#[test]
fn same_seed_gives_byte_identical_wavs_on_any_thread_count() {
    let dir = scratch("determinism");
    let args = |seed: &'static str, threads: &'static str| {
        vec![
            "--scenario",
            "angle-sweep",
            "--seed",
            seed,
            "--trials",
            "1",
            "--threads",
            threads,
        ]
    };
    ok(&simulate(&dir.join("a"), &args("11", "1")));
    ok(&simulate(&dir.join("b"), &args("11", "3")));
    ok(&simulate(&dir.join("c"), &args("12", "2")));
    let files = listing(&dir.join("a"));
    assert_eq!(files, listing(&dir.join("b")));
    let wavs: Vec<_> = files
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "wav"))
        .collect();
    assert_eq!(wavs.len(), 6);
    for p in &files {
        let a = std::fs::read(dir.join("a").join(p)).unwrap();
        let b = std::fs::read(dir.join("b").join(p)).unwrap();
        assert!(a == b, "{} differs between runs", p.display());
    }
    for p in wavs {
        let a = std::fs::read(dir.join("a").join(p)).unwrap();
        let c = std::fs::read(dir.join("c").join(p)).unwrap();
        assert!(a != c, "{} is the same for another seed", p.display());
    }
}

#[test]
fn simulate_replaces_a_dataset_or_an_empty_folder_and_refuses_anything_else() {
    let dir = scratch("replace");
    let out = dir.join("ds");
    let sweep = ["--scenario", "sweep", "--seed", "1", "--duration", "0.2"];
    let noise = [
        "--scenario",
        "arm-noise",
        "--seed",
        "1",
        "--duration",
        "0.2",
    ];
    ok(&simulate(&out, &sweep));
    assert!(out.join("sweep-000.wav").is_file());
    // A dataset is replaced as a whole: the old recordings are gone.
    ok(&simulate(&out, &noise));
    assert!(out.join("arm-noise-000.wav").is_file());
    assert!(!out.join("sweep-000.wav").exists());
    assert_eq!(lsw_hw::Dataset::open(&out).unwrap().len(), 1);
    // An empty folder is filled.
    let empty = dir.join("empty");
    std::fs::create_dir(&empty).unwrap();
    ok(&simulate(&empty, &sweep));
    assert!(empty.join("manifest.json").is_file());
    // A non-empty folder that is not a dataset, and a file, are left alone.
    let foreign = dir.join("foreign");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("notes.txt"), "keep me").unwrap();
    let file = dir.join("file");
    std::fs::write(&file, "keep me too").unwrap();
    let before = listing(&dir);
    for target in [&foreign, &file] {
        let o = simulate(target, &sweep);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        let err = stderr(&o);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains("refusing to overwrite"), "{err}");
    }
    assert_eq!(listing(&dir), before);
    assert_eq!(
        std::fs::read_to_string(foreign.join("notes.txt")).unwrap(),
        "keep me"
    );
}

#[test]
fn config_overrides_take_effect_and_unknown_keys_fail() {
    let dir = scratch("config");
    let half = dir.join("half.toml");
    std::fs::write(
        &half,
        "# partial: the rest keeps its defaults\ncarrier_amplitude = 0.125\n\n[noise]\nfloor_rms = 4e-4\n",
    )
    .unwrap();
    let base = ["--scenario", "angle-sweep", "--seed", "5", "--trials", "1"];
    let mut with = base.to_vec();
    with.extend(["--config", half.to_str().unwrap()]);
    ok(&simulate(&dir.join("default"), &base));
    ok(&simulate(&dir.join("half"), &with));
    let sim: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("half").join("simulation.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(sim["config"]["carrier_amplitude"], 0.125);
    assert_eq!(sim["config"]["noise"]["floor_rms"], 4e-4);
    assert_eq!(sim["config"]["noise"]["electrical_hz"], 30_000.0); // a default kept
    assert_eq!(sim["config"]["sample_rate"], 96_000);
    // The recordings carry half the carrier.
    let level = |ds: &str| {
        let wav = dir.join(ds).join("angle-sweep-120deg-000.wav");
        f(&analyze_json(&wav, &[]), "carrier_amplitude")
    };
    let ratio = level("half") / level("default");
    assert!((ratio - 0.5).abs() < 0.01, "carrier ratio {ratio}");

    // Unknown keys (top level and nested) and invalid values fail before anything is
    // written.
    for (name, text, needle) in [
        ("unknown.toml", "carrier_amplitude = 0.1\nfoo = 1\n", "foo"),
        ("nested.toml", "[noise]\nflor_rms = 1e-4\n", "flor_rms"),
        ("range.toml", "[noise]\nfloor_rms = -1\n", "noise.floor_rms"),
        ("syntax.toml", "[noise\n", "line 1"),
        ("type.toml", "sample_rate = \"fast\"\n", "sample_rate"),
    ] {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        let out = dir.join(format!("out-{name}"));
        let mut args = base.to_vec();
        args.extend(["--config", p.to_str().unwrap()]);
        let o = simulate(&out, &args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{name}: {err}");
        assert!(err.starts_with("error: --config"), "{name}: {err}");
        assert!(err.contains(needle), "{name}: {err}");
        assert!(!out.exists(), "{name}: output left behind");
    }
}

/// The carrier RMS by complex demodulation at exactly `fc` over 10 ms blocks (an
/// integer number of carrier cycles at 19 kHz): independent of lsw-dsp's band-pass.
fn lock_in_rms(x: &[f32], fc: f64, fs: f64, block: usize) -> f64 {
    let mut acc = 0.0;
    let mut n = 0;
    for (b, chunk) in x.chunks_exact(block).enumerate() {
        let (mut re, mut im) = (0.0, 0.0);
        for (i, v) in chunk.iter().enumerate() {
            let ph = std::f64::consts::TAU * fc * (b * block + i) as f64 / fs;
            re += f64::from(*v) * ph.cos();
            im += f64::from(*v) * ph.sin();
        }
        let amp = 2.0 * (re * re + im * im).sqrt() / block as f64;
        acc += amp * amp / 2.0;
        n += 1;
    }
    (acc / n as f64).sqrt()
}

#[test]
fn analyze_json_makes_physical_sense_on_a_simulated_recording() {
    let ds = lsw_hw::Dataset::open(angle_dataset()).unwrap();
    let meta = ds.get("angle-sweep-0deg-000").expect("the 0 deg trial");
    let wav = ds.wav_path(meta);
    let v = analyze_json(&wav, &[]);
    for key in [
        "file",
        "sample_rate",
        "samples",
        "duration_s",
        "carrier_hz",
        "carrier_rms",
        "carrier_amplitude",
        "carrier_dbfs",
        "snr_db",
        "noise_psd",
        "cusum_alarms_s",
        "cusum_directions",
        "plot",
    ] {
        assert!(v.get(key).is_some(), "missing `{key}` in {v}");
    }
    assert_eq!(v["sample_rate"], 96_000);
    assert_eq!(v["samples"], 192_000);
    assert!((f(&v, "duration_s") - 2.0).abs() < 1e-12);
    assert_eq!(v["carrier_hz"], 19_000.0);
    assert!(v["plot"].is_null());

    // The carrier level against an independent lock-in measurement over the same part.
    let x = ds.load_samples(meta).unwrap();
    let skip = (f(&v, "skip_s") * f64::from(FS)).round() as usize;
    let reference = lock_in_rms(&x[skip..], 19_000.0, f64::from(FS), 960);
    let rms = f(&v, "carrier_rms");
    println!(
        "carrier_rms {rms:.6} vs lock-in {reference:.6} ({:+.3} %), snr {} dB, first alarm {} s",
        100.0 * (rms / reference - 1.0),
        v["snr_db"],
        v["cusum_alarms_s"][0]
    );
    assert!(
        (rms / reference - 1.0).abs() < 0.01,
        "carrier_rms {rms} vs lock-in {reference}"
    );
    assert!((f(&v, "carrier_amplitude") - rms * 2f64.sqrt()).abs() < 1e-12);
    let dbfs = 20.0 * (rms * 2f64.sqrt()).log10();
    assert!((f(&v, "carrier_dbfs") - dbfs).abs() < 1e-9);
    // The PSD's carrier power agrees with the band-passed RMS; the rig's carrier is
    // about 0.25 full scale times the day's coupling, far above its noise.
    let p = f(&v, "carrier_power");
    assert!((p / (rms * rms) - 1.0).abs() < 0.05, "{p} vs {}", rms * rms);
    assert!((0.05..0.6).contains(&f(&v, "carrier_amplitude")), "{v}");
    let snr = f(&v, "snr_db");
    assert!(snr > 40.0 && snr < 120.0, "snr {snr}");
    assert!(f(&v, "noise_psd") > 0.0);
    // The stick approaches from 30 cm at 20 cm/s from 0.3 s and touches at 1.8 s; the
    // calibrated CUSUM fires first at about 18 cm, i.e. near 0.88 s.
    let impact = meta.impact_time_s.unwrap();
    let alarms: Vec<f64> = v["cusum_alarms_s"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.as_f64().unwrap())
        .collect();
    assert!(!alarms.is_empty());
    assert_eq!(
        v["cusum_directions"].as_array().unwrap().len(),
        alarms.len()
    );
    assert!(
        alarms[0] > 0.5 && alarms[0] < impact,
        "first alarm {} (impact {impact})",
        alarms[0]
    );
    assert!(alarms.windows(2).all(|w| w[0] < w[1]));
    let (lo, hi) = (f(&v, "envelope_min"), f(&v, "envelope_max"));
    assert!(lo <= f(&v, "envelope_mean") && f(&v, "envelope_mean") <= hi);

    // The human summary names the same numbers.
    let text = ok(&run(&["analyze", wav.to_str().unwrap(), "--no-progress"]));
    assert!(text.contains("carrier 19000 Hz"), "{text}");
    assert!(text.contains(&format!("{:.2} dBFS", dbfs)), "{text}");
    assert!(text.contains(&format!("SNR {snr:.1} dB")), "{text}");
}

#[test]
fn analyze_reads_a_pure_tone_at_its_amplitude() {
    let dir = scratch("tone");
    let wav = dir.join("tone.wav");
    lsw_hw::wav::write_mono(&wav, &tone(0.25, 19_000.0, 1.0, FS), FS).unwrap();
    let v = analyze_json(&wav, &[]);
    let a = f(&v, "carrier_amplitude");
    assert!((a / 0.25 - 1.0).abs() < 0.01, "amplitude {a}");
    assert!((f(&v, "carrier_dbfs") - 20.0 * 0.25f64.log10()).abs() < 0.1);
    assert!((f(&v, "envelope_mean") / 0.25 - 1.0).abs() < 0.01, "{v}");
    assert!(f(&v, "snr_db") > 60.0, "{v}");
    assert_eq!(v["cusum_alarms_s"].as_array().unwrap().len(), 0, "{v}");
    // Off the carrier (a 17 kHz tone, outside the 18-20 kHz band) little is left.
    let off = dir.join("off.wav");
    lsw_hw::wav::write_mono(&off, &tone(0.25, 17_000.0, 1.0, FS), FS).unwrap();
    let v = analyze_json(&off, &[]);
    assert!(f(&v, "carrier_amplitude") < 0.25 * 0.1, "{v}");
    // At 20 kHz with --carrier 20000 (the pipe's carrier) and another sample rate.
    let pipe = dir.join("pipe.wav");
    lsw_hw::wav::write_mono(&pipe, &tone(0.1, 20_000.0, 0.5, 48_000), 48_000).unwrap();
    let v = analyze_json(&pipe, &["--carrier", "20000"]);
    assert_eq!(v["sample_rate"], 48_000);
    assert!((f(&v, "carrier_amplitude") / 0.1 - 1.0).abs() < 0.01, "{v}");
}

fn is_png(path: &Path) -> bool {
    let bytes = std::fs::read(path).unwrap();
    bytes.len() > 1000 && bytes.starts_with(&[0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'])
}

#[test]
fn analyze_and_calibrate_plot_write_pngs() {
    let dir = scratch("plots");
    let ds = angle_dataset();
    let wav = ds.join("angle-sweep-120deg-000.wav");
    let png = dir.join("sub").join("analysis.png");
    let v = analyze_json(&wav, &["--plot", png.to_str().unwrap()]);
    assert_eq!(v["plot"].as_str(), png.to_str());
    assert!(is_png(&png));
    let (sweep, noise) = sweep_and_noise();
    let cal = dir.join("calibration.png");
    let text = ok(&calibrate(sweep, noise, &["--plot", cal.to_str().unwrap()]));
    assert!(text.contains("plot:"), "{text}");
    assert!(is_png(&cal));
    // Only the two PNGs (and the folder made for one) are left.
    let expect: BTreeSet<PathBuf> = ["sub", "sub/analysis.png", "calibration.png"]
        .iter()
        .map(PathBuf::from)
        .collect();
    assert_eq!(listing(&dir), expect);
}

#[test]
fn calibrate_chooses_a_carrier_inside_the_sweep_band() {
    let (sweep, noise) = sweep_and_noise();
    let v = json(&calibrate(sweep, noise, &["--json"]));
    let c = f(&v, "carrier_hz");
    // Inside the searched band (15-25 kHz) and the sweep's 0-48 kHz; the simulated link's
    // strongest mode is at 18.6 kHz.
    assert!((15_000.0..=25_000.0).contains(&c), "{v}");
    assert!((17_500.0..=19_500.0).contains(&c), "carrier {c}");
    assert_eq!(v["band_hz"], serde_json::json!([15_000.0, 25_000.0]));
    assert_eq!(v["sample_rate"], 96_000);
    let snr = f(&v, "snr_db");
    assert!(snr > 20.0, "{v}");
    let expect = 10.0 * (f(&v, "sweep_psd") / f(&v, "noise_psd")).log10();
    assert!((snr - expect).abs() < 1e-9);
    assert!(f(&v, "margin_db") >= 0.0);
    assert!(f(&v, "response_rel_db") <= 0.0);
    let usable = v["usable_band_hz"].as_array().unwrap();
    assert!(usable[0].as_f64().unwrap() <= c && c <= usable[1].as_f64().unwrap());
    let ups = v["runner_ups"].as_array().unwrap();
    assert_eq!(ups.len(), 5);
    for u in ups {
        assert!(f(u, "snr_db") <= snr);
        assert!((f(u, "frequency_hz") - c).abs() >= 500.0);
        assert!((15_000.0..=25_000.0).contains(&f(u, "frequency_hz")));
    }
    let paper = &v["paper_carrier"];
    assert!((f(paper, "frequency_hz") - 19_000.0).abs() < 12.0, "{v}");
    assert!(f(paper, "below_best_db") >= 0.0);

    // A band that excludes 18.6 kHz moves the choice into it.
    let v = json(&calibrate(
        sweep,
        noise,
        &["--band-min", "20000", "--band-max", "30000", "--json"],
    ));
    assert!((20_000.0..=30_000.0).contains(&f(&v, "carrier_hz")), "{v}");
    assert!(v["paper_carrier"].is_null());
}

#[test]
fn calibrate_with_healthy_recordings_reports_and_writes_the_watchdog() {
    let (sweep, noise) = sweep_and_noise();
    let c = f(&json(&calibrate(sweep, noise, &["--json"])), "carrier_hz");
    // a healthy recording: a 0.2-amplitude tone at the chosen carrier, so |z| = 0.2
    let dir = scratch("watchdog");
    let healthy = dir.join("healthy.wav");
    lsw_hw::wav::write_mono(&healthy, &tone(0.2, c, 1.0, FS), FS).unwrap();
    let out = dir.join("watchdog.json");
    let v = json(&calibrate(
        sweep,
        noise,
        &[
            "--healthy",
            healthy.to_str().unwrap(),
            "--watchdog-out",
            out.to_str().unwrap(),
            "--json",
        ],
    ));
    let w = &v["watchdog"];
    let stats = &w["stats"];
    assert!(
        (f(stats, "carrier_rms_min") / 0.2 - 1.0).abs() < 0.02,
        "{w}"
    );
    assert!(
        (f(stats, "raw_std_min") / (0.2 / 2f64.sqrt()) - 1.0).abs() < 0.02,
        "{w}"
    );
    let cfg = &w["config"];
    assert!((f(cfg, "carrier_min_rms") - f(stats, "carrier_rms_min") / 4.0).abs() < 1e-12);
    assert!((f(cfg, "disconnect_rms") - f(stats, "raw_std_min") / 1000.0).abs() < 1e-12);
    assert!((f(w, "duration_s") - 1.0).abs() < 1e-9);
    // the file holds the same thresholds, as a WatchdogConfig a model folder takes
    let written: lsw_runtime::WatchdogConfig =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let reported: lsw_runtime::WatchdogConfig = serde_json::from_value(cfg.clone()).unwrap();
    assert_eq!(written, reported);
    written.validate().unwrap();
    // --watchdog-out needs --healthy; a silent "healthy" recording has no carrier
    let o = calibrate(sweep, noise, &["--watchdog-out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--healthy"), "{}", stderr(&o));
    let silent = dir.join("silent.wav");
    lsw_hw::wav::write_mono(&silent, &vec![0.0; FS as usize], FS).unwrap();
    let o = calibrate(sweep, noise, &["--healthy", silent.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
}

/// Runs `args` in a folder holding the inputs; checks the exit code, that the error
/// starts with `error:` and names the problem (`needle`; one line for our own errors,
/// exit 1, clap's layout for its parse errors, exit 2), that nothing panicked, and that
/// nothing new is left in the folder.
fn check_bad(dir: &Path, args: &[&str], codes: &[i32], needle: &str) {
    let before = listing(dir);
    let o = run_in(dir, args);
    let err = stderr(&o);
    let code = o.status.code();
    assert!(
        code.is_some_and(|c| codes.contains(&c)),
        "{args:?}: exit {code:?}, stderr: {err}"
    );
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    let first = err.lines().next().unwrap_or_default();
    assert!(first.starts_with("error: "), "{args:?}: {err}");
    if code == Some(1) {
        // Our own errors: exactly one line naming the problem.
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(first.contains(needle), "{args:?}: `{needle}` not in: {err}");
    } else {
        // clap's parse errors (exit 2): its own layout, the problem named in it.
        assert!(err.contains(needle), "{args:?}: `{needle}` not in: {err}");
    }
    assert!(stdout(&o).is_empty(), "{args:?}: stdout {}", stdout(&o));
    assert_eq!(listing(dir), before, "{args:?}: files left behind");
}

#[test]
fn bad_inputs_fail_with_one_line_and_leave_nothing_behind() {
    let dir = scratch("bad");
    lsw_hw::wav::write_mono(dir.join("tone.wav"), &tone(0.25, 19_000.0, 0.5, FS), FS).unwrap();
    lsw_hw::wav::write_mono(dir.join("low.wav"), &tone(0.25, 3_000.0, 0.5, 8_000), 8_000).unwrap();
    lsw_hw::wav::write_mono(dir.join("silent.wav"), &[0.0; 48_000], FS).unwrap();
    lsw_hw::wav::write_mono(dir.join("empty.wav"), &[], FS).unwrap();
    lsw_hw::wav::write_mono(dir.join("short.wav"), &tone(0.25, 19_000.0, 0.01, FS), FS).unwrap();
    std::fs::write(dir.join("text.wav"), "this is not a WAV file\n").unwrap();
    let mut truncated = std::fs::read(dir.join("tone.wav")).unwrap();
    truncated.truncate(1000);
    std::fs::write(dir.join("truncated.wav"), truncated).unwrap();

    // A case's arguments: its command's fixed words, then its own.
    let with = |head: &[&'static str], extra: &[&'static str]| [head, extra].concat();
    let a = |extra: &[&'static str]| with(&["analyze"], extra);
    // simulate SCENARIO with seed 1 into `o`
    let s = |scenario: &'static str, extra: &[&'static str]| {
        with(
            &[
                "simulate",
                "--scenario",
                scenario,
                "--seed",
                "1",
                "--out",
                "o",
            ],
            extra,
        )
    };
    let c = |sweep: &'static str, noise: &'static str, extra: &[&'static str]| {
        with(&["calibrate", "--sweep", sweep, "--noise", noise], extra)
    };
    let cases: Vec<(Vec<&str>, &[i32], &str)> = vec![
        // analyze: files
        (a(&["missing.wav"]), &[1], "missing.wav"),
        (a(&["missing.wav", "--plot", "p.png"]), &[1], "missing.wav"),
        (a(&["text.wav", "--json"]), &[1], "not a readable WAV"),
        (a(&["truncated.wav"]), &[1], "truncated.wav"),
        (a(&["low.wav"]), &[1], "sample rate 8000 Hz"),
        (a(&["silent.wav", "--plot", "p.png"]), &[1], "silent"),
        (a(&["empty.wav", "--json"]), &[1], "empty"),
        (a(&["short.wav"]), &[1], "too short"),
        (a(&["."]), &[1], "not a file"),
        // analyze: flags
        (a(&["tone.wav", "--carrier", "abc"]), &[2], "--carrier"),
        (a(&["tone.wav", "--carrier", "-5"]), &[1], "--carrier -5"),
        (a(&["tone.wav", "--carrier", "47500"]), &[1], "sample rate"),
        (a(&["tone.wav", "--carrier", "NaN"]), &[1], "--carrier"),
        (a(&["tone.wav", "--bandwidth", "0"]), &[1], "--bandwidth"),
        (a(&["tone.wav", "--skip", "1e9"]), &[1], "--skip"),
        (a(&["tone.wav", "--block", "0"]), &[1], "--block"),
        (a(&["tone.wav", "--snr-guard", "5000"]), &[1], "--snr-guard"),
        (a(&["tone.wav", "--plot", "p.svg"]), &[1], "--plot"),
        (a(&["tone.wav", "--threads", "100000"]), &[1], "--threads"),
        (a(&["tone.wav", "--analytic", "fft"]), &[2], "--analytic"),
        // simulate
        (
            s("nope", &[]),
            &[1],
            "unknown scenario `nope`; valid scenarios: rod-retreat",
        ),
        (s("sweep", &["--trials", "1e9"]), &[1, 2], "--trials"),
        (s("sweep", &["--trials", "0"]), &[1], "--trials"),
        (s("sweep", &["--trials", "many"]), &[2], "--trials"),
        (
            vec![
                "simulate",
                "--scenario",
                "sweep",
                "--seed",
                "-1",
                "--out",
                "o",
            ],
            &[2],
            "--seed",
        ),
        (s("field-static-arm", &["--days", "31"]), &[1], "--days"),
        (
            s("field-static-arm", &["--negatives", "10001"]),
            &[1],
            "--negatives",
        ),
        (s("sweep", &["--duration", "3601"]), &[1], "--duration"),
        (s("sweep", &["--duration", "-1"]), &[1], "--duration -1"),
        (s("sweep", &["--carrier", "48000"]), &[1], "--carrier"),
        (s("sweep", &["--config", "none.toml"]), &[1], "none.toml"),
        (
            vec!["simulate", "--scenario", "sweep", "--seed", "1"],
            &[2],
            "--out",
        ),
        // calibrate
        (c("missing.wav", "tone.wav", &[]), &[1], "missing.wav"),
        (
            c("tone.wav", "text.wav", &["--plot", "c.png"]),
            &[1],
            "text.wav",
        ),
        (c("tone.wav", "low.wav", &[]), &[1], "sample rates differ"),
        (c("tone.wav", "silent.wav", &[]), &[1], "silent"),
        (
            c("tone.wav", "tone.wav", &["--band-max", "60000"]),
            &[1],
            "--band-max",
        ),
        (
            c("tone.wav", "tone.wav", &["--segment", "1000000000"]),
            &[1],
            "--segment",
        ),
        (
            c("tone.wav", "tone.wav", &["--segment", "65536"]),
            &[1],
            "too short",
        ),
        (vec!["calibrate", "--sweep", "tone.wav"], &[2], "--noise"),
    ];
    for (args, codes, needle) in &cases {
        check_bad(&dir, args, codes, needle);
    }
}

#[test]
fn help_documents_defaults_and_units() {
    for (cmd, needles) in [
        (
            "simulate",
            &[
                "--scenario",
                "field-moving-arm",
                "--trials",
                "10000",
                "--config",
                "--threads",
                "--no-progress",
            ][..],
        ),
        (
            "analyze",
            &[
                "[default: 19000]",
                "Hz",
                "snr_db",
                "cusum_alarms_s",
                "--plot",
                "--json",
                "--threads",
            ][..],
        ),
        (
            "calibrate",
            &[
                "[default: 15000]",
                "[default: 25000]",
                "carrier_hz",
                "runner_ups",
                "--plot",
                "--json",
            ][..],
        ),
    ] {
        let text = ok(&run(&[cmd, "--help"]));
        for n in needles {
            assert!(text.contains(n), "`{cmd} --help` lacks `{n}`:\n{text}");
        }
    }
}
