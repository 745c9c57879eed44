//! Fault injection: wrap any [`Recorder`] (the simulator's, a WAV's) so that it
//! develops one fault at a chosen sample, to check that the
//! [`Pipeline`](crate::Pipeline) stops in time and stays stopped while it lasts.
//!
//! [`FaultInjector`] changes the samples or the block sequence as the real failure
//! would; the wall-clock faults (stall, deadline) move a [`ManualClock`] that the
//! pipeline under test must use ([`Pipeline::with_clock`](crate::Pipeline::with_clock)),
//! the deadline through [`InjectSink`], which wraps the stop sink and makes the
//! decision path slow while the fault lasts.
//!
//! | fault | what the injector does from `start` for `len` samples |
//! |---|---|
//! | [`InjectedFault::CarrierLoss`] | the signal drops by `factor` (the paper measured about 60× for a detached transmitter) and the receiver's noise floor stays |
//! | [`InjectedFault::Disconnect`] | the input goes dead: noise of 1e-8 full scale |
//! | [`InjectedFault::Clipping`] | the signal is amplified by `gain` and clipped at full scale |
//! | [`InjectedFault::NonFinite`] | NaN at the first sample, then every 97th |
//! | [`InjectedFault::DcDrift`] | an offset of `offset` full scale is added |
//! | [`InjectedFault::DroppedBlocks`] | the blocks that start inside the span are lost (counted in the next block's `dropped`) |
//! | [`InjectedFault::RepeatedBlock`] | the block that starts inside the span is delivered twice |
//! | [`InjectedFault::Stall`] | the block that starts inside the span arrives `delay` late on the clock |
//! | [`InjectedFault::Deadline`] | every sink call while the span is processed takes `delay` on the clock |

use std::sync::{Arc, Mutex};
use std::time::Duration;

use lsw_hw::{BlockInfo, ErrorType, Recorder, StopReason, StopSink};

use crate::watchdog::ManualClock;

/// What goes wrong (see the [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum InjectedFault {
    /// The carrier drops by `factor`; noise of `noise_rms` full scale remains.
    CarrierLoss {
        /// How much weaker (> 1).
        factor: f64,
        /// The receiver's own noise, RMS full scale.
        noise_rms: f64,
    },
    /// The input goes dead.
    Disconnect,
    /// Overdrive: the signal times `gain`, clipped to `[-1, 1]`.
    Clipping {
        /// The amplification (> 1).
        gain: f64,
    },
    /// NaN samples.
    NonFinite,
    /// A DC offset.
    DcDrift {
        /// The offset, full scale.
        offset: f64,
    },
    /// Lost blocks.
    DroppedBlocks,
    /// A block delivered twice.
    RepeatedBlock,
    /// A block arriving late.
    Stall {
        /// How late.
        delay: Duration,
    },
    /// A slow decision path.
    Deadline {
        /// How long each sink call takes.
        delay: Duration,
    },
}

impl InjectedFault {
    /// The pipeline fault that must stop the robot for it.
    pub fn expected(&self) -> crate::Fault {
        use crate::Fault;
        match self {
            InjectedFault::CarrierLoss { .. } => Fault::CarrierLoss,
            InjectedFault::Disconnect => Fault::Disconnect,
            InjectedFault::Clipping { .. } => Fault::Clipping,
            InjectedFault::NonFinite => Fault::NonFinite,
            InjectedFault::DcDrift { .. } => Fault::DcDrift,
            InjectedFault::DroppedBlocks | InjectedFault::RepeatedBlock => Fault::DroppedBlocks,
            InjectedFault::Stall { .. } => Fault::Stall,
            InjectedFault::Deadline { .. } => Fault::Deadline,
        }
    }
}

/// One fault over a span of the stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Injection {
    /// What goes wrong.
    pub fault: InjectedFault,
    /// The first faulty sample on the recorder's clock.
    pub start: u64,
    /// How many samples it lasts.
    pub len: u64,
}

impl Injection {
    /// One past the last faulty sample.
    pub fn end(&self) -> u64 {
        self.start.saturating_add(self.len)
    }

    fn covers(&self, sample: u64) -> bool {
        (self.start..self.end()).contains(&sample)
    }
}

#[derive(Debug)]
struct Span {
    injection: Injection,
    /// The stream position the pipeline is processing (the end of the last block
    /// delivered).
    delivered_end: u64,
}

/// A [`Recorder`] that develops one fault (see the [module docs](self)).
#[derive(Debug)]
pub struct FaultInjector<R> {
    inner: R,
    span: Arc<Mutex<Span>>,
    clock: ManualClock,
    rng: u64,
    pending_drop: u64,
    sequence: u64,
    last: Vec<f32>,
    last_info: Option<BlockInfo>,
    repeated: bool,
    stalled: bool,
}

impl<R: Recorder> FaultInjector<R> {
    /// Wraps `inner`; `clock` is the pipeline's clock (for stalls and deadlines), `seed`
    /// drives the injected noise.
    pub fn new(inner: R, injection: Injection, clock: ManualClock, seed: u64) -> Self {
        Self {
            inner,
            span: Arc::new(Mutex::new(Span {
                injection,
                delivered_end: 0,
            })),
            clock,
            rng: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1,
            pending_drop: 0,
            sequence: 0,
            last: Vec::new(),
            last_info: None,
            repeated: false,
            stalled: false,
        }
    }

