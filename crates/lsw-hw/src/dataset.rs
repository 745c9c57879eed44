//! See [`Dataset`]: its documentation is this module's.
use std::collections::HashSet;
use std::fmt::Write as _;
use std::fs::File;
use std::io::{Read, Write as _};
use std::path::{Component, Path, PathBuf};

use lsw_core::ArmMotion;
use serde::{Deserialize, Serialize};

use crate::error::{HwError, Result};
use crate::joint_track::{parse_joints, read_joints, JointTrack};
use crate::wav::{decode_into, open_mono, read_mono, WavInfo};
use crate::wav_stream::{WavRecorder, WavSink, WavSinkConfig};
use crate::Durability;

/// The manifest's file name inside a dataset folder.
pub const MANIFEST_FILE: &str = "manifest.json";
/// The header line of a track CSV file.
pub const TRACK_HEADER: &str = "time_s,distance_m";
/// The largest `manifest.json` [`Dataset::open`] reads, bytes (256 MiB: about a
/// million recordings).
pub const MAX_MANIFEST_BYTES: u64 = 256 << 20;
/// The most recordings a manifest may list.
pub const MAX_RECORDINGS: usize = 1_000_000;
/// The largest track CSV [`read_track`] reads, bytes (256 MiB: hours of a 1 kHz
/// motion-capture track).
pub const MAX_TRACK_BYTES: u64 = 256 << 20;
/// What [`Dataset::open`] says about a folder without a manifest.
const NO_MANIFEST: &str =
    "not found: the folder is not a dataset, or writing it was interrupted (the manifest is written last)";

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
    /// The recording day (session number, 1-based: 0 is refused), to split
    /// train/test by day.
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
    /// A CSV file `time_s,NAME,...` with the robot's joint positions over time (see
    /// [`JointTrack`]), relative to the dataset folder. Absent from the manifest when
    /// `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joints_file: Option<String>,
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
///
/// A valid track (what [`read_track`] returns and [`DatasetWriter::add`] accepts;
/// see [`validate_track`]) has at least one row, finite times `>= 0` that strictly
/// increase, and finite distances `>= 0`.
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
            joints_file: None,
            notes: None,
        }
    }

    /// Whether the recording contains an approach (`impact_time_s` is set).
    pub fn is_positive(&self) -> bool {
        self.impact_time_s.is_some()
    }

    /// Checks the fields on their own (not against the files): the id's characters,
    /// relative paths inside the folder, a positive rate, the carrier below Nyquist,
    /// a scenario name, a day `>= 1`, and the optional numbers' ranges.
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
        if let Some(j) = &self.joints_file {
            check_rel_path(id, "joints_file", j)?;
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
        if self.day == 0 {
            return Err(meta_err(id, "day", "is 0; days are 1-based"));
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
///
/// Never panics, whatever the slice holds: on a track that is not valid (see
/// [`TrackPoint`]: NaN or infinite values, times out of order) the result is some
/// distance of the track near `t_s`, or `None` where no finite one can be given.
pub fn distance_at(track: &[TrackPoint], t_s: f64) -> Option<f64> {
    if !t_s.is_finite() {
        return None;
    }
    let first = track.first()?;
    let last = track.last()?;
    let d = if t_s <= first.time_s {
        first.distance_m
    } else if t_s >= last.time_s {
        last.distance_m
    } else {
        // first row with time > t_s; on a valid track it exists and is not the first
        // row, but an unsorted or NaN-holding slice may give any index in 0..=len
        let i = track.partition_point(|p| p.time_s <= t_s);
        match (i.checked_sub(1).and_then(|j| track.get(j)), track.get(i)) {
            (Some(a), Some(b)) => {
                let span = b.time_s - a.time_s;
                if span > 0.0 {
                    let w = ((t_s - a.time_s) / span).clamp(0.0, 1.0);
                    a.distance_m + w * (b.distance_m - a.distance_m)
                } else {
                    a.distance_m
                }
            }
            (Some(p), None) | (None, Some(p)) => p.distance_m,
            (None, None) => return None,
        }
    };
    d.is_finite().then_some(d)
}

/// Checks one row against the previous one; the reason if it breaks a rule.
fn check_point(prev: Option<&TrackPoint>, p: &TrackPoint) -> std::result::Result<(), String> {
    if !p.time_s.is_finite() {
        return Err(format!("time_s {} is not a finite number", p.time_s));
    }
    if !p.distance_m.is_finite() {
        return Err(format!(
            "distance_m {} is not a finite number",
            p.distance_m
        ));
    }
    if p.time_s < 0.0 {
        return Err(format!("time_s {} is negative", p.time_s));
    }
    if p.distance_m < 0.0 {
        return Err(format!("distance_m {} is negative", p.distance_m));
    }
    if let Some(prev) = prev {
        if p.time_s <= prev.time_s {
            return Err(format!(
                "time_s {} does not increase (previous {})",
                p.time_s, prev.time_s
            ));
        }
    }
    Ok(())
}

/// Checks a track in memory by the rules [`read_track`] applies to a file (at least
/// one row; finite times `>= 0`, strictly increasing; finite distances `>= 0`).
///
/// # Errors
/// [`HwError::Track`] naming `track_file` (the file the track is, or will be, stored
/// in) and the line the first bad row has there (row `i` is line `i + 2`, after the
/// header).
pub fn validate_track(track_file: impl AsRef<Path>, points: &[TrackPoint]) -> Result<()> {
    let terr = |line: usize, reason: String| HwError::Track {
        path: track_file.as_ref().to_path_buf(),
        line,
        reason,
    };
    if points.is_empty() {
        return Err(terr(1, "no data rows".into()));
    }
    let mut prev = None;
    for (i, p) in points.iter().enumerate() {
        check_point(prev, p).map_err(|r| terr(i + 2, r))?;
        prev = Some(p);
    }
    Ok(())
}

/// Reads a whole small file as text, refusing one larger than `max` bytes before
/// reading it.
pub(crate) fn read_limited(path: &Path, max: u64) -> Result<String> {
    let io = |e| HwError::io(path, e);
    let file = File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    let too_large = |got| HwError::TooLarge {
        path: path.to_path_buf(),
        what: "the file size in bytes",
        got,
        max,
    };
    if len > max {
        return Err(too_large(len));
    }
    let mut text = String::new();
    // `take` bounds the read even if the file grows after the size check
    file.take(max + 1).read_to_string(&mut text).map_err(io)?;
    if text.len() as u64 > max {
        return Err(too_large(text.len() as u64));
    }
    Ok(text)
}

/// Parses a track CSV (`time_s,distance_m` header; one row per line; `#` comment lines
/// and blank lines ignored; finite times >= 0, strictly increasing; finite distances
/// >= 0).
///
/// # Errors
/// [`HwError::Track`] naming the file and line; [`HwError::TooLarge`] for a file over
/// [`MAX_TRACK_BYTES`] (refused before it is read); [`HwError::Io`] if it cannot be
/// read (not UTF-8 among them).
pub fn read_track(path: impl AsRef<Path>) -> Result<Vec<TrackPoint>> {
    let path = path.as_ref();
    let text = read_limited(path, MAX_TRACK_BYTES)?;
    parse_track(path, &text)
}

/// The lines of a track CSV that hold data, numbered from 1 and trimmed: blank lines
/// and `#` comments dropped.
pub(crate) fn csv_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
}

/// A [`HwError::Track`] at `line` of `path`.
pub(crate) fn track_error(path: &Path, line: usize, reason: String) -> HwError {
    HwError::Track {
        path: path.to_path_buf(),
        line,
        reason,
    }
}

fn parse_track(path: &Path, text: &str) -> Result<Vec<TrackPoint>> {
    let terr = |line: usize, reason: String| track_error(path, line, reason);
    let mut lines = csv_lines(text);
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
        check_point(out.last(), &p).map_err(|r| terr(n, r))?;
        out.push(p);
    }
    if out.is_empty() {
        return Err(terr(1, "no data rows".into()));
    }
    Ok(out)
}

