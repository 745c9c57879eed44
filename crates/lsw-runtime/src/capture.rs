//! The capture side: a thread that reads a recorder and hands its blocks to the
//! pipeline through a wait-free ring buffer (rtrb), so a slow or stalled device never
//! blocks the decision loop, and a slow decision loop never blocks the device.
//!
//! ```text
//! capture thread: Recorder::read ─► rtrb ring (samples + block infos) ─► RingRecorder::read
//!                                   (overrun: block counted, never hidden)   (time-out: a stall)
//! ```
//!
//! - **Overruns are counted, not hidden.** When the ring has no room for a block, the
//!   capture thread drops it whole and adds its samples to the `dropped` count of the
//!   next block it does deliver; the pipeline turns that into a `dropped-blocks` fault
//!   and zero-fills the gap, so its time base stays the recorder's.
//! - **Stalls are noticed on the wall clock.** [`RingRecorder::read`] waits at most
//!   [`CaptureConfig::read_timeout`] for a block and then fails with a retryable
//!   [`ErrorKind::Timeout`] error, which the pipeline reports as `fault:stall` while it
//!   keeps waiting: the robot is stopped within the time-out of the last block, even
//!   while the device delivers nothing.
//! - The ring, the capture buffer and the block queue are allocated once in
//!   [`spawn_capture`]; neither side allocates per block.
//!
//! [`Paced`] replays a file or a simulator at real time (for `aurasense run --realtime`
//! and tests of the real-time path).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::{JoinHandle, Thread};
use std::time::{Duration, Instant};

use lsw_hw::{BlockInfo, ErrorType, Recorder};

use lsw_core::ErrorKind;

use crate::error::{Result, RuntimeError};

/// Most blocks a capture ring holds.
pub const MAX_RING_BLOCKS: usize = 10_000;

/// How the capture thread and its ring are sized.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CaptureConfig {
    /// Samples per read of the source (default 960).
    pub block_len: usize,
    /// Blocks the ring holds before it overruns (default 100: 1 s at 960 samples and
    /// 96 kHz).
    pub ring_blocks: usize,
    /// Longest wait of [`RingRecorder::read`] for a block (default 40 ms, the
    /// watchdog's stall limit).
    pub read_timeout: Duration,
}

impl Default for CaptureConfig {
    fn default() -> Self {
        Self {
            block_len: crate::DEFAULT_BLOCK_LEN,
            ring_blocks: 100,
            read_timeout: Duration::from_millis(40),
        }
    }
}

/// An error of the capture side, classified like the hardware layer's.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct CaptureError {
    kind: ErrorKind,
    message: String,
}

impl CaptureError {
    fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        Self {
            kind,
            message: message.into(),
        }
    }
}

impl lsw_hw::Error for CaptureError {
    fn kind(&self) -> ErrorKind {
        self.kind
    }
}

/// Counters of the capture thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CaptureStats {
    /// Blocks handed to the ring.
    pub blocks: u64,
    /// Blocks dropped because the ring was full.
    pub overrun_blocks: u64,
    /// Samples of those blocks.
    pub overrun_samples: u64,
}

#[derive(Debug, Default)]
struct Shared {
    consumer: OnceLock<Thread>,
    stop: AtomicBool,
    done: AtomicBool,
    error: Mutex<Option<CaptureError>>,
    blocks: AtomicU64,
    overrun_blocks: AtomicU64,
    overrun_samples: AtomicU64,
    /// Samples lost after the last block delivered (reported once, at the end).
    lost_at_end: AtomicU64,
}

impl Shared {
    fn wake(&self) {
        if let Some(t) = self.consumer.get() {
            t.unpark();
        }
    }
}

/// The pipeline's side of a capture ring: a [`Recorder`] that pops the blocks the
/// capture thread pushed.
#[derive(Debug)]
pub struct RingRecorder {
    samples: rtrb::Consumer<f32>,
    infos: rtrb::Consumer<BlockInfo>,
    shared: Arc<Shared>,
    sample_rate: u32,
    block_len: usize,
    timeout: Duration,
    sequence: u64,
    ended: Option<u64>,
}

/// The capture thread's handle: stop it and collect its counters.
#[derive(Debug)]
pub struct CaptureThread {
    shared: Arc<Shared>,
    handle: Option<JoinHandle<()>>,
}

