//! The command line's guards against bad input, table-driven over the subcommands:
//!
//! - every size, count, duration and rate flag has a range, documented in `--help`
//!   and checked before anything is read or allocated (a huge value fails at once,
//!   naming the flag, the value and the range);
//! - every output (CSV, PNG, model folder, dataset, WAV) is written under a temporary
//!   name and renamed: a failing write (a full disk, simulated with `ulimit -f`; a
//!   destination that is a folder; a parent that is a file) leaves an existing output
//!   byte-identical and no temporary file, and a successful one replaces it whole;
//! - an output that is one of the inputs (the same path, another spelling, a hard
//!   link) is refused before anything is read, naming both;
//! - zero samples processed (an empty recording, one shorter than a block) is an error.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

mod common;

const BIN: &str = env!("CARGO_BIN_EXE_aurasense");
const FS: u32 = 96_000;

/// A fresh, empty folder for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("cli_guards")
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

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|a| a.to_string()).collect()
}

fn run_in(dir: &Path, args: &[String]) -> Output {
    let out = Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{args:?}: panic: {err}");
    out
}

/// Runs `args` in `dir` with the file size limited to `kb` KiB and SIGXFSZ ignored:
/// a write past the limit fails with EFBIG, as on a full disk.
fn run_full_disk(dir: &Path, kb: u32, args: &[String]) -> Output {
    let out = Command::new("bash")
        .arg("-c")
        .arg(format!("trap '' XFSZ; ulimit -f {kb}; exec \"$0\" \"$@\""))
        .arg(BIN)
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{args:?}: panic: {err}");
    out
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn ok(o: &Output, what: &str) {
    assert!(o.status.success(), "{what}: {}", stderr(o));
}

/// A failure with exit 1 and one `error: ` line on stderr, which it returns (a
/// command may have printed its progress lines before).
fn fails(o: &Output, what: &str) -> String {
    assert_eq!(o.status.code(), Some(1), "{what}: {}", stderr(o));
    let err = stderr(o);
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error: ")).collect();
    assert_eq!(lines.len(), 1, "{what}: {err}");
    assert_eq!(
        err.trim_end().lines().last(),
        Some(lines[0]),
        "{what}: {err}"
    );
    lines[0].to_string()
}

/// Every file and folder below `dir` with its bytes (folders: `None`).
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Option<Vec<u8>>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(dir).unwrap().to_path_buf();
            if p.is_dir() {
                out.insert(rel, None);
                stack.push(p);
            } else {
                out.insert(rel, Some(std::fs::read(&p).unwrap()));
            }
        }
    }
    out
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let dest = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &dest);
        } else {
            std::fs::copy(&p, &dest).unwrap();
        }
    }
}

fn tone(amplitude: f32, freq: f64, n: usize) -> Vec<f32> {
    (0..n)
        .map(|i| amplitude * (std::f64::consts::TAU * freq * i as f64 / f64::from(FS)).sin() as f32)
        .collect()
}

struct Fixture {
    data: PathBuf,
    model: PathBuf,
    /// An obstacle-free day-2 recording of `data` (several seconds).
    rec: PathBuf,
    /// A sweep and a noise recording for `calibrate`.
    sweep: PathBuf,
    noise: PathBuf,
}

/// A tiny dataset, a tiny model and calibration recordings, made once.
fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = scratch("fixture");
        let data = dir.join("data");
        let model = dir.join("model");
        let run = |args: &[&str]| ok(&run_in(&dir, &strings(args)), &args.join(" "));
        run(&[
            "simulate",
            "--scenario",
            "field-moving-arm-static-object",
            "--seed",
            "3",
            "--out",
            &s(&data),
            "--trials",
            "3",
            "--negatives",
            "2",
            "--no-progress",
        ]);
        let (data_s, model_s) = (s(&data), s(&model));
        let mut train = vec!["train", "--data", &data_s, "--out", &model_s];
        train.extend_from_slice(common::TINY_CNN);
        run(&train);
        let sweep = dir.join("sweep");
        let noise = dir.join("noise");
        run(&[
            "simulate",
            "--scenario",
            "sweep",
            "--seed",
            "9",
            "--duration",
            "1",
            "--out",
            &s(&sweep),
            "--no-progress",
        ]);
        run(&[
            "simulate",
            "--scenario",
            "arm-noise",
            "--seed",
            "9",
            "--duration",
            "1",
            "--out",
            &s(&noise),
            "--no-progress",
        ]);
        let man: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(data.join("manifest.json")).unwrap())
                .unwrap();
        let neg = man["recordings"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["day"] == 2 && r["impact_time_s"].is_null())
            .unwrap();
        let rec = data.join(neg["file"].as_str().unwrap());
        Fixture {
            data,
            model,
            rec,
            sweep: sweep.join("sweep-000.wav"),
            noise: noise.join("arm-noise-000.wav"),
        }
    })
}