/// The dataset format: a folder with `manifest.json` and one mono WAV per recording
/// (96 kHz in the paper's rig), plus optional obstacle tracks as CSV.
///
/// ```text
/// data/
///   manifest.json          {"recordings": [ {...RecordingMeta...}, ... ]}
///   approach_0001.wav      mono, any of 16/24/32-bit int or 32-bit float
///   approach_0001_track.csv  time_s,distance_m
/// ```
///
/// Paths in the manifest are relative to the folder. [`Dataset::open`] checks
/// everything up front (files present, WAV headers match the manifest and the files'
/// sizes, float samples finite, impact times and tracks inside the files, unique ids
/// and files, well-formed tracks), so later loads only fail on I/O.
/// [`DatasetWriter`] writes a dataset (the simulator uses it). The format is
/// documented for users in `docs/dataset-format.md`.
///
/// # The manifest is written last
///
/// A folder is a dataset exactly when it holds `manifest.json`, and a manifest is
/// only ever in place next to the complete set of files it names:
/// [`DatasetWriter`] removes an existing manifest (durably) before it writes the
/// first file into a folder, and writes the new one last, atomically (a temporary
/// sibling, `fsync`, rename, `fsync` of the folder). A write interrupted at any point
/// (killed, power lost) therefore leaves either the old complete dataset (nothing
/// was written yet) or a folder without a manifest, which [`Dataset::open`] refuses
/// with "not a dataset, or writing it was interrupted"; never WAVs of two writes
/// under one manifest.
///
/// # Limits
///
/// Inputs are refused before anything is allocated from them when they exceed
/// [`MAX_MANIFEST_BYTES`], [`MAX_RECORDINGS`] or [`MAX_TRACK_BYTES`]; WAV headers are
/// checked against the files' sizes (see [`crate::wav`]).
///
/// A validated dataset folder.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    dir: PathBuf,
    manifest: Manifest,
    lengths: Vec<u64>,
}

