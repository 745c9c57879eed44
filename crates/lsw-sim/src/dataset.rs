//! Writing simulated datasets in the `lsw-hw` dataset format (`manifest.json`, one mono
//! WAV per recording, one `time_s,distance_m` track CSV per recording with an
//! obstacle, one `time_s,j1,...,j7` joint-state CSV per recording on the arm), plus
//! `simulation.json` with everything needed to regenerate it.

use std::path::Path;

use lsw_hw::Dataset;
use lsw_hw::{DatasetWriter, JointTrack, RecordingMeta, TrackPoint};
use serde::Serialize;

use crate::arm::JOINT_NAMES;
use crate::config::{SimConfig, JOINTS};
use crate::error::{Result, SimError};
use crate::scenario::{scenario_trials, Scenario, ScenarioOptions};
use crate::sim::Simulator;
use crate::spec::{Excitation, SimRecording, Transmitter, TrialSpec};

/// Name of the file holding the seed, scenario, options and config of a dataset.
pub const SIMULATION_FILE: &str = "simulation.json";

#[derive(Serialize)]
struct SimulationRecord<'a> {
    generator: &'static str,
    version: &'static str,
    scenario: &'a str,
    seed: u64,
    options: &'a ScenarioOptions,
    config: &'a SimConfig,
}

/// The manifest entry of a simulated recording.
pub fn recording_meta(sim: &Simulator, spec: &TrialSpec, rec: &SimRecording) -> RecordingMeta {
    let g = &rec.meta;
    let carrier = match spec.excitation {
        Excitation::Tone { freq_hz } => freq_hz,
        // The format needs a carrier; noise and sweep recordings name the rig's.
        _ => sim.config().carrier_hz,
    };
    let motion = g.arm_motion;
    let mut m = RecordingMeta::new(
        g.id.clone(),
        g.sample_rate,
        carrier,
        g.scenario.clone(),
        g.day,
        motion,
    );
    m.object = g.object.clone();
    m.material = Some(g.material.clone());
    m.impact_time_s = g.impact_time_s;
    m.approach_angle_deg = g.approach_angle_deg.map(|a| {
        let w = a.rem_euclid(360.0);
        if w > 180.0 {
            w - 360.0
        } else {
            w
        }
    });
    m.position_m = g.position_m.map(|p| p.max(0.0));
    m.speed_m_s = g.speed_m_s;
    let mut notes = Vec::new();
    match spec.excitation {
        Excitation::Off => notes.push("excitation off".to_string()),
        Excitation::Sweep { start_hz, end_hz } => {
            notes.push(format!("linear sweep {start_hz}-{end_hz} Hz"));
        }
        Excitation::Tone { .. } => {}
    }
    if let Transmitter::Detached { height_m } = spec.transmitter {
        notes.push(format!(
            "transmitter detached {height_m} m above the surface"
        ));
    }
    if let Some(min) = rec
        .track
        .self_distance_m
        .iter()
        .flatten()
        .copied()
        .reduce(f64::min)
    {
        notes.push(format!("nearest own link {min:.3} m"));
    }
    notes.push(format!("simulated, trial index {}", spec.trial_index));
    m.notes = Some(notes.join("; "));
    m
}

/// The obstacle track of a recording as dataset track points (distances clamped at 0
/// during contact); `None` without an obstacle.
///
/// Only rows the dataset format accepts are kept (finite times `>= 0`, strictly
/// increasing, with a finite distance): the simulator's track always qualifies, and
/// a hand-edited [`SimRecording`] cannot smuggle a NaN, an infinity or an unordered
/// time into a dataset (which [`DatasetWriter::add`] would refuse anyway).
pub fn track_points(rec: &SimRecording) -> Option<Vec<TrackPoint>> {
    let t = &rec.track;
    t.obstacle_distance_m.first().copied().flatten()?;
    let mut out: Vec<TrackPoint> = Vec::with_capacity(t.time_s.len());
    for (&time_s, d) in t.time_s.iter().zip(&t.obstacle_distance_m) {
        let Some(d) = d.filter(|d| d.is_finite()) else {
            continue;
        };
        let later = out.last().is_none_or(|p| time_s > p.time_s);
        if time_s.is_finite() && time_s >= 0.0 && later {
            out.push(TrackPoint {
                time_s,
                distance_m: d.max(0.0),
            });
        }
    }
    (!out.is_empty()).then_some(out)
}

