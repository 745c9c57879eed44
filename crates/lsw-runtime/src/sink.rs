//! Stop sinks for library users: a callback, a no-op, and JSON lines of events.
//!
//! The pipeline tells its [`StopSink`] the current state after every block (see
//! [`crate::pipeline`]); [`CallbackSink`] hands that to a closure, [`NullSink`] drops
//! it (offline scoring). [`JsonLines`] writes the pipeline's [`Event`]s (changes only)
//! as JSON lines, the format of `aurasense detect`.

use std::convert::Infallible;
use std::io::Write;
use std::time::Duration;

use lsw_hw::{ErrorType, StopReason, StopSink};

use crate::error::{Result, RuntimeError};
use crate::event::Event;

/// What a [`CallbackSink`] hears after every block.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopCommand<'a> {
    /// The robot must be stopped (or stay stopped).
    Stop {
        /// Why.
        reason: &'a StopReason,
        /// Stream time of the block's end.
        at: Duration,
    },
    /// The robot may move.
    Clear {
        /// Stream time of the block's end.
        at: Duration,
    },
}

/// A [`StopSink`] that calls a closure with the current state after every block
/// (level-triggered: compare with the previous call to act on changes only).
#[derive(Debug, Clone, Copy, Default)]
pub struct CallbackSink<F>(pub F);

impl<F> ErrorType for CallbackSink<F> {
    type Error = Infallible;
}

impl<F: FnMut(StopCommand<'_>)> StopSink for CallbackSink<F> {
    fn stop(&mut self, reason: &StopReason, at: Duration) -> Result<(), Infallible> {
        (self.0)(StopCommand::Stop { reason, at });
        Ok(())
    }

    fn resume(&mut self, at: Duration) -> Result<(), Infallible> {
        (self.0)(StopCommand::Clear { at });
        Ok(())
    }
}

/// A [`StopSink`] that ignores everything (offline scoring and evaluation).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NullSink;

impl ErrorType for NullSink {
    type Error = Infallible;
}

impl StopSink for NullSink {
    fn stop(&mut self, _reason: &StopReason, _at: Duration) -> Result<(), Infallible> {
        Ok(())
    }

    fn resume(&mut self, _at: Duration) -> Result<(), Infallible> {
        Ok(())
    }
}

/// Writes events as JSON lines (see [`Event::write_json_line`]), flushing after each
/// so a reader on a pipe sees a stop at once. The line buffer is reused.
#[derive(Debug)]
pub struct JsonLines<W> {
    out: W,
    line: String,
    written: u64,
}

impl<W: Write> JsonLines<W> {
    /// A writer to `out`.
    pub fn new(out: W) -> Self {
        Self {
            out,
            line: String::with_capacity(128),
            written: 0,
        }
    }

    /// Writes one event as a line and flushes.
    ///
    /// # Errors
    /// [`RuntimeError::Io`] when the writer fails.
    pub fn write(&mut self, event: &Event) -> Result<()> {
        event.write_json_line(&mut self.line);
        let res = self
            .out
            .write_all(self.line.as_bytes())
            .and_then(|()| self.out.flush());
        res.map_err(|cause| RuntimeError::Io {
            path: "<event stream>".into(),
            cause,
        })?;
        self.written += 1;
        Ok(())
    }

    /// Lines written.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// The writer back.
    pub fn into_inner(self) -> W {
        self.out
    }
}
