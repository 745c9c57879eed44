//! Stop sinks: [`StopLog`] (records events in memory), [`StopFlag`] (a lock-free flag
//! another thread polls), [`LineStopSink`] (a line protocol over any writer: a pipe, a
//! serial port, a socket) and the [`StopLatch`] driver that forwards only changes.

use std::convert::Infallible;
use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crate::error::{ErrorType, HwError, Result};
use crate::traits::{StopReason, StopSink};

/// One event recorded by a [`StopLog`].
#[derive(Debug, Clone, PartialEq)]
pub enum StopEvent {
    /// A stop was requested.
    Stop {
        /// When, on the caller's clock.
        at: Duration,
        /// Why.
        reason: StopReason,
    },
    /// A resume was requested.
    Resume {
        /// When, on the caller's clock.
        at: Duration,
    },
}

impl StopEvent {
    /// The time of the event.
    pub fn at(&self) -> Duration {
        match self {
            StopEvent::Stop { at, .. } | StopEvent::Resume { at } => *at,
        }
    }
}

/// A [`StopSink`] that records every request with its time, in order.
///
/// Recording a reason clones it (no allocation for static messages); the event list
/// grows as needed (reserve with [`StopLog::with_capacity`] for real-time use).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StopLog {
    events: Vec<StopEvent>,
}

impl StopLog {
    /// An empty log.
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty log with room for `n` events.
    pub fn with_capacity(n: usize) -> Self {
        StopLog {
            events: Vec::with_capacity(n),
        }
    }

    /// The events, oldest first.
    pub fn events(&self) -> &[StopEvent] {
        &self.events
    }

    /// Whether the last event was a stop.
    pub fn is_stopped(&self) -> bool {
        matches!(self.events.last(), Some(StopEvent::Stop { .. }))
    }

    /// The stop events' times, oldest first.
    pub fn stop_times(&self) -> impl Iterator<Item = Duration> + '_ {
        self.events.iter().filter_map(|e| match e {
            StopEvent::Stop { at, .. } => Some(*at),
            StopEvent::Resume { .. } => None,
        })
    }

    /// Forgets all events.
    pub fn clear(&mut self) {
        self.events.clear();
    }
}

impl ErrorType for StopLog {
    type Error = Infallible;
}

impl StopSink for StopLog {
    fn stop(&mut self, reason: &StopReason, at: Duration) -> Result<(), Infallible> {
        self.events.push(StopEvent::Stop {
            at,
            reason: reason.clone(),
        });
        Ok(())
    }

    fn resume(&mut self, at: Duration) -> Result<(), Infallible> {
        self.events.push(StopEvent::Resume { at });
        Ok(())
    }
}

#[derive(Debug, Default)]
struct FlagState {
    stopped: AtomicBool,
    stops: AtomicU64,
    /// Time of the last change, ns.
    changed_ns: AtomicU64,
}

/// A [`StopSink`] that sets a shared flag: clones share the state, so a control loop
/// on another thread can poll [`StopFlag::is_stopped`]. Lock-free, no allocation.
///
/// ```
/// use std::time::Duration;
/// use lsw_hw::{StopFlag, StopKind, StopReason, StopSink};
/// let mut detector_side = StopFlag::new();
/// let robot_side = detector_side.clone();
/// const NEAR: StopReason = StopReason::new(StopKind::Obstacle, "obstacle within range");
/// detector_side.stop(&NEAR, Duration::from_millis(1500)).unwrap();
/// assert!(robot_side.is_stopped());
/// assert_eq!(robot_side.stop_count(), 1);
/// ```
#[derive(Debug, Clone, Default)]
pub struct StopFlag {
    state: Arc<FlagState>,
}

impl StopFlag {
    /// A flag in the running (not stopped) state.
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether the last request was a stop.
    pub fn is_stopped(&self) -> bool {
        self.state.stopped.load(Ordering::Acquire)
    }

    /// How many stop requests arrived.
    pub fn stop_count(&self) -> u64 {
        self.state.stops.load(Ordering::Acquire)
    }

    /// The time passed with the last request.
    pub fn last_change(&self) -> Duration {
        Duration::from_nanos(self.state.changed_ns.load(Ordering::Acquire))
    }
}

impl ErrorType for StopFlag {
    type Error = Infallible;
}

fn nanos(at: Duration) -> u64 {
    u64::try_from(at.as_nanos()).unwrap_or(u64::MAX)
}

