//! Datasets as the CLI reads them: opening several folders, choosing recordings by day,
//! loading their samples in parallel, and mapping a manifest entry onto lsw-detect's
//! trial metadata.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use anyhow::{bail, Context, Result};
use lsw_hw::{Dataset, RecordingMeta};
use lsw_runtime::offline::{self, RecordingRun};
use lsw_runtime::{Model, OwnTrack, PipelineConfig};
use lsw_sim::arm::SelfGeometry;

use crate::cmd::simulate::MAX_DAYS;

/// Scenario of the paper's static-object approaches with the arm moving.
pub const STATIC_OBJECT_SCENARIO: &str = "field-moving-arm-static-object";
/// Scenarios whose approaching objects move (hand-held): the moving-arm study with
/// random trajectories and the static-arm study.
pub const MOVING_OBJECT_SCENARIOS: [&str; 2] = ["field-moving-arm", "field-static-arm"];

/// Upper bound on `--data` folders.
pub const MAX_DATASETS: usize = 64;

/// One recording of one of the datasets.
#[derive(Debug, Clone)]
pub struct Rec {
    /// Index of its dataset in the `--data` list.
    pub dataset: usize,
    /// Its manifest entry.
    pub meta: RecordingMeta,
    /// Its WAV file.
    pub wav: PathBuf,
    /// Its joint-state track, if it has one.
    pub joints: Option<PathBuf>,
    /// The arm's self geometry of its dataset: a simulated dataset's (from its
    /// `simulation.json`; no other self model is read yet), or why there is none.
    pub self_model: std::result::Result<Arc<SelfGeometry>, Arc<str>>,
}

impl Rec {
    /// `dataset-index/id` when several datasets are given, else the id.
    pub fn name(&self, several: bool) -> String {
        if several {
            format!("{}/{}", self.dataset, self.meta.id)
        } else {
            self.meta.id.clone()
        }
    }

    /// Whether the approaching object moves (the paper's "moving objects"): the
    /// hand-held objects of `field-moving-arm` and `field-static-arm`. Every other
    /// approach is of a static object.
    pub fn moving_object(&self) -> bool {
        MOVING_OBJECT_SCENARIOS.contains(&self.meta.scenario.as_str())
    }

    /// `static` or `moving` for an approach, empty for an obstacle-free recording.
    pub fn motion(&self) -> &'static str {
        match (self.meta.is_positive(), self.moving_object()) {
            (false, _) => "",
            (true, true) => "moving",
            (true, false) => "static",
        }
    }

    /// The recording as lsw-detect's trial metadata.
    pub fn trial(&self, several: bool, duration_s: f64) -> lsw_detect::Trial {
        lsw_detect::Trial {
            id: self.name(several),
            scenario: self.meta.scenario.clone(),
            object: self.meta.object.clone(),
            day: self.meta.day,
            duration_s,
            impact_time_s: self.meta.impact_time_s,
            arm_motion: self.meta.arm_motion,
        }
    }
}

/// Opens every dataset folder and returns the recordings of the given days, in
/// dataset then manifest order.
///
/// # Errors
/// No folder, too many, a folder that is not a dataset, or no recording on the days.
pub fn recordings(dirs: &[PathBuf], days: &[u32]) -> Result<Vec<Rec>> {
    if dirs.is_empty() {
        bail!("no --data folder given");
    }
    if dirs.len() > MAX_DATASETS {
        bail!("{} --data folders: at most {MAX_DATASETS}", dirs.len());
    }
    let mut out = Vec::new();
    for (i, d) in dirs.iter().enumerate() {
        let ds =
            Dataset::open(d).with_context(|| format!("cannot open dataset {}", d.display()))?;
        // only a model with own-link inputs needs it: a dataset without one still opens
        let self_model = self_geometry(d)
            .map(Arc::new)
            .map_err(|e| Arc::from(format!("{e:#}")));
        for m in ds.recordings() {
            if days.contains(&m.day) {
                out.push(Rec {
                    dataset: i,
                    meta: m.clone(),
                    wav: ds.wav_path(m),
                    joints: m.joints_file.as_ref().map(|j| d.join(j)),
                    self_model: self_model.clone(),
                });
            }
        }
    }
    if out.is_empty() {
        bail!("no recording of day {days:?} in {}", list(dirs));
    }
    Ok(out)
}

