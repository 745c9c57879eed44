//! In-memory devices: [`MemoryRecorder`] plays a `Vec` back as a recorder stream,
//! [`MemoryExciter`] collects what would be played, [`MemorySink`] collects recorded
//! blocks.
//!
//! They are exact (no conversion, no clock): use them in tests and to feed recorded
//! or simulated signals through code written against the traits.

use std::time::Duration;

use crate::error::{ErrorType, HwError, Result};
use crate::traits::{BlockInfo, BlockSink, Exciter, GapPolicy, Recorder};
use crate::wav::check_rate;
use lsw_core::check_finite;
use lsw_core::ErrorKind;

/// A fault a [`MemoryRecorder`] injects at a given `read` call, to exercise error
/// handling in consumers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// Skip this many source samples: they are lost and reported in the
    /// [`BlockInfo::dropped`] of the next block delivered.
    Drop(u64),
    /// Return an error of this kind instead of a block (the source position does not
    /// move). [`ErrorKind::Disconnected`] is sticky: every later call fails too.
    /// Only `Overrun`, `Dropout`, `Timeout` and `Disconnected` are accepted.
    Fail(ErrorKind),
}

/// A [`Recorder`] that delivers a vector of samples in blocks of at most
/// `block_size`, like a device with a fixed period.
///
/// Timestamps are `first_sample / sample_rate`.
///
/// ```
/// use lsw_hw::{MemoryRecorder, Recorder};
/// let mut rec = MemoryRecorder::new(vec![0.5; 10], 96_000, 4)?;
/// let mut buf = [0.0f32; 8];
/// let a = rec.read(&mut buf)?; // at most one period
/// assert_eq!((a.len, a.first_sample), (4, 0));
/// let b = rec.read(&mut buf)?;
/// let c = rec.read(&mut buf)?;
/// assert_eq!((b.len, c.len, c.first_sample), (4, 2, 8));
/// assert!(rec.read(&mut buf)?.is_end());
/// # Ok::<(), lsw_hw::HwError>(())
/// ```
#[derive(Debug, Clone)]
pub struct MemoryRecorder {
    samples: Vec<f32>,
    sample_rate: u32,
    block_size: usize,
    pos: usize,
    sequence: u64,
    calls: u64,
    faults: Vec<(u64, Fault)>,
    pending_dropped: u64,
    disconnected: bool,
}

impl MemoryRecorder {
    /// A recorder that plays `samples` at `sample_rate` Hz in blocks of at most
    /// `block_size` samples.
    ///
    /// # Errors
    /// [`HwError::InvalidParameter`] for a zero rate or block size,
    /// [`HwError::NonFinite`] if a sample is NaN or infinite.
    pub fn new(samples: Vec<f32>, sample_rate: u32, block_size: usize) -> Result<Self> {
        check_rate(sample_rate)?;
        if block_size == 0 {
            return Err(HwError::invalid("block_size", 0.0, "must be at least 1"));
        }
        check_finite("samples", &samples)?;
        Ok(MemoryRecorder {
            samples,
            sample_rate,
            block_size,
            pos: 0,
            sequence: 0,
            calls: 0,
            faults: Vec::new(),
            pending_dropped: 0,
            disconnected: false,
        })
    }

    /// Injects `fault` at the `call`-th call of `read` (0-based, failed calls
    /// counted). Several faults may target the same call; they apply in order.
    ///
    /// # Errors
    /// [`HwError::InvalidParameter`] for a [`Fault::Fail`] of a kind other than
    /// `Overrun`, `Dropout`, `Timeout`, `Disconnected`.
    pub fn with_fault(mut self, call: u64, fault: Fault) -> Result<Self> {
        if let Fault::Fail(kind) = fault {
            if !matches!(
                kind,
                ErrorKind::Overrun
                    | ErrorKind::Dropout
                    | ErrorKind::Timeout
                    | ErrorKind::Disconnected
            ) {
                return Err(HwError::invalid(
                    "fault",
                    call as f64,
                    format!("cannot inject a `{kind}` error"),
                ));
            }
        }
        self.faults.push((call, fault));
        Ok(self)
    }

    /// How many samples are left to deliver.
    pub fn remaining(&self) -> usize {
        self.samples.len() - self.pos
    }

    /// Starts over from the first sample (faults are re-armed).
    pub fn reset(&mut self) {
        self.pos = 0;
        self.sequence = 0;
        self.calls = 0;
        self.pending_dropped = 0;
        self.disconnected = false;
    }
}

impl ErrorType for MemoryRecorder {
    type Error = HwError;
}

impl Recorder for MemoryRecorder {
    fn sample_rate(&self) -> u32 {
        self.sample_rate
    }