// ---------------------------------------------------------------------------------
// 1. Ranges

/// `(arguments, flag, the value as the message shows it, the range as it shows it)`:
/// one huge value per row; every path names nothing, so a command that read before
/// checking would fail on the path instead.
fn huge_value_cases(
    nowhere: &Path,
) -> Vec<(Vec<String>, &'static str, &'static str, &'static str)> {
    let p = |name: &str| s(&nowhere.join(name));
    let (wav, model, data, out) = (p("rec.wav"), p("model"), p("data"), p("out"));
    let big = "1000000000";
    let sim = |extra: &[&str]| {
        let mut v = strings(&[
            "simulate",
            "--scenario",
            "sweep",
            "--seed",
            "1",
            "--out",
            &out,
        ]);
        v.extend(strings(extra));
        v
    };
    let analyze = |extra: &[&str]| {
        let mut v = strings(&["analyze", &wav]);
        v.extend(strings(extra));
        v
    };
    let calibrate = |extra: &[&str]| {
        let mut v = strings(&["calibrate", "--sweep", &wav, "--noise", &wav]);
        v.extend(strings(extra));
        v
    };
    let train = |extra: &[&str]| {
        let mut v = strings(&["train", "--data", &data, "--out", &out]);
        v.extend(strings(extra));
        v
    };
    let eval = |extra: &[&str]| {
        let mut v = strings(&["eval", "--data", &data, "--model", &model]);
        v.extend(strings(extra));
        v
    };
    let score = |extra: &[&str]| {
        let mut v = strings(&["score", &wav, "--model", &model, "--out", &p("s.csv")]);
        v.extend(strings(extra));
        v
    };
    let detect = |extra: &[&str]| {
        let mut v = strings(&["detect", &wav, "--model", &model]);
        v.extend(strings(extra));
        v
    };
    let run = |extra: &[&str]| {
        let mut v = strings(&["run", "--source", &format!("wav:{wav}"), "--model", &model]);
        v.extend(strings(extra));
        v
    };
    let bench = |extra: &[&str]| {
        let mut v = strings(&["bench", "--preset", "fast"]);
        v.extend(strings(extra));
        v
    };
    let record = |extra: &[&str]| {
        let mut v = strings(&[
            "record",
            "--source",
            &format!("wav:{wav}"),
            "--out",
            &p("r.wav"),
        ]);
        v.extend(strings(extra));
        v
    };
    vec![
        (
            sim(&["--trials", "1e9"]),
            "--trials",
            big,
            "between 1 and 10000",
        ),
        (sim(&["--days", "1e9"]), "--days", big, "between 1 and 30"),
        (
            sim(&["--negatives", "1e9"]),
            "--negatives",
            big,
            "between 0 and 10000",
        ),
        (
            sim(&["--duration", "1e9"]),
            "--duration",
            big,
            "between 0.01 and 3600 s",
        ),
        (
            sim(&["--threads", "1e9"]),
            "--threads",
            big,
            "between 0 and 256",
        ),
        (
            sim(&["--trials", "10000", "--days", "30"]),
            "--trials/--days/--negatives",
            "8100000",
            "at most 1000000",
        ),
        (
            analyze(&["--block", "2e9"]),
            "--block",
            "2000000000",
            "between 1 and 96000 samples",
        ),
        (
            analyze(&["--skip", "1e9"]),
            "--skip",
            big,
            "between 0 and 3600",
        ),
        (
            analyze(&["--baseline", "1e9"]),
            "--baseline",
            big,
            "between 0.001 and 3600",
        ),
        (
            analyze(&["--bandwidth", "1e9"]),
            "--bandwidth",
            big,
            "between 10 and 20000",
        ),
        (
            analyze(&["--carrier", "1e9"]),
            "--carrier",
            big,
            "at most 10000000 Hz",
        ),
        (
            analyze(&["--snr-guard", "1e9"]),
            "--snr-guard",
            big,
            "below half the bandwidth",
        ),
        (
            analyze(&["--cusum-threshold", "1e9"]),
            "--cusum-threshold",
            big,
            "between 0 and 1000",
        ),
        (
            analyze(&["--cusum-drift", "1e9"]),
            "--cusum-drift",
            big,
            "between 0 and 1000",
        ),
        (
            analyze(&["--threads", "1e9"]),
            "--threads",
            big,
            "between 0 and 256",
        ),
        (
            calibrate(&["--segment", "2e9"]),
            "--segment",
            "2000000000",
            "between 64 and 1048576 samples",
        ),
        (
            calibrate(&["--runner-ups", "1e9"]),
            "--runner-ups",
            big,
            "between 0 and 50",
        ),
        (
            calibrate(&["--separation", "1e9"]),
            "--separation",
            big,
            "between 0 and 1000000",
        ),
        (
            calibrate(&["--band-min", "1e9"]),
            "--band-min",
            big,
            "between 0 and 10000000",
        ),
        (
            calibrate(&["--band-max", "1e9"]),
            "--band-max",
            big,
            "between 0 and 10000000",
        ),
        (
            calibrate(&["--threads", "1e9"]),
            "--threads",
            big,
            "between 0 and 256",
        ),
        (
            train(&["--steps", "1e9"]),
            "--steps",
            big,
            "between 1 and 1000000",
        ),
        (
            train(&["--epochs", "1e9"]),
            "--epochs",
            big,
            "between 1 and 10000",
        ),
        (
            train(&["--patience", "1e9"]),
            "--patience",
            big,
            "between 1 and 10000",
        ),
        (
            train(&["--batch", "1e9"]),
            "--batch",
            big,
            "between 1 and 1024",
        ),
        (
            train(&["--preset", "paper", "--batch", "1024"]),
            "--batch",
            "1024",
            "between 1 and 128 with 256 channels",
        ),
        (
            train(&["--channels", "1e9"]),
            "--channels",
            big,
            "between 1 and 1024",
        ),
        (
            train(&["--layers", "1e9"]),
            "--layers",
            big,
            "between 1 and 12",
        ),
        (
            train(&["--context", "1e9"]),
            "--context",
            big,
            "from 0.01 to 1 s",
        ),
        (
            train(&["--recal", "1e9"]),
            "--recal",
            big,
            "between 0 and 1000000",
        ),
        (
            train(&["--order", "1e9"]),
            "--order",
            big,
            "between 0 and 2",
        ),
        (
            train(&["--threads", "1e9"]),
            "--threads",
            big,
            "between 0 and 256",
        ),
        (
            train(&["--cosine", "1e9"]),
            "--cosine",
            big,
            "between 0 and 1",
        ),
        (train(&["--unit", "1e9"]), "--unit", big, "at most 1000"),
        (train(&["--lr", "1e9"]), "--lr", big, "below 1"),
        (
            train(&["--val-fraction", "1e9"]),
            "--val-fraction",
            big,
            "below 1",
        ),
        (
            eval(&["--threads", "1e9"]),
            "--threads",
            big,
            "between 0 and 256",
        ),
        (
            eval(&["--threshold", "1e9"]),
            "--threshold",
            big,
            "between 0 and 1",
        ),
        (
            score(&["--threads", "1e9"]),
            "--threads",
            big,
            "between 0 and 256",
        ),
        (
            detect(&["--threads", "1e9"]),
            "--threads",
            big,
            "between 0 and 256",
        ),
        (
            detect(&["--threshold", "1e9"]),
            "--threshold",
            big,
            "between 0 and 1",
        ),
        (
            run(&["--duration", "1e9"]),
            "--duration",
            big,
            "at most 86400 s",
        ),
        (
            run(&["--period-ms", "1e9"]),
            "--period-ms",
            big,
            "between 1 and 1000 ms",
        ),
        (
            run(&["--threads", "1e9"]),
            "--threads",
            big,
            "between 0 and 256",
        ),
        (
            run(&["--threshold", "1e9"]),
            "--threshold",
            big,
            "between 0 and 1",
        ),
        (
            bench(&["--batch", "1e9"]),
            "--batch",
            big,
            "between 1 and 1024 windows",
        ),
        (
            strings(&["bench", "--preset", "paper", "--batch", "1024"]),
            "--batch",
            "1024",
            "between 1 and 256 for a network of 256 channels",
        ),
        (
            bench(&["--seconds", "1e9"]),
            "--seconds",
            big,
            "at most 600 s",
        ),
        (
            bench(&["--threads", "1e9"]),
            "--threads",
            big,
            "between 1 and 256",
        ),
        (
            record(&["--duration", "1e9"]),
            "--duration",
            big,
            "between 0.001 and 86400 s",
        ),
        (
            record(&["--block", "2e9"]),
            "--block",
            "2000000000",
            "between 1 and 960000 samples",
        ),
    ]
}