/// The simulator config a simulated dataset was made with (`config` of its
/// `simulation.json`, validated); `None` for a dataset without one (a real rig's).
///
/// # Errors
/// A `simulation.json` that cannot be read or holds no valid simulator config.
pub fn sim_config(dir: &Path) -> Result<Option<lsw_sim::SimConfig>> {
    let Some((path, v)) = simulation_json(dir)? else {
        return Ok(None);
    };
    let cfg: lsw_sim::SimConfig = serde_json::from_value(v["config"].clone())
        .with_context(|| format!("{}: its `config` is not a simulator config", path.display()))?;
    cfg.validate()
        .with_context(|| format!("{}: its `config`", path.display()))?;
    Ok(Some(cfg))
}

/// The seed a simulated dataset was made with (`seed` of its `simulation.json`: the
/// simulated arm); `None` for a dataset without one (a real rig's) or a file without a
/// seed.
///
/// # Errors
/// A `simulation.json` that cannot be read or is not JSON.
pub fn sim_seed(dir: &Path) -> Result<Option<u64>> {
    Ok(simulation_json(dir)?.and_then(|(_, v)| v["seed"].as_u64()))
}

/// The path and contents of `dir`'s `simulation.json`; `None` where there is none.
fn simulation_json(dir: &Path) -> Result<Option<(PathBuf, serde_json::Value)>> {
    let path = dir.join(lsw_sim::SIMULATION_FILE);
    if !path.is_file() {
        return Ok(None);
    }
    let text = crate::util::read_small(&path)?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    Ok(Some((path, v)))
}

/// The simulated arm's self geometry from a dataset's `simulation.json` (its
/// `config.link`).
///
/// # Errors
/// No `simulation.json` (a recording of a real rig: only simulated datasets carry a
/// self model so far), or one that cannot be read or holds no valid link config.
fn self_geometry(dir: &Path) -> Result<SelfGeometry> {
    let Some(cfg) = sim_config(dir)? else {
        bail!(
            "no {} (only simulated datasets carry a self model so far)",
            lsw_sim::SIMULATION_FILE
        );
    };
    Ok(SelfGeometry::new(cfg.link))
}

/// A recording's own-link clearance track: its joint-state track through its
/// dataset's self geometry.
///
/// # Errors
/// A recording without a joint-state track, a dataset without a self model, or an
/// unreadable track.
pub fn own_track(rec: &Rec) -> Result<OwnTrack> {
    let id = &rec.meta.id;
    let Some(path) = &rec.joints else {
        bail!(
            "recording {id}: the model needs the arm's own-link clearance, but the recording has no joint-state track (`joints_file`)"
        );
    };
    let model = match &rec.self_model {
        Ok(m) => m,
        Err(why) => bail!(
            "recording {id}: the model needs the arm's own-link clearance, but its dataset has no self model: {why}"
        ),
    };
    let joints = lsw_hw::read_joints(path).with_context(|| format!("recording {id}"))?;
    OwnTrack::new(&joints, model.as_ref()).with_context(|| format!("recording {id}"))
}

