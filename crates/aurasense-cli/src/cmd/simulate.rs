//! `aurasense simulate`: writes a simulated dataset (mono WAVs, `manifest.json`, track
//! CSVs, `simulation.json`) for one of the rig simulator's scenarios.
//!
//! ```text
//! aurasense simulate --scenario NAME --seed N --out DIR [--trials K] [--days D]
//!     [--negatives N] [--session S] [--hand-speed LO,HI] [--objects NAME,...]
//!     [--carrier HZ] [--duration S] [--config FILE.toml] [--no-progress] [--threads N]
//! ```
//!
//! `--session S` (default 0) records another session of the same seed: the same rig on
//! the same days, new trials (their own spec and noise streams, ids tagged `-sS`).
//! With `--trials 0` a field study gives its obstacle-free recordings alone, so
//! `--trials 0 --negatives 288 --days 1 --session 1` adds obstacle-free runs to day 1
//! of the seed's dataset. `--hand-speed LO,HI` (m/s, default `0.1,0.45`) sets the range
//! of the hand's peak approach speed in `field-static-arm` and `field-moving-arm`, e.g.
//! `--session 6 --days 1 --negatives 0 --hand-speed 0.1,0.2` records a session of the
//! slowest approaches the 3 s recordings hold. `--objects NAME,...` approaches only the
//! field-study objects named (each `--trials` times a day), e.g. `--session 8 --days 1
//! --negatives 0 --trials 72 --objects sound-absorber,stick,paper-towels,rope-bundle`
//! records a session of the weakest reflectors for a training day.
//!
//! The behaviour of the former `examples/simulate.rs`, on lsw-sim: the scenario's trial
//! specs ([`lsw_sim::scenario_trials`]) are simulated ([`lsw_sim::Simulator`]) and
//! written in order with the lsw-hw [`DatasetWriter`], followed by `simulation.json`
//! (generator, version, scenario, seed, options, config: the same file, field for
//! field, as [`lsw_sim::write_dataset`] writes). Recordings are simulated in parallel on
//! `--threads` threads; a recording depends only on (seed, config, spec), so the
//! dataset is byte-identical for any thread count.
//!
//! Output: the dataset is written into a temporary sibling folder `.NAME.tmp-PID` and
//! moved into place when complete. An existing `--out` that is empty or a dataset (holds
//! `manifest.json`) is renamed aside, replaced, and then removed; a non-empty folder
//! that is not a dataset (or a file) is never overwritten. On any error the temporary
//! folder is removed and `--out` is left as it was.
//!
//! `--config FILE.toml` overrides any field of lsw-sim's `SimConfig` (a partial file:
//! fields not named keep the paper's defaults; an unknown key is an error, as is a value
//! `SimConfig::validate` rejects). Tables follow the struct: `[noise]`, `[link]`,
//! `[[link.modes]]`, `[day]`, `[arm]`, `[contact]`, `[standing_wave]`.
//!
//! Stdout stays empty; a one-line summary goes to stderr:
//! `wrote N recordings (P with an impact, M negatives or noise) to DIR`.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use lsw_hw::{DatasetWriter, MANIFEST_FILE};
use lsw_sim::TrialSpec;
use lsw_sim::HAND_PEAK_RANGE_M_S;
use lsw_sim::{joint_track, recording_meta, track_points, SIMULATION_FILE};
use lsw_sim::{scenario_trials, Scenario, ScenarioOptions, SimConfig, SimRecording, Simulator};
use serde::Serialize;

use crate::util;

/// Most trials per condition `--trials` accepts.
pub const MAX_TRIALS: usize = 10_000;
/// Most recording days `--days` accepts.
pub const MAX_DAYS: u32 = 30;
/// Most negative recordings per day `--negatives` accepts.
pub const MAX_NEGATIVES: usize = 10_000;
/// Largest `--session`.
pub const MAX_SESSION: u32 = 1_000;
/// Shortest and longest `--duration`, s.
pub const DURATION_RANGE_S: (f64, f64) = (0.01, 3600.0);
/// Most recordings one run may write (an upper estimate from the flags, checked before
/// anything is simulated).
pub const MAX_RECORDINGS: u64 = 1_000_000;
/// Samples held in memory at once by the parallel simulation, at most (2^28 samples,
/// 1 GiB of `f32`); fewer recordings run at once when they are long.
const MAX_SAMPLES_IN_FLIGHT: f64 = (1u64 << 28) as f64;
/// Largest `--config` file read, bytes.
const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// Output, config and errors, for `--help`.
const AFTER_HELP: &str = "\
Output: DIR/manifest.json, one mono 32-bit float WAV per recording, a time_s,distance_m track
CSV per recording with an obstacle, and simulation.json (generator, version, scenario, seed,
options, config: enough to regenerate the dataset). It is written into .DIR.tmp-PID beside
DIR and moved into place when complete; an old dataset or empty folder at DIR is replaced, a
non-empty folder without manifest.json (or a file) is refused. A one-line summary goes to
stderr.

