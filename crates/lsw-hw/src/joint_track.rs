//! See [`JointTrack`]: its documentation is this module's.
use std::fmt::Write as _;
use std::path::Path;
use std::time::Duration;

use crate::dataset::{csv_lines, read_limited, track_error};
use crate::error::{HwError, Result};
use crate::joints::JointReplay;
use crate::traits::SelfModel;

/// The first field of a joint-state CSV's header; the others name the joints.
pub const JOINTS_TIME_FIELD: &str = "time_s";
/// The most joints a [`JointTrack`] holds (a humanoid's upper body; a 7-joint arm
/// needs 7).
pub const MAX_JOINTS: usize = 64;
/// The largest joint-state CSV [`read_joints`] reads, bytes (256 MiB: hours of a
/// 7-joint arm logged at 100 Hz).
pub const MAX_JOINTS_BYTES: u64 = 256 << 20;

/// The robot's joint positions over one recording, as its controller logged them: one
/// row per time, one position (rad, or m for a prismatic joint) per joint.
///
/// It is what a self-detection-aware consumer needs beside the sound: where the
/// arm's own links were, so that it can tell its own wrist folding towards the
/// sensorised link from an obstacle. On disk it is a CSV file named by a recording's
/// `joints_file` (see `docs/dataset-format.md`):
///
/// ```text
/// time_s,j1,j2,j3,j4,j5,j6,j7
/// 0.0,0.0,2.9,0.0,1.3,0.0,3.1,0.0
/// 0.01,0.0012,2.9,0.0,1.3004,0.0,3.1,0.0
/// ```
///
/// A valid track has 1 to [`MAX_JOINTS`] uniquely named joints (letters, digits,
/// `-`, `_`, `.`; not `time_s`), at least one row, finite times `>= 0` that strictly
/// increase, and finite positions.
///
/// ```
/// use lsw_hw::JointTrack;
/// let track = JointTrack::new(
///     vec!["shoulder".into(), "elbow".into()],
///     vec![0.0, 1.0],
///     vec![0.0, 1.0, 0.5, 3.0], // row 0: (0, 1), row 1: (0.5, 3)
/// )?;
/// let mut q = [0.0; 2];
/// track.positions_at(0.5, &mut q)?; // linear between the rows
/// assert_eq!(q, [0.25, 2.0]);
/// assert_eq!(JointTrack::parse(&track.to_csv())?, track); // exact round trip
/// # Ok::<(), lsw_hw::HwError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct JointTrack {
    names: Vec<String>,
    times_s: Vec<f64>,
    /// Row-major: row `i` is `positions[i * joints..(i + 1) * joints]`.
    positions: Vec<f64>,
}

/// The reason a joint name breaks the rules, if it does.
fn bad_name(name: &str) -> Option<&'static str> {
    if name.is_empty() {
        Some("is empty")
    } else if name == JOINTS_TIME_FIELD {
        Some("is the time column's name")
    } else if !name
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
    {
        Some("may use only letters, digits, `-`, `_`, `.`")
    } else {
        None
    }
}

/// Checks the joint names; the reason if they break a rule.
fn check_names(names: &[String]) -> std::result::Result<(), String> {
    if names.is_empty() {
        return Err("no joint".into());
    }
    if names.len() > MAX_JOINTS {
        return Err(format!(
            "{} joints, more than the {MAX_JOINTS} allowed",
            names.len()
        ));
    }
    for (j, n) in names.iter().enumerate() {
        if let Some(r) = bad_name(n) {
            return Err(format!("joint name `{n}` {r}"));
        }
        if names[..j].contains(n) {
            return Err(format!("joint name `{n}` appears twice"));
        }
    }
    Ok(())
}

/// Checks one row's time against the previous one and its positions; the reason if
/// it breaks a rule.
fn check_row(
    prev: Option<f64>,
    t: f64,
    q: &[f64],
    names: &[String],
) -> std::result::Result<(), String> {
    if !t.is_finite() {
        return Err(format!("time_s {t} is not a finite number"));
    }
    if t < 0.0 {
        return Err(format!("time_s {t} is negative"));
    }
    if let Some(p) = prev {
        if t <= p {
            return Err(format!("time_s {t} does not increase (previous {p})"));
        }
    }
    if let Some(j) = q.iter().position(|x| !x.is_finite()) {
        return Err(format!(
            "position of joint `{}` {} is not a finite number",
            names[j], q[j]
        ));
    }
    Ok(())
}

