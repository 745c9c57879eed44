//! The hardware traits: [`Exciter`], [`Recorder`], [`BlockSink`], [`StopSink`] and
//! [`JointStateSource`].
//!
//! Each trait is small, blocking and fallible, and names its error through
//! [`ErrorType`] so generic code can react to [`ErrorKind`](lsw_core::ErrorKind)s. Every
//! trait has a blanket implementation for `&mut T`, so a driver can take a device by
//! value or by mutable reference.
//!
//! Units: samples are `f32` in `[-1, 1)` (full scale of the converter), sample rates in
//! Hz, times as [`Duration`] since the start of the stream (or of the process, for
//! stop events), joint positions in radians.

use std::borrow::Cow;
use std::time::Duration;

use lsw_core::StreamTime;

use serde::{Deserialize, Serialize};

use crate::error::ErrorType;

/// A DAC that plays samples: the exciter that drives the transmitter piezo.
///
/// `write` blocks until the device has accepted all of `buf` (or, for a file, until it
/// is written). Consecutive calls form one continuous stream: a tone split over calls
/// stays phase-continuous as long as the samples are (see
/// [`ToneSource`](crate::ToneSource)).
pub trait Exciter: ErrorType {
    /// The rate at which samples are played, Hz.
    fn sample_rate(&self) -> u32;

    /// Plays `buf`, appended to everything written before.
    ///
    /// # Errors
    /// Device-specific; a non-finite sample is an
    /// [`InvalidInput`](lsw_core::ErrorKind::InvalidInput) error in the implementations of
    /// this crate, and nothing of `buf` is played then.
    fn write(&mut self, buf: &[f32]) -> Result<(), Self::Error>;
}

impl<T: Exciter + ?Sized> Exciter for &mut T {
    fn sample_rate(&self) -> u32 {
        T::sample_rate(self)
    }
    fn write(&mut self, buf: &[f32]) -> Result<(), Self::Error> {
        T::write(self, buf)
    }
}

/// What a [`Recorder::read`] delivered.
///
/// The recorder counts samples on its own clock from 0 at the start of the stream,
/// including samples it lost, so for consecutive blocks `a`, `b`:
/// `b.first_sample == a.first_sample + a.len as u64 + b.dropped` and
/// `b.sequence == a.sequence + 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct BlockInfo {
    /// The sample rate of the block, Hz.
    pub sample_rate: u32,
    /// The number of this block: 0 for the first successful read, then +1 per read
    /// (the end-of-stream marker included).
    pub sequence: u64,
    /// The index of `buf[0]` on the recorder's sample clock (dropped samples counted).
    pub first_sample: u64,
    /// How many samples of `buf` were filled (`buf[..len]`). 0 means end of stream.
    pub len: usize,
    /// When `buf[0]` was captured, since the start of the stream. For files and
    /// memory this is `first_sample / sample_rate`.
    pub timestamp: Duration,
    /// Samples lost between the previous block and this one (overrun or dropout).
    pub dropped: u64,
}

impl BlockInfo {
    /// Whether this block marks the end of the stream (`len == 0`).
    pub fn is_end(&self) -> bool {
        self.len == 0
    }

    /// The index on the sample clock one past the last sample of this block.
    pub fn end_sample(&self) -> u64 {
        self.first_sample + self.len as u64
    }

    /// The time of sample number `sample` on a stream clock of `sample_rate` Hz:
    /// [`StreamTime::duration`] (`sample / sample_rate`, truncated to whole
    /// nanoseconds), and zero for a zero rate.
    pub fn clock_time(sample: u64, sample_rate: u32) -> Duration {
        StreamTime::new(sample, sample_rate).duration()
    }

    /// The block's first sample on the stream clock.
    pub fn start(&self) -> StreamTime {
        StreamTime::new(self.first_sample, self.sample_rate)
    }
}

/// A source of blocks of samples: an ADC, a file, a simulator.
pub trait Recorder: ErrorType {
    /// The rate at which samples arrive, Hz.
    fn sample_rate(&self) -> u32;

    /// Fills `buf[..info.len]` with the next samples of the stream and describes them.
    ///
    /// Blocks until samples are available. It may deliver fewer than `buf.len()`
    /// samples (a device with a fixed period, the end of a file); `len == 0` (with a
    /// non-empty `buf`) means the stream has ended and every later call returns the
    /// same. Samples lost since the previous block are counted in
    /// [`BlockInfo::dropped`].
    ///
    /// # Errors
    /// Device-specific, classified by kind: [`Overrun`](lsw_core::ErrorKind::Overrun),
    /// [`Dropout`](lsw_core::ErrorKind::Dropout) and [`Timeout`](lsw_core::ErrorKind::Timeout)
    /// are retryable (call `read` again); [`Disconnected`](lsw_core::ErrorKind::Disconnected)
    /// is not.
    fn read(&mut self, buf: &mut [f32]) -> Result<BlockInfo, Self::Error>;
}

impl<T: Recorder + ?Sized> Recorder for &mut T {
    fn sample_rate(&self) -> u32 {
        T::sample_rate(self)
    }
    fn read(&mut self, buf: &mut [f32]) -> Result<BlockInfo, Self::Error> {
        T::read(self, buf)
    }
}

/// Where recorded blocks go: a WAV file, memory, a network link.
///
/// Unlike [`Exciter::write`], a block sink gets the [`BlockInfo`], so it can keep
/// the time axis intact across dropped samples (see [`GapPolicy`]).
pub trait BlockSink: ErrorType {
    /// Stores `samples`, described by `info` (`samples.len() == info.len`).
    ///
    /// # Errors
    /// Sink-specific; the implementations of this crate return a
    /// [`LengthMismatch`](crate::HwError::LengthMismatch) if `samples.len() != info.len`
    /// and a [`SampleRateMismatch`](crate::HwError::SampleRateMismatch) if
    /// `info.sample_rate` is not the sink's rate.
    fn write_block(&mut self, samples: &[f32], info: &BlockInfo) -> Result<(), Self::Error>;
}

