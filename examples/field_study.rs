//! The paper's field study at the paper's scale, end to end through the `aurasense`
//! command line. This is the one command behind the field-study tables of
//! `docs/results.md`.
//!
//! ```text
//! cargo run --release --example field_study -- [--out DIR] [--seed N] [--trials K]
//!     [--static-trials K] [--reuse] [--only NAME[,NAME...]]
//! ```
//!
//! It simulates, with one seed (the same arm throughout), the datasets the runs need:
//! `field-moving-arm` (24 objects x K trials x 2 days, default K = 24: 1 152
//! approaches), `field-moving-arm-static-object` (default 60 per day),
//! `field-static-arm` (24 x K x 2), each with the simulator's negatives, and a second
//! recording session of obstacle-free runs on day 1 (`simulate --session 1 --trials 0`:
//! 288 of the moving-arm kind, 60 of the static-object kind) and a third session of
//! approaches alone on day 1 (`simulate --session 2 --days 1 --negatives 0`: 576 and
//! 60), and a fourth (`--session 3`, the same sizes), and a fifth session of
//! obstacle-free runs of the static-object kind alone (`--session 4 --trials 0
//! --negatives 480`: 240 of the repeatable trajectory, 240 random), and a sixth of
//! obstacle-free runs of the moving-arm kind alone (`--session 5 --trials 0 --negatives
//! 576`), and a seventh of slow approaches alone (`--session 6 --days 1 --negatives 0
//! --hand-speed 0.1,0.2`: 576, each hand peaking at 10 to 20 cm/s, or faster where the
//! approach must start 0.15 s into the recording), and an eighth of as many slow
//! approaches again (`--session 7`, the same flags), and a ninth of the four weakest
//! reflectors alone (`--session 8 --days 1 --negatives 0 --trials 72 --objects
//! sound-absorber,paper-towels,stick,rope-bundle`: 288, the lowest echo factors of
//! lsw-sim's catalogue); for the reversed split of the
//! slow-approach runs it simulates sessions 1 to 6 again on both days (the same flags
//! without `--days 1`: day 1 is the same recordings again, day 2 is new). It then
//! trains on the training day and evaluates on the held-out day through the streaming
//! pipeline, for each of these runs:
//!
//! | run | classifier and inputs | data | split |
//! | --- | --- | --- | --- |
//! | `four-channel` | `fast` CNN: envelope, phase, context, context_phase, carrier-relative (the default) | moving arm (both kinds of object) | train day 1, test day 2 |
//! | `four-channel-reversed` | the same | the same | train day 2, test day 1 (the paper's second split for Table II) |
//! | `paper-inputs` | envelope and phase, z-scored over 0.3 s (the paper's first reading) | the same | day 1 → day 2 |
//! | `analytic-parts` | Re z and Im z, z-scored over 0.3 s (the paper's second reading) | the same | day 1 → day 2 |
//! | `four-channel-long` | as `four-channel`, up to 80 epochs, patience 10, cosine decay to 5 % | the same | day 1 → day 2 |
//! | `four-channel-static-object` | the model of `four-channel` | tested on `field-moving-arm-static-object` alone | day 1 → day 2 |
//! | `four-channel-more-negatives` | as `four-channel-long` | the same, with the 348 extra obstacle-free runs on day 1 | day 1 → day 2 |
//! | `wide-more-negatives` | as `four-channel-more-negatives` with 64 channels in place of 32 | the same | day 1 → day 2 |
//! | `four-channel-more-data` | as `four-channel-long` | the same as `four-channel-more-negatives`, with a third session of approaches on day 1 (as many again) | day 1 → day 2 |
//! | `own-link-more-data` | as `four-channel-more-data`, with the arm's own-link clearance beside the sound (`own`, `own_cos`, `own_sin`: from each recording's joint-state track through the simulated arm's geometry), against self-detection | the same as `four-channel-more-data` | day 1 → day 2 |
//! | `own-cancel-more-data` | as `own-link-more-data`, with the own link's standing wave fitted and removed from the sound channels (`--own-cancel`) | the same as `four-channel-more-data` | day 1 → day 2 |
//! | `four-channel-most-data` | as `four-channel-long` | the same as `four-channel-more-data`, with a fourth session of approaches on day 1 (three times the day's approaches in all) | day 1 → day 2 |
//! | `four-channel-balanced` | as `four-channel-long`, up to 100 epochs, patience 25 | the same as `four-channel-most-data`, with the fifth session's 480 obstacle-free runs of the static-object kind, so that the trajectory all its static-object approaches share is seen without the box as often | day 1 → day 2 |
//! | `own-cancel-balanced` | as `own-cancel-more-data`, up to 100 epochs, patience 25 | the same as `four-channel-balanced` | day 1 → day 2 |
//! | `four-channel-balanced-tnr` | the model of `four-channel-balanced`, its threshold chosen again on its day-1 validation recordings as the lowest with TNR ≥ 99.5 % (`aurasense threshold --tnr 0.995`) | the same | day 1 → day 2 |
//! | `own-cancel-balanced-tnr` | the same for `own-cancel-balanced` | the same | day 1 → day 2 |
//! | `four-channel-balanced-200` | as `four-channel-balanced`, up to 200 epochs, patience 50 (the cosine decay over 200) | the same as `four-channel-balanced` | day 1 → day 2 |
//! | `four-channel-balanced-200-tnr` | its model at validation TNR ≥ 99.5 % (`threshold --tnr 0.995`) | the same | day 1 → day 2 |
//! | `four-channel-motion-negatives-200` | as `four-channel-balanced-200` | the same as `four-channel-balanced`, with the sixth session's 576 obstacle-free runs of the moving-arm kind | day 1 → day 2 |
//! | `four-channel-motion-negatives-200-tnr` | its model at validation TNR ≥ 99.5 % | the same | day 1 → day 2 |
//! | `four-channel-slow-approaches-200` | as `four-channel-balanced-200` | the same as `four-channel-motion-negatives-200`, with the seventh session's 576 slow approaches | day 1 → day 2 |
//! | `four-channel-slow-approaches-200-tnr` | its model at validation TNR ≥ 99.5 % | the same | day 1 → day 2 |
//! | `four-channel-slow-approaches-200-seed-2` | as `four-channel-slow-approaches-200` with training seed `--seed` + 1 (initialisation, sampling, validation split): the seed's share of a run's figures | the same | day 1 → day 2 |
//! | `four-channel-more-slow-approaches-200` | as `four-channel-balanced-200` | the same as `four-channel-slow-approaches-200`, with the eighth session's 576 slow approaches | day 1 → day 2 |
//! | `four-channel-more-slow-approaches-200-tnr` | its model at validation TNR ≥ 99.5 % | the same | day 1 → day 2 |
//! | `four-channel-slow-approaches-200-guard` | the model of `four-channel-slow-approaches-200` with an own-link guard against self-detection (`aurasense threshold --own-guard 0.03`): its threshold the knee of the day-1 validation datapoints whose own link stays at 3 cm or more, and within 3 cm the lowest threshold that keeps those obstacle-free datapoints at TNR ≥ 99.5 % | the same | day 1 → day 2 |
//! | `four-channel-slow-approaches-200-guard-tnr` | the same guard, its threshold beyond 3 cm the lowest with validation TNR ≥ 99.5 % there (`--tnr 0.995 --own-guard 0.03`) | the same | day 1 → day 2 |
//! | `four-channel-slow-approaches-200-guard-4cm` | the guard of `four-channel-slow-approaches-200-guard` at 4 cm (`--own-guard 0.04`) | the same | day 1 → day 2 |
//! | `four-channel-slow-approaches-200-seed-2-guard`, `four-channel-motion-negatives-200-guard`, `four-channel-more-slow-approaches-200-guard` | the guard of `four-channel-slow-approaches-200-guard` for those runs' models | their data | day 1 → day 2 |
//! | `four-channel-slow-approaches-200-context-0.6` | as `four-channel-slow-approaches-200`, with a 0.6 s normalisation context instead of the paper's 0.3 s (`train --context 0.6`) | the same | day 1 → day 2 |
//! | `four-channel-slow-approaches-200-context-0.6-tnr` | its model at validation TNR ≥ 99.5 % (`threshold --tnr 0.995`) | the same | day 1 → day 2 |
//! | `four-channel-slow-approaches-200-context-0.6-guard` | its model with the guard of `four-channel-slow-approaches-200-guard` | the same | day 1 → day 2 |
//! | `four-channel-slow-approaches-200-context-0.6-seed-2`, `-seed-2-guard` | `four-channel-slow-approaches-200-context-0.6` and its `-guard` run with training seed `--seed` + 1 | the same | day 1 → day 2 |
//! | `four-channel-slow-approaches-200-context-0.6-reversed` | as `four-channel-slow-approaches-200-context-0.6` | the same sessions, day 2 of each (sessions 1 to 6 simulated on both days) | train day 2, test day 1 |
//! | `four-channel-slow-approaches-200-context-0.6-reversed-guard` | its model with the guard of `four-channel-slow-approaches-200-guard`, chosen on day 2 | the same | day 2 → day 1 |
//! | `four-channel-slow-approaches-200-context-0.6-seed-2-reversed`, `-seed-2-reversed-guard` | the same two with training seed `--seed` + 1 | the same | day 2 → day 1 |
//! | `four-channel-weak-reflectors-200-context-0.6`, `-guard` | as `four-channel-slow-approaches-200-context-0.6` and its `-guard` run | the same, with the ninth session's 288 approaches of the weakest reflectors | day 1 → day 2 |
//! | `static-arm` | as `four-channel` | `field-static-arm` | day 1 → day 2 |
//! | `svm-static-arm` | RBF SVM on 0.3 s windows (`train --classifier svm`) | `field-static-arm` | day 1 → day 2 |
//! | `svm-static-object` | the same | `field-moving-arm-static-object` | day 1 → day 2 |
//! | `svm-moving-arm` | the same | moving arm (both kinds of object) | day 1 → day 2 |
//!
//! Each run's Table I and Table II are printed at the threshold the model chose on its
//! training day, at the knee of the test day's ROC, and at the paper's 0.717, followed
//! at the model's threshold by the obstacle-free datapoints by how near the arm's own
//! link came (self-detection) and the moving objects' approaches by their standing
//! wave's amplitude at the end of the datapoint and by the fringes they cross in it
//! (how weak a wave, and how slow an approach, is still found); for a CNN, the same three
//! tables follow on its training day's validation recordings (`eval --validation`: its
//! errors before any test day). They are also written to `DIR/<run>.json` (the
//! validation tables as `validation_self_detection` and `validation_detection_by_wave`).
//! For each pair of runs that splits the days both ways (`four-channel` and
//! `four-channel-reversed`, and the 0.6 s context runs of both seeds with and without
//! the guard) whose two summaries are in `DIR`,
//! Table II follows after the runs over both held-out days, as the paper counts
//! it (48 approaches a moving object: its 93.8 % is 45 of 48), also written to
//! `DIR/both-days-<reversed run>.json`.
//! `--reuse` keeps datasets and models that already exist; `--only` picks runs (and
//! simulates only what they need).