--config FILE.toml: any field of lsw-sim's SimConfig (docs/simulator.md), e.g.
    carrier_amplitude = 0.125
    [noise]
    floor_rms = 4e-4
    [day]
    noise_spread = 0.5
Fields not named keep the paper's defaults; unknown keys and invalid values are errors.

Errors (exit 1, one line): an unknown scenario (the valid names are listed), a flag out of
range, an unreadable or invalid config, an output folder that may not be overwritten.";

/// Options of `aurasense simulate`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = AFTER_HELP)]
pub struct Args {
    /// Scenario: rod-retreat, hand-touch, detached-control, angle-sweep, location-sweep,
    /// material-sweep, arm-noise, sweep, field-static-arm, field-moving-arm-static-object,
    /// field-moving-arm (docs/simulator.md, "Scenarios").
    #[arg(long, value_name = "NAME")]
    pub scenario: String,

    /// Seed of the simulation: the same seed, options and config give byte-identical
    /// WAVs.
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    pub seed: u64,

    /// Output folder (created with its parents if missing). Written under a temporary
    /// name and moved into place when complete; an existing folder is replaced only if
    /// it is empty or a dataset (holds manifest.json).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,

    /// Trials per condition (angle, position, material) or per object and day (field
    /// studies); per day in field-moving-arm-static-object. Scenario defaults (the
    /// paper's): 1 for single recordings, 13 for the sweeps, 24 per object, 60 per day.
    /// 1..=10000; 0 in the field studies gives their negatives alone.
    #[arg(long, value_name = "K", value_parser = parse_count, allow_negative_numbers = true)]
    pub trials: Option<u64>,

    /// Recording days of the field studies (default 2; other scenarios have 1). 1..=30.
    #[arg(long, value_name = "D", value_parser = parse_count, allow_negative_numbers = true)]
    pub days: Option<u64>,

    /// Negative recordings per day in the field studies (default: an eighth of the
    /// positives per day, at least 2; a quarter in field-moving-arm-static-object).
    /// 0..=10000.
    #[arg(long, value_name = "N", value_parser = parse_count, allow_negative_numbers = true)]
    pub negatives: Option<u64>,

    /// Recording session, 0..=1000 (default 0: the dataset the seed names). Another
    /// session records new trials of the same rig on the same days (own spec and noise
    /// streams, ids tagged `-sS`), e.g. more obstacle-free runs for a training day.
    #[arg(long, value_name = "S", value_parser = parse_count, allow_negative_numbers = true)]
    pub session: Option<u64>,

    /// Range of the hand's peak approach speed in field-static-arm and
    /// field-moving-arm, m/s, as LO,HI (default 0.1,0.45; LO = HI fixes it). Each
    /// approach is sped up where needed to start at least 0.15 s into its recording.
    /// 0.01 <= LO <= HI <= 5.
    #[arg(long, value_name = "LO,HI", value_parser = parse_speed_range)]
    pub hand_speed: Option<[f64; 2]>,

    /// The field-study objects field-static-arm and field-moving-arm approach, as
    /// NAME,NAME... (default: all 24): `--trials` approaches a day of each, in the
    /// paper's order. Each must be a field-study object of lsw-sim's catalogue
    /// (e.g. paper-towels, sound-absorber), named once.
    #[arg(long, value_name = "NAME,...", value_delimiter = ',')]
    pub objects: Option<Vec<String>>,

    /// Carrier frequency, Hz (default 20000 on the aluminium pipe: rod-retreat,
    /// hand-touch, detached-control; the config's carrier_hz, 19000, elsewhere). Must
    /// lie strictly inside (0, fs/2), fs the config's sample rate (96000 Hz).
    #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
    pub carrier: Option<f64>,

    /// Length of the arm-noise and sweep recordings, s (defaults 8 and 4; ignored by
    /// the other scenarios). 0.01..=3600.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub duration: Option<f64>,

