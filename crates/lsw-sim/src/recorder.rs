//! [`SimRecorder`]: the simulator behind the `lsw-hw` [`Recorder`] trait, so every
//! consumer of a recorder (the detector, the CLI's `run --source sim`) runs on
//! simulated data unchanged.

use std::time::Duration;

use lsw_hw::{BlockInfo, ErrorType, Recorder};

use lsw_core::ErrorKind;

use crate::error::{Result, SimError};
use crate::sim::Simulator;
use crate::spec::TrialSpec;
use crate::synth::Synth;

impl lsw_hw::Error for SimError {
    fn kind(&self) -> ErrorKind {
        match self {
            SimError::Hw(e) => lsw_hw::Error::kind(e),
            SimError::Io { .. } => ErrorKind::Io,
            _ => ErrorKind::InvalidInput,
        }
    }
}

/// Streams simulated recordings block by block, as a sound card would: one recording
/// ([`SimRecorder::new`]) or several back to back ([`SimRecorder::playlist`]).
///
/// Blocks are generated on demand (nothing is precomputed; nothing is allocated per
/// block, only when a playlist moves on to its next recording); the timestamps are
/// `first_sample / sample_rate`; nothing is ever dropped. After the last sample every
/// `read` returns `len == 0`.
///
/// ```
/// use lsw_hw::Recorder;
/// use lsw_sim::{scenario_trials, Scenario, ScenarioOptions, SimConfig, SimRecorder, Simulator};
///
/// let cfg = SimConfig::default();
/// let opt = ScenarioOptions { duration_s: Some(0.05), ..ScenarioOptions::default() };
/// let spec = scenario_trials(&cfg, Scenario::ArmNoise, 1, &opt)?.remove(0);
/// let mut rec = SimRecorder::new(&Simulator::new(cfg, 1)?, &spec)?;
/// let mut buf = [0.0_f32; 960];
/// let mut total = 0;
/// loop {
///     let info = rec.read(&mut buf)?;
///     if info.is_end() { break; }
///     total += info.len;
/// }
/// assert_eq!(total, 4_800);
/// # Ok::<(), lsw_sim::SimError>(())
/// ```
pub struct SimRecorder {
    sim: Simulator,
    queue: Vec<TrialSpec>,
    next: usize,
    synth: Synth,
    sample_rate: u32,
    sequence: u64,
    emitted: u64,
}

impl SimRecorder {
    /// A recorder that plays `spec` through `sim`.
    ///
    /// # Errors
    /// Any error of [`TrialSpec::validate`].
    pub fn new(sim: &Simulator, spec: &TrialSpec) -> Result<Self> {
        Self::playlist(sim, std::slice::from_ref(spec))
    }

    /// A recorder that plays `specs` one after another as one continuous stream (for
    /// a live-like source: a detector sees approaches, negatives and arm motion in
    /// sequence). Every spec is validated up front.
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] for an empty list; any error of
    /// [`TrialSpec::validate`].
    pub fn playlist(sim: &Simulator, specs: &[TrialSpec]) -> Result<Self> {
        let first = specs
            .first()
            .ok_or_else(|| SimError::invalid("specs", 0.0, "at least one recording"))?;
        for s in specs {
            s.validate(sim.config())?;
        }
        Ok(SimRecorder {
            sim: sim.clone(),
            queue: specs.to_vec(),
            next: 1,
            synth: sim.synth(first)?,
            sample_rate: sim.config().sample_rate,
            sequence: 0,
            emitted: 0,
        })
    }

    /// Samples still to come in the current recording.
    pub fn remaining(&self) -> u64 {
        self.synth.len() - self.synth.position()
    }

    /// Index (in the playlist) of the recording now playing.
    pub fn current(&self) -> usize {
        self.next - 1
    }
}

impl ErrorType for SimRecorder {
    type Error = SimError;
}

impl Recorder for SimRecorder {
    fn sample_rate(&self) -> u32 {
        self.sample_rate
    }

    fn read(&mut self, buf: &mut [f32]) -> Result<BlockInfo> {
        let first_sample = self.emitted;
        let mut len = self.synth.fill(buf);
        while len < buf.len() && self.next < self.queue.len() {
            self.synth = self.sim.synth(&self.queue[self.next])?;
            self.next += 1;
            len += self.synth.fill(&mut buf[len..]);
        }
        self.emitted += len as u64;
        let info = BlockInfo {
            sample_rate: self.sample_rate,
            sequence: self.sequence,
            first_sample,
            len,
            timestamp: Duration::from_secs_f64(first_sample as f64 / f64::from(self.sample_rate)),
            dropped: 0,
        };
        self.sequence += 1;
        Ok(info)
    }
}
