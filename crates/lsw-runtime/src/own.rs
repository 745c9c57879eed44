//! The arm's own-link clearance beside the sound, for a model whose inputs include
//! own-link channels (`lsw_nn::Feature::OwnProximity` and the fringe pair): the
//! pipeline's second input, against self-detection.
//!
//! The arm's own wrist and hand form the same standing wave on the sensorised link as
//! an obstacle does; the robot knows where they are. An [`OwnClearance`] gives the
//! pipeline, for every input sample, the clearance (m) between the sensorised link
//! and the arm's own nearest other link: [`OwnTrack`] from a recorded joint-state
//! track (a dataset's `joints_file`) through the robot's [`SelfModel`],
//! [`LiveOwn`] from a live [`JointStateSource`].

use lsw_hw::{JointStateSource, JointTrack, SelfModel};

use crate::error::{Result, RuntimeError};

/// The own-link clearance on the recorder's sample clock.
pub trait OwnClearance: Send + std::fmt::Debug {
    /// Writes the clearance (m, finite, `>= 0`) at input samples `first`, `first + 1`,
    /// ... of the recorder's clock (sample 0 is the recording's first; `first` may be
    /// negative during the front end's warm-up) into `out`.
    ///
    /// # Errors
    /// Source-specific, as text: the pipeline stops the robot with a processing fault
    /// and ends the stream (no sound is scored without its clearance).
    fn fill(
        &mut self,
        first: i64,
        sample_rate: u32,
        out: &mut [f64],
    ) -> std::result::Result<(), String>;
}

impl<T: OwnClearance + ?Sized> OwnClearance for Box<T> {
    fn fill(
        &mut self,
        first: i64,
        sample_rate: u32,
        out: &mut [f64],
    ) -> std::result::Result<(), String> {
        T::fill(self, first, sample_rate, out)
    }
}

/// The clearance along a recorded joint-state track: computed through a
/// [`SelfModel`] at every row, linear between rows, held before the first row and
/// after the last.
#[derive(Debug, Clone, PartialEq)]
pub struct OwnTrack {
    times_s: Vec<f64>,
    clearance_m: Vec<f64>,
    /// Row at or before the last time asked for (the search starts there).
    cursor: usize,
}

impl OwnTrack {
    /// The clearance of `joints` through `model`.
    ///
    /// # Errors
    /// [`RuntimeError::InvalidParameter`] when the model takes another number of
    /// joints than the track has, or returns a negative or non-finite clearance.
    pub fn new(joints: &JointTrack, model: &dyn SelfModel) -> Result<Self> {
        let clearance_m = joints
            .clearances(model)
            .map_err(|e| RuntimeError::invalid("joints", joints.len() as f64, e.to_string()))?;
        Ok(OwnTrack {
            times_s: joints.times_s().to_vec(),
            clearance_m,
            cursor: 0,
        })
    }

    /// The rows' times, s.
    pub fn times_s(&self) -> &[f64] {
        &self.times_s
    }

    /// The clearance at each row, m.
    pub fn clearance_m(&self) -> &[f64] {
        &self.clearance_m
    }

    /// The clearance at `t_s` (linear between rows, held outside them).
    pub fn at(&mut self, t_s: f64) -> f64 {
        let (t, d) = (&self.times_s, &self.clearance_m);
        let last = t.len() - 1;
        if t_s <= t[0] {
            return d[0];
        }
        if t_s >= t[last] {
            return d[last];
        }
        // the row before t_s: walk on from the cursor (times asked for increase), or
        // search again for an earlier time
        if t[self.cursor.min(last)] > t_s {
            self.cursor = t.partition_point(|&x| x <= t_s).saturating_sub(1);
        }
        while self.cursor + 1 < last && t[self.cursor + 1] <= t_s {
            self.cursor += 1;
        }
        let i = self.cursor;
        let w = (t_s - t[i]) / (t[i + 1] - t[i]);
        d[i] + w * (d[i + 1] - d[i])
    }
}

impl OwnClearance for OwnTrack {
    fn fill(
        &mut self,
        first: i64,
        sample_rate: u32,
        out: &mut [f64],
    ) -> std::result::Result<(), String> {
        let fs = f64::from(sample_rate);
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.at((first + i as i64) as f64 / fs);
        }
        Ok(())
    }
}

/// The clearance of a live [`JointStateSource`] through a [`SelfModel`]: the joints
/// are read once per block and their clearance held over it (the joint state of a
/// robot controller changes slowly against a block of a few milliseconds).
pub struct LiveOwn<J, M> {
    joints: J,
    model: M,
    q: Vec<f64>,
}

impl<J, M> std::fmt::Debug for LiveOwn<J, M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveOwn")
            .field("joints", &self.q.len())
            .field("last_positions", &self.q)
            .finish_non_exhaustive()
    }
}

impl<J: JointStateSource, M: SelfModel> LiveOwn<J, M> {
    /// The clearance of `joints` through `model`.
    ///
    /// # Errors
    /// [`RuntimeError::InvalidParameter`] when the model takes another number of
    /// joints than the source reports.
    pub fn new(joints: J, model: M) -> Result<Self> {
        let n = joints.joint_count();
        if model.joint_count() != n {
            return Err(RuntimeError::invalid(
                "joints",
                n as f64,
                format!(
                    "the source reports {n} joints, the self model takes {}",
                    model.joint_count()
                ),
            ));
        }
        Ok(LiveOwn {
            joints,
            model,
            q: vec![0.0; n],
        })
    }
}

impl<J: JointStateSource + Send, M: SelfModel> OwnClearance for LiveOwn<J, M> {
    fn fill(
        &mut self,
        _first: i64,
        _sample_rate: u32,
        out: &mut [f64],
    ) -> std::result::Result<(), String> {
        self.joints
            .read_joints(&mut self.q)
            .map_err(|e| format!("joint state: {e}"))?;
        let d = self.model.clearance_m(&self.q);
        if !(d.is_finite() && d >= 0.0) {
            return Err(format!(
                "the self model's clearance {d} m is not finite and >= 0"
            ));
        }
        out.fill(d);
        Ok(())
    }
}