/// The arm's joint positions over a recording, as its controller would log them: the
/// plan's pose at every time of the recording's track (the config's track rate, 100
/// Hz by default), joints named [`JOINT_NAMES`]. `None` for a bench "robot" (the
/// aluminium pipe, the dummies), which has no joints.
///
/// # Errors
/// [`SimError::Hw`] if the track cannot be one (a hand-edited [`SimRecording`] with
/// unordered or non-finite times).
pub fn joint_track(spec: &TrialSpec, rec: &SimRecording) -> Result<Option<JointTrack>> {
    let t = &rec.track;
    if !matches!(t.self_distance_m.first(), Some(Some(_))) {
        return Ok(None);
    }
    let mut positions = Vec::with_capacity(t.time_s.len() * JOINTS);
    for &time in &t.time_s {
        positions.extend_from_slice(&spec.arm.eval(time).0);
    }
    let names = JOINT_NAMES.iter().map(|n| (*n).to_string()).collect();
    Ok(Some(JointTrack::new(names, t.time_s.clone(), positions)?))
}

/// Simulates every recording of `specs` into `w`; `progress(done, total)` is called
/// after each recording.
fn simulate_into(
    sim: &Simulator,
    specs: &[TrialSpec],
    w: &mut DatasetWriter,
    mut progress: impl FnMut(usize, usize),
) -> Result<()> {
    for (i, spec) in specs.iter().enumerate() {
        let rec = sim.simulate_recording(spec)?;
        let meta = recording_meta(sim, spec, &rec);
        let track = track_points(&rec);
        let joints = joint_track(spec, &rec)?;
        w.add_recording(meta, &rec.samples, track.as_deref(), joints.as_ref())?;
        progress(i + 1, specs.len());
    }
    Ok(())
}

/// Simulates every recording of `specs` and writes them as a dataset into `out`;
/// `progress(done, total)` is called after each recording.
///
/// Interruption-safe as [`DatasetWriter`] is: a dataset already in `out` stops being
/// one (its manifest is removed) before the first new file is written, and the new
/// manifest is written last, so a run killed half-way leaves a folder that
/// [`Dataset::open`] refuses, never recordings of two runs under one manifest.
///
/// # Errors
/// Any error of [`Simulator::simulate_recording`]; [`SimError::Hw`] when writing fails.
pub fn write_specs(
    sim: &Simulator,
    specs: &[TrialSpec],
    out: impl AsRef<Path>,
    progress: impl FnMut(usize, usize),
) -> Result<Dataset> {
    let mut w = DatasetWriter::create(out.as_ref())?;
    simulate_into(sim, specs, &mut w, progress)?;
    Ok(w.finish()?)
}

/// Simulates `scenario` with `seed` and writes the dataset into `out`, with
/// `simulation.json` (seed, scenario, options, config) beside the manifest.
///
/// Interruption-safe as [`write_specs`]; `simulation.json` is written after the
/// recordings and before the manifest, so it always describes the recordings of the
/// manifest next to it.
///
/// # Errors
/// Any error of [`scenario_trials`] or [`write_specs`]; [`SimError::Io`] if
/// `simulation.json` cannot be serialised.
pub fn write_dataset(
    cfg: &SimConfig,
    scenario: Scenario,
    seed: u64,
    out: impl AsRef<Path>,
    opt: &ScenarioOptions,
    progress: impl FnMut(usize, usize),
) -> Result<Dataset> {
    let sim = Simulator::new(cfg.clone(), seed)?;
    let specs = scenario_trials(cfg, scenario, seed, opt)?;
    let out = out.as_ref();
    let mut w = DatasetWriter::create(out)?;
    simulate_into(&sim, &specs, &mut w, progress)?;
    let record = SimulationRecord {
        generator: "lsw-sim",
        version: env!("CARGO_PKG_VERSION"),
        scenario: scenario.name(),
        seed,
        options: opt,
        config: cfg,
    };
    let text = serde_json::to_string_pretty(&record).map_err(|e| SimError::Io {
        path: out.join(SIMULATION_FILE).display().to_string(),
        cause: std::io::Error::other(e),
    })?;
    w.add_file(SIMULATION_FILE, (text + "\n").as_bytes())?;
    Ok(w.finish()?)
}