    /// Wraps the pipeline's stop sink so that a [`InjectedFault::Deadline`] makes its
    /// calls slow while the faulty span is processed.
    pub fn sink<S: StopSink>(&self, sink: S) -> InjectSink<S> {
        InjectSink {
            inner: sink,
            span: Arc::clone(&self.span),
            clock: self.clock.clone(),
        }
    }

    fn injection(&self) -> Injection {
        self.span.lock().map(|s| s.injection).unwrap_or(Injection {
            fault: InjectedFault::DroppedBlocks,
            start: u64::MAX,
            len: 0,
        })
    }

    fn noise(&mut self) -> f64 {
        // xorshift64*, uniform in [-1, 1): the injected noise needs no quality
        self.rng ^= self.rng >> 12;
        self.rng ^= self.rng << 25;
        self.rng ^= self.rng >> 27;
        let v = self.rng.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11;
        (v as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    fn modify(&mut self, inj: &Injection, info: &BlockInfo, buf: &mut [f32]) {
        for (i, v) in buf.iter_mut().enumerate() {
            let s = info.first_sample + i as u64;
            if !inj.covers(s) {
                continue;
            }
            let x = f64::from(*v);
            let y = match inj.fault {
                InjectedFault::CarrierLoss { factor, noise_rms } => {
                    // uniform noise of this RMS: amplitude sqrt(3) * rms
                    x / factor + noise_rms * 3f64.sqrt() * self.noise()
                }
                InjectedFault::Disconnect => 1e-8 * self.noise(),
                InjectedFault::Clipping { gain } => (x * gain).clamp(-1.0, 1.0),
                InjectedFault::NonFinite if (s - inj.start).is_multiple_of(97) => f64::NAN,
                InjectedFault::DcDrift { offset } => x + offset,
                _ => x,
            };
            *v = y as f32;
        }
    }
}

impl<R: Recorder> ErrorType for FaultInjector<R> {
    type Error = R::Error;
}

impl<R: Recorder> Recorder for FaultInjector<R> {
    fn sample_rate(&self) -> u32 {
        self.inner.sample_rate()
    }

    fn read(&mut self, buf: &mut [f32]) -> Result<BlockInfo, R::Error> {
        let inj = self.injection();
        if let (InjectedFault::RepeatedBlock, Some(prev), false) =
            (inj.fault, self.last_info, self.repeated)
        {
            if inj.covers(prev.first_sample) && buf.len() >= prev.len {
                self.repeated = true;
                buf[..prev.len].copy_from_slice(&self.last[..prev.len]);
                let info = BlockInfo {
                    sequence: self.sequence,
                    ..prev
                };
                self.sequence += 1;
                return Ok(info);
            }
        }
        loop {
            let info = self.inner.read(buf)?;
            if info.is_end() {
                return Ok(BlockInfo {
                    sequence: self.sequence,
                    ..info
                });
            }
            if inj.fault == InjectedFault::DroppedBlocks && inj.covers(info.first_sample) {
                self.pending_drop += info.len as u64;
                continue;
            }
            if let InjectedFault::Stall { delay } = inj.fault {
                if !self.stalled && inj.covers(info.first_sample) {
                    self.stalled = true;
                    self.clock.advance(delay);
                }
            }
            self.modify(&inj, &info, &mut buf[..info.len]);
            let out = BlockInfo {
                sequence: self.sequence,
                dropped: info.dropped + self.pending_drop,
                ..info
            };
            self.sequence += 1;
            self.pending_drop = 0;
            if inj.fault == InjectedFault::RepeatedBlock {
                self.last.clear();
                self.last.extend_from_slice(&buf[..info.len]);
                self.last_info = Some(out);
            }
            if let Ok(mut s) = self.span.lock() {
                s.delivered_end = out.end_sample();
            }
            return Ok(out);
        }
    }
}

/// The stop sink of a pipeline under [`FaultInjector`]: slow while a
/// [`InjectedFault::Deadline`] lasts, otherwise the wrapped sink.
#[derive(Debug)]
pub struct InjectSink<S> {
    inner: S,
    span: Arc<Mutex<Span>>,
    clock: ManualClock,
}

impl<S> InjectSink<S> {
    /// The wrapped sink.
    pub fn inner(&self) -> &S {
        &self.inner
    }

    fn maybe_slow(&self) {
        if let Ok(s) = self.span.lock() {
            if let InjectedFault::Deadline { delay } = s.injection.fault {
                let block_end = s.delivered_end;
                if block_end > s.injection.start && block_end <= s.injection.end() {
                    self.clock.advance(delay);
                }
            }
        }
    }
}

impl<S: StopSink> ErrorType for InjectSink<S> {
    type Error = S::Error;
}

impl<S: StopSink> StopSink for InjectSink<S> {
    fn stop(&mut self, reason: &StopReason, at: Duration) -> Result<(), S::Error> {
        self.maybe_slow();
        self.inner.stop(reason, at)
    }

    fn resume(&mut self, at: Duration) -> Result<(), S::Error> {
        self.maybe_slow();
        self.inner.resume(at)
    }
}
