//! The dataset format: a folder with `manifest.json` and one mono WAV per recording
//! (96 kHz in the paper's rig), plus optional obstacle tracks as CSV.
//!
//! ```text
//! data/
//!   manifest.json          {"recordings": [ {...RecordingMeta...}, ... ]}
//!   approach_0001.wav      mono, any of 16/24/32-bit int or 32-bit float
//!   approach_0001_track.csv  time_s,distance_m
//! ```
//!
//! Paths in the manifest are relative to the folder. [`Dataset::open`] checks
//! everything up front (files present, WAV headers match the manifest, impact times
//! inside the files, unique ids, well-formed tracks), so later loads only fail on I/O.
//! [`DatasetWriter`] writes a dataset (the simulator uses it). The format is
//! documented for users in `docs/dataset-format.md`.

use std::collections::HashSet;
use std::fmt::Write as _;
use std::path::{Component, Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{HwError, Result};
use crate::wav::{open_mono, read_mono};
use crate::wav_stream::{WavRecorder, WavSink};

/// The manifest's file name inside a dataset folder.
pub const MANIFEST_FILE: &str = "manifest.json";
/// The header line of a track CSV file.
pub const TRACK_HEADER: &str = "time_s,distance_m";

/// How the arm moved during a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArmMotion {
    /// The arm stood still.
    Still,
    /// The arm followed a planned trajectory.
    Trajectory,
    /// The arm moved randomly.
    Random,
}

/// One recording's metadata: one entry of `manifest.json`.
///
/// Optional fields are `null` or absent when unknown or not applicable (a negative
/// recording has no impact, object, angle, position or speed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordingMeta {
    /// Unique id within the dataset (letters, digits, `-`, `_`, `.`).
    pub id: String,
    /// The WAV file, relative to the dataset folder.
    pub file: String,
    /// The sample rate, Hz; must equal the WAV header's.
    pub sample_rate: u32,
    /// The carrier (excitation tone) frequency, Hz, `0 < carrier_hz < sample_rate/2`.
    pub carrier_hz: f64,
    /// The scenario name (e.g. `lab-static`, `field-moving-arm`).
    pub scenario: String,
    /// The approaching object (e.g. `hand`, `box`); `None` for negatives.
    #[serde(default)]
    pub object: Option<String>,
    /// The object's material (e.g. `skin`, `wood`, `metal`); `None` if unknown.
    #[serde(default)]
    pub material: Option<String>,
    /// The recording day (session number, 1-based), to split train/test by day.
    pub day: u32,
    /// How the arm moved.
    pub arm_motion: ArmMotion,
    /// When the object reached the surface, s from the start of the file; `None` for
    /// negatives (no approach).
    #[serde(default)]
    pub impact_time_s: Option<f64>,
    /// The approach angle to the surface normal, degrees in `-180..=180`.
    #[serde(default)]
    pub approach_angle_deg: Option<f64>,
    /// The impact position along the link, m from the receiver (>= 0).
    #[serde(default)]
    pub position_m: Option<f64>,
    /// The approach speed, m/s (>= 0).
    #[serde(default)]
    pub speed_m_s: Option<f64>,
    /// A CSV file `time_s,distance_m` with the nearest obstacle's distance to the
    /// surface over time, relative to the dataset folder.
    #[serde(default)]
    pub track_file: Option<String>,
    /// Free text.
    #[serde(default)]
    pub notes: Option<String>,
}

/// The contents of `manifest.json`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Every recording of the dataset.
    pub recordings: Vec<RecordingMeta>,
}

/// One row of a track file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackPoint {
    /// Time from the start of the recording, s.
    pub time_s: f64,
    /// Distance of the nearest obstacle to the surface, m (>= 0).
    pub distance_m: f64,
}

fn meta_err(id: &str, field: &'static str, reason: impl Into<String>) -> HwError {
    HwError::InvalidMeta {
        id: id.to_string(),
        field,
        reason: reason.into(),
    }
}

