//! Joint-state sources: [`StaticJoints`] (fixed positions, real clock) and
//! [`JointReplay`] (a recorded table played back row by row).

use std::time::{Duration, Instant};

use crate::error::{ErrorType, HwError, Result};
use crate::traits::JointStateSource;

fn check_finite_positions(row: &[f64], index: usize) -> Result<()> {
    if let Some(j) = row.iter().position(|p| !p.is_finite()) {
        return Err(HwError::invalid(
            "positions",
            row[j],
            format!("joint {j} of row {index} is not finite"),
        ));
    }
    Ok(())
}

fn check_out(expected: usize, out: &[f64]) -> Result<()> {
    if out.len() != expected {
        return Err(HwError::LengthMismatch {
            name: "out",
            expected,
            got: out.len(),
        });
    }
    Ok(())
}

/// A [`JointStateSource`] for an arm that does not move (the `still` scenarios):
/// returns fixed positions, timestamped with the time since construction.
#[derive(Debug, Clone)]
pub struct StaticJoints {
    positions: Vec<f64>,
    start: Instant,
}

impl StaticJoints {
    /// Joints held at `positions` (rad).
    ///
    /// # Errors
    /// [`HwError::InvalidParameter`] if a position is not finite.
    pub fn new(positions: Vec<f64>) -> Result<Self> {
        check_finite_positions(&positions, 0)?;
        Ok(StaticJoints {
            positions,
            start: Instant::now(),
        })
    }
}

impl ErrorType for StaticJoints {
    type Error = HwError;
}

impl JointStateSource for StaticJoints {
    fn joint_count(&self) -> usize {
        self.positions.len()
    }

    fn read_joints(&mut self, out: &mut [f64]) -> Result<Duration> {
        check_out(self.positions.len(), out)?;
        out.copy_from_slice(&self.positions);
        Ok(self.start.elapsed())
    }
}

/// A [`JointStateSource`] that replays a recorded trajectory: each `read_joints`
/// returns the next row and its timestamp; after the last row it fails with
/// [`HwError::EndOfStream`] (kind `Disconnected`).
#[derive(Debug, Clone, PartialEq)]
pub struct JointReplay {
    times: Vec<Duration>,
    positions: Vec<f64>,
    joints: usize,
    next: usize,
}

impl JointReplay {
    /// A replay of `rows`: `(time, positions in rad)`, times non-decreasing, every
    /// row as long as the first.
    ///
    /// # Errors
    /// [`HwError::InvalidParameter`] for an empty table, rows of differing length,
    /// decreasing times or non-finite positions.
    pub fn new(rows: Vec<(Duration, Vec<f64>)>) -> Result<Self> {
        let joints = rows
            .first()
            .map(|r| r.1.len())
            .ok_or_else(|| HwError::invalid("rows", 0.0, "the table is empty"))?;
        let mut times = Vec::with_capacity(rows.len());
        let mut positions = Vec::with_capacity(rows.len() * joints);
        for (i, (t, row)) in rows.into_iter().enumerate() {
            if row.len() != joints {
                return Err(HwError::invalid(
                    "rows",
                    i as f64,
                    format!("row {i} has {} joints, the first row {joints}", row.len()),
                ));
            }
            if times.last().is_some_and(|&prev| t < prev) {
                return Err(HwError::invalid(
                    "rows",
                    i as f64,
                    format!("time of row {i} goes backwards"),
                ));
            }
            check_finite_positions(&row, i)?;
            times.push(t);
            positions.extend_from_slice(&row);
        }
        Ok(JointReplay {
            times,
            positions,
            joints,
            next: 0,
        })
    }

    /// A replay of rows already validated (by [`JointTrack`](crate::JointTrack)).
    pub(crate) fn from_parts(times: Vec<Duration>, positions: Vec<f64>, joints: usize) -> Self {
        JointReplay {
            times,
            positions,
            joints,
            next: 0,
        }
    }

    /// Rows not yet read.
    pub fn remaining(&self) -> usize {
        self.times.len() - self.next
    }

    /// Starts over from the first row.
    pub fn reset(&mut self) {
        self.next = 0;
    }
}

impl ErrorType for JointReplay {
    type Error = HwError;
}

impl JointStateSource for JointReplay {
    fn joint_count(&self) -> usize {
        self.joints
    }

    fn read_joints(&mut self, out: &mut [f64]) -> Result<Duration> {
        check_out(self.joints, out)?;
        let i = self.next;
        let t = *self.times.get(i).ok_or(HwError::EndOfStream {
            what: "joint replay",
        })?;
        out.copy_from_slice(&self.positions[i * self.joints..(i + 1) * self.joints]);
        self.next += 1;
        Ok(t)
    }
}