    fn read(&mut self, buf: &mut [f32]) -> Result<BlockInfo> {
        let call = self.calls;
        self.calls += 1;
        if self.disconnected {
            return Err(HwError::Disconnected {
                detail: "memory recorder: injected disconnect".into(),
            });
        }
        for &(at, fault) in &self.faults {
            if at != call {
                continue;
            }
            match fault {
                Fault::Drop(n) => {
                    let n = usize::try_from(n)
                        .unwrap_or(usize::MAX)
                        .min(self.remaining());
                    self.pos += n;
                    self.pending_dropped += n as u64;
                }
                Fault::Fail(kind) => {
                    // a failed call delivers nothing; losses so far show in the next
                    // block's `dropped`
                    return Err(match kind {
                        ErrorKind::Overrun => HwError::Overrun { dropped: 0 },
                        ErrorKind::Dropout => HwError::Dropout {
                            detail: "memory recorder: injected dropout".into(),
                        },
                        ErrorKind::Timeout => HwError::Timeout {
                            after: Duration::ZERO,
                        },
                        _ => {
                            self.disconnected = true;
                            HwError::Disconnected {
                                detail: "memory recorder: injected disconnect".into(),
                            }
                        }
                    });
                }
            }
        }
        let dropped = std::mem::take(&mut self.pending_dropped);
        let first_sample = self.pos as u64;
        let len = buf.len().min(self.block_size).min(self.remaining());
        buf[..len].copy_from_slice(&self.samples[self.pos..self.pos + len]);
        self.pos += len;
        let info = BlockInfo {
            sample_rate: self.sample_rate,
            sequence: self.sequence,
            first_sample,
            len,
            timestamp: BlockInfo::clock_time(first_sample, self.sample_rate),
            dropped,
        };
        self.sequence += 1;
        Ok(info)
    }
}

/// An [`Exciter`] that appends everything written to a vector.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MemoryExciter {
    samples: Vec<f32>,
    sample_rate: u32,
}

impl MemoryExciter {
    /// An empty exciter at `sample_rate` Hz.
    ///
    /// # Errors
    /// [`HwError::InvalidParameter`] for a zero rate.
    pub fn new(sample_rate: u32) -> Result<Self> {
        check_rate(sample_rate)?;
        Ok(MemoryExciter {
            samples: Vec::new(),
            sample_rate,
        })
    }

    /// Everything written so far.
    pub fn samples(&self) -> &[f32] {
        &self.samples
    }

    /// Consumes the exciter, returning everything written.
    pub fn into_samples(self) -> Vec<f32> {
        self.samples
    }

    /// Forgets everything written.
    pub fn clear(&mut self) {
        self.samples.clear();
    }
}

impl ErrorType for MemoryExciter {
    type Error = HwError;
}

impl Exciter for MemoryExciter {
    fn sample_rate(&self) -> u32 {
        self.sample_rate
    }

    /// Appends `buf` (allocates as the vector grows).
    fn write(&mut self, buf: &[f32]) -> Result<()> {
        check_finite("buf", buf)?;
        self.samples.extend_from_slice(buf);
        Ok(())
    }
}

/// A [`BlockSink`] that collects samples and block descriptions in memory.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MemorySink {
    samples: Vec<f32>,
    blocks: Vec<BlockInfo>,
    sample_rate: u32,
    gap_policy: GapPolicy,
    dropped: u64,
}

impl MemorySink {
    /// An empty sink for blocks at `sample_rate` Hz, handling lost samples per
    /// `gap_policy`.
    ///
    /// # Errors
    /// [`HwError::InvalidParameter`] for a zero rate.
    pub fn new(sample_rate: u32, gap_policy: GapPolicy) -> Result<Self> {
        check_rate(sample_rate)?;
        Ok(MemorySink {
            samples: Vec::new(),
            blocks: Vec::new(),
            sample_rate,
            gap_policy,
            dropped: 0,
        })
    }

    /// The samples stored (zeros in the gaps under [`GapPolicy::ZeroFill`]).
    pub fn samples(&self) -> &[f32] {
        &self.samples
    }

    /// The descriptions of the blocks received, in order.
    pub fn blocks(&self) -> &[BlockInfo] {
        &self.blocks
    }

    /// The total of [`BlockInfo::dropped`] over the blocks received.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Consumes the sink, returning the samples.
    pub fn into_samples(self) -> Vec<f32> {
        self.samples
    }
}

impl ErrorType for MemorySink {
    type Error = HwError;
}

impl BlockSink for MemorySink {
    fn write_block(&mut self, samples: &[f32], info: &BlockInfo) -> Result<()> {
        check_block(self.sample_rate, samples, info)?;
        check_finite("samples", samples)?;
        if self.gap_policy == GapPolicy::ZeroFill {
            let gap = usize::try_from(info.dropped).map_err(|_| {
                HwError::invalid("dropped", info.dropped as f64, "gap too large for memory")
            })?;
            self.samples.resize(self.samples.len() + gap, 0.0);
        }
        self.samples.extend_from_slice(samples);
        self.blocks.push(*info);
        self.dropped += info.dropped;
        Ok(())
    }
}

/// Checks a block against a sink: rate and length.
pub(crate) fn check_block(sample_rate: u32, samples: &[f32], info: &BlockInfo) -> Result<()> {
    if info.sample_rate != sample_rate {
        return Err(HwError::SampleRateMismatch {
            expected: sample_rate,
            got: info.sample_rate,
        });
    }
    if samples.len() != info.len {
        return Err(HwError::LengthMismatch {
            name: "samples",
            expected: info.len,
            got: samples.len(),
        });
    }
    Ok(())
}
