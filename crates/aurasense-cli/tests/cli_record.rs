//! `aurasense record` end to end through the binary: a WAV source is copied sample for
//! sample; SIGINT and SIGTERM stop a real-time recording with a complete WAV (its
//! header matching its data, its samples exactly the first N of the source) and exit
//! 0 with a summary; zero samples and unsafe outputs are errors that leave nothing.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_aurasense");
const FS: u32 = 96_000;

/// A fresh, empty folder for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("cli_record")
        .join(name);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).unwrap();
    }
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

fn run(args: &[&str]) -> Output {
    let out = Command::new(BIN).args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{args:?}: panic: {err}");
    out
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", stderr(o));
    assert!(o.stdout.is_empty(), "stdout stays empty");
    stderr(o)
}

/// A failure with exit 1 and a one-line message.
fn fails(o: &Output) -> String {
    assert_eq!(o.status.code(), Some(1), "{}", stderr(o));
    let err = stderr(o);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.starts_with("error: "), "{err}");
    err
}

/// The names in `dir`.
fn names(dir: &Path) -> BTreeSet<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect()
}

/// `n` samples of a deterministic, non-periodic signal (no two neighbours equal).
fn signal(n: usize) -> Vec<f32> {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    (0..n)
        .map(|i| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let noise = (state >> 40) as f32 / (1u64 << 24) as f32 - 0.5;
            0.25 * (i as f32 * 1.243).sin() + 0.1 * noise
        })
        .collect()
}

/// The samples of a WAV file, after checking with hound that its header's length is
/// the data present (a finished file, not a torn one).
fn finished_wav(path: &Path) -> Vec<f32> {
    let reader = hound::WavReader::open(path).unwrap();
    let spec = reader.spec();
    assert_eq!(spec.channels, 1);
    assert_eq!(spec.sample_rate, FS);
    assert_eq!(spec.sample_format, hound::SampleFormat::Float);
    let declared = u64::from(reader.len());
    let bytes = std::fs::metadata(path).unwrap().len();
    assert_eq!(
        declared * 4 + 44,
        bytes,
        "the header's length is the data present"
    );
    reader.into_samples::<f32>().map(Result::unwrap).collect()
}

#[test]
fn a_wav_source_is_copied_sample_for_sample() {
    let dir = scratch("copy");
    let input = dir.join("in.wav");
    let x = signal(123_457);
    lsw_hw::wav::write_mono(&input, &x, FS).unwrap();
    for block in ["960", "777", "1", "960000"] {
        let out = dir.join(format!("out-{block}.wav"));
        let err = ok(&run(&[
            "record",
            "--source",
            &format!("wav:{}", s(&input)),
            "--out",
            &s(&out),
            "--block",
            block,
        ]));
        assert_eq!(finished_wav(&out), x, "--block {block}");
        assert!(err.contains("record: 123457 samples"), "{err}");
        assert!(err.contains("dropped 0 samples in 0 blocks"), "{err}");
        assert!(err.contains("end of the source"), "{err}");
    }
    // --duration: exactly the first round(d * fs) samples
    let out = dir.join("half.wav");
    let err = ok(&run(&[
        "record",
        "--source",
        &format!("wav:{}", s(&input)),
        "--out",
        &s(&out),
        "--duration",
        "0.5",
    ]));
    assert_eq!(finished_wav(&out), x[..48_000]);
    assert!(err.contains("--duration reached"), "{err}");
    // the simulator: deterministic for a seed
    let (a, b) = (dir.join("sim-a.wav"), dir.join("sim-b.wav"));
    for out in [&a, &b] {
        ok(&run(&[
            "record",
            "--source",
            "sim:arm-noise",
            "--out",
            &s(out),
            "--duration",
            "0.2",
            "--seed",
            "4",
        ]));
    }
    let sa = finished_wav(&a);
    assert_eq!(sa.len(), 19_200);
    assert_eq!(sa, finished_wav(&b));
    assert!(sa.iter().any(|v| *v != 0.0));
    let mut expect: BTreeSet<String> = ["in.wav", "half.wav", "sim-a.wav", "sim-b.wav"]
        .iter()
        .map(|n| n.to_string())
        .collect();
    expect.extend(["960", "777", "1", "960000"].map(|b| format!("out-{b}.wav")));
    assert_eq!(names(&dir), expect, "no .partial or temporary file is left");
}