fn check_rel_path(id: &str, field: &'static str, p: &str) -> Result<()> {
    if p.is_empty() {
        return Err(meta_err(id, field, "is empty"));
    }
    let path = Path::new(p);
    if !path
        .components()
        .all(|c| matches!(c, Component::Normal(_) | Component::CurDir))
    {
        return Err(meta_err(
            id,
            field,
            format!("`{p}` must be a relative path inside the dataset folder"),
        ));
    }
    Ok(())
}

fn check_opt(
    id: &str,
    field: &'static str,
    v: Option<f64>,
    ok: impl Fn(f64) -> bool,
    rule: &str,
) -> Result<()> {
    match v {
        Some(x) if !(x.is_finite() && ok(x)) => Err(meta_err(id, field, format!("{x} {rule}"))),
        _ => Ok(()),
    }
}

impl RecordingMeta {
    /// A recording with the required fields set and every optional one `None`
    /// (`file` is `ID.wav`).
    pub fn new(
        id: impl Into<String>,
        sample_rate: u32,
        carrier_hz: f64,
        scenario: impl Into<String>,
        day: u32,
        arm_motion: ArmMotion,
    ) -> Self {
        let id = id.into();
        RecordingMeta {
            file: format!("{id}.wav"),
            id,
            sample_rate,
            carrier_hz,
            scenario: scenario.into(),
            object: None,
            material: None,
            day,
            arm_motion,
            impact_time_s: None,
            approach_angle_deg: None,
            position_m: None,
            speed_m_s: None,
            track_file: None,
            notes: None,
        }
    }

    /// Whether the recording contains an approach (`impact_time_s` is set).
    pub fn is_positive(&self) -> bool {
        self.impact_time_s.is_some()
    }

    /// Checks the fields on their own (not against the files).
    ///
    /// # Errors
    /// [`HwError::InvalidMeta`] naming the recording and the first bad field.
    pub fn validate(&self) -> Result<()> {
        let id = self.id.as_str();
        if id.is_empty()
            || !id
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        {
            return Err(meta_err(
                id,
                "id",
                "must be non-empty and use only letters, digits, `-`, `_`, `.`",
            ));
        }
        check_rel_path(id, "file", &self.file)?;
        if let Some(t) = &self.track_file {
            check_rel_path(id, "track_file", t)?;
        }
        if self.sample_rate == 0 {
            return Err(meta_err(id, "sample_rate", "must be positive"));
        }
        let nyq = f64::from(self.sample_rate) / 2.0;
        if !(self.carrier_hz.is_finite() && self.carrier_hz > 0.0 && self.carrier_hz < nyq) {
            return Err(meta_err(
                id,
                "carrier_hz",
                format!("{} is not within (0, {nyq}) Hz", self.carrier_hz),
            ));
        }
        if self.scenario.is_empty() {
            return Err(meta_err(id, "scenario", "is empty"));
        }
        check_opt(
            id,
            "impact_time_s",
            self.impact_time_s,
            |x| x >= 0.0,
            "must be >= 0 s",
        )?;
        check_opt(
            id,
            "approach_angle_deg",
            self.approach_angle_deg,
            |x| (-180.0..=180.0).contains(&x),
            "must be within -180..=180 degrees",
        )?;
        check_opt(
            id,
            "position_m",
            self.position_m,
            |x| x >= 0.0,
            "must be >= 0 m",
        )?;
        check_opt(
            id,
            "speed_m_s",
            self.speed_m_s,
            |x| x >= 0.0,
            "must be >= 0 m/s",
        )?;
        Ok(())
    }
}

/// The distance of a track at time `t_s`, interpolated linearly between rows and held
/// constant before the first and after the last row. `None` for an empty track or a
/// non-finite `t_s`.
pub fn distance_at(track: &[TrackPoint], t_s: f64) -> Option<f64> {
    if !t_s.is_finite() {
        return None;
    }
    let first = track.first()?;
    let last = track.last()?;
    if t_s <= first.time_s {
        return Some(first.distance_m);
    }
    if t_s >= last.time_s {
        return Some(last.distance_m);
    }
    // first row with time > t_s; it exists and is not the first row
    let i = track.partition_point(|p| p.time_s <= t_s);
    let (a, b) = (track[i - 1], track[i]);
    let w = (t_s - a.time_s) / (b.time_s - a.time_s);
    Some(a.distance_m + w * (b.distance_m - a.distance_m))
}