#[test]
fn huge_sizes_fail_fast_naming_the_flag_value_and_range() {
    let dir = scratch("bounds");
    let nowhere = dir.join("nowhere");
    let cases = huge_value_cases(&nowhere);
    let mut commands = std::collections::BTreeSet::new();
    for (args, flag, value, range) in &cases {
        commands.insert(args[0].clone());
        let t = Instant::now();
        let res =
            aurasense_cli::run_args(std::iter::once("aurasense".to_string()).chain(args.clone()));
        let took = t.elapsed();
        let e = res.expect_err(&format!("{args:?} should fail"));
        let msg = aurasense_cli::util::one_line(&e);
        assert!(
            msg.contains(flag) && msg.contains(value) && msg.contains(range),
            "{args:?}: `{flag} {value}` ({range}) not in: {msg}"
        );
        assert!(took < Duration::from_secs(2), "{args:?} took {took:?}");
    }
    // every subcommand with a size, count, duration or rate flag is in the table
    for c in [
        "simulate",
        "analyze",
        "calibrate",
        "train",
        "eval",
        "score",
        "detect",
        "run",
        "bench",
        "record",
    ] {
        assert!(commands.contains(c), "no case for {c}");
    }
    assert!(!nowhere.exists(), "nothing may be created");
    assert!(snapshot(&dir).is_empty(), "nothing may be created");
    // the same through the binary: exit 1, one line
    for (args, flag, ..) in cases.iter().step_by(7) {
        let msg = fails(&run_in(&dir, args), &args.join(" "));
        assert!(msg.contains(flag), "{msg}");
    }
}