/// Samples decoded at a time when [`Dataset::open`] scans a float WAV.
const SCAN_BLOCK: usize = 16_384;

/// `p` with `.` components dropped (the manifest's paths are relative, without `..`).
fn lexical(p: &Path) -> PathBuf {
    p.components()
        .filter(|c| !matches!(c, Component::CurDir))
        .collect()
}

impl Dataset {
    /// Opens and validates the dataset in `dir`: reads `manifest.json` (refusing one
    /// over [`MAX_MANIFEST_BYTES`] or [`MAX_RECORDINGS`]), checks every recording's
    /// fields ([`RecordingMeta::validate`]: days are 1-based, ...), that ids are
    /// unique and no WAV is named by two recordings, and for each WAV that it exists,
    /// is mono with a supported encoding and the manifest's rate, declares no more
    /// data than the file holds ([`crate::wav`]), and holds no NaN or infinite
    /// sample; that impact times lie inside the file; and that track files parse and
    /// end no later than their WAV, give or take one track period or 0.1 s,
    /// whichever is larger (the period is the track's mean row spacing).
    ///
    /// # Cost
    /// Headers and file sizes are checked for every WAV (a few small reads each).
    /// Integer WAVs cannot hold non-finite samples and are not read further; **float
    /// WAVs are read in full**, once, sequentially through a fixed 64 KiB buffer, to
    /// find NaN and infinity: opening costs one pass over the float audio on disk
    /// (memory stays constant). Track files are read once.
    ///
    /// # Errors
    /// Each names the file (or the recording and field) and what is wrong:
    /// [`HwError::Io`] (a missing WAV or track file, naming the path; a folder
    /// without a manifest: `NotFound` on `manifest.json`, with a message that says
    /// it is not a dataset or its write was interrupted),
    /// [`HwError::TooLarge`] (manifest too large or too many recordings),
    /// [`HwError::Manifest`] (bad JSON, unknown field), [`HwError::InvalidMeta`]
    /// (a field, a WAV named twice, an impact or a track past the end of its WAV),
    /// [`HwError::DuplicateId`], [`HwError::RateMismatch`], [`HwError::WavFormat`]
    /// (not mono), [`HwError::WavSampleFormat`], [`HwError::WavTruncated`],
    /// [`HwError::WavTooLong`], [`HwError::NonFinite`] (with the WAV's path),
    /// [`HwError::Wav`], [`HwError::Track`].
    pub fn open(dir: impl AsRef<Path>) -> Result<Dataset> {
        let dir = dir.as_ref().to_path_buf();
        let mpath = dir.join(MANIFEST_FILE);
        let text = read_limited(&mpath, MAX_MANIFEST_BYTES).map_err(|e| match e {
            HwError::Io { path, cause } if cause.kind() == std::io::ErrorKind::NotFound => {
                HwError::Io {
                    path,
                    cause: std::io::Error::new(std::io::ErrorKind::NotFound, NO_MANIFEST),
                }
            }
            e => e,
        })?;
        let manifest: Manifest = serde_json::from_str(&text).map_err(|e| HwError::Manifest {
            path: mpath.clone(),
            cause: e,
        })?;
        drop(text);
        if manifest.recordings.len() > MAX_RECORDINGS {
            return Err(HwError::TooLarge {
                path: mpath,
                what: "the number of recordings",
                got: manifest.recordings.len() as u64,
                max: MAX_RECORDINGS as u64,
            });
        }
        let mut seen = HashSet::new();
        let mut files: std::collections::HashMap<PathBuf, &str> = std::collections::HashMap::new();
        let mut lengths = Vec::with_capacity(manifest.recordings.len());
        let mut scan = Vec::new();
        for meta in &manifest.recordings {
            meta.validate()?;
            if !seen.insert(meta.id.as_str()) {
                return Err(HwError::DuplicateId {
                    id: meta.id.clone(),
                });
            }
            let wav = dir.join(&meta.file);
            let (mut reader, info) = open_mono(&wav, None)?;
            let spec = info.spec;
            if spec.sample_rate != meta.sample_rate {
                return Err(HwError::RateMismatch {
                    id: meta.id.clone(),
                    path: wav,
                    manifest_rate: meta.sample_rate,
                    file_rate: spec.sample_rate,
                });
            }
            // the same file under two names (`a.wav`, `./a.wav`, a link) is one file
            let key = std::fs::canonicalize(&wav).unwrap_or_else(|_| lexical(&wav));
            if let Some(first) = files.insert(key, meta.id.as_str()) {
                return Err(meta_err(
                    &meta.id,
                    "file",
                    format!(
                        "`{}` is also the WAV of recording `{first}`: one file cannot hold two recordings",
                        wav.display()
                    ),
                ));
            }
            if spec.sample_format == hound::SampleFormat::Float {
                scan_finite(&wav, &mut reader, info, &mut scan)?;
            }
            let len = info.samples;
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
                let tpath = dir.join(track);
                let points = read_track(&tpath)?;
                let times: Vec<f64> = points.iter().map(|p| p.time_s).collect();
                check_fits(&meta.id, "track_file", &tpath, &times, &wav, duration)?;
            }
            if let Some(joints) = &meta.joints_file {
                let jpath = dir.join(joints);
                let track = read_joints(&jpath)?;
                check_fits(
                    &meta.id,
                    "joints_file",
                    &jpath,
                    track.times_s(),
                    &wav,
                    duration,
                )?;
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

    /// Loads a recording's joint-state track, `None` if it has none.
    ///
    /// # Errors
    /// As [`read_joints`].
    pub fn load_joints(&self, meta: &RecordingMeta) -> Result<Option<JointTrack>> {
        meta.joints_file
            .as_ref()
            .map(|j| read_joints(self.dir.join(j)))
            .transpose()
    }
}

/// Reads a float WAV to its end through `buf` (grown to at most [`SCAN_BLOCK`]),
/// failing on the first non-finite sample.
fn scan_finite<R: Read>(
    path: &Path,
    reader: &mut hound::WavReader<R>,
    info: WavInfo,
    buf: &mut Vec<f32>,
) -> Result<()> {
    let want = usize::try_from(info.samples)
        .unwrap_or(usize::MAX)
        .min(SCAN_BLOCK);
    if buf.len() < want {
        buf.resize(want, 0.0);
    }
    let mut done = 0u64;
    while done < info.samples {
        let n = decode_into(path, reader, buf, done)?;
        if n == 0 {
            return Err(HwError::WavTruncated {
                path: path.to_path_buf(),
                chunk: "data chunk",
                declared: info.samples,
                present: done,
                unit: "samples",
            });
        }
        done += n as u64;
    }
    Ok(())
}

/// Refuses a track (obstacle or joints: `field` names it, `times` are its rows'
/// times) that ends more than one track period (its mean row spacing) or 0.1 s,
/// whichever is larger, after the end of its WAV.
fn check_fits(
    id: &str,
    field: &'static str,
    file: &Path,
    times: &[f64],
    wav: &Path,
    duration_s: f64,
) -> Result<()> {
    let (Some(&first), Some(&last)) = (times.first(), times.last()) else {
        return Ok(());
    };
    let period = if times.len() > 1 {
        (last - first) / (times.len() - 1) as f64
    } else {
        0.0
    };
    let slack = period.max(0.1);
    if last > duration_s + slack {
        return Err(meta_err(
            id,
            field,
            format!(
                "track `{}` ends at {last} s, after the end of its WAV `{}` ({duration_s} s) by more than {slack} s (one track period or 0.1 s, whichever is larger)",
                file.display(),
                wav.display()
            ),
        ));
    }
    Ok(())
}

/// `fsync`s a folder, so that the renames and removals in it survive a power loss.
/// Unix only: elsewhere a folder cannot be opened for syncing and this does nothing.
///
/// # Errors
/// [`HwError::Io`] on Unix if the folder cannot be opened or synced.
fn sync_dir(dir: &Path) -> Result<()> {
    #[cfg(unix)]
    {
        let d = if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        };
        File::open(d)
            .and_then(|f| f.sync_all())
            .map_err(|e| HwError::io(d, e))?;
    }
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

/// Writes `bytes` to `path` atomically: to a temporary sibling `NAME.partial`, which
/// is synced to disk and then renamed over `path` (the folder is synced by the
/// caller).
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = crate::wav::partial_path(path);
    let mut f = File::create(&tmp).map_err(|e| HwError::io(&tmp, e))?;
    f.write_all(bytes)
        .and_then(|()| f.sync_all())
        .map_err(|e| HwError::io(&tmp, e))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(|e| HwError::io(path, e))
}

/// Writes a dataset: WAVs (32-bit float), track CSVs and, in
/// [`finish`](DatasetWriter::finish), `manifest.json`.
///
/// Interruption-safe: before the first file is
/// written into the folder, a manifest already there is removed (and the removal
/// synced to disk), so from then on the folder is no dataset until `finish` writes
/// the new manifest, last and atomically. A writer dropped (or a process killed)
/// before `finish` leaves a folder that [`Dataset::open`] refuses; one that never
/// wrote a file leaves the old dataset as it was. Files of the same names are
/// replaced; files the new manifest does not name are left alone. Each WAV is
/// written as `NAME.partial`, synced to disk and renamed when complete; each track
/// and extra file likewise through a temporary sibling. The cost of this is one
/// `fsync` per file written, and one per folder at `finish`.
///
/// ```
/// use lsw_core::ArmMotion;
/// use lsw_hw::{DatasetWriter, RecordingMeta, TrackPoint};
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
    /// Every file written so far, relative to `dir` (lexically normalised).
    files: HashSet<PathBuf>,
    /// Folders files were written into (synced at `finish`).
    dirs: HashSet<PathBuf>,
    /// Whether an old manifest has been removed (done before the first file).
    cleared: bool,
}

