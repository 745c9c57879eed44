//! See [`Error`]: its documentation is this module's.
use std::convert::Infallible;
use std::path::PathBuf;
use std::time::Duration;

use lsw_core::ErrorKind;
use lsw_core::ParamError;
use thiserror::Error as ThisError;

/// Errors: the generic [`Error`] trait with its [`ErrorKind`], and the concrete [`HwError`].
///
/// The design follows embedded-hal: every hardware trait names its error through
/// [`ErrorType`], and every error type implements [`Error`], whose [`Error::kind`] maps
/// the device-specific error onto a small, stable set of [`ErrorKind`]s. Generic code
/// (a watchdog, a recording loop) reacts to the kind only: [`ErrorKind::is_retryable`]
/// says whether calling the same method again can succeed.
///
/// # Messages and causes
///
/// Every message is complete on its own: a variant that wraps another error (an
/// I/O error, hound's, serde_json's) includes that error's text in its own message
/// and does **not** also return it from [`std::error::Error::source`], so a printer
/// that walks the `source()` chain (anyhow's `{:#}`, `eyre`) shows each cause once.
/// The wrapped error stays available as the variant's `cause` field.
///
/// An error of a hardware trait, classified by [`kind`](Error::kind).
pub trait Error: std::error::Error {
    /// The generic kind of this error.
    fn kind(&self) -> ErrorKind;

    /// Shorthand for `self.kind().is_retryable()`.
    fn is_retryable(&self) -> bool {
        self.kind().is_retryable()
    }
}

impl Error for Infallible {
    fn kind(&self) -> ErrorKind {
        match *self {}
    }
}

impl<E: Error + ?Sized> Error for &E {
    fn kind(&self) -> ErrorKind {
        (**self).kind()
    }
}

/// Names the error type of a hardware trait (as in embedded-hal).
pub trait ErrorType {
    /// The error every fallible method of the implementing trait returns.
    type Error: Error;
}

impl<T: ErrorType + ?Sized> ErrorType for &mut T {
    type Error = T::Error;
}