mod study;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use study::{aurasense, s, tables};

struct Opts {
    out: PathBuf,
    seed: u64,
    trials: u32,
    static_trials: u32,
    reuse: bool,
    only: Option<Vec<String>>,
}

fn parse() -> Result<Option<Opts>> {
    let mut o = Opts {
        out: PathBuf::from("target/field_study"),
        seed: 1,
        trials: 24,
        static_trials: 60,
        reuse: false,
        only: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut v = || it.next().with_context(|| format!("{a} needs a value"));
        match a.as_str() {
            "--out" => o.out = PathBuf::from(v()?),
            "--seed" => o.seed = v()?.parse().context("--seed")?,
            "--trials" => o.trials = v()?.parse().context("--trials")?,
            "--static-trials" => o.static_trials = v()?.parse().context("--static-trials")?,
            "--reuse" => o.reuse = true,
            "--only" => o.only = Some(v()?.split(',').map(str::to_string).collect()),
            "-h" | "--help" => {
                println!("field_study [--out DIR] [--seed N] [--trials K] [--static-trials K] [--reuse] [--only RUN,...]");
                return Ok(None);
            }
            other => bail!("unknown argument {other} (see --help)"),
        }
    }
    Ok(Some(o))
}

/// A simulated dataset of the study: its folder, scenario and `simulate` flags beyond
/// `--scenario`, `--seed` and `--out`.
struct Data {
    key: &'static str,
    dir: &'static str,
    scenario: &'static str,
    /// `--trials` from the options: `Some(true)` the moving-object count, `Some(false)`
    /// the static-object count, `None` the extra flags alone.
    trials: Option<bool>,
    flags: &'static [&'static str],
    /// `--negatives`, when not the scenario's default.
    negatives: Option<&'static str>,
}