impl JointTrack {
    /// A track of the joints `names` at `times_s`, with `positions` row by row
    /// (`times_s.len() * names.len()` values: row `i` holds every joint's position at
    /// `times_s[i]`).
    ///
    /// # Errors
    /// [`HwError::InvalidParameter`] naming the first rule broken (see
    /// [`JointTrack`]), or [`HwError::LengthMismatch`] when `positions` does not hold
    /// one value per joint and row.
    pub fn new(names: Vec<String>, times_s: Vec<f64>, positions: Vec<f64>) -> Result<Self> {
        check_names(&names).map_err(|r| HwError::invalid("names", names.len() as f64, r))?;
        let expected = times_s.len().saturating_mul(names.len());
        if positions.len() != expected {
            return Err(HwError::LengthMismatch {
                name: "positions",
                expected,
                got: positions.len(),
            });
        }
        if times_s.is_empty() {
            return Err(HwError::invalid("times_s", 0.0, "no row"));
        }
        let n = names.len();
        for (i, (&t, q)) in times_s.iter().zip(positions.chunks_exact(n)).enumerate() {
            let prev = i.checked_sub(1).map(|p| times_s[p]);
            check_row(prev, t, q, &names)
                .map_err(|r| HwError::invalid("times_s", i as f64, format!("row {i}: {r}")))?;
        }
        Ok(JointTrack {
            names,
            times_s,
            positions,
        })
    }

    /// The joints' names, in column order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// How many joints each row holds.
    pub fn joint_count(&self) -> usize {
        self.names.len()
    }

    /// How many rows the track has (at least one).
    pub fn len(&self) -> usize {
        self.times_s.len()
    }

    /// Always `false`: a valid track has at least one row.
    pub fn is_empty(&self) -> bool {
        self.times_s.is_empty()
    }

    /// The rows' times, s from the start of the recording.
    pub fn times_s(&self) -> &[f64] {
        &self.times_s
    }

    /// Row `i`'s positions, `None` past the last row.
    pub fn row(&self, i: usize) -> Option<&[f64]> {
        let n = self.names.len();
        self.positions.get(i * n..(i + 1) * n)
    }

    /// The time of the last row, s.
    pub fn end_s(&self) -> f64 {
        self.times_s.last().copied().unwrap_or(0.0)
    }

    /// Writes every joint's position at `t_s` into `out`: linear between the two
    /// rows around `t_s`, the first row's before it and the last row's after it.
    ///
    /// # Errors
    /// [`HwError::LengthMismatch`] unless `out.len() == joint_count()`;
    /// [`HwError::InvalidParameter`] for a non-finite `t_s`.
    pub fn positions_at(&self, t_s: f64, out: &mut [f64]) -> Result<()> {
        let n = self.names.len();
        if out.len() != n {
            return Err(HwError::LengthMismatch {
                name: "out",
                expected: n,
                got: out.len(),
            });
        }
        if !t_s.is_finite() {
            return Err(HwError::invalid("t_s", t_s, "must be finite"));
        }
        let rows = self.times_s.len();
        // first row with a time > t_s
        let i = self.times_s.partition_point(|&t| t <= t_s);
        let (a, b, w) = if i == 0 {
            (0, 0, 0.0)
        } else if i >= rows {
            (rows - 1, rows - 1, 0.0)
        } else {
            let (ta, tb) = (self.times_s[i - 1], self.times_s[i]);
            (i - 1, i, (t_s - ta) / (tb - ta))
        };
        let (qa, qb) = (
            &self.positions[a * n..(a + 1) * n],
            &self.positions[b * n..],
        );
        for ((o, &x), &y) in out.iter_mut().zip(qa).zip(qb) {
            *o = x + w * (y - x);
        }
        Ok(())
    }

    /// The own-link clearance (m) at every row through `model` (see [`SelfModel`]).
    ///
    /// # Errors
    /// [`HwError::LengthMismatch`] when the model takes another number of joints than
    /// the track has; [`HwError::InvalidParameter`] when the model returns a
    /// clearance that is negative or not finite (naming the row).
    pub fn clearances(&self, model: &dyn SelfModel) -> Result<Vec<f64>> {
        let n = self.names.len();
        if model.joint_count() != n {
            return Err(HwError::LengthMismatch {
                name: "self model joints",
                expected: n,
                got: model.joint_count(),
            });
        }
        let mut out = Vec::with_capacity(self.times_s.len());
        for (i, q) in self.positions.chunks_exact(n).enumerate() {
            let d = model.clearance_m(q);
            if !(d.is_finite() && d >= 0.0) {
                return Err(HwError::invalid(
                    "clearance_m",
                    d,
                    format!("the self model's clearance at row {i} must be finite and >= 0"),
                ));
            }
            out.push(d);
        }
        Ok(out)
    }