impl DatasetWriter {
    /// Prepares to write a dataset into `dir` (created if missing). Nothing in the
    /// folder is touched yet.
    ///
    /// # Errors
    /// [`HwError::Io`] if the folder cannot be created.
    pub fn create(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref().to_path_buf();
        std::fs::create_dir_all(&dir).map_err(|e| HwError::io(&dir, e))?;
        Ok(DatasetWriter {
            dirs: HashSet::from([dir.clone()]),
            dir,
            manifest: Manifest::default(),
            ids: HashSet::new(),
            files: HashSet::new(),
            cleared: false,
        })
    }

    /// The recordings added so far.
    pub fn recordings(&self) -> &[RecordingMeta] {
        &self.manifest.recordings
    }

    /// Removes the manifest of a dataset already in the folder, once, before the
    /// first file is written, and syncs the folder so the removal is durable.
    fn clear_old_manifest(&mut self) -> Result<()> {
        if self.cleared {
            return Ok(());
        }
        let path = self.dir.join(MANIFEST_FILE);
        match std::fs::remove_file(&path) {
            Ok(()) => sync_dir(&self.dir)?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(HwError::io(&path, e)),
        }
        self.cleared = true;
        Ok(())
    }

    /// Refuses `rel` (a path relative to the folder) as the name of a new file if
    /// this writer already wrote it, or it is the manifest or a name ending in the
    /// writers' temporary suffix `.partial`. Touches nothing.
    fn check_free(&self, id: &str, field: &'static str, rel: &str) -> Result<PathBuf> {
        let key = lexical(Path::new(rel));
        let reason = if key == Path::new(MANIFEST_FILE) {
            Some("is the manifest's name")
        } else if rel.ends_with(".partial") {
            Some("ends in `.partial`, the suffix of files being written")
        } else if self.files.contains(&key) {
            Some("is already a file of this dataset")
        } else {
            None
        };
        match reason {
            Some(r) => Err(meta_err(id, field, format!("`{rel}` {r}"))),
            None => Ok(key),
        }
    }