/// Runs a recording's samples `x` through the streaming pipeline, with its own-link
/// clearance as the second input when the model needs it (own-link channels), its
/// detector does (an own-link guard), or `clearance` asks for every window's
/// clearance ([`RecordingRun::clearances`]).
///
/// # Errors
/// As [`own_track`] and [`offline::run_samples`].
pub fn run_recording(
    rec: &Rec,
    x: Vec<f32>,
    model: &Model,
    cfg: &PipelineConfig,
    clearance: bool,
) -> Result<RecordingRun> {
    let fs = rec.meta.sample_rate;
    let guarded = cfg.detector_for(model).own_guard.is_some();
    let run = if clearance || model.config().needs_own() || guarded {
        let own = own_track(rec)?;
        offline::run_samples_with_own(x, fs, model, cfg, Box::new(own))
    } else {
        offline::run_samples(x, fs, model, cfg)
    };
    run.with_context(|| format!("{}: scoring", rec.meta.id))
}

fn list(dirs: &[PathBuf]) -> String {
    dirs.iter()
        .map(|d| d.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Reads a recording's samples, checking the WAV's rate against the manifest.
///
/// # Errors
/// A missing or malformed WAV, or one of another rate than the manifest says.
pub fn load(rec: &Rec) -> Result<Vec<f32>> {
    lsw_hw::wav::read_mono(&rec.wav, Some(rec.meta.sample_rate))
        .with_context(|| format!("cannot read {}", rec.wav.display()))
}

/// Reads a recording's samples as [`load`] does, refusing an empty recording; `what`
/// ends the message (what could not be done with it).
///
/// # Errors
/// As [`load`], and an empty recording.
pub fn load_nonempty(rec: &Rec, what: &str) -> Result<Vec<f32>> {
    let x = load(rec)?;
    if x.is_empty() {
        bail!(
            "recording {}: {}: the recording is empty (0 samples): {what}",
            rec.meta.id,
            rec.wav.display()
        );
    }
    Ok(x)
}

/// Runs `f` on every item with `threads` workers, results in input order; `tick` is
/// called after each item (progress). The first error wins.
///
/// # Errors
/// The first error of `f`.
pub fn par_map<T: Sync, U: Send>(
    items: &[T],
    threads: usize,
    f: impl Fn(&T) -> Result<U> + Sync,
    tick: impl Fn() + Sync,
) -> Result<Vec<U>> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, Result<U>)>> = Mutex::new(Vec::with_capacity(items.len()));
    std::thread::scope(|s| {
        for _ in 0..threads.clamp(1, items.len().max(1)) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= items.len() {
                    break;
                }
                let r = f(&items[i]);
                let failed = r.is_err();
                if let Ok(mut v) = results.lock() {
                    v.push((i, r));
                }
                tick();
                if failed {
                    // stop handing out work
                    next.store(items.len(), Ordering::Relaxed);
                    break;
                }
            });
        }
    });
    let mut v = results
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a worker thread panicked"))?;
    v.sort_by_key(|(i, _)| *i);
    let mut out = Vec::with_capacity(v.len());
    for (_, r) in v {
        out.push(r?);
    }
    if out.len() != items.len() {
        bail!("a worker stopped early");
    }
    Ok(out)
}

/// A list of recording days (`--days 1,2`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Days(pub Vec<u32>);

/// Every day number a dataset may hold, `1..=`[`MAX_DAYS`]: to read a dataset's
/// recordings whatever their day.
pub fn every_day() -> Vec<u32> {
    (1..=MAX_DAYS).collect()
}

/// Parses `--days`-like lists: `1`, `1,2`.
///
/// # Errors
/// A value that is not an integer in `1..=`[`MAX_DAYS`] (30).
pub fn parse_days(s: &str) -> Result<Days, String> {
    let mut v = Vec::new();
    for p in s.split(',') {
        let d: u32 = p
            .trim()
            .parse()
            .map_err(|_| format!("{p:?} is not a day number"))?;
        if !(1..=MAX_DAYS).contains(&d) {
            return Err(format!("day {d} outside 1..={MAX_DAYS}"));
        }
        if !v.contains(&d) {
            v.push(d);
        }
    }
    Ok(Days(v))
}

/// The path shown in messages.
pub fn shown(p: &Path) -> String {
    p.display().to_string()
}