#[test]
fn every_range_is_documented_in_help() {
    let cases: &[(&str, &[&str])] = &[
        (
            "simulate",
            &[
                "1..=10000",
                "1..=30",
                "0..=10000",
                "0.01..=3600",
                "at most 256",
            ],
        ),
        (
            "analyze",
            &[
                "(0, 1e7]",
                "10..=20000",
                "0..=3600",
                "0.001..=3600",
                "0..=1000",
                "1..=96000",
                "(0, bandwidth/2)",
                "at most 256",
            ],
        ),
        (
            "calibrate",
            &[
                "0..=1e7",
                "64..=1048576",
                "0..=50",
                "0..=1e6",
                "at most 256",
            ],
        ),
        (
            "train",
            &[
                "(0, 1)",
                "1..=1000000",
                "1..=10000",
                "0..=1",
                "0..=1000000",
                "(0, 1000]",
                "0..=2",
                "1..=1024",
                "32768",
                "1..=12",
                "from 0.01 to 1 s",
                "[0, 1)",
                "0..=256",
                "at most 64",
            ],
        ),
        ("eval", &["0..=1", "0..=256", "at most 64"]),
        ("score", &["0..=256"]),
        ("detect", &["0..=1", "0..=256"]),
        ("run", &["(0, 86400]", "0..=1", "1..=1000", "0..=256"]),
        ("bench", &["1..=256", "1..=1024", "65536", "(0, 600]"]),
        ("record", &["0.001..=86400", "1..=960000"]),
    ];
    for (cmd, needles) in cases {
        let o = run_in(Path::new("."), &strings(&[cmd, "--help"]));
        ok(&o, cmd);
        let text = String::from_utf8_lossy(&o.stdout);
        for n in *needles {
            assert!(text.contains(n), "`{cmd} --help` lacks `{n}`:\n{text}");
        }
    }
}

// ---------------------------------------------------------------------------------
// 2. Atomic outputs

/// The command line for an output path.
type ArgsFor = Box<dyn Fn(&str) -> Vec<String>>;

/// One kind of output: the command line writing it to `OUT` (relative to the test's
/// folder), whether it is a folder, and the file size limit that makes it fail.
struct OutputKind {
    name: &'static str,
    args: ArgsFor,
    /// Where the output lies for `OUT` (`--plots DIR` writes `DIR/roc.png`).
    at: fn(&Path) -> PathBuf,
    /// The extension the command wants (`.png` for `--plot`).
    ext: &'static str,
    folder: bool,
    limit_kb: u32,
    /// Whether two runs give byte-identical outputs.
    deterministic: bool,
}