/// Obstacle-free recordings alone, of a second session on day 1.
const SESSION_1_DAY_1: &[&str] = &["--session", "1", "--trials", "0", "--days", "1"];
/// Approaches alone, of a third session on day 1.
const SESSION_2_DAY_1: &[&str] = &["--session", "2", "--days", "1"];
/// Approaches alone, of a fourth session on day 1.
const SESSION_3_DAY_1: &[&str] = &["--session", "3", "--days", "1"];
/// Obstacle-free recordings alone, of a fifth session on day 1.
const SESSION_4_DAY_1: &[&str] = &["--session", "4", "--trials", "0", "--days", "1"];
/// Obstacle-free recordings alone, of a sixth session on day 1.
const SESSION_5_DAY_1: &[&str] = &["--session", "5", "--trials", "0", "--days", "1"];
/// The slowest approaches the recordings hold, of a seventh session on day 1.
const SESSION_6_DAY_1: &[&str] = &["--session", "6", "--days", "1", "--hand-speed", "0.1,0.2"];
/// As many slow approaches again, of an eighth session on day 1.
const SESSION_7_DAY_1: &[&str] = &["--session", "7", "--days", "1", "--hand-speed", "0.1,0.2"];
/// Approaches of the four weakest reflectors alone (the lowest echo factors of
/// lsw-sim's catalogue, reflectivity times size: sound absorber 0.38, paper towels 0.44,
/// stick 0.47, rope bundle 0.49; the next is the human hand at 0.69), three sessions'
/// worth (72 a day each), of a ninth session on day 1.
const SESSION_8_DAY_1: &[&str] = &[
    "--session",
    "8",
    "--days",
    "1",
    "--trials",
    "72",
    "--objects",
    "sound-absorber,paper-towels,stick,rope-bundle",
];
/// The suffix of a dataset key that names the day-1 session of the key without it
/// simulated on both days (its flags without `--days 1`, in its folder with the same
/// suffix), for the reversed split: its day 1 is the same recordings as the day-1
/// dataset's (a day's recordings do not depend on how many days are simulated), its
/// day 2 is new.
const BOTH_DAYS: &str = "-both-days";

