//! # lsw-hw
//!
//! Hardware abstraction for AuraSense: the exciter (DAC), the recorder, the robot's
//! stop input and joint state, WAV files and the dataset format.
//!
//! - Traits: [`Exciter`], [`Recorder`] (with [`BlockInfo`]),
//!   [`BlockSink`], [`StopSink`], [`JointStateSource`]; small, blocking, fallible,
//!   with blanket `&mut T` impls, errors named by [`ErrorType`] and classified by
//!   [`ErrorKind`](lsw_core::ErrorKind) (see [`Error`] for retry semantics).
//! - Implementations: files ([`WavRecorder`], [`WavSink`], [`WavExciter`], all
//!   interruption-safe writers), memory ([`MemoryRecorder`], [`MemoryExciter`],
//!   [`MemorySink`]), stop sinks ([`StopLog`], [`StopFlag`], [`LineStopSink`]), joints
//!   ([`StaticJoints`], [`JointReplay`]) and, behind the off-by-default `live-audio`
//!   feature, a sound card through cpal (`live::LiveRecorder`).
//! - Generators ([`Generator`]): [`ToneSource`], [`ChirpSource`].
//! - Drivers: [`record`], [`play`], [`StopLatch`].
//! - Datasets ([`Dataset`], [`DatasetWriter`]): a folder with `manifest.json` and mono WAVs, validated
//!   in full when opened and written so that an interrupted write never opens; per
//!   recording, optional obstacle tracks ([`TrackPoint`]) and joint-state tracks
//!   ([`JointTrack`], replayed as a [`JointStateSource`] by [`JointTrack::replay`]).
//!
//! Samples are `f32` in `[-1, 1)` (converter full scale), rates in Hz, times as
//! [`std::time::Duration`] from the start of the stream.
//!
//! ```
//! use lsw_hw::{play, record, MemoryExciter, MemoryRecorder, MemorySink, GapPolicy,
//!              RecordOptions, ToneConfig, ToneSource};
//! // drive: 0.1 s of the 19 kHz carrier into a DAC
//! let mut dac = MemoryExciter::new(96_000)?;
//! play(&mut dac, ToneSource::new(&ToneConfig::default())?, 9_600, &mut [0.0; 960])?;
//! // receive: play it back as a recorder and copy it into a sink
//! let recorder = MemoryRecorder::new(dac.into_samples(), 96_000, 960)?;
//! let mut sink = MemorySink::new(96_000, GapPolicy::ZeroFill)?;
//! let stats = record(recorder, &mut sink, &mut [0.0; 960], &RecordOptions::default())?;
//! assert_eq!((stats.blocks, stats.samples), (10, 9_600));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod dataset;
mod driver;
mod error;
mod generator;
mod joint_track;
mod joints;
#[cfg(feature = "live-audio")]
pub mod live;
mod memory;
mod stop;
mod traits;
pub mod wav;
mod wav_stream;

pub use dataset::{
    distance_at, read_track, validate_track, Dataset, DatasetWriter, Manifest, RecordingMeta,
    TrackPoint, MANIFEST_FILE, MAX_MANIFEST_BYTES, MAX_RECORDINGS, MAX_TRACK_BYTES, TRACK_HEADER,
};
pub use driver::{play, read_to_end, record, DriverError, RecordEnd, RecordOptions, RecordStats};
pub use error::{Error, ErrorType, HwError, Result};
pub use generator::{
    ChirpConfig, ChirpSource, Generator, SweepEnd, SweepLaw, ToneConfig, ToneSource,
};
pub use joint_track::{read_joints, JointTrack, JOINTS_TIME_FIELD, MAX_JOINTS, MAX_JOINTS_BYTES};
pub use joints::{JointReplay, StaticJoints};
pub use memory::{Fault, MemoryExciter, MemoryRecorder, MemorySink};
pub use stop::{LineStopSink, StopEvent, StopFlag, StopLatch, StopLog};
pub use traits::{
    BlockInfo, BlockSink, Exciter, GapPolicy, JointStateSource, Recorder, SelfModel, StopKind,
    StopReason, StopSink,
};
pub use wav_stream::{Durability, WavExciter, WavRecorder, WavSink, WavSinkConfig};