fn output_kinds() -> Vec<OutputKind> {
    let f = fixture();
    let (rec, model, data) = (s(&f.rec), s(&f.model), s(&f.data));
    let (sweep, noise) = (s(&f.sweep), s(&f.noise));
    let same = |p: &Path| p.to_path_buf();
    vec![
        OutputKind {
            name: "score CSV",
            ext: ".csv",
            args: Box::new({
                let (rec, model) = (rec.clone(), model.clone());
                move |out| {
                    strings(&[
                        "score",
                        &rec,
                        "--model",
                        &model,
                        "--out",
                        out,
                        "--no-progress",
                    ])
                }
            }),
            at: same,
            folder: false,
            limit_kb: 4,
            deterministic: true,
        },
        OutputKind {
            name: "eval windows CSV",
            ext: ".csv",
            args: Box::new({
                let (data, model) = (data.clone(), model.clone());
                move |out| {
                    strings(&[
                        "eval",
                        "--data",
                        &data,
                        "--model",
                        &model,
                        "--windows-out",
                        out,
                        "--no-progress",
                    ])
                }
            }),
            at: same,
            folder: false,
            limit_kb: 4,
            deterministic: true,
        },
        OutputKind {
            name: "eval decisions CSV",
            ext: ".csv",
            args: Box::new({
                let (data, model) = (data.clone(), model.clone());
                move |out| {
                    strings(&[
                        "eval",
                        "--data",
                        &data,
                        "--model",
                        &model,
                        "--decisions-out",
                        out,
                        "--no-progress",
                    ])
                }
            }),
            at: same,
            folder: false,
            limit_kb: 1,
            deterministic: true,
        },
        OutputKind {
            name: "eval ROC PNG",
            ext: "",
            args: Box::new({
                let (data, model) = (data.clone(), model.clone());
                move |out| {
                    strings(&[
                        "eval",
                        "--data",
                        &data,
                        "--model",
                        &model,
                        "--plots",
                        out,
                        "--no-progress",
                    ])
                }
            }),
            at: |p| p.join("roc.png"),
            folder: false,
            limit_kb: 1,
            deterministic: true,
        },
        OutputKind {
            name: "analyze PNG",
            ext: ".png",
            args: Box::new({
                let rec = rec.clone();
                move |out| strings(&["analyze", &rec, "--plot", out, "--no-progress"])
            }),
            at: same,
            folder: false,
            limit_kb: 4,
            deterministic: true,
        },
        OutputKind {
            name: "calibrate PNG",
            ext: ".png",
            args: Box::new(move |out| {
                strings(&[
                    "calibrate",
                    "--sweep",
                    &sweep,
                    "--noise",
                    &noise,
                    "--plot",
                    out,
                    "--no-progress",
                ])
            }),
            at: same,
            folder: false,
            limit_kb: 4,
            deterministic: true,
        },
        OutputKind {
            name: "record WAV",
            ext: ".wav",
            args: Box::new({
                let rec = rec.clone();
                move |out| strings(&["record", "--source", &format!("wav:{rec}"), "--out", out])
            }),
            at: same,
            folder: false,
            limit_kb: 16,
            deterministic: true,
        },
        OutputKind {
            name: "simulate dataset",
            ext: "",
            args: Box::new(|out| {
                strings(&[
                    "simulate",
                    "--scenario",
                    "sweep",
                    "--seed",
                    "2",
                    "--duration",
                    "0.2",
                    "--out",
                    out,
                    "--no-progress",
                ])
            }),
            at: same,
            folder: true,
            limit_kb: 16,
            deterministic: true,
        },
        OutputKind {
            name: "train model folder",
            ext: "",
            args: Box::new(move |out| {
                strings(&[
                    "train",
                    "--data",
                    &data,
                    "--out",
                    out,
                    "--channels",
                    "2",
                    "--layers",
                    "2",
                    "--steps",
                    "1",
                    "--epochs",
                    "1",
                    "--batch",
                    "2",
                    "--threads",
                    "1",
                    "--no-progress",
                ])
            }),
            at: same,
            folder: true,
            limit_kb: 1,
            deterministic: false,
        },
    ]
}