    /// Takes `key` (checked by [`check_free`](Self::check_free)) for a new file:
    /// removes an old manifest first (before the first file), creates the file's
    /// folder. Returns the full path.
    fn claim(&mut self, key: PathBuf) -> Result<PathBuf> {
        self.clear_old_manifest()?;
        let path = self.dir.join(&key);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|e| HwError::io(parent, e))?;
            self.dirs.insert(parent.to_path_buf());
        }
        self.files.insert(key);
        Ok(path)
    }

    /// Writes one recording: `samples` to `meta.file` and `track` (if any) to
    /// `meta.track_file` (set to `ID_track.csv` if `None`). The same as
    /// [`add_recording`](Self::add_recording) without a joint track.
    ///
    /// # Errors
    /// As [`add_recording`](Self::add_recording).
    pub fn add(
        &mut self,
        meta: RecordingMeta,
        samples: &[f32],
        track: Option<&[TrackPoint]>,
    ) -> Result<()> {
        self.add_recording(meta, samples, track, None)
    }

    /// Writes one recording: `samples` to `meta.file`, `track` (if any) to
    /// `meta.track_file` (set to `ID_track.csv` if `None`) and `joints` (if any) to
    /// `meta.joints_file` (set to `ID_joints.csv` if `None`).
    ///
    /// Everything is checked before anything is written: a refused recording leaves
    /// the folder as it was.
    ///
    /// # Errors
    /// [`RecordingMeta::validate`]'s; [`HwError::DuplicateId`];
    /// [`HwError::InvalidMeta`] if `impact_time_s` is after the end of `samples`,
    /// `meta.track_file` is set without a `track` or `meta.joints_file` without
    /// `joints`, a track ends after the samples (as [`Dataset::open`] checks), or
    /// `meta.file` / `meta.track_file` / `meta.joints_file` is a file this writer
    /// already wrote, another file of the same recording, `manifest.json`, or ends in
    /// `.partial` (the writers' temporary suffix); [`HwError::Track`]
    /// ([`validate_track`]'s) for an empty or non-increasing track or non-finite or
    /// negative values; [`HwError::NonFinite`]; [`HwError::Io`].
    pub fn add_recording(
        &mut self,
        mut meta: RecordingMeta,
        samples: &[f32],
        track: Option<&[TrackPoint]>,
        joints: Option<&JointTrack>,
    ) -> Result<()> {
        if track.is_some() && meta.track_file.is_none() {
            meta.track_file = Some(format!("{}_track.csv", meta.id));
        }
        if joints.is_some() && meta.joints_file.is_none() {
            meta.joints_file = Some(format!("{}_joints.csv", meta.id));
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
        if meta.joints_file.is_some() && joints.is_none() {
            return Err(meta_err(
                &meta.id,
                "joints_file",
                "is set but no joint track was given",
            ));
        }
        lsw_core::check_finite("samples", samples)?;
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
        let wav_path = self.dir.join(&meta.file);
        let wav_key = self.check_free(&meta.id, "file", &meta.file)?;
        let mut own = vec![wav_key.clone()];
        let track = match (&meta.track_file, track) {
            (Some(name), Some(points)) => {
                let path = self.dir.join(name);
                validate_track(&path, points)?;
                let times: Vec<f64> = points.iter().map(|p| p.time_s).collect();
                check_fits(&meta.id, "track_file", &path, &times, &wav_path, duration)?;
                let text = format_track(points);
                // validate exactly what will be read back
                parse_track(&path, &text)?;
                let key = self.check_own(&meta.id, "track_file", name, &own)?;
                own.push(key.clone());
                Some((key, text))
            }
            _ => None,
        };
        let joints = match (&meta.joints_file, joints) {
            (Some(name), Some(j)) => {
                let path = self.dir.join(name);
                check_fits(
                    &meta.id,
                    "joints_file",
                    &path,
                    j.times_s(),
                    &wav_path,
                    duration,
                )?;
                let text = j.to_csv();
                parse_joints(&path, &text)?;
                let key = self.check_own(&meta.id, "joints_file", name, &own)?;
                Some((key, text))
            }
            _ => None,
        };
        // everything is checked: from here on the folder is written to
        let wav = self.claim(wav_key)?;
        let mut texts = Vec::with_capacity(2);
        for (key, text) in track.into_iter().chain(joints) {
            texts.push((self.claim(key)?, text));
        }
        // synced at `finish`'s latest: one flush at the end of the file, no
        // intermediate header patches
        let cfg = WavSinkConfig {
            header_interval_s: 1e9,
            durability: Durability::PowerLoss,
            ..WavSinkConfig::default()
        };
        let mut sink = WavSink::with_config(&wav, meta.sample_rate, &cfg)?;
        sink.write_samples(samples)?;
        sink.finish()?;
        for (path, text) in texts {
            write_atomic(&path, text.as_bytes())?;
        }
        self.ids.insert(meta.id.clone());
        self.manifest.recordings.push(meta);
        Ok(())
    }

    /// [`check_free`](Self::check_free) for one more file of a recording, which may
    /// not also be one of the recording's files already named (`own`).
    fn check_own(
        &self,
        id: &str,
        field: &'static str,
        rel: &str,
        own: &[PathBuf],
    ) -> Result<PathBuf> {
        let key = self.check_free(id, field, rel)?;
        if own.contains(&key) {
            return Err(meta_err(
                id,
                field,
                format!("`{rel}` is also another file of the recording"),
            ));
        }
        Ok(key)
    }

    /// Writes an extra file into the dataset folder (the simulator's
    /// `simulation.json`, a README), atomically and before the manifest, so it is
    /// covered by the same guarantee as the recordings: it is only ever next to a
    /// manifest if that manifest's write completed. `name` is relative to the folder.
    ///
    /// # Errors
    /// [`HwError::Unsupported`] for a path outside the folder, `manifest.json`, a
    /// name ending in `.partial`, or a file this writer already wrote;
    /// [`HwError::Io`].
    pub fn add_file(&mut self, name: &str, contents: &[u8]) -> Result<()> {
        let refuse = |why: &str| HwError::Unsupported {
            what: format!("extra dataset file `{name}`: {why}"),
        };
        check_rel_path(name, "file", name)
            .map_err(|_| refuse("must be a relative path inside the dataset folder"))?;
        let key = self.check_free(name, "file", name).map_err(|e| match e {
            HwError::InvalidMeta { reason, .. } => refuse(&reason),
            e => e,
        })?;
        let path = self.claim(key)?;
        write_atomic(&path, contents)
    }

    /// Writes `manifest.json` (last, atomically: a temporary sibling, synced, renamed
    /// into place; the folders are synced before and after), then opens and
    /// validates the dataset.
    ///
    /// # Errors
    /// [`HwError::Io`]; any error of [`Dataset::open`].
    pub fn finish(self) -> Result<Dataset> {
        let path = self.dir.join(MANIFEST_FILE);
        let text = serde_json::to_string_pretty(&self.manifest).map_err(|e| HwError::Manifest {
            path: path.clone(),
            cause: e,
        })?;
        // the renames of every file into place are durable before the manifest
        for d in &self.dirs {
            sync_dir(d)?;
        }
        write_atomic(&path, (text + "\n").as_bytes())?;
        sync_dir(&self.dir)?;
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