/// Parses a track CSV (`time_s,distance_m` header; one row per line; `#` comment lines
/// and blank lines ignored; times strictly increasing; distances >= 0).
///
/// # Errors
/// [`HwError::Track`] naming the file and line; [`HwError::Io`] if it cannot be read.
pub fn read_track(path: impl AsRef<Path>) -> Result<Vec<TrackPoint>> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| HwError::io(path, e))?;
    parse_track(path, &text)
}

fn parse_track(path: &Path, text: &str) -> Result<Vec<TrackPoint>> {
    let terr = |line: usize, reason: String| HwError::Track {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    match lines.next() {
        Some((_, h)) if h.replace(' ', "") == TRACK_HEADER => {}
        Some((n, h)) => return Err(terr(n, format!("header `{h}`, expected `{TRACK_HEADER}`"))),
        None => return Err(terr(1, "empty file".into())),
    }
    let mut out: Vec<TrackPoint> = Vec::new();
    for (n, l) in lines {
        let mut fields = l.split(',').map(str::trim);
        let (Some(a), Some(b), None) = (fields.next(), fields.next(), fields.next()) else {
            return Err(terr(n, format!("`{l}`: expected two fields")));
        };
        let parse = |s: &str, what: &str| -> Result<f64> {
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(terr(n, format!("{what} `{s}` is not a finite number"))),
            }
        };
        let p = TrackPoint {
            time_s: parse(a, "time_s")?,
            distance_m: parse(b, "distance_m")?,
        };
        if p.time_s < 0.0 {
            return Err(terr(n, format!("time_s {} is negative", p.time_s)));
        }
        if p.distance_m < 0.0 {
            return Err(terr(n, format!("distance_m {} is negative", p.distance_m)));
        }
        if let Some(prev) = out.last() {
            if p.time_s <= prev.time_s {
                return Err(terr(
                    n,
                    format!(
                        "time_s {} does not increase (previous {})",
                        p.time_s, prev.time_s
                    ),
                ));
            }
        }
        out.push(p);
    }
    if out.is_empty() {
        return Err(terr(1, "no data rows".into()));
    }
    Ok(out)
}

/// A validated dataset folder.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    dir: PathBuf,
    manifest: Manifest,
    lengths: Vec<u64>,
}

impl Dataset {
    /// Opens and validates the dataset in `dir`: parses `manifest.json`, checks every
    /// recording's fields, that ids are unique, that each WAV exists, is mono and has
    /// the manifest's rate, that impact times lie inside the file and that track files
    /// parse.
    ///
    /// # Errors
    /// [`HwError::Io`] (missing manifest, WAV or track file, naming the path),
    /// [`HwError::Manifest`] (bad JSON, unknown field), [`HwError::InvalidMeta`],
    /// [`HwError::DuplicateId`], [`HwError::RateMismatch`], [`HwError::WavFormat`]
    /// (not mono), [`HwError::Wav`], [`HwError::Track`].
    pub fn open(dir: impl AsRef<Path>) -> Result<Dataset> {
        let dir = dir.as_ref().to_path_buf();
        let mpath = dir.join(MANIFEST_FILE);
        let text = std::fs::read_to_string(&mpath).map_err(|e| HwError::io(&mpath, e))?;
        let manifest: Manifest = serde_json::from_str(&text).map_err(|e| HwError::Manifest {
            path: mpath.clone(),
            source: e,
        })?;
        let mut seen = HashSet::new();
        let mut lengths = Vec::with_capacity(manifest.recordings.len());
        for meta in &manifest.recordings {
            meta.validate()?;
            if !seen.insert(meta.id.as_str()) {
                return Err(HwError::DuplicateId {
                    id: meta.id.clone(),
                });
            }
            let wav = dir.join(&meta.file);
            let reader = open_mono(&wav, None)?;
            let spec = reader.spec();
            if spec.sample_rate != meta.sample_rate {
                return Err(HwError::RateMismatch {
                    id: meta.id.clone(),
                    path: wav,
                    manifest_rate: meta.sample_rate,
                    file_rate: spec.sample_rate,
                });
            }
            let len = u64::from(reader.len());
            let duration = len as f64 / f64::from(spec.sample_rate);
            if let Some(t) = meta.impact_time_s {
                if t > duration {
                    return Err(meta_err(
                        &meta.id,
                        "impact_time_s",
                        format!("{t} s is after the end of the file ({duration} s)"),
                    ));
                }
            }
            if let Some(track) = &meta.track_file {
                read_track(dir.join(track))?;
            }
            lengths.push(len);
        }
        Ok(Dataset {
            dir,
            manifest,
            lengths,
        })
    }