/// The bytes of an output (a file, or every file of a folder).
fn contents(p: &Path) -> BTreeMap<PathBuf, Option<Vec<u8>>> {
    if p.is_dir() {
        snapshot(p)
    } else {
        BTreeMap::from([(PathBuf::new(), Some(std::fs::read(p).unwrap()))])
    }
}

#[test]
fn outputs_are_replaced_whole_or_not_at_all() {
    let dir = scratch("atomic");
    for kind in output_kinds() {
        let name = kind.name;
        let base = dir.join(name.replace(' ', "-"));
        std::fs::create_dir_all(&base).unwrap();
        let ext = kind.ext;
        let args = |out: &str| (kind.args)(&format!("{out}{ext}"));
        let named = |out: &str| base.join(format!("{out}{ext}"));
        // a reference output written where nothing was
        ok(&run_in(&base, &args("ref")), name);
        let reference = contents(&(kind.at)(&named("ref")));

        // an older output: junk larger than the new one (a file), or an old
        // output plus a marker (a folder: replaced only when it is of its kind)
        let old = (kind.at)(&named("old"));
        if kind.folder {
            copy_dir(&named("ref"), &old);
            std::fs::write(old.join("old-marker.txt"), "old").unwrap();
        } else {
            std::fs::create_dir_all(old.parent().unwrap()).unwrap();
            let size: usize = reference.values().flatten().map(Vec::len).sum();
            std::fs::write(&old, vec![b'x'; size + 10_000]).unwrap();
        }

        // a full disk: the old output stays byte-identical, no temporary file
        let before = snapshot(&base);
        let o = run_full_disk(&base, kind.limit_kb, &args("old"));
        fails(&o, &format!("{name} on a full disk"));
        assert_eq!(snapshot(&base), before, "{name}: a full disk changed files");

        if !kind.folder {
            // the destination is a folder: the rename fails, nothing changes
            let busy = (kind.at)(&named("busy"));
            std::fs::create_dir_all(&busy).unwrap();
            std::fs::write(busy.join("keep.txt"), "keep").unwrap();
            let before = snapshot(&base);
            fails(
                &run_in(&base, &args("busy")),
                &format!("{name} onto a folder"),
            );
            assert_eq!(
                snapshot(&base),
                before,
                "{name}: onto a folder changed files"
            );
        }

        // the parent is a file: nothing is created
        std::fs::write(base.join("afile"), "a file").unwrap();
        let before = snapshot(&base);
        let o = run_in(&base, &args("afile/out"));
        fails(&o, &format!("{name} below a file"));
        assert_eq!(
            snapshot(&base),
            before,
            "{name}: below a file changed files"
        );

        // success replaces the old output whole
        ok(&run_in(&base, &args("old")), name);
        let new = contents(&old);
        if kind.deterministic {
            assert_eq!(new, reference, "{name}: not replaced whole");
        } else {
            let keys =
                |m: &BTreeMap<PathBuf, Option<Vec<u8>>>| m.keys().cloned().collect::<Vec<_>>();
            assert_eq!(keys(&new), keys(&reference), "{name}: not replaced whole");
        }
        let left: Vec<String> = std::fs::read_dir(old.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains(".tmp") || n.contains(".partial") || n.contains(".old"))
            .collect();
        assert!(left.is_empty(), "{name}: left behind {left:?}");
    }
}

// ---------------------------------------------------------------------------------
// 3. Outputs that are inputs