impl StopSink for StopFlag {
    fn stop(&mut self, _reason: &StopReason, at: Duration) -> Result<(), Infallible> {
        self.state.changed_ns.store(nanos(at), Ordering::Release);
        self.state.stops.fetch_add(1, Ordering::AcqRel);
        self.state.stopped.store(true, Ordering::Release);
        Ok(())
    }

    fn resume(&mut self, at: Duration) -> Result<(), Infallible> {
        self.state.changed_ns.store(nanos(at), Ordering::Release);
        self.state.stopped.store(false, Ordering::Release);
        Ok(())
    }
}

/// A [`StopSink`] that writes one line per request to a writer and flushes it:
///
/// ```text
/// stop <kind> <at_s> <message>
/// resume <at_s>
/// ```
///
/// with `<at_s>` in seconds with 6 decimals and `<kind>` as in
/// [`StopKind`](crate::StopKind)'s `Display` (`obstacle`, `contact`, ...). Newlines in
/// the message are written as spaces. No allocation.
#[derive(Debug)]
pub struct LineStopSink<W: Write> {
    out: W,
}

impl<W: Write> LineStopSink<W> {
    /// A sink writing to `out`.
    pub fn new(out: W) -> Self {
        LineStopSink { out }
    }

    /// The writer back.
    pub fn into_inner(self) -> W {
        self.out
    }

    fn io(e: std::io::Error) -> HwError {
        HwError::io("<stop line>", e)
    }
}

impl<W: Write> ErrorType for LineStopSink<W> {
    type Error = HwError;
}

impl<W: Write> StopSink for LineStopSink<W> {
    fn stop(&mut self, reason: &StopReason, at: Duration) -> Result<()> {
        write!(self.out, "stop {} {:.6} ", reason.kind, at.as_secs_f64()).map_err(Self::io)?;
        for part in reason.message.split(['\n', '\r']).enumerate() {
            if part.0 > 0 {
                self.out.write_all(b" ").map_err(Self::io)?;
            }
            self.out.write_all(part.1.as_bytes()).map_err(Self::io)?;
        }
        self.out.write_all(b"\n").map_err(Self::io)?;
        self.out.flush().map_err(Self::io)
    }

    fn resume(&mut self, at: Duration) -> Result<()> {
        writeln!(self.out, "resume {:.6}", at.as_secs_f64()).map_err(Self::io)?;
        self.out.flush().map_err(Self::io)
    }
}

/// A driver over any [`StopSink`] that forwards only state changes: a stop while
/// stopped, or a resume while running, is swallowed. A detector can then call
/// [`StopLatch::stop`] on every block that is "near" without flooding the robot.
///
/// ```
/// use std::time::Duration;
/// use lsw_hw::{StopKind, StopLatch, StopLog, StopReason};
/// let mut latch = StopLatch::new(StopLog::new());
/// let r = StopReason::new(StopKind::Obstacle, "near");
/// for i in 0..5 {
///     latch.stop(&r, Duration::from_millis(100 * i)).unwrap();
/// }
/// latch.resume(Duration::from_secs(1)).unwrap();
/// assert_eq!(latch.inner().events().len(), 2); // one stop, one resume
/// ```
#[derive(Debug, Clone)]
pub struct StopLatch<S> {
    inner: S,
    stopped: bool,
}

impl<S: StopSink> StopLatch<S> {
    /// A latch in the running state over `inner`.
    pub fn new(inner: S) -> Self {
        StopLatch {
            inner,
            stopped: false,
        }
    }

    /// Whether the last forwarded request was a stop.
    pub fn is_stopped(&self) -> bool {
        self.stopped
    }

    /// Forwards a stop if running. Returns whether it was forwarded.
    ///
    /// # Errors
    /// The inner sink's; the latch then stays in its previous state, so the next call
    /// tries again.
    pub fn stop(&mut self, reason: &StopReason, at: Duration) -> Result<bool, S::Error> {
        if self.stopped {
            return Ok(false);
        }
        self.inner.stop(reason, at)?;
        self.stopped = true;
        Ok(true)
    }

    /// Forwards a resume if stopped. Returns whether it was forwarded.
    ///
    /// # Errors
    /// The inner sink's (the latch stays stopped).
    pub fn resume(&mut self, at: Duration) -> Result<bool, S::Error> {
        if !self.stopped {
            return Ok(false);
        }
        self.inner.resume(at)?;
        self.stopped = false;
        Ok(true)
    }

    /// The inner sink.
    pub fn inner(&self) -> &S {
        &self.inner
    }

    /// The inner sink, mutably.
    pub fn inner_mut(&mut self) -> &mut S {
        &mut self.inner
    }

    /// The inner sink back.
    pub fn into_inner(self) -> S {
        self.inner
    }
}