/// Starts a real-time recording of a 6 s input, sends `signal` once the recording has
/// begun (its `.partial` exists) and about 0.7 s later, and checks the result.
fn interrupted(signal_name: &str, name: &str) {
    let dir = scratch(name);
    let input = dir.join("in.wav");
    let out = dir.join("out.wav");
    let x = signal(6 * FS as usize);
    lsw_hw::wav::write_mono(&input, &x, FS).unwrap();
    let mut child = Command::new(BIN)
        .args([
            "record",
            "--source",
            &format!("wav:{}", s(&input)),
            "--out",
            &s(&out),
            "--realtime",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let partial = lsw_hw::wav::partial_path(&out);
    let t = Instant::now();
    while !partial.exists() {
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "the recording did not start"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(700));
    let status = Command::new("kill")
        .args([format!("-{signal_name}"), child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let t = Instant::now();
    while child.try_wait().unwrap().is_none() {
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "record did not stop on SIG{signal_name}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let o = child.wait_with_output().unwrap();
    let err = stderr(&o);
    // documented: a recording stopped by SIGINT or SIGTERM is complete, exit 0
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(
        err.contains(&format!("stopped by SIG{signal_name}")),
        "{err}"
    );
    assert!(o.stdout.is_empty());
    let y = finished_wav(&out);
    let n = y.len();
    assert!(n > 0 && n < x.len(), "{n} samples of {}", x.len());
    assert_eq!(y, x[..n], "exactly the first {n} samples of the input");
    // about the time it ran (0.7 s and the start-up), not the whole input
    assert!(n as f64 / f64::from(FS) < 5.0, "{n} samples");
    assert!(err.contains(&format!("record: {n} samples")), "{err}");
    assert_eq!(
        names(&dir),
        BTreeSet::from(["in.wav".to_string(), "out.wav".to_string()]),
        "no .partial or temporary file is left"
    );
}

#[test]
fn sigint_finishes_the_wav_with_every_sample_so_far() {
    interrupted("INT", "sigint");
}

#[test]
fn sigterm_finishes_the_wav_with_every_sample_so_far() {
    interrupted("TERM", "sigterm");
}

#[test]
fn zero_samples_and_unsafe_outputs_are_errors_that_leave_nothing() {
    let dir = scratch("bad");
    let input = dir.join("in.wav");
    let x = signal(9_600);
    lsw_hw::wav::write_mono(&input, &x, FS).unwrap();
    lsw_hw::wav::write_mono(dir.join("empty.wav"), &[], FS).unwrap();
    std::fs::write(dir.join("old.wav"), b"an older take").unwrap();
    std::fs::create_dir(dir.join("folder.wav")).unwrap();
    std::fs::write(dir.join("left.wav.partial"), b"an unfinished take").unwrap();
    let src = format!("wav:{}", s(&input));
    let at = |n: &str| s(&dir.join(n));
    let before = names(&dir);
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![format!("wav:{}", at("empty.wav")), at("out.wav")],
            "nothing was recorded",
        ),
        (vec![src.clone(), at("folder.wav")], "is a folder"),
        (vec![src.clone(), at("left.wav")], "left.wav.partial exists"),
        (vec![src.clone(), at("in.wav/x.wav")], "is not a folder"),
        (vec![src.clone(), at("in.wav")], "same file"),
        (
            vec![format!("wav:{}", at("missing.wav")), at("out.wav")],
            "missing.wav",
        ),
        (vec!["tape:x".into(), at("out.wav")], "--source"),
        (vec!["sim:nowhere".into(), at("out.wav")], "nowhere"),
    ];
    for (args, needle) in &cases {
        let o = run(&["record", "--source", &args[0], "--out", &args[1]]);
        let err = fails(&o);
        assert!(err.contains(needle), "{args:?}: `{needle}` not in {err}");
        assert_eq!(names(&dir), before, "{args:?}: files changed");
    }
    assert_eq!(
        std::fs::read(dir.join("old.wav")).unwrap(),
        b"an older take"
    );
    assert_eq!(
        std::fs::read(dir.join("left.wav.partial")).unwrap(),
        b"an unfinished take"
    );
    #[cfg(not(feature = "live-audio"))]
    {
        let err = fails(&run(&[
            "record",
            "--source",
            "device",
            "--out",
            &at("out.wav"),
        ]));
        assert!(err.contains("live-audio"), "{err}");
    }
    // a successful recording replaces an older file whole
    ok(&run(&["record", "--source", &src, "--out", &at("old.wav")]));
    assert_eq!(finished_wav(&dir.join("old.wav")), x);
}