impl CaptureThread {
    /// The counters so far.
    pub fn stats(&self) -> CaptureStats {
        stats(&self.shared)
    }

    /// Asks the thread to stop after its current read, waits for it and returns the
    /// counters.
    pub fn stop(mut self) -> CaptureStats {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
        stats(&self.shared)
    }
}

impl Drop for CaptureThread {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn stats(s: &Shared) -> CaptureStats {
    CaptureStats {
        blocks: s.blocks.load(Ordering::SeqCst),
        overrun_blocks: s.overrun_blocks.load(Ordering::SeqCst),
        overrun_samples: s.overrun_samples.load(Ordering::SeqCst),
    }
}

/// Starts a thread that reads `recorder` in blocks of `config.block_len` and pushes
/// them into a ring of `config.ring_blocks` blocks; returns the pipeline's side and
/// the thread's handle.
///
/// # Errors
/// [`RuntimeError::InvalidParameter`] for a block outside `1..=MAX_BLOCK_LEN`, a ring
/// outside `2..=MAX_RING_BLOCKS` blocks, or a zero time-out; an I/O error when the
/// thread cannot be started.
pub fn spawn_capture<R>(
    recorder: R,
    config: &CaptureConfig,
) -> Result<(RingRecorder, CaptureThread)>
where
    R: Recorder + Send + 'static,
{
    if !(1..=crate::MAX_BLOCK_LEN).contains(&config.block_len) {
        return Err(RuntimeError::invalid(
            "block_len",
            config.block_len as f64,
            format!("must lie in 1..={}", crate::MAX_BLOCK_LEN),
        ));
    }
    if !(2..=MAX_RING_BLOCKS).contains(&config.ring_blocks) {
        return Err(RuntimeError::invalid(
            "ring_blocks",
            config.ring_blocks as f64,
            format!("must lie in 2..={MAX_RING_BLOCKS}"),
        ));
    }
    if config.read_timeout.is_zero() {
        return Err(RuntimeError::invalid(
            "read_timeout",
            0.0,
            "must be positive",
        ));
    }
    let sample_rate = recorder.sample_rate();
    let (sp, sc) = rtrb::RingBuffer::<f32>::new(config.ring_blocks * config.block_len);
    let (ip, ic) = rtrb::RingBuffer::<BlockInfo>::new(config.ring_blocks);
    let shared = Arc::new(Shared::default());
    let thread_shared = Arc::clone(&shared);
    let block_len = config.block_len;
    let handle = std::thread::Builder::new()
        .name("lsw-capture".into())
        .spawn(move || capture_loop(recorder, block_len, sp, ip, &thread_shared))
        .map_err(|e| RuntimeError::Io {
            path: "capture thread".into(),
            cause: e,
        })?;
    let rec = RingRecorder {
        samples: sc,
        infos: ic,
        shared: Arc::clone(&shared),
        sample_rate,
        block_len,
        timeout: config.read_timeout,
        sequence: 0,
        ended: None,
    };
    Ok((
        rec,
        CaptureThread {
            shared,
            handle: Some(handle),
        },
    ))
}

fn capture_loop<R: Recorder>(
    mut rec: R,
    block_len: usize,
    mut samples: rtrb::Producer<f32>,
    mut infos: rtrb::Producer<BlockInfo>,
    shared: &Shared,
) {
    let mut buf = vec![0.0f32; block_len];
    let mut pending_drop = 0u64;
    while !shared.stop.load(Ordering::SeqCst) {
        let info = match rec.read(&mut buf) {
            Ok(i) => i,
            Err(e) => {
                let kind = lsw_hw::Error::kind(&e);
                if kind.is_retryable() {
                    continue;
                }
                if let Ok(mut slot) = shared.error.lock() {
                    *slot = Some(CaptureError::new(kind, e.to_string()));
                }
                break;
            }
        };
        if info.is_end() {
            break;
        }
        let len = info.len.min(buf.len());
        let room = samples.slots() >= len && infos.slots() >= 1;
        if !room {
            // overrun: the pipeline is too slow; count the block, never hide it
            pending_drop += len as u64;
            shared.overrun_blocks.fetch_add(1, Ordering::SeqCst);
            shared
                .overrun_samples
                .fetch_add(len as u64, Ordering::SeqCst);
            continue;
        }
        let dropped = info.dropped + pending_drop;
        let out = BlockInfo {
            len,
            dropped,
            ..info
        };
        if samples.push_entire_slice(&buf[..len]).is_err() || infos.push(out).is_err() {
            pending_drop += len as u64;
            continue;
        }
        pending_drop = 0;
        shared.blocks.fetch_add(1, Ordering::SeqCst);
        shared.wake();
    }
    shared.lost_at_end.store(pending_drop, Ordering::SeqCst);
    shared.done.store(true, Ordering::SeqCst);
    shared.wake();
}

impl ErrorType for RingRecorder {
    type Error = CaptureError;
}

impl Recorder for RingRecorder {
    fn sample_rate(&self) -> u32 {
        self.sample_rate
    }