const DATA: [Data; 14] = [
    Data {
        key: "moving",
        dir: "data-moving",
        scenario: "field-moving-arm",
        trials: Some(true),
        flags: &[],
        negatives: None,
    },
    Data {
        key: "static",
        dir: "data-static",
        scenario: "field-moving-arm-static-object",
        trials: Some(false),
        flags: &[],
        negatives: None,
    },
    // Session 1 of the same seed: more obstacle-free runs of the same arm on day 1
    // (288 with random motion or still, 60 of the repeatable trajectory or random).
    Data {
        key: "moving-negatives",
        dir: "data-moving-negatives",
        scenario: "field-moving-arm",
        trials: None,
        flags: SESSION_1_DAY_1,
        negatives: Some("288"),
    },
    Data {
        key: "static-negatives",
        dir: "data-static-negatives",
        scenario: "field-moving-arm-static-object",
        trials: None,
        flags: SESSION_1_DAY_1,
        negatives: Some("60"),
    },
    // Session 2: as many approaches again on day 1 (24 per object, 60 of the static
    // object), with no obstacle-free run.
    Data {
        key: "moving-positives",
        dir: "data-moving-positives",
        scenario: "field-moving-arm",
        trials: Some(true),
        flags: SESSION_2_DAY_1,
        negatives: Some("0"),
    },
    Data {
        key: "static-positives",
        dir: "data-static-positives",
        scenario: "field-moving-arm-static-object",
        trials: Some(false),
        flags: SESSION_2_DAY_1,
        negatives: Some("0"),
    },
    // Session 3: as many approaches again on day 1.
    Data {
        key: "moving-positives-3",
        dir: "data-moving-positives-3",
        scenario: "field-moving-arm",
        trials: Some(true),
        flags: SESSION_3_DAY_1,
        negatives: Some("0"),
    },
    Data {
        key: "static-positives-3",
        dir: "data-static-positives-3",
        scenario: "field-moving-arm-static-object",
        trials: Some(false),
        flags: SESSION_3_DAY_1,
        negatives: Some("0"),
    },
    // Session 4: obstacle-free runs of the static-object kind alone on day 1 (240 of
    // the repeatable trajectory, 240 random), so the trajectory the approaches of
    // sessions 0, 2 and 3 share is seen without the box as well.
    Data {
        key: "static-negatives-4",
        dir: "data-static-negatives-4",
        scenario: "field-moving-arm-static-object",
        trials: None,
        flags: SESSION_4_DAY_1,
        negatives: Some("480"),
    },
    // Session 5: obstacle-free runs of the moving-arm kind alone on day 1 (random
    // motion or still), as many as the day's approaches of one session.
    Data {
        key: "moving-negatives-5",
        dir: "data-moving-negatives-5",
        scenario: "field-moving-arm",
        trials: None,
        flags: SESSION_5_DAY_1,
        negatives: Some("576"),
    },
    // Session 6: as many approaches again on day 1, each hand peaking at 10 to 20 cm/s
    // (sped up where needed to start 0.15 s into the recording): the slowest the 3 s
    // recordings hold, with no obstacle-free run.
    Data {
        key: "moving-slow-6",
        dir: "data-moving-slow-6",
        scenario: "field-moving-arm",
        trials: Some(true),
        flags: SESSION_6_DAY_1,
        negatives: Some("0"),
    },
    // Session 7: as many slow approaches again on day 1.
    Data {
        key: "moving-slow-7",
        dir: "data-moving-slow-7",
        scenario: "field-moving-arm",
        trials: Some(true),
        flags: SESSION_7_DAY_1,
        negatives: Some("0"),
    },
    // Session 8: 72 approaches of each of the four weakest reflectors on day 1, with
    // no obstacle-free run.
    Data {
        key: "moving-weak-8",
        dir: "data-moving-weak-8",
        scenario: "field-moving-arm",
        trials: None,
        flags: SESSION_8_DAY_1,
        negatives: Some("0"),
    },
    Data {
        key: "static-arm",
        dir: "data-static-arm",
        scenario: "field-static-arm",
        trials: Some(true),
        flags: &[],
        negatives: None,
    },
];