    /// The dataset folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// All recordings, in manifest order.
    pub fn recordings(&self) -> &[RecordingMeta] {
        &self.manifest.recordings
    }

    /// The number of recordings.
    pub fn len(&self) -> usize {
        self.manifest.recordings.len()
    }

    /// Whether there are no recordings.
    pub fn is_empty(&self) -> bool {
        self.manifest.recordings.is_empty()
    }

    /// The recording with this id.
    pub fn get(&self, id: &str) -> Option<&RecordingMeta> {
        self.manifest.recordings.iter().find(|m| m.id == id)
    }

    /// The number of samples in a recording's WAV (`None` if `meta` is not in this
    /// dataset).
    pub fn sample_count(&self, meta: &RecordingMeta) -> Option<u64> {
        self.manifest
            .recordings
            .iter()
            .position(|m| m.id == meta.id)
            .map(|i| self.lengths[i])
    }

    /// The full path of a recording's WAV.
    pub fn wav_path(&self, meta: &RecordingMeta) -> PathBuf {
        self.dir.join(&meta.file)
    }

    /// Loads a recording's samples (`f32` in `[-1, 1)`).
    ///
    /// # Errors
    /// As [`read_mono`] (the file changed since [`Dataset::open`]).
    pub fn load_samples(&self, meta: &RecordingMeta) -> Result<Vec<f32>> {
        read_mono(self.wav_path(meta), Some(meta.sample_rate))
    }

    /// Opens a recording as a [`Recorder`](crate::Recorder) stream.
    ///
    /// # Errors
    /// As [`WavRecorder::open`].
    pub fn recorder(&self, meta: &RecordingMeta) -> Result<WavRecorder> {
        WavRecorder::open(self.wav_path(meta), Some(meta.sample_rate))
    }

    /// Loads a recording's obstacle track, `None` if it has none.
    ///
    /// # Errors
    /// As [`read_track`].
    pub fn load_track(&self, meta: &RecordingMeta) -> Result<Option<Vec<TrackPoint>>> {
        meta.track_file
            .as_ref()
            .map(|t| read_track(self.dir.join(t)))
            .transpose()
    }
}

/// Writes a dataset: WAVs (32-bit float), track CSVs and, in
/// [`finish`](DatasetWriter::finish), `manifest.json`.
///
/// A manifest already in the folder is replaced at `finish`, as are files of the same
/// names. Each WAV is written as `NAME.partial` and renamed when complete.
///
/// ```
/// use lsw_hw::{ArmMotion, DatasetWriter, RecordingMeta, TrackPoint};
/// # let dir = std::env::temp_dir().join("lsw-hw-doc-dataset");
/// let mut w = DatasetWriter::create(&dir)?;
/// let mut meta = RecordingMeta::new("approach-1", 96_000, 19_000.0, "lab-static", 1, ArmMotion::Still);
/// meta.impact_time_s = Some(0.5);
/// meta.object = Some("hand".into());
/// let track = [TrackPoint { time_s: 0.0, distance_m: 0.2 }, TrackPoint { time_s: 0.5, distance_m: 0.0 }];
/// w.add(meta, &vec![0.0; 96_000], Some(&track))?;
/// let ds = w.finish()?; // re-opened and validated
/// assert_eq!(ds.load_track(&ds.recordings()[0])?.unwrap(), track);
/// # Ok::<(), lsw_hw::HwError>(())
/// ```
#[derive(Debug)]
pub struct DatasetWriter {
    dir: PathBuf,
    manifest: Manifest,
    ids: HashSet<String>,
}