    /// Pops the next block; waits at most the time-out.
    ///
    /// # Errors
    /// [`ErrorKind::InvalidInput`] for a `buf` shorter than the capture block,
    /// [`ErrorKind::Timeout`] (retryable) when no block arrived in time,
    /// [`ErrorKind::Overrun`] (retryable, once) when blocks were lost after the last one
    /// delivered and the source has ended, the source's
    /// own error kind (not retryable) when the capture thread stopped on an error.
    fn read(&mut self, buf: &mut [f32]) -> std::result::Result<BlockInfo, CaptureError> {
        if buf.len() < self.block_len {
            return Err(CaptureError::new(
                ErrorKind::InvalidInput,
                format!(
                    "a read of {} samples from a capture ring of {}-sample blocks",
                    buf.len(),
                    self.block_len
                ),
            ));
        }
        if let Some(end) = self.ended {
            return Ok(self.end_info(end));
        }
        let _ = self.shared.consumer.set(std::thread::current());
        let deadline = Instant::now() + self.timeout;
        loop {
            if let Ok(info) = self.infos.pop() {
                let len = info.len;
                if self.samples.pop_entire_slice(&mut buf[..len]).is_err() {
                    return Err(CaptureError::new(
                        ErrorKind::Other,
                        "the capture ring lost its samples",
                    ));
                }
                let out = BlockInfo {
                    sequence: self.sequence,
                    ..info
                };
                self.sequence += 1;
                return Ok(out);
            }
            if self.shared.done.load(Ordering::SeqCst) && self.infos.is_empty() {
                if let Ok(mut slot) = self.shared.error.lock() {
                    if let Some(e) = slot.take() {
                        return Err(e);
                    }
                }
                let lost = self.shared.lost_at_end.swap(0, Ordering::SeqCst);
                if lost > 0 {
                    return Err(CaptureError::new(
                        ErrorKind::Overrun,
                        format!("the capture ring overran: {lost} samples lost at the end"),
                    ));
                }
                let end = self.sequence;
                self.ended = Some(end);
                return Ok(self.end_info(end));
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(CaptureError::new(
                    ErrorKind::Timeout,
                    format!(
                        "no block from the capture thread within {} ms",
                        self.timeout.as_millis()
                    ),
                ));
            }
            std::thread::park_timeout(deadline - now);
        }
    }
}

impl RingRecorder {
    fn end_info(&self, sequence: u64) -> BlockInfo {
        BlockInfo {
            sample_rate: self.sample_rate,
            sequence,
            ..BlockInfo::default()
        }
    }

    /// The capture thread's counters.
    pub fn stats(&self) -> CaptureStats {
        stats(&self.shared)
    }
}

/// A recorder replayed at real time: each block is delivered no earlier than its end
/// on the stream clock after the first read.
#[derive(Debug)]
pub struct Paced<R> {
    inner: R,
    start: Option<Instant>,
}

impl<R> Paced<R> {
    /// Paces `inner`.
    pub fn new(inner: R) -> Self {
        Self { inner, start: None }
    }
}

impl<R: Recorder> ErrorType for Paced<R> {
    type Error = R::Error;
}

impl<R: Recorder> Recorder for Paced<R> {
    fn sample_rate(&self) -> u32 {
        self.inner.sample_rate()
    }

    fn read(&mut self, buf: &mut [f32]) -> std::result::Result<BlockInfo, R::Error> {
        let start = *self.start.get_or_insert_with(Instant::now);
        let info = self.inner.read(buf)?;
        let due = BlockInfo::clock_time(info.end_sample(), info.sample_rate);
        if let Some(wait) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
        Ok(info)
    }
}