    /// TOML file overriding fields of lsw-sim's SimConfig (partial: fields not named
    /// keep the paper's defaults; unknown keys are errors), e.g. `carrier_amplitude =
    /// 0.125` or `[noise]` / `floor_rms = 4e-4`.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,

    /// No progress bar (it is also hidden when stderr is not a terminal).
    #[arg(long)]
    pub no_progress: bool,

    /// Recordings simulated in parallel (default, or 0: all cores; at most 256). The
    /// output does not depend on it.
    #[arg(long, value_name = "N", value_parser = util::parse_size)]
    pub threads: Option<usize>,
}

/// `simulation.json`: the same fields as lsw-sim's `write_dataset` writes.
#[derive(Serialize)]
struct SimulationRecord<'a> {
    generator: &'static str,
    version: &'static str,
    scenario: &'a str,
    seed: u64,
    options: &'a ScenarioOptions,
    config: &'a SimConfig,
}

/// Runs `aurasense simulate`.
pub fn run(args: Args) -> Result<()> {
    let threads = util::threads(args.threads)?;
    let opt = options(&args)?;
    if let Some(c) = &args.config {
        if util::is_within(c, &args.out) {
            bail!(
                "--out {} holds the --config file {}: replacing the folder would delete it",
                args.out.display(),
                c.display()
            );
        }
    }
    let cfg = match &args.config {
        Some(path) => load_config(path)?,
        None => SimConfig::default(),
    };
    if let Some(c) = opt.carrier_hz {
        let nyq = f64::from(cfg.sample_rate) / 2.0;
        if !(c.is_finite() && c > 0.0 && c < nyq) {
            bail!(
                "--carrier {c}: must lie strictly between 0 and {nyq} Hz (half the sample rate {} Hz)",
                cfg.sample_rate
            );
        }
    }
    let scenario: Scenario = args
        .scenario
        .parse()
        .map_err(|e: lsw_sim::SimError| anyhow!("--scenario: {e}"))?;
    let estimate = recordings_upper_bound(&opt);
    if estimate > MAX_RECORDINGS {
        bail!(
            "--trials/--days/--negatives would make up to {estimate} recordings; at most {MAX_RECORDINGS}"
        );
    }
    let out = args.out.as_path();
    if out.file_name().is_none() {
        bail!("--out {}: must name a folder", out.display());
    }
    util::check_out_parent("--out", out)?;
    check_target(out)?;

    let specs = scenario_trials(&cfg, scenario, args.seed, &opt)
        .with_context(|| format!("scenario `{scenario}`"))?;
    let sim = Simulator::new(cfg.clone(), args.seed).context("simulator configuration")?;

    util::ensure_parent(out)?;
    let tmp = TempDir::new(util::temp_path(out))?;
    let pb = util::progress(specs.len() as u64, "simulate", args.no_progress);
    let mut writer = DatasetWriter::create(tmp.path())
        .with_context(|| format!("cannot create {}", tmp.path().display()))?;
    simulate_in_order(&sim, &specs, threads, |spec, rec| {
        let meta = recording_meta(&sim, spec, &rec);
        let track = track_points(&rec);
        let joints =
            joint_track(spec, &rec).with_context(|| format!("the joint track of `{}`", spec.id))?;
        writer
            .add_recording(meta, &rec.samples, track.as_deref(), joints.as_ref())
            .with_context(|| format!("writing recording `{}`", spec.id))?;
        pb.inc(1);
        Ok(())
    })?;
    pb.finish_and_clear();
    let ds = writer
        .finish()
        .with_context(|| format!("writing {}", tmp.path().join(MANIFEST_FILE).display()))?;
    let record = SimulationRecord {
        generator: "lsw-sim",
        version: env!("CARGO_PKG_VERSION"),
        scenario: scenario.name(),
        seed: args.seed,
        options: &opt,
        config: &cfg,
    };
    let text = serde_json::to_string_pretty(&record).context("simulation.json")? + "\n";
    util::write_string_atomic(&tmp.path().join(SIMULATION_FILE), &text)?;

    move_into_place(tmp, out)?;
    let positives = ds.recordings().iter().filter(|m| m.is_positive()).count();
    eprintln!(
        "wrote {} recordings ({} with an impact, {} negatives or noise) to {}",
        ds.len(),
        positives,
        ds.len() - positives,
        out.display()
    );
    Ok(())
}

/// A count flag: a whole number, also in exponent notation (`1e4`); range checks come
/// later, in [`options`], as one-line errors.
fn parse_count(s: &str) -> std::result::Result<u64, String> {
    util::parse_count(s)
}