impl<T: BlockSink + ?Sized> BlockSink for &mut T {
    fn write_block(&mut self, samples: &[f32], info: &BlockInfo) -> Result<(), Self::Error> {
        T::write_block(self, samples, info)
    }
}

/// What a [`BlockSink`] does with the samples a recorder lost
/// ([`BlockInfo::dropped`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GapPolicy {
    /// Write that many zeros before the block, so sample `i` of the file is sample `i`
    /// of the recorder's clock (the default: times in the file stay true).
    #[default]
    ZeroFill,
    /// Write only the samples received (the file is shorter than the stream).
    Skip,
}

/// Why the robot is asked to stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum StopKind {
    /// An obstacle is near the surface (the proximity detector fired).
    Obstacle,
    /// Something touches the surface.
    Contact,
    /// The sensing chain failed (recorder disconnected, too many timeouts): stop to be
    /// safe.
    Fault,
    /// A person asked for it.
    Manual,
    /// A heartbeat or watchdog expired.
    Watchdog,
}

impl std::fmt::Display for StopKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            StopKind::Obstacle => "obstacle",
            StopKind::Contact => "contact",
            StopKind::Fault => "fault",
            StopKind::Manual => "manual",
            StopKind::Watchdog => "watchdog",
        })
    }
}

/// Why a stop is requested: a kind plus a human-readable message.
///
/// `message` is a [`Cow`]: build reasons on the hot path from `&'static str` with
/// [`StopReason::new`] (no allocation); an owned message is possible where a detail
/// must be formatted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StopReason {
    /// The category.
    pub kind: StopKind,
    /// A description for logs and operators.
    pub message: Cow<'static, str>,
}

impl StopReason {
    /// A reason with a static message (no allocation; usable in `const`).
    pub const fn new(kind: StopKind, message: &'static str) -> Self {
        StopReason {
            kind,
            message: Cow::Borrowed(message),
        }
    }

    /// A reason with a formatted message (allocates).
    pub fn with_message(kind: StopKind, message: impl Into<String>) -> Self {
        StopReason {
            kind,
            message: Cow::Owned(message.into()),
        }
    }
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.kind, self.message)
    }
}

/// The robot's stop input: where the detector sends stop and resume requests.
///
/// Both calls must be cheap and must not block for long: they sit on the detection
/// path. `at` is the time of the decision on the caller's clock (usually the
/// [`BlockInfo::timestamp`] of the block that triggered it). Calling `stop` while
/// stopped, or `resume` while running, is allowed (use a
/// [`StopLatch`](crate::StopLatch) to forward only changes).
pub trait StopSink: ErrorType {
    /// Asks the robot to stop.
    ///
    /// # Errors
    /// Sink-specific (a broken link); a caller should treat any error as a reason to
    /// stop by other means.
    fn stop(&mut self, reason: &StopReason, at: Duration) -> Result<(), Self::Error>;

    /// Allows the robot to move again.
    ///
    /// # Errors
    /// Sink-specific.
    fn resume(&mut self, at: Duration) -> Result<(), Self::Error>;
}

impl<T: StopSink + ?Sized> StopSink for &mut T {
    fn stop(&mut self, reason: &StopReason, at: Duration) -> Result<(), Self::Error> {
        T::stop(self, reason, at)
    }
    fn resume(&mut self, at: Duration) -> Result<(), Self::Error> {
        T::resume(self, at)
    }
}

/// The robot's joint encoders.
pub trait JointStateSource: ErrorType {
    /// How many joints [`read_joints`](JointStateSource::read_joints) reports.
    fn joint_count(&self) -> usize;

    /// Writes the current joint positions (rad) into `out` and returns when they were
    /// measured (on the source's clock).
    ///
    /// # Errors
    /// Source-specific; the implementations of this crate return a
    /// [`LengthMismatch`](crate::HwError::LengthMismatch) if `out.len() !=
    /// joint_count()`.
    fn read_joints(&mut self, out: &mut [f64]) -> Result<Duration, Self::Error>;
}

impl<T: JointStateSource + ?Sized> JointStateSource for &mut T {
    fn joint_count(&self) -> usize {
        T::joint_count(self)
    }
    fn read_joints(&mut self, out: &mut [f64]) -> Result<Duration, Self::Error> {
        T::read_joints(self, out)
    }
}

/// The robot's own geometry as the sensorised link sees it: how close the arm's
/// other links (its wrist and hand, say) come to the link's surface at a joint
/// configuration. A robot stack has this in its collision model (the distance
/// queries of its URDF's collision bodies); the simulator implements it for its arm
/// (`lsw_sim::arm::SelfGeometry`).
///
/// It is how a consumer tells the arm's own links, which form the same standing wave
/// as an obstacle, from obstacles (self-detection): see
/// [`JointTrack::clearances`](crate::JointTrack::clearances).
pub trait SelfModel: Send + Sync {
    /// How many joint positions [`clearance_m`](SelfModel::clearance_m) takes.
    fn joint_count(&self) -> usize;

    /// The surface-to-surface distance, m (`>= 0`), from the sensorised link to the
    /// arm's own nearest other link at joint positions `q` (`q.len() ==
    /// joint_count()`; rad, or m for a prismatic joint).
    fn clearance_m(&self, q: &[f64]) -> f64;
}