    /// The track as a [`JointStateSource`](crate::JointStateSource) that returns one
    /// row per read, timestamped with the row's time.
    pub fn replay(&self) -> JointReplay {
        JointReplay::from_parts(
            self.times_s
                .iter()
                .map(|&t| Duration::from_secs_f64(t))
                .collect(),
            self.positions.clone(),
            self.names.len(),
        )
    }

    /// The track as CSV: the header `time_s,NAME,...`, then one row per line in the
    /// shortest decimal form that reads back to the same `f64`, so
    /// [`parse`](Self::parse) returns exactly this track.
    pub fn to_csv(&self) -> String {
        let n = self.names.len();
        let mut s = String::with_capacity(12 * (n + 1) * (self.times_s.len() + 1));
        s.push_str(JOINTS_TIME_FIELD);
        for name in &self.names {
            s.push(',');
            s.push_str(name);
        }
        s.push('\n');
        for (t, q) in self.times_s.iter().zip(self.positions.chunks_exact(n)) {
            // writing to a String cannot fail
            let _ = write!(s, "{t:?}");
            for x in q {
                let _ = write!(s, ",{x:?}");
            }
            s.push('\n');
        }
        s
    }

    /// Parses a joint-state CSV held in memory (as [`read_joints`] does a file; its
    /// errors name the file `<memory>`).
    ///
    /// # Errors
    /// As [`read_joints`].
    pub fn parse(text: &str) -> Result<Self> {
        parse_joints(Path::new("<memory>"), text)
    }
}

/// Reads a joint-state CSV file: a header `time_s,NAME,...` naming 1 to
/// [`MAX_JOINTS`] joints, then one row per line with a time and one position per
/// joint (`#` comment lines and blank lines are ignored). The rules are
/// [`JointTrack`]'s.
///
/// # Errors
/// [`HwError::Track`] naming the file, the line and what is wrong;
/// [`HwError::TooLarge`] for a file over [`MAX_JOINTS_BYTES`] (refused before it is
/// read); [`HwError::Io`] if it cannot be read (not UTF-8 among them).
pub fn read_joints(path: impl AsRef<Path>) -> Result<JointTrack> {
    let path = path.as_ref();
    let text = read_limited(path, MAX_JOINTS_BYTES)?;
    parse_joints(path, &text)
}

pub(crate) fn parse_joints(path: &Path, text: &str) -> Result<JointTrack> {
    let terr = |line: usize, reason: String| track_error(path, line, reason);
    let mut lines = csv_lines(text);
    let (hline, header) = lines.next().ok_or_else(|| terr(1, "empty file".into()))?;
    let mut fields = header.split(',').map(str::trim);
    if fields.next() != Some(JOINTS_TIME_FIELD) {
        return Err(terr(
            hline,
            format!("header `{header}` must start with `{JOINTS_TIME_FIELD}`"),
        ));
    }
    // bounded before anything is allocated from it
    let n = header.split(',').count() - 1;
    if n > MAX_JOINTS {
        return Err(terr(
            hline,
            format!("{n} joints, more than the {MAX_JOINTS} allowed"),
        ));
    }
    let names: Vec<String> = fields.map(str::to_string).collect();
    check_names(&names).map_err(|r| terr(hline, r))?;
    let mut times_s: Vec<f64> = Vec::new();
    let mut positions: Vec<f64> = Vec::new();
    let mut row = vec![0.0; n];
    for (line, l) in lines {
        let mut fields = l.split(',').map(str::trim);
        let parse = |s: Option<&str>, what: &str| -> Result<f64> {
            let s = s.ok_or_else(|| terr(line, format!("`{l}`: expected {} fields", n + 1)))?;
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(terr(line, format!("{what} `{s}` is not a finite number"))),
            }
        };
        let t = parse(fields.next(), JOINTS_TIME_FIELD)?;
        for (q, name) in row.iter_mut().zip(&names) {
            *q = parse(fields.next(), name)?;
        }
        if fields.next().is_some() {
            return Err(terr(line, format!("`{l}`: expected {} fields", n + 1)));
        }
        check_row(times_s.last().copied(), t, &row, &names).map_err(|r| terr(line, r))?;
        times_s.push(t);
        positions.extend_from_slice(&row);
    }
    if times_s.is_empty() {
        return Err(terr(hline, "no data rows".into()));
    }
    Ok(JointTrack {
        names,
        times_s,
        positions,
    })
}