/// `LO,HI`: two finite numbers, `LO <= HI`, within [`HAND_PEAK_RANGE_M_S`].
fn parse_speed_range(s: &str) -> std::result::Result<[f64; 2], String> {
    let (lo, hi) = s
        .split_once(',')
        .ok_or_else(|| format!("{s:?}: expected LO,HI in m/s, e.g. 0.1,0.2"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<f64>()
            .map_err(|e| format!("{v:?} in {s:?}: {e}"))
    };
    let (lo, hi) = (num(lo)?, num(hi)?);
    let (min, max) = HAND_PEAK_RANGE_M_S;
    if !(lo.is_finite() && hi.is_finite() && min <= lo && lo <= hi && hi <= max) {
        return Err(format!(
            "{s:?}: need {min} <= LO <= HI <= {max} m/s (finite numbers)"
        ));
    }
    Ok([lo, hi])
}

/// Whether `name` is one of the field studies (where `--trials 0` is allowed).
fn field_study(name: &str) -> bool {
    matches!(
        name.parse::<Scenario>(),
        Ok(Scenario::FieldStaticArm
            | Scenario::FieldMovingArm
            | Scenario::FieldMovingArmStaticObject)
    )
}

/// The scenario options from the flags, each bounded.
fn options(args: &Args) -> Result<ScenarioOptions> {
    let trials = match args.trials {
        Some(t) if t > MAX_TRIALS as u64 || (t == 0 && !field_study(&args.scenario)) => {
            bail!("--trials {t}: must be between 1 and {MAX_TRIALS} (0 only in the field studies, for their negatives alone)")
        }
        t => t.map(|t| t as usize),
    };
    let days = match args.days {
        Some(d) if !(1..=u64::from(MAX_DAYS)).contains(&d) => {
            bail!("--days {d}: must be between 1 and {MAX_DAYS}")
        }
        d => d.map(|d| d as u32),
    };
    let negatives = match args.negatives {
        Some(n) if n > MAX_NEGATIVES as u64 => {
            bail!("--negatives {n}: must be between 0 and {MAX_NEGATIVES}")
        }
        n => n.map(|n| n as usize),
    };
    let session = match args.session {
        Some(n) if n > u64::from(MAX_SESSION) => {
            bail!("--session {n}: must be between 0 and {MAX_SESSION}")
        }
        n => n.map_or(0, |n| n as u32),
    };
    if args.hand_speed.is_some()
        && !matches!(
            args.scenario.parse::<Scenario>(),
            Ok(Scenario::FieldStaticArm | Scenario::FieldMovingArm)
        )
    {
        bail!(
            "--hand-speed: only field-static-arm and field-moving-arm have hand-held approaches, not {}",
            args.scenario
        );
    }
    if let Some(d) = args.duration {
        let (lo, hi) = DURATION_RANGE_S;
        if !(d.is_finite() && (lo..=hi).contains(&d)) {
            bail!("--duration {d}: must be between {lo} and {hi} s");
        }
    }
    Ok(ScenarioOptions {
        carrier_hz: args.carrier,
        trials,
        days,
        negatives_per_day: negatives,
        duration_s: args.duration,
        session,
        hand_peak_m_s: args.hand_speed,
        objects: args.objects.clone(),
        ..ScenarioOptions::default()
    })
}

/// An upper estimate of the recordings a scenario makes with these options: the
/// largest condition count of any scenario (24 field objects) times the trials, plus
/// the negatives, per day.
fn recordings_upper_bound(opt: &ScenarioOptions) -> u64 {
    let trials = opt.trials.unwrap_or(60) as u64;
    let days = u64::from(opt.days.unwrap_or(2));
    let negatives = opt
        .negatives_per_day
        .map_or_else(|| (24 * trials / 8).max(2), |n| n as u64);
    days * (24 * trials + negatives)
}

/// Reads a partial `SimConfig` from TOML (SimConfig and all its parts are
/// `#[serde(default, deny_unknown_fields)]`) and validates it.
fn load_config(path: &Path) -> Result<SimConfig> {
    let shown = path.display();
    let len = std::fs::metadata(path)
        .with_context(|| format!("--config {shown}: cannot read"))?
        .len();
    if len > MAX_CONFIG_BYTES {
        bail!("--config {shown}: {len} bytes, at most {MAX_CONFIG_BYTES}");
    }
    let text =
        std::fs::read_to_string(path).with_context(|| format!("--config {shown}: cannot read"))?;
    let cfg: SimConfig = toml::from_str(&text).map_err(|e| {
        let at = e
            .span()
            .map(|s| {
                let start = s.start.min(text.len());
                let line = text.get(..start).unwrap_or_default().matches('\n').count() + 1;
                let src = text.lines().nth(line - 1).unwrap_or_default().trim();
                let src: String = src.chars().take(80).collect();
                format!(" at line {line} (`{src}`)")
            })
            .unwrap_or_default();
        anyhow!("--config {shown}{at}: {}", e.message().trim())
    })?;
    cfg.validate()
        .with_context(|| format!("--config {shown}: invalid configuration"))?;
    Ok(cfg)
}

/// Fails unless `out` is missing, an empty folder, or a dataset folder.
fn check_target(out: &Path) -> Result<()> {
    let shown = out.display();
    let meta = match std::fs::symlink_metadata(out) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(e).with_context(|| format!("--out {shown}: cannot inspect")),
    };
    if !meta.is_dir() {
        bail!("--out {shown}: exists and is not a folder; refusing to overwrite it");
    }
    if out.join(MANIFEST_FILE).is_file() {
        return Ok(());
    }
    let mut entries =
        std::fs::read_dir(out).with_context(|| format!("--out {shown}: cannot list"))?;
    if entries.next().is_some() {
        bail!(
            "--out {shown}: a non-empty folder that is not a dataset (no {MANIFEST_FILE}); refusing to overwrite it"
        );
    }
    Ok(())
}