/// One run: extra `train` flags, the datasets it trains and tests on, the days.
struct Run {
    name: &'static str,
    /// The `train` flags, in parts joined in order.
    flags: &'static [&'static [&'static str]],
    /// The training datasets' keys, in parts joined in order.
    train: &'static [&'static [&'static str]],
    test: &'static [&'static str],
    train_day: &'static str,
    test_day: &'static str,
    /// Evaluate the model of this earlier run (the same flags and training data) on
    /// `test` instead of training one of its own.
    model_of: Option<&'static str>,
    /// With `model_of`: a copy of that model whose threshold `aurasense threshold
    /// --tnr` chooses again on its validation recordings (`train`'s data, day 1).
    threshold_tnr: Option<&'static str>,
    /// With `model_of`: a copy of that model whose threshold `aurasense threshold`
    /// chooses again with an own-link guard of this clearance (`--own-guard`, m).
    own_guard: Option<&'static str>,
    /// Added to `--seed` for `train` (initialisation, sampling, the validation split):
    /// 0 but for a run that repeats another with another training seed.
    seed_offset: u64,
}

const MOVING: &[&str] = &["moving", "static"];
const STATIC_ARM: &[&str] = &["static-arm"];
/// Day 1 with the second session's obstacle-free runs.
const MORE_NEGATIVES: &[&str] = &["moving", "static", "moving-negatives", "static-negatives"];
/// The third session's approaches.
const SESSION_2: &[&str] = &["moving-positives", "static-positives"];
/// The fourth session's approaches.
const SESSION_3: &[&str] = &["moving-positives-3", "static-positives-3"];
/// The fifth session's obstacle-free runs of the static-object kind.
const SESSION_4: &[&str] = &["static-negatives-4"];
/// Day 1 with a second session of obstacle-free runs and a third of approaches.
const MORE_DATA: &[&[&str]] = &[MORE_NEGATIVES, SESSION_2];
/// [`MORE_DATA`] with a fourth session of approaches on day 1.
const MOST_DATA: &[&[&str]] = &[MORE_NEGATIVES, SESSION_2, SESSION_3];
/// [`MOST_DATA`] with a fifth session of obstacle-free runs of the static-object kind.
const BALANCED: &[&[&str]] = &[MORE_NEGATIVES, SESSION_2, SESSION_3, SESSION_4];
/// [`BALANCED`] with a sixth session of obstacle-free runs of the moving-arm kind, in
/// one part: the datasets of [`MORE_NEGATIVES`] and sessions 2 to 5 (the sixth's is
/// `moving-negatives-5`), in that order.
const BALANCED_MOTION_DATA: &[&str] = &[
    "moving",
    "static",
    "moving-negatives",
    "static-negatives",
    "moving-positives",
    "static-positives",
    "moving-positives-3",
    "static-positives-3",
    "static-negatives-4",
    "moving-negatives-5",
];
/// [`BALANCED_MOTION_DATA`] as a run's training data.
const BALANCED_MOTION: &[&[&str]] = &[BALANCED_MOTION_DATA];
/// The seventh session's slow approaches.
const SESSION_6: &[&str] = &["moving-slow-6"];
/// The eighth session's slow approaches.
const SESSION_7: &[&str] = &["moving-slow-7"];
/// [`BALANCED_MOTION`] with a seventh session of slow approaches.
const SLOW_APPROACHES: &[&[&str]] = &[BALANCED_MOTION_DATA, SESSION_6];
/// The ninth session's approaches of the weakest reflectors.
const SESSION_8: &[&str] = &["moving-weak-8"];
/// [`SLOW_APPROACHES`] with a ninth session of the weakest reflectors' approaches.
const WEAK_REFLECTORS: &[&[&str]] = &[BALANCED_MOTION_DATA, SESSION_6, SESSION_8];
/// [`SLOW_APPROACHES`] on both days, for the reversed split: the same sessions, in
/// the same order, with sessions 1 to 6 simulated on both days.
const SLOW_APPROACHES_BOTH_DAYS: &[&[&str]] = &[&[
    "moving",
    "static",
    "moving-negatives-both-days",
    "static-negatives-both-days",
    "moving-positives-both-days",
    "static-positives-both-days",
    "moving-positives-3-both-days",
    "static-positives-3-both-days",
    "static-negatives-4-both-days",
    "moving-negatives-5-both-days",
    "moving-slow-6-both-days",
]];
/// [`SLOW_APPROACHES`] with an eighth session of slow approaches.
const MORE_SLOW_APPROACHES: &[&[&str]] = &[BALANCED_MOTION_DATA, SESSION_6, SESSION_7];

const LONG: &[&str] = &["--epochs", "80", "--patience", "10", "--cosine", "0.05"];
/// [`LONG`] for up to 100 epochs with patience 25: on the balanced data the
/// validation loss is noisier, and patience 10 stopped at epoch 26 (best 16) while it
/// was still falling.
const LONGER: &[&str] = &["--epochs", "100", "--patience", "25", "--cosine", "0.05"];
/// [`LONGER`] stretched to up to 200 epochs with patience 50: both balanced runs had
/// their best epoch at 97 of 100, at the end of the cosine decay.
const LONGEST: &[&str] = &["--epochs", "200", "--patience", "50", "--cosine", "0.05"];
/// A 0.6 s normalisation context instead of the paper's 0.3 s: a slow approach crosses
/// fewer than 5 fringes in a 0.3 s datapoint, and its fringe rate then lies in the band
/// of the arm's own slow swing; twice the context holds the approach's faster part too.
const CONTEXT_06: &[&str] = &["--context", "0.6"];
const SVM: &[&str] = &["--classifier", "svm"];
/// The own-link channels beside the sound.
const OWN_INPUTS: &[&str] = &[
    "--features",
    "envelope,phase,context,context_phase,own,own_cos,own_sin",
];
/// The own link's standing wave cancelled in the sound channels.
const OWN_CANCEL: &[&str] = &["--own-cancel"];

/// A run trained on day 1 and tested on day 2.
const fn day1(
    name: &'static str,
    flags: &'static [&'static [&'static str]],
    train: &'static [&'static [&'static str]],
    test: &'static [&'static str],
) -> Run {
    Run {
        name,
        flags,
        train,
        test,
        train_day: "1",
        test_day: "2",
        model_of: None,
        threshold_tnr: None,
        own_guard: None,
        seed_offset: 0,
    }
}

/// The model of the day 1 → 2 run `of` at the lowest threshold with a validation TNR
/// of at least `tnr` (a false-stop budget chosen on day 1).
const fn tnr_of(name: &'static str, of: &'static str, tnr: &'static str) -> Run {
    Run {
        model_of: Some(of),
        threshold_tnr: Some(tnr),
        ..day1(name, &[], &[], MOVING)
    }
}

/// The own-link guard's clearance, m: the day-1 validation recordings' self-detection
/// table bins the own link at 3 cm, and nearer than that the obstacle-free datapoints
/// of `four-channel-motion-negatives-200` and `four-channel-slow-approaches-200` have
/// most of their false positives.
const OWN_GUARD_M: &str = "0.03";

/// The model of the day 1 → 2 run `of` with an own-link guard of [`OWN_GUARD_M`]
/// (`aurasense threshold --own-guard`), its threshold the knee (or with `tnr` the
/// lowest with that TNR) of the validation datapoints beyond it.
const fn guard_of(name: &'static str, of: &'static str, tnr: Option<&'static str>) -> Run {
    Run {
        model_of: Some(of),
        threshold_tnr: tnr,
        own_guard: Some(OWN_GUARD_M),
        ..day1(name, &[], &[], MOVING)
    }
}

/// `r` with the days swapped: trained on day 2, tested on day 1.
const fn reversed(r: Run) -> Run {
    Run {
        train_day: "2",
        test_day: "1",
        ..r
    }
}

/// The runs, in this order (see the module docs).
const RUNS: [Run; 46] = [
    day1("four-channel", &[], &[MOVING], MOVING),
    reversed(day1("four-channel-reversed", &[], &[MOVING], MOVING)),
    day1("paper-inputs", &[&["--paper-inputs"]], &[MOVING], MOVING),
    day1(
        "analytic-parts",
        &[&["--features", "real,imag", "--norm", "zscore"]],
        &[MOVING],
        MOVING,
    ),
    day1("four-channel-long", &[LONG], &[MOVING], MOVING),
    // the CNN of `four-channel` on the static-object experiment alone (beside its SVM)
    Run {
        model_of: Some("four-channel"),
        ..day1("four-channel-static-object", &[], &[MOVING], &["static"])
    },
    day1(
        "four-channel-more-negatives",
        &[LONG],
        &[MORE_NEGATIVES],
        MOVING,
    ),
    day1(
        "wide-more-negatives",
        &[&["--channels", "64"], LONG],
        &[MORE_NEGATIVES],
        MOVING,
    ),
    day1("four-channel-more-data", &[LONG], MORE_DATA, MOVING),
    day1("own-link-more-data", &[OWN_INPUTS, LONG], MORE_DATA, MOVING),
    day1("four-channel-most-data", &[LONG], MOST_DATA, MOVING),
    day1(
        "own-cancel-more-data",
        &[OWN_INPUTS, OWN_CANCEL, LONG],
        MORE_DATA,
        MOVING,
    ),
    day1("four-channel-balanced", &[LONGER], BALANCED, MOVING),
    day1(
        "own-cancel-balanced",
        &[OWN_INPUTS, OWN_CANCEL, LONGER],
        BALANCED,
        MOVING,
    ),
    tnr_of(
        "four-channel-balanced-tnr",
        "four-channel-balanced",
        "0.995",
    ),
    tnr_of("own-cancel-balanced-tnr", "own-cancel-balanced", "0.995"),
    day1("four-channel-balanced-200", &[LONGEST], BALANCED, MOVING),
    tnr_of(
        "four-channel-balanced-200-tnr",
        "four-channel-balanced-200",
        "0.995",
    ),
    day1(
        "four-channel-motion-negatives-200",
        &[LONGEST],
        BALANCED_MOTION,
        MOVING,
    ),
    tnr_of(
        "four-channel-motion-negatives-200-tnr",
        "four-channel-motion-negatives-200",
        "0.995",
    ),
    day1(
        "four-channel-slow-approaches-200",
        &[LONGEST],
        SLOW_APPROACHES,
        MOVING,
    ),
    tnr_of(
        "four-channel-slow-approaches-200-tnr",
        "four-channel-slow-approaches-200",
        "0.995",
    ),
    // the same as `four-channel-slow-approaches-200` with the next training seed
    Run {
        seed_offset: 1,
        ..day1(
            "four-channel-slow-approaches-200-seed-2",
            &[LONGEST],
            SLOW_APPROACHES,
            MOVING,
        )
    },
    day1(
        "four-channel-more-slow-approaches-200",
        &[LONGEST],
        MORE_SLOW_APPROACHES,
        MOVING,
    ),
    tnr_of(
        "four-channel-more-slow-approaches-200-tnr",
        "four-channel-more-slow-approaches-200",
        "0.995",
    ),
    guard_of(
        "four-channel-slow-approaches-200-guard",
        "four-channel-slow-approaches-200",
        None,
    ),
    guard_of(
        "four-channel-slow-approaches-200-guard-tnr",
        "four-channel-slow-approaches-200",
        Some("0.995"),
    ),
    // the same with a 4 cm guard, which the day-1 self-detection table (binned at 3
    // and 5 cm) does not rule out
    Run {
        own_guard: Some("0.04"),
        ..guard_of(
            "four-channel-slow-approaches-200-guard-4cm",
            "four-channel-slow-approaches-200",
            None,
        )
    },
    guard_of(
        "four-channel-slow-approaches-200-seed-2-guard",
        "four-channel-slow-approaches-200-seed-2",
        None,
    ),
    guard_of(
        "four-channel-motion-negatives-200-guard",
        "four-channel-motion-negatives-200",
        None,
    ),
    guard_of(
        "four-channel-more-slow-approaches-200-guard",
        "four-channel-more-slow-approaches-200",
        None,
    ),
    day1(
        "four-channel-slow-approaches-200-context-0.6",
        &[LONGEST, CONTEXT_06],
        SLOW_APPROACHES,
        MOVING,
    ),
    tnr_of(
        "four-channel-slow-approaches-200-context-0.6-tnr",
        "four-channel-slow-approaches-200-context-0.6",
        "0.995",
    ),
    guard_of(
        "four-channel-slow-approaches-200-context-0.6-guard",
        "four-channel-slow-approaches-200-context-0.6",
        None,
    ),
    // the same with the next training seed
    Run {
        seed_offset: 1,
        ..day1(
            "four-channel-slow-approaches-200-context-0.6-seed-2",
            &[LONGEST, CONTEXT_06],
            SLOW_APPROACHES,
            MOVING,
        )
    },
    guard_of(
        "four-channel-slow-approaches-200-context-0.6-seed-2-guard",
        "four-channel-slow-approaches-200-context-0.6-seed-2",
        None,
    ),
    // `four-channel-slow-approaches-200-context-0.6` with the days swapped (the paper's
    // second split for Table II), and its guard chosen on day 2
    reversed(day1(
        "four-channel-slow-approaches-200-context-0.6-reversed",
        &[LONGEST, CONTEXT_06],
        SLOW_APPROACHES_BOTH_DAYS,
        MOVING,
    )),
    reversed(guard_of(
        "four-channel-slow-approaches-200-context-0.6-reversed-guard",
        "four-channel-slow-approaches-200-context-0.6-reversed",
        None,
    )),
    // the same with the next training seed
    Run {
        seed_offset: 1,
        ..reversed(day1(
            "four-channel-slow-approaches-200-context-0.6-seed-2-reversed",
            &[LONGEST, CONTEXT_06],
            SLOW_APPROACHES_BOTH_DAYS,
            MOVING,
        ))
    },
    reversed(guard_of(
        "four-channel-slow-approaches-200-context-0.6-seed-2-reversed-guard",
        "four-channel-slow-approaches-200-context-0.6-seed-2-reversed",
        None,
    )),
    // `four-channel-slow-approaches-200-context-0.6` with more approaches of the
    // weakest reflectors on day 1, and its guard
    day1(
        "four-channel-weak-reflectors-200-context-0.6",
        &[LONGEST, CONTEXT_06],
        WEAK_REFLECTORS,
        MOVING,
    ),
    guard_of(
        "four-channel-weak-reflectors-200-context-0.6-guard",
        "four-channel-weak-reflectors-200-context-0.6",
        None,
    ),
    day1("static-arm", &[], &[STATIC_ARM], STATIC_ARM),
    day1("svm-static-arm", &[SVM], &[STATIC_ARM], STATIC_ARM),
    day1("svm-static-object", &[SVM], &[&["static"]], &["static"]),
    day1("svm-moving-arm", &[SVM], &[MOVING], MOVING),
];

/// Pairs of runs that split the days both ways (day 1 → 2, day 2 → 1): the paper's
/// Table II counts each object's approaches of both held-out days, 48 a moving object
/// (its 93.8 % is 45 of 48), each day tested by the model trained on the other.
const BOTH_SPLITS: [(&str, &str); 5] = [
    ("four-channel", "four-channel-reversed"),
    (
        "four-channel-slow-approaches-200-context-0.6",
        "four-channel-slow-approaches-200-context-0.6-reversed",
    ),
    (
        "four-channel-slow-approaches-200-context-0.6-guard",
        "four-channel-slow-approaches-200-context-0.6-reversed-guard",
    ),
    (
        "four-channel-slow-approaches-200-context-0.6-seed-2",
        "four-channel-slow-approaches-200-context-0.6-seed-2-reversed",
    ),
    (
        "four-channel-slow-approaches-200-context-0.6-seed-2-guard",
        "four-channel-slow-approaches-200-context-0.6-seed-2-reversed-guard",
    ),
];

/// Table II over both held-out days for the pair `(forward, reversed)` from their
/// `DIR/<run>.json` ([`study::both_days`]), printed and returned (`None` if either run
/// has not been run yet).
///
/// # Errors
/// A summary that cannot be read, or as [`study::both_days`].
fn both_days_table(out: &Path, forward: &str, reversed: &str) -> Result<Option<serde_json::Value>> {
    let read = |run: &str| -> Result<Option<serde_json::Value>> {
        let f = out.join(format!("{run}.json"));
        if !f.is_file() {
            return Ok(None);
        }
        let text = aurasense_cli::util::read_small(&f)?;
        Ok(Some(
            serde_json::from_str(&text).with_context(|| format!("{}", f.display()))?,
        ))
    };
    let (Some(a), Some(b)) = (read(forward)?, read(reversed)?) else {
        return Ok(None);
    };
    let t = study::both_days(&a, &b).with_context(|| format!("{forward} and {reversed}"))?;
    println!("\n## Table II over both held-out days: {forward} (day 2) and {reversed} (day 1)\n");
    println!("| object | paper (0.717) | n | day 2, day-1 threshold | day 1, day-2 threshold | both days, own thresholds | both days, 0.717 |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for (object, paper) in study::PAPER_TABLE_II {
        let o = &t["per_object"][study::sim_name(object).as_str()];
        if o.is_null() {
            continue; // not in this study
        }
        println!(
            "| {object} | {paper:.1} | {} | {} | {} | {} | {} |",
            o["n"],
            study::pct(&o["tpr_forward"]),
            study::pct(&o["tpr_reversed"]),
            study::pct(&o["tpr"]),
            study::pct(&o["tpr_at_paper_threshold"]),
        );
    }
    println!(
        "\n{} of {} objects at >= 95 % over both days at their own thresholds",
        t["objects_at_95"], t["objects"]
    );
    Ok(Some(t))
}

/// Simulates `d` (with `both_days`, on both days: its flags without `--days`).
fn simulate(o: &Opts, d: &Data, both_days: bool) -> Result<PathBuf> {
    let dir = if both_days {
        o.out.join(format!("{}{BOTH_DAYS}", d.dir))
    } else {
        o.out.join(d.dir)
    };
    let mut args: Vec<String> = vec![
        "--scenario".into(),
        d.scenario.into(),
        "--seed".into(),
        o.seed.to_string(),
    ];
    if let Some(moving) = d.trials {
        let k = if moving { o.trials } else { o.static_trials };
        args.extend(["--trials".into(), k.to_string()]);
    }
    let mut flags = d.flags.iter();
    while let Some(f) = flags.next() {
        if both_days && *f == "--days" {
            flags.next(); // and its value
            continue;
        }
        args.push(f.to_string());
    }
    if let Some(n) = d.negatives {
        args.extend(["--negatives".into(), n.into()]);
    }
    study::simulate(&dir, o.reuse, &args)?;
    Ok(dir)
}

/// The folders of `keys` (a key ending in [`BOTH_DAYS`]: its day-1 session on both
/// days), simulating each once.
fn datasets(o: &Opts, made: &mut BTreeMap<String, PathBuf>, keys: &[&str]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for &k in keys {
        let (key, both_days) = k.strip_suffix(BOTH_DAYS).map_or((k, false), |b| (b, true));
        let d = DATA
            .iter()
            .find(|d| d.key == key)
            .with_context(|| format!("no dataset {k}"))?;
        if both_days && !d.flags.contains(&"--days") {
            bail!("dataset {k}: {key} is simulated on both days already");
        }
        if !made.contains_key(k) {
            let dir = simulate(o, d, both_days)?;
            made.insert(k.to_string(), dir);
        }
        out.push(made[k].clone());
    }
    Ok(out)
}

fn run(o: Opts) -> Result<()> {
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create {}", o.out.display()))?;
    if let Some(only) = &o.only {
        if let Some(bad) = only.iter().find(|n| !RUNS.iter().any(|r| r.name == *n)) {
            bail!("--only: no run {bad}");
        }
    }
    let mut made = BTreeMap::new();
    for r in &RUNS {
        if o.only
            .as_ref()
            .is_some_and(|v| !v.iter().any(|x| x == r.name))
        {
            continue;
        }
        // a run on an earlier run's model trains (when it must) as that run does
        let base = r
            .model_of
            .and_then(|n| RUNS.iter().find(|x| x.name == n))
            .unwrap_or(r);
        let train_data = datasets(&o, &mut made, &base.train.concat())?;
        let test_data = datasets(&o, &mut made, r.test)?;
        let (name, train_day, test_day) = (r.name, r.train_day, r.test_day);
        println!("\n## {name}: train day {train_day}, test day {test_day}");
        let trained_model = o.out.join(format!("model-{}", r.model_of.unwrap_or(name)));
        let t0 = Instant::now();
        let trained = ["detector.json", "svm.json"]
            .iter()
            .any(|f| trained_model.join(f).is_file());
        if !(trained && (o.reuse || r.model_of.is_some())) {
            let mut args: Vec<String> = vec!["train".into()];
            for d in &train_data {
                args.extend(["--data".into(), s(d)]);
            }
            args.extend(
                [
                    "--out",
                    &s(&trained_model),
                    "--train-days",
                    base.train_day,
                    "--seed",
                    &o.seed.wrapping_add(base.seed_offset).to_string(),
                    "--no-progress",
                ]
                .iter()
                .map(|x| x.to_string()),
            );
            args.extend(base.flags.concat().iter().map(|x| x.to_string()));
            aurasense(&args)?;
        }
        let model = match r.model_of {
            Some(of) if r.threshold_tnr.is_some() || r.own_guard.is_some() => {
                let own = o.out.join(format!("model-{name}"));
                if !(o.reuse && own.join("detector.json").is_file()) {
                    study::copy_model(&trained_model, &own)
                        .with_context(|| format!("model of {of}"))?;
                    let mut args: Vec<String> = vec!["threshold".into()];
                    for d in &train_data {
                        args.extend(["--data".into(), s(d)]);
                    }
                    args.extend(["--model".into(), s(&own)]);
                    if let Some(tnr) = r.threshold_tnr {
                        args.extend(["--tnr".into(), tnr.into()]);
                    }
                    if let Some(m) = r.own_guard {
                        args.extend(["--own-guard".into(), m.into()]);
                    }
                    args.push("--no-progress".into());
                    aurasense(&args)?;
                }
                own
            }
            _ => trained_model,
        };
        let train_s = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let test: Vec<&Path> = test_data.iter().map(PathBuf::as_path).collect();
        let ev = study::evaluate(&test, &model, Some(test_day), true)?;
        let eval_s = t1.elapsed().as_secs_f64();
        let mut summary = tables(&ev, train_day, test_day)?;
        summary["self_detection"] = study::self_detection(&ev, ev.model_cut(), "")?;
        summary["detection_by_wave"] = study::detection_by_wave(&ev, ev.model_cut(), "")?;
        let report: serde_json::Value = std::fs::read_to_string(model.join("report.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or(serde_json::Value::Null);
        let svm = report["classifier"] == "svm";
        // The self-detection and approach tables on the training day's validation
        // recordings (a CNN's; an SVM holds none out): its errors before any test day.
        if !svm {
            let train: Vec<&Path> = train_data.iter().map(PathBuf::as_path).collect();
            let val = study::evaluate(&train, &model, None, true)?;
            let scope = format!(" of the validation recordings (day {train_day})");
            summary["validation_self_detection"] =
                study::self_detection(&val, ev.model_cut(), &scope)?;
            summary["validation_detection_by_wave"] =
                study::detection_by_wave(&val, ev.model_cut(), &scope)?;
        }
        if svm {
            println!(
                "\ntraining {train_s:.0} s (of which fitting {:.1} s: C {}, gamma {:.4}, {} support vectors), evaluation {eval_s:.0} s",
                report["fit_seconds"].as_f64().unwrap_or(f64::NAN),
                report["C"],
                report["gamma"].as_f64().unwrap_or(f64::NAN),
                report["support_vectors"]
            );
        } else {
            println!(
                "\ntraining {train_s:.0} s (of which fitting {:.0} s, {} epochs, best {}), evaluation {eval_s:.0} s",
                report["train_seconds"].as_f64().unwrap_or(f64::NAN),
                report["epochs"].as_array().map_or(0, Vec::len),
                report["best_epoch"]
            );
        }
        summary["run"] = name.into();
        summary["train_day"] = train_day.into();
        summary["test_day"] = test_day.into();
        summary["eval_seconds"] = eval_s.into();
        summary["training"] = report;
        ev.write_plots(&o.out.join(format!("plots-{name}")))?;
        aurasense_cli::util::write_string_atomic(
            &o.out.join(format!("{name}.json")),
            &serde_json::to_string_pretty(&summary)?,
        )?;
    }
    for (forward, reversed) in BOTH_SPLITS {
        if let Some(t) = both_days_table(&o.out, forward, reversed)? {
            aurasense_cli::util::write_string_atomic(
                &o.out.join(format!("both-days-{reversed}.json")),
                &serde_json::to_string_pretty(&t)?,
            )?;
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let res = parse().and_then(|o| match o {
        Some(o) => run(o),
        None => Ok(()),
    });
    study::exit_code(res)
}