/// Everything that can go wrong in `lsw-hw`.
///
/// Every variant carries what is needed to act on it (paths, expected and actual
/// values). [`HwError::kind`] (from [`Error`]) classifies it.
#[derive(Debug, ThisError)]
#[non_exhaustive]
pub enum HwError {
    /// An operating-system I/O error on a file (a missing file has
    /// `cause.kind() == std::io::ErrorKind::NotFound`).
    ///
    /// The message includes the cause's, so `source()` is `None` (see the module
    /// docs).
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file or folder involved.
        path: PathBuf,
        /// The underlying error (its text is part of this error's message).
        cause: std::io::Error,
    },
    /// The WAV decoder or encoder failed (malformed header, truncated data).
    #[error("WAV file {}: {cause}", path.display())]
    Wav {
        /// The file involved.
        path: PathBuf,
        /// hound's error (its text is part of this error's message).
        cause: hound::Error,
    },
    /// The WAV header declares more data than the file holds: the file was cut short
    /// (or its header is corrupt). Nothing is read from such a file, so a truncated
    /// recording is never taken for a shorter valid one; a recording whose writer was
    /// killed can be fixed with [`repair`](crate::wav::repair).
    #[error(
        "WAV file {}: truncated or corrupt: the {chunk} declares {declared} {unit}, but the file holds {present}",
        path.display()
    )]
    WavTruncated {
        /// The file involved.
        path: PathBuf,
        /// What declares the length: `"data chunk"` (counted in samples) or
        /// `"RIFF header"` (counted in bytes).
        chunk: &'static str,
        /// What the header declares, in `unit`s.
        declared: u64,
        /// What the file really holds, in `unit`s.
        present: u64,
        /// `"samples"` or `"bytes"`.
        unit: &'static str,
    },
    /// The WAV file has another sample rate or channel count than required.
    #[error(
        "WAV file {}: expected {} channel(s) at {}, got {got_channels} channel(s) at {got_rate} Hz",
        path.display(),
        expected_channels,
        match expected_rate { Some(r) => format!("{r} Hz"), None => "any rate".to_string() }
    )]
    WavFormat {
        /// The file involved.
        path: PathBuf,
        /// The sample rate required, Hz (`None`: any).
        expected_rate: Option<u32>,
        /// The sample rate in the header, Hz.
        got_rate: u32,
        /// The channel count required (always 1 here).
        expected_channels: u16,
        /// The channel count in the header.
        got_channels: u16,
    },
    /// The WAV sample encoding is not supported (only 8/16/24/32-bit integer and
    /// 32-bit float are).
    #[error(
        "WAV file {}: unsupported sample format {bits}-bit {format}; expected 8, 16, 24 or 32-bit int or 32-bit float",
        path.display()
    )]
    WavSampleFormat {
        /// The file involved.
        path: PathBuf,
        /// Bits per sample in the header.
        bits: u16,
        /// `"int"`, `"float"`, or the name of another encoding (`"ADPCM"`,
        /// `"A-law"`, `"mu-law"`, `"non-PCM"`).
        format: &'static str,
    },
    /// A parameter is outside its valid range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// The parameter's name.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// The rule it breaks.
        reason: String,
    },
    /// A buffer has the wrong length.
    #[error("buffer `{name}` has length {got}, expected {expected}")]
    LengthMismatch {
        /// Which buffer.
        name: &'static str,
        /// The length required.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// A sample is NaN or infinite.
    #[error("non-finite sample {value} at index {index}{}", in_file(path.as_deref()))]
    NonFinite {
        /// Index of the first non-finite sample (in the block or file).
        index: usize,
        /// Its value.
        value: f32,
        /// The WAV file it was read from (`None` for a buffer in memory).
        path: Option<PathBuf>,
    },
    /// Samples were lost because the consumer was too slow (ring buffer full).
    #[error("overrun: {dropped} samples lost")]
    Overrun {
        /// How many samples were lost.
        dropped: u64,
    },
    /// The device skipped samples (driver xrun).
    #[error("dropout: {detail}")]
    Dropout {
        /// The backend's description.
        detail: String,
    },
    /// The device went away.
    #[error("device disconnected: {detail}")]
    Disconnected {
        /// The backend's description.
        detail: String,
    },
    /// No data arrived in time.
    #[error("timeout after {after:?}")]
    Timeout {
        /// How long was waited.
        after: Duration,
    },
    /// The device or backend cannot do what was asked.
    #[error("unsupported: {what}")]
    Unsupported {
        /// What was asked.
        what: String,
    },
    /// A dataset manifest cannot be parsed.
    #[error("manifest {}: {cause}", path.display())]
    Manifest {
        /// The manifest file.
        path: PathBuf,
        /// The JSON error, with line and column (its text is part of this error's
        /// message).
        cause: serde_json::Error,
    },
    /// A file, or a count in it, is larger than this crate accepts: a corrupt or
    /// hostile input, refused before anything is allocated from it.
    #[error("{}: {what} is {got}, more than the limit of {max}", path.display())]
    TooLarge {
        /// The file involved.
        path: PathBuf,
        /// What is too large (`"the file size in bytes"`, `"the number of recordings"`).
        what: &'static str,
        /// Its value.
        got: u64,
        /// The most accepted.
        max: u64,
    },
    /// A dataset holds two recordings with the same id.
    #[error("dataset: duplicate recording id `{id}`")]
    DuplicateId {
        /// The repeated id.
        id: String,
    },
    /// A recording's metadata is inconsistent with itself or its files.
    #[error("recording `{id}`: field `{field}`: {reason}")]
    InvalidMeta {
        /// The recording id.
        id: String,
        /// The offending field of [`RecordingMeta`](crate::dataset::RecordingMeta).
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// The sample rate in the manifest differs from the WAV header.
    #[error("recording `{id}`: manifest says {manifest_rate} Hz, WAV header of {} says {file_rate} Hz", path.display())]
    RateMismatch {
        /// The recording id.
        id: String,
        /// The WAV file.
        path: PathBuf,
        /// `sample_rate` in the manifest, Hz.
        manifest_rate: u32,
        /// The rate in the WAV header, Hz.
        file_rate: u32,
    },
    /// A track CSV file is malformed.
    #[error("track file {}: line {line}: {reason}", path.display())]
    Track {
        /// The CSV file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// Blocks or a stream carry another sample rate than the receiver expects.
    #[error("sample rate mismatch: expected {expected} Hz, got {got} Hz")]
    SampleRateMismatch {
        /// The receiver's rate, Hz.
        expected: u32,
        /// The rate given, Hz.
        got: u32,
    },
    /// A WAV file would exceed the 4 GiB RIFF limit.
    #[error("WAV file {}: {samples} samples exceed the RIFF limit of {max} samples", path.display())]
    WavTooLong {
        /// The file involved.
        path: PathBuf,
        /// The number of samples that would be in the file.
        samples: u64,
        /// The most samples a RIFF file of this format holds.
        max: u64,
    },
    /// A finite source (a replay) has nothing more to deliver.
    #[error("end of stream: {what}")]
    EndOfStream {
        /// Which source ended.
        what: &'static str,
    },
    /// The live-audio backend reported an error that fits no other variant.
    #[error("audio backend: {detail}")]
    Backend {
        /// The backend's description.
        detail: String,
    },
}

impl Error for HwError {
    fn kind(&self) -> ErrorKind {
        match self {
            HwError::Io { .. } => ErrorKind::Io,
            HwError::Wav { cause, .. } => match cause {
                hound::Error::IoError(_) => ErrorKind::Io,
                hound::Error::Unsupported => ErrorKind::Unsupported,
                _ => ErrorKind::InvalidInput,
            },
            HwError::WavFormat { .. } | HwError::WavSampleFormat { .. } => ErrorKind::Unsupported,
            HwError::InvalidParameter { .. }
            | HwError::LengthMismatch { .. }
            | HwError::NonFinite { .. }
            | HwError::WavTruncated { .. }
            | HwError::Manifest { .. }
            | HwError::TooLarge { .. }
            | HwError::DuplicateId { .. }
            | HwError::InvalidMeta { .. }
            | HwError::RateMismatch { .. }
            | HwError::Track { .. } => ErrorKind::InvalidInput,
            HwError::SampleRateMismatch { .. } | HwError::WavTooLong { .. } => {
                ErrorKind::Unsupported
            }
            HwError::EndOfStream { .. } => ErrorKind::Disconnected,
            HwError::Overrun { .. } => ErrorKind::Overrun,
            HwError::Dropout { .. } => ErrorKind::Dropout,
            HwError::Disconnected { .. } => ErrorKind::Disconnected,
            HwError::Timeout { .. } => ErrorKind::Timeout,
            HwError::Unsupported { .. } => ErrorKind::Unsupported,
            HwError::Backend { .. } => ErrorKind::Other,
        }
    }
}

impl From<ParamError> for HwError {
    fn from(e: ParamError) -> Self {
        match e {
            ParamError::InvalidParameter {
                name,
                value,
                reason,
            } => HwError::InvalidParameter {
                name,
                value,
                reason,
            },
            ParamError::LengthMismatch {
                name,
                expected,
                got,
            } => HwError::LengthMismatch {
                name,
                expected,
                got,
            },
            // the checks of this crate run on f32 samples in memory
            ParamError::NonFinite { index, value, .. } => HwError::NonFinite {
                index,
                value: value as f32,
                path: None,
            },
        }
    }
}

/// `Result` with [`HwError`].
pub type Result<T, E = HwError> = std::result::Result<T, E>;

impl HwError {
    /// Shorthand for [`HwError::InvalidParameter`].
    pub fn invalid(name: &'static str, value: f64, reason: impl Into<String>) -> Self {
        ParamError::invalid(name, value, reason).into()
    }

    /// Shorthand for [`HwError::Io`].
    pub fn io(path: impl Into<PathBuf>, cause: std::io::Error) -> Self {
        HwError::Io {
            path: path.into(),
            cause,
        }
    }

    /// Converts a hound error on `path`: I/O errors become [`HwError::Io`], the rest
    /// [`HwError::Wav`].
    pub fn wav(path: impl Into<PathBuf>, cause: hound::Error) -> Self {
        match cause {
            hound::Error::IoError(e) => HwError::Io {
                path: path.into(),
                cause: e,
            },
            other => HwError::Wav {
                path: path.into(),
                cause: other,
            },
        }
    }

    /// The generic kind (same as [`Error::kind`], callable without importing the trait).
    pub fn kind(&self) -> ErrorKind {
        <Self as Error>::kind(self)
    }

    /// Whether retrying the operation may succeed (see [`ErrorKind::is_retryable`]).
    pub fn is_retryable(&self) -> bool {
        self.kind().is_retryable()
    }
}

/// `" in FILE"` for a sample read from a file, nothing for a buffer.
fn in_file(path: Option<&std::path::Path>) -> String {
    path.map(|p| format!(" in {}", p.display()))
        .unwrap_or_default()
}