/// A folder removed when dropped, unless [`TempDir::keep`] was called.
struct TempDir {
    path: PathBuf,
    armed: bool,
}

impl TempDir {
    /// Creates `path` (removing a stale folder of the same name first).
    fn new(path: PathBuf) -> Result<Self> {
        if path.exists() {
            std::fs::remove_dir_all(&path)
                .with_context(|| format!("cannot remove stale {}", path.display()))?;
        }
        std::fs::create_dir(&path).with_context(|| format!("cannot create {}", path.display()))?;
        Ok(TempDir { path, armed: true })
    }

    fn path(&self) -> &Path {
        &self.path
    }

    /// Keeps the folder (it has been renamed into place).
    fn keep(mut self) {
        self.armed = false;
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if self.armed {
            let _ = std::fs::remove_dir_all(&self.path);
        }
    }
}

/// Renames the finished dataset `tmp` to `out`, replacing an empty folder or an old
/// dataset there ([`util::replace_dir`]).
fn move_into_place(tmp: TempDir, out: &Path) -> Result<()> {
    check_target(out)?;
    util::replace_dir(tmp.path(), out, "dataset")?;
    tmp.keep();
    Ok(())
}

/// Simulates every spec on up to `threads` threads and hands the recordings to `each`
/// in spec order. Recordings run in batches small enough that at most
/// [`MAX_SAMPLES_IN_FLIGHT`] samples are held at once.
fn simulate_in_order(
    sim: &Simulator,
    specs: &[TrialSpec],
    threads: usize,
    mut each: impl FnMut(&TrialSpec, SimRecording) -> Result<()>,
) -> Result<()> {
    let fs = f64::from(sim.config().sample_rate);
    let longest = specs
        .iter()
        .map(|s| s.duration_s * fs)
        .fold(1.0_f64, f64::max);
    let by_memory = (MAX_SAMPLES_IN_FLIGHT / longest).floor().max(1.0) as usize;
    let batch = threads.min(by_memory).max(1);
    let one = |spec: &TrialSpec| {
        sim.simulate_recording(spec)
            .with_context(|| format!("simulating recording `{}`", spec.id))
    };
    for chunk in specs.chunks(batch) {
        let recs: Vec<Result<SimRecording>> = if chunk.len() == 1 {
            chunk.iter().map(one).collect()
        } else {
            std::thread::scope(|s| {
                let handles: Vec<_> = chunk
                    .iter()
                    .map(|spec| s.spawn(move || one(spec)))
                    .collect();
                handles
                    .into_iter()
                    .zip(chunk)
                    .map(|(h, spec)| {
                        h.join().unwrap_or_else(|_| {
                            Err(anyhow!(
                                "simulating recording `{}`: thread panicked",
                                spec.id
                            ))
                        })
                    })
                    .collect()
            })
        };
        for (spec, rec) in chunk.iter().zip(recs) {
            each(spec, rec?)?;
        }
    }
    Ok(())
}