#[cfg(unix)]
#[test]
fn an_output_that_is_an_input_is_refused_before_reading() {
    let f = fixture();
    let dir = scratch("same");
    std::fs::create_dir_all(dir.join("sub")).unwrap();
    std::fs::copy(&f.rec, dir.join("rec.wav")).unwrap();
    // analyze and calibrate write PNGs: inputs named .png to be overwritable by them
    std::fs::copy(&f.rec, dir.join("rec.png")).unwrap();
    std::fs::copy(&f.sweep, dir.join("sweep.png")).unwrap();
    std::fs::copy(&f.noise, dir.join("noise.png")).unwrap();
    copy_dir(&f.model, &dir.join("model"));
    copy_dir(&f.data, &dir.join("data"));
    let wav_in_data = std::fs::read_dir(dir.join("data"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .find(|n| n.ends_with(".wav"))
        .unwrap();
    let wav_in_data = format!("data/{wav_in_data}");
    for (file, link) in [
        ("rec.wav", "link.wav"),
        ("rec.png", "link.png"),
        ("sweep.png", "link-sweep.png"),
        ("noise.png", "link-noise.png"),
        (wav_in_data.as_str(), "link-data.wav"),
        ("model/config.json", "link-config.json"),
    ] {
        std::fs::hard_link(dir.join(file), dir.join(link)).unwrap();
    }
    std::fs::write(dir.join("sub/sim.toml"), "carrier_amplitude = 0.125\n").unwrap();

    // (arguments, the output as spelled, the input it is)
    let spellings = |file: &str, link: &str| {
        vec![
            file.to_string(),
            format!("./{file}"),
            format!("sub/../{file}"),
            link.to_string(),
        ]
    };
    let mut cases: Vec<(Vec<String>, String, String)> = Vec::new();
    for out in spellings("rec.wav", "link.wav") {
        cases.push((
            strings(&["score", "rec.wav", "--model", "model", "--out", &out]),
            out.clone(),
            "rec.wav".into(),
        ));
        cases.push((
            strings(&["record", "--source", "wav:rec.wav", "--out", &out]),
            out.clone(),
            "rec.wav".into(),
        ));
    }
    for out in spellings("model/config.json", "link-config.json") {
        cases.push((
            strings(&["score", "rec.wav", "--model", "model", "--out", &out]),
            out.clone(),
            "config.json".into(),
        ));
        cases.push((
            strings(&[
                "eval",
                "--data",
                "data",
                "--model",
                "model",
                "--decisions-out",
                &out,
            ]),
            out.clone(),
            "config.json".into(),
        ));
    }
    for out in spellings(&wav_in_data, "link-data.wav") {
        cases.push((
            strings(&[
                "eval",
                "--data",
                "data",
                "--model",
                "model",
                "--windows-out",
                &out,
            ]),
            out.clone(),
            "data".into(),
        ));
    }
    for out in spellings("rec.png", "link.png") {
        cases.push((
            strings(&["analyze", "rec.png", "--plot", &out]),
            out.clone(),
            "rec.png".into(),
        ));
    }
    for out in spellings("sweep.png", "link-sweep.png") {
        cases.push((
            strings(&[
                "calibrate",
                "--sweep",
                "sweep.png",
                "--noise",
                "noise.png",
                "--plot",
                &out,
            ]),
            out.clone(),
            "sweep.png".into(),
        ));
    }
    for out in spellings("noise.png", "link-noise.png") {
        cases.push((
            strings(&[
                "calibrate",
                "--sweep",
                "sweep.png",
                "--noise",
                "noise.png",
                "--plot",
                &out,
            ]),
            out.clone(),
            "noise.png".into(),
        ));
    }
    let train = |out: &str| {
        strings(&[
            "train",
            "--data",
            "data",
            "--out",
            out,
            "--channels",
            "2",
            "--layers",
            "2",
            "--steps",
            "1",
            "--epochs",
            "1",
        ])
    };
    for out in ["data", "./data", "sub/../data", "data/"] {
        cases.push((train(out), out.to_string(), "data".into()));
    }
    cases.push((train("."), ".".into(), "data".into()));
    cases.push((
        strings(&[
            "simulate",
            "--scenario",
            "sweep",
            "--seed",
            "1",
            "--duration",
            "0.2",
            "--config",
            "sub/sim.toml",
            "--out",
            "sub",
        ]),
        "sub".into(),
        "sub/sim.toml".into(),
    ));

    let before = snapshot(&dir);
    for (args, out, input) in &cases {
        let t = Instant::now();
        let msg = fails(&run_in(&dir, args), &args.join(" "));
        assert!(
            msg.contains(out.as_str()) && msg.contains(input.as_str()),
            "{args:?}: `{out}` and `{input}` not both named in: {msg}"
        );
        assert!(
            msg.contains("same file")
                || msg.contains("is the --data folder")
                || msg.contains("holds"),
            "{args:?}: {msg}"
        );
        assert!(
            t.elapsed() < Duration::from_secs(5),
            "{args:?}: not refused at once"
        );
        assert_eq!(snapshot(&dir), before, "{args:?}: files changed");
    }
}

// ---------------------------------------------------------------------------------
// 4. Zero samples

#[test]
fn zero_samples_or_too_few_for_a_block_is_an_error() {
    let f = fixture();
    let dir = scratch("zero");
    lsw_hw::wav::write_mono(dir.join("empty.wav"), &[], FS).unwrap();
    lsw_hw::wav::write_mono(dir.join("short.wav"), &tone(0.25, 19_000.0, 100), FS).unwrap();
    std::fs::copy(&f.rec, dir.join("long.wav")).unwrap();
    let (sweep, noise) = (s(&f.sweep), s(&f.noise));
    let model = s(&f.model);

    // datasets whose first obstacle-free recording of day 1 / day 2 is replaced
    let man: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(f.data.join("manifest.json")).unwrap())
            .unwrap();
    let negative = |day: u64| {
        man["recordings"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["day"] == day && r["impact_time_s"].is_null())
            .unwrap()
            .clone()
    };
    for (kind, samples) in [("empty", vec![]), ("short", tone(0.25, 19_000.0, 100))] {
        for day in [1, 2] {
            let d = dir.join(format!("data-{kind}-day{day}"));
            copy_dir(&f.data, &d);
            let rec = negative(day);
            lsw_hw::wav::write_mono(d.join(rec["file"].as_str().unwrap()), &samples, FS).unwrap();
            // its joint-state log ends with it: the first row alone
            if let Some(j) = rec["joints_file"].as_str() {
                let text = std::fs::read_to_string(d.join(j)).unwrap();
                let first: Vec<&str> = text.lines().take(2).collect();
                std::fs::write(d.join(j), first.join("\n") + "\n").unwrap();
            }
        }
    }

    let mut cases: Vec<(Vec<String>, &[&str])> = Vec::new();
    const MONITORED: &[&str] = &[
        "nothing was monitored",
        "nothing was processed",
        "no samples",
    ];
    const READ: &[&str] = &["empty", "too short"];
    for kind in ["empty", "short"] {
        let wav = format!("{kind}.wav");
        cases.push((
            strings(&["score", &wav, "--model", &model, "--out", "s.csv"]),
            MONITORED,
        ));
        cases.push((strings(&["detect", &wav, "--model", &model]), MONITORED));
        cases.push((
            strings(&["run", "--source", &format!("wav:{wav}"), "--model", &model]),
            MONITORED,
        ));
        cases.push((strings(&["analyze", &wav, "--plot", "a.png"]), READ));
        cases.push((
            strings(&[
                "calibrate",
                "--sweep",
                &wav,
                "--noise",
                &noise,
                "--plot",
                "c.png",
            ]),
            READ,
        ));
        cases.push((
            strings(&[
                "calibrate",
                "--sweep",
                &sweep,
                "--noise",
                &wav,
                "--plot",
                "c.png",
            ]),
            READ,
        ));
        cases.push((
            strings(&[
                "eval",
                "--data",
                &format!("data-{kind}-day2"),
                "--model",
                &model,
                "--windows-out",
                "w.csv",
                "--no-progress",
            ]),
            &["nothing was monitored", "no samples", "empty", "too short"],
        ));
        cases.push((
            strings(&[
                "train",
                "--data",
                &format!("data-{kind}-day1"),
                "--out",
                "m",
                "--channels",
                "2",
                "--layers",
                "2",
                "--steps",
                "1",
                "--epochs",
                "1",
                "--no-progress",
            ]),
            &["nothing to train on", "too short", "empty"],
        ));
    }
    cases.push((
        strings(&["record", "--source", "wav:empty.wav", "--out", "r.wav"]),
        &["nothing was recorded"],
    ));
    // a run stopped before its first window score monitored nothing
    cases.push((
        strings(&[
            "run",
            "--source",
            "wav:long.wav",
            "--model",
            &model,
            "--duration",
            "0.05",
        ]),
        MONITORED,
    ));
    let before = snapshot(&dir);
    for (args, needles) in &cases {
        let msg = fails(&run_in(&dir, args), &args.join(" "));
        assert!(
            needles.iter().any(|n| msg.contains(n)),
            "{args:?}: none of {needles:?} in: {msg}"
        );
        assert_eq!(snapshot(&dir), before, "{args:?}: an output was written");
    }
    // a recording shorter than a block but not empty is recorded whole
    let o = run_in(
        &dir,
        &strings(&["record", "--source", "wav:short.wav", "--out", "r.wav"]),
    );
    ok(&o, "record short.wav");
    assert_eq!(
        lsw_hw::wav::read_mono(dir.join("r.wav"), Some(FS)).unwrap(),
        lsw_hw::wav::read_mono(dir.join("short.wav"), Some(FS)).unwrap()
    );
}