impl DatasetWriter {
    /// Prepares to write a dataset into `dir` (created if missing).
    ///
    /// # Errors
    /// [`HwError::Io`] if the folder cannot be created.
    pub fn create(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref().to_path_buf();
        std::fs::create_dir_all(&dir).map_err(|e| HwError::io(&dir, e))?;
        Ok(DatasetWriter {
            dir,
            manifest: Manifest::default(),
            ids: HashSet::new(),
        })
    }

    /// The recordings added so far.
    pub fn recordings(&self) -> &[RecordingMeta] {
        &self.manifest.recordings
    }

    /// Writes one recording: `samples` to `meta.file` and `track` (if any) to
    /// `meta.track_file` (set to `ID_track.csv` if `None`).
    ///
    /// # Errors
    /// [`RecordingMeta::validate`]'s; [`HwError::DuplicateId`];
    /// [`HwError::InvalidMeta`] if `impact_time_s` is after the end of `samples` or
    /// `meta.track_file` is set without a `track`; [`HwError::Track`] for an empty or
    /// non-increasing track or non-finite values; [`HwError::NonFinite`]; [`HwError::Io`].
    pub fn add(
        &mut self,
        mut meta: RecordingMeta,
        samples: &[f32],
        track: Option<&[TrackPoint]>,
    ) -> Result<()> {
        if track.is_some() && meta.track_file.is_none() {
            meta.track_file = Some(format!("{}_track.csv", meta.id));
        }
        meta.validate()?;
        if self.ids.contains(&meta.id) {
            return Err(HwError::DuplicateId { id: meta.id });
        }
        if meta.track_file.is_some() && track.is_none() {
            return Err(meta_err(
                &meta.id,
                "track_file",
                "is set but no track was given",
            ));
        }
        let duration = samples.len() as f64 / f64::from(meta.sample_rate);
        if let Some(t) = meta.impact_time_s {
            if t > duration {
                return Err(meta_err(
                    &meta.id,
                    "impact_time_s",
                    format!("{t} s is after the end of the samples ({duration} s)"),
                ));
            }
        }
        let track_text = match (&meta.track_file, track) {
            (Some(name), Some(points)) => {
                let path = self.dir.join(name);
                let text = format_track(points);
                // validate exactly what will be read back
                parse_track(&path, &text)?;
                Some((path, text))
            }
            _ => None,
        };
        let wav = self.dir.join(&meta.file);
        for p in std::iter::once(&wav).chain(track_text.as_ref().map(|t| &t.0)) {
            if let Some(parent) = p.parent() {
                std::fs::create_dir_all(parent).map_err(|e| HwError::io(parent, e))?;
            }
        }
        let mut sink = WavSink::create(&wav, meta.sample_rate)?;
        sink.write_samples(samples)?;
        sink.finish()?;
        if let Some((path, text)) = track_text {
            std::fs::write(&path, text).map_err(|e| HwError::io(&path, e))?;
        }
        self.ids.insert(meta.id.clone());
        self.manifest.recordings.push(meta);
        Ok(())
    }

    /// Writes `manifest.json` (via a temporary file and a rename), then opens and
    /// validates the dataset.
    ///
    /// # Errors
    /// [`HwError::Io`]; any error of [`Dataset::open`].
    pub fn finish(self) -> Result<Dataset> {
        let path = self.dir.join(MANIFEST_FILE);
        let tmp = self.dir.join(format!("{MANIFEST_FILE}.partial"));
        let text = serde_json::to_string_pretty(&self.manifest).map_err(|e| HwError::Manifest {
            path: path.clone(),
            source: e,
        })?;
        std::fs::write(&tmp, text + "\n").map_err(|e| HwError::io(&tmp, e))?;
        std::fs::rename(&tmp, &path).map_err(|e| HwError::io(&path, e))?;
        Dataset::open(&self.dir)
    }
}

/// Formats a track as CSV (shortest round-tripping decimal form).
fn format_track(points: &[TrackPoint]) -> String {
    let mut s = String::with_capacity(24 * (points.len() + 1));
    s.push_str(TRACK_HEADER);
    s.push('\n');
    for p in points {
        // writing to a String cannot fail
        let _ = writeln!(s, "{:?},{:?}", p.time_s, p.distance_m);
    }
    s
}
