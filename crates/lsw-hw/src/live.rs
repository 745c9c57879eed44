//! Live audio through cpal (feature `live-audio`, off by default): [`LiveRecorder`]
//! records a sound-card input, [`LiveExciter`] plays to an output.
//!
//! Building needs ALSA's development files on Linux: on Debian/Ubuntu
//! `apt-get install libasound2-dev pkg-config`.
//!
//! # How it works
//!
//! [`LiveRecorder::open`] picks an input config explicitly: 32-bit float at
//! [`LiveConfig::sample_rate`] (96 kHz by default; cpal's default config would often
//! be 48 kHz) with a fixed buffer of [`LiveConfig::buffer_frames`] frames. The audio
//! callback copies the selected channel into a wait-free SPSC ring buffer (rtrb) in
//! one chunk: no allocation, no lock, no logging. [`Recorder::read`] drains the ring.
//!
//! Losses are counted, not hidden, and arrive in [`BlockInfo::dropped`]:
//! - **overrun**: the ring was full (the reader was too slow); the callback counts the
//!   samples it could not store;
//! - **dropout**: the driver skipped frames (an xrun); the callback detects the gap
//!   from the capture timestamps (the time between two callbacks exceeds the frames
//!   delivered by more than half a callback). xrun reports of the backend are counted
//!   in [`LiveRecorder::xruns`].
//!
//! Losses are attributed to the next block read, so their position is exact to within
//! the samples waiting in the ring at the time. A device that goes away makes `read`
//! fail with [`HwError::Disconnected`]; a `read` that gets no full buffer within
//! [`LiveConfig::read_timeout_s`] fails with [`HwError::Timeout`] (retryable: the
//! samples stay in the ring). Timestamps are on the sample clock
//! (`first_sample / sample_rate`, dropped samples counted).
//!
//! Many USB recorders offer only packed 24-bit (`S24_3LE`) through ALSA's `hw:`
//! devices; choose the `plughw:` device (by name or id in [`LiveConfig::device`]) so
//! ALSA converts to float.
//!
//! ```no_run
//! use lsw_hw::live::{LiveConfig, LiveRecorder};
//! use lsw_hw::{record, RecordOptions, WavSink};
//! let mut rec = LiveRecorder::open(&LiveConfig::default())?; // 96 kHz, default input
//! let mut sink = WavSink::create("take.wav", 96_000)?;
//! let opts = RecordOptions { duration: Some(std::time::Duration::from_secs(10)), ..Default::default() };
//! let stats = record(&mut rec, &mut sink, &mut vec![0.0; 960], &opts)?;
//! println!("{} samples, {} dropped, {} xruns", stats.samples, stats.dropped, rec.xruns());
//! sink.finish()?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use cpal::traits::{DeviceTrait, HostTrait, StreamTrait};
use serde::{Deserialize, Serialize};

use crate::error::{ErrorType, HwError, Result};
use crate::traits::{BlockInfo, Exciter, Recorder};
use lsw_core::check_finite;

/// Settings of a [`LiveRecorder`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LiveConfig {
    /// Input device: `None` for the default; otherwise a device id as cpal prints it
    /// (e.g. `alsa:plughw:CARD=F8n,DEV=0`) or a case-insensitive substring of the
    /// device name.
    pub device: Option<String>,
    /// Sample rate, Hz. Default: the paper's 96 kHz.
    pub sample_rate: u32,
    /// Which input channel to record (0-based) of an interleaved multi-channel device.
    pub channel: u16,
    /// Fixed device buffer, frames (clamped into the device's range). Default 960
    /// (10 ms at 96 kHz).
    pub buffer_frames: u32,
    /// Ring buffer between callback and reader, s of audio (> 0). Default 1.
    pub ring_s: f64,
    /// Longest wait for a full buffer in `read`, s (> 0). Default 1.
    pub read_timeout_s: f64,
}

impl Default for LiveConfig {
    fn default() -> Self {
        LiveConfig {
            device: None,
            sample_rate: lsw_core::PAPER_SAMPLE_RATE_HZ,
            channel: 0,
            buffer_frames: 960,
            ring_s: 1.0,
            read_timeout_s: 1.0,
        }
    }
}

impl LiveConfig {
    /// Checks the fields.
    ///
    /// # Errors
    /// [`HwError::InvalidParameter`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        crate::wav::check_rate(self.sample_rate)?;
        if self.buffer_frames == 0 {
            return Err(HwError::invalid("buffer_frames", 0.0, "must be at least 1"));
        }
        for (name, v) in [
            ("ring_s", self.ring_s),
            ("read_timeout_s", self.read_timeout_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(HwError::invalid(
                    name,
                    v,
                    "must be a positive number of seconds",
                ));
            }
        }
        let ring = self.ring_s * f64::from(self.sample_rate);
        if ring < f64::from(self.buffer_frames) * 2.0 {
            return Err(HwError::invalid(
                "ring_s",
                self.ring_s,
                "the ring must hold at least two device buffers",
            ));
        }
        Ok(())
    }
}

/// Detects frames the driver skipped from the capture timestamps of consecutive
/// callbacks.
#[derive(Debug, Clone, Default)]
struct GapDetector {
    /// Capture time of the previous callback, ns, and its frame count.
    prev: Option<(u128, u64)>,
}

impl GapDetector {
    /// Returns the frames missing before a callback captured at `capture_ns` with
    /// `frames` frames.
    fn gap(&mut self, capture_ns: u128, frames: u64, sample_rate: u32) -> u64 {
        let gap = match self.prev {
            Some((t, n)) if capture_ns > t => {
                let elapsed = (capture_ns - t) as f64 * 1e-9;
                let expected = n as f64;
                let got = elapsed * f64::from(sample_rate);
                let missing = got - expected;
                if missing > (expected / 2.0).max(32.0) {
                    missing.round() as u64
                } else {
                    0
                }
            }
            _ => 0,
        };
        self.prev = Some((capture_ns, frames));
        gap
    }
}

/// Counters the audio callbacks share with the reader or writer.
#[derive(Debug, Default)]
struct Shared {
    /// Samples lost at the ring: overruns of an input (ring full), underruns of an
    /// output (ring empty after playback started).
    lost: AtomicU64,
    /// Frames an input's driver skipped (see [`GapDetector`]).
    gap: AtomicU64,
    xruns: AtomicU64,
    disconnected: AtomicBool,
}

/// The error callback of a stream: counts xruns and notes a device that went away.
fn error_callback(shared: Arc<Shared>) -> impl FnMut(cpal::Error) + Send + 'static {
    move |e: cpal::Error| match e.kind() {
        cpal::ErrorKind::Xrun => {
            shared.xruns.fetch_add(1, Ordering::Relaxed);
        }
        cpal::ErrorKind::DeviceNotAvailable
        | cpal::ErrorKind::HostUnavailable
        | cpal::ErrorKind::StreamInvalidated => {
            shared.disconnected.store(true, Ordering::Release);
        }
        _ => {}
    }
}

fn backend(e: &cpal::Error) -> HwError {
    match e.kind() {
        cpal::ErrorKind::DeviceNotAvailable
        | cpal::ErrorKind::HostUnavailable
        | cpal::ErrorKind::StreamInvalidated => HwError::Disconnected {
            detail: e.to_string(),
        },
        cpal::ErrorKind::UnsupportedConfig | cpal::ErrorKind::UnsupportedOperation => {
            HwError::Unsupported {
                what: e.to_string(),
            }
        }
        _ => HwError::Backend {
            detail: e.to_string(),
        },
    }
}

/// The names of the input devices of the default host.
///
/// # Errors
/// [`HwError::Disconnected`] if the host is unavailable, [`HwError::Backend`].
pub fn input_devices() -> Result<Vec<String>> {
    let host = cpal::default_host();
    let devices = host.input_devices().map_err(|e| backend(&e))?;
    Ok(devices
        .map(|d| {
            let name = device_name(&d);
            match d.id() {
                Ok(id) => format!("{id} ({name})"),
                Err(_) => name,
            }
        })
        .collect())
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Direction {
    Input,
    Output,
}

fn find_device(host: &cpal::Host, wanted: Option<&str>, dir: Direction) -> Result<cpal::Device> {
    let Some(wanted) = wanted else {
        let d = match dir {
            Direction::Input => host.default_input_device(),
            Direction::Output => host.default_output_device(),
        };
        return d.ok_or(HwError::Disconnected {
            detail: format!("no default {dir:?} device").to_lowercase(),
        });
    };
    if let Ok(id) = wanted.parse::<cpal::DeviceId>() {
        if let Some(d) = host.device_by_id(&id) {
            return Ok(d);
        }
    }
    let lower = wanted.to_lowercase();
    let devices: Vec<cpal::Device> = match dir {
        Direction::Input => host.input_devices().map_err(|e| backend(&e))?.collect(),
        Direction::Output => host.output_devices().map_err(|e| backend(&e))?.collect(),
    };
    for d in devices {
        let name = d
            .description()
            .map(|x| x.name().to_lowercase())
            .unwrap_or_default();
        let id = d
            .id()
            .map(|i| i.to_string().to_lowercase())
            .unwrap_or_default();
        if name.contains(&lower) || id.contains(&lower) {
            return Ok(d);
        }
    }
    Err(HwError::Disconnected {
        detail: format!("no {dir:?} device matches `{wanted}`").to_lowercase(),
    })
}

fn device_name(device: &cpal::Device) -> String {
    device
        .description()
        .map(|d| d.name().to_string())
        .unwrap_or_else(|_| "?".into())
}

/// Picks an f32 config at `rate` with the fewest channels that include `channel`, and
/// a fixed buffer of `buffer_frames` clamped into the device's range.
fn choose_config(
    device_name: &str,
    ranges: &[cpal::SupportedStreamConfigRange],
    rate: u32,
    channel: u16,
    buffer_frames: u32,
) -> Result<cpal::StreamConfig> {
    let chosen = ranges
        .iter()
        .filter(|r| {
            r.sample_format() == cpal::SampleFormat::F32
                && r.channels() > channel
                && (r.min_sample_rate()..=r.max_sample_rate()).contains(&rate)
        })
        .min_by_key(|r| r.channels())
        .ok_or_else(|| HwError::Unsupported {
            what: format!(
                "device `{device_name}` has no f32 stream at {rate} Hz with channel {channel}; it offers: {}",
                ranges
                    .iter()
                    .map(|r| format!(
                        "{:?} {}ch {}-{} Hz",
                        r.sample_format(),
                        r.channels(),
                        r.min_sample_rate(),
                        r.max_sample_rate()
                    ))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        })?;
    let buffer_size = match *chosen.buffer_size() {
        cpal::SupportedBufferSize::Range { min, max } => {
            cpal::BufferSize::Fixed(buffer_frames.clamp(min, max))
        }
        cpal::SupportedBufferSize::Unknown => cpal::BufferSize::Fixed(buffer_frames),
    };
    Ok(cpal::StreamConfig {
        channels: chosen.channels(),
        sample_rate: rate,
        buffer_size,
    })
}

/// The length of a ring buffer of `ring_s` seconds at `sample_rate`.
fn ring_len(ring_s: f64, sample_rate: u32) -> usize {
    (ring_s * f64::from(sample_rate)).ceil() as usize
}

/// What a [`LiveRecorder`] and a [`LiveExciter`] have in common: a started stream,
/// the counters its callbacks share, and the settings it was opened with.
struct LiveStream {
    stream: cpal::Stream,
    shared: Arc<Shared>,
    dir: Direction,
    sample_rate: u32,
    /// Longest wait in [`LiveStream::wait_for`].
    timeout: Duration,
    device_name: String,
    channels: u16,
}

impl LiveStream {
    /// Opens `cfg.device` for `dir` with the config [`choose_config`] picks, builds
    /// the stream with `build` (given the device and that config) and starts it.
    /// `shared` are the counters the callbacks of `build` update;
    /// `cfg.read_timeout_s` becomes the timeout of [`LiveStream::wait_for`]. `cfg`
    /// must be valid.
    fn open<B>(cfg: &LiveConfig, dir: Direction, shared: Arc<Shared>, build: B) -> Result<Self>
    where
        B: FnOnce(
            &cpal::Device,
            cpal::StreamConfig,
        ) -> std::result::Result<cpal::Stream, cpal::Error>,
    {
        let host = cpal::default_host();
        let device = find_device(&host, cfg.device.as_deref(), dir)?;
        let device_name = device_name(&device);
        let ranges: Vec<cpal::SupportedStreamConfigRange> = match dir {
            Direction::Input => device
                .supported_input_configs()
                .map_err(|e| backend(&e))?
                .collect(),
            Direction::Output => device
                .supported_output_configs()
                .map_err(|e| backend(&e))?
                .collect(),
        };
        let config = choose_config(
            &device_name,
            &ranges,
            cfg.sample_rate,
            cfg.channel,
            cfg.buffer_frames,
        )?;
        let channels = config.channels;
        let stream = build(&device, config).map_err(|e| backend(&e))?;
        stream.play().map_err(|e| backend(&e))?;
        Ok(LiveStream {
            stream,
            shared,
            dir,
            sample_rate: cfg.sample_rate,
            timeout: Duration::from_secs_f64(cfg.read_timeout_s),
            device_name,
            channels,
        })
    }

    /// A `Debug` builder named `name` with the fields both directions show.
    fn debug_struct<'a, 'b: 'a>(
        &self,
        f: &'a mut std::fmt::Formatter<'b>,
        name: &str,
    ) -> std::fmt::DebugStruct<'a, 'b> {
        let mut d = f.debug_struct(name);
        d.field("device", &self.device_name)
            .field("sample_rate", &self.sample_rate)
            .field("channels", &self.channels);
        d
    }

    /// Waits until `slots()` reaches `need`, sleeping about as long as the missing
    /// samples take to play or arrive.
    ///
    /// # Errors
    /// [`HwError::Disconnected`] if the device went away; [`HwError::Timeout`] after
    /// [`LiveStream::timeout`].
    fn wait_for(&self, need: usize, slots: impl Fn() -> usize) -> Result<()> {
        let start = Instant::now();
        loop {
            if self.shared.disconnected.load(Ordering::Acquire) {
                return Err(self.gone());
            }
            let avail = slots();
            if avail >= need {
                return Ok(());
            }
            let waited = start.elapsed();
            if waited >= self.timeout {
                return Err(HwError::Timeout { after: waited });
            }
            let missing = (need - avail) as f64 / f64::from(self.sample_rate);
            std::thread::sleep(Duration::from_secs_f64(missing.clamp(0.000_2, 0.005)));
        }
    }

    /// The error of a device that went away.
    fn gone(&self) -> HwError {
        let dir = match self.dir {
            Direction::Input => "input",
            Direction::Output => "output",
        };
        HwError::Disconnected {
            detail: format!("{dir} device `{}` went away", self.device_name),
        }
    }

    fn xruns(&self) -> u64 {
        self.shared.xruns.load(Ordering::Relaxed)
    }

    fn pause(&self) -> Result<()> {
        self.stream.pause().map_err(|e| backend(&e))
    }

    fn resume(&self) -> Result<()> {
        self.stream.play().map_err(|e| backend(&e))
    }
}

/// A [`Recorder`] on a live sound-card input (see the [module docs](self)).
pub struct LiveRecorder {
    core: LiveStream,
    consumer: rtrb::Consumer<f32>,
    clock: u64,
    sequence: u64,
}

impl std::fmt::Debug for LiveRecorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.core
            .debug_struct(f, "LiveRecorder")
            .field("clock", &self.clock)
            .finish_non_exhaustive()
    }
}

impl LiveRecorder {
    /// Opens the input device, picks a 32-bit float config at `cfg.sample_rate` with
    /// the fewest channels that include `cfg.channel`, and starts the stream.
    ///
    /// # Errors
    /// [`LiveConfig::validate`]'s; [`HwError::Disconnected`] if there is no such
    /// device; [`HwError::Unsupported`] (listing what the device offers) if it has no
    /// float config at that rate; [`HwError::Backend`] for other backend failures.
    pub fn open(cfg: &LiveConfig) -> Result<Self> {
        cfg.validate()?;
        let (mut producer, consumer) =
            rtrb::RingBuffer::<f32>::new(ring_len(cfg.ring_s, cfg.sample_rate));
        let shared = Arc::new(Shared::default());
        let cb_shared = Arc::clone(&shared);
        let err_cb = error_callback(Arc::clone(&shared));
        let ch = usize::from(cfg.channel);
        let rate = cfg.sample_rate;
        let mut gaps = GapDetector::default();
        let core = LiveStream::open(cfg, Direction::Input, shared, |device, config| {
            let nch = usize::from(config.channels);
            let data_cb = move |data: &[f32], info: &cpal::InputCallbackInfo| {
                let frames = data.len() / nch;
                let capture = info.timestamp().capture.as_nanos();
                let gap = gaps.gap(capture, frames as u64, rate);
                if gap > 0 {
                    cb_shared.gap.fetch_add(gap, Ordering::Relaxed);
                }
                let n = frames.min(producer.slots());
                if let Ok(chunk) = producer.write_chunk_uninit(n) {
                    chunk.fill_from_iter(data.iter().skip(ch).step_by(nch).copied());
                }
                if n < frames {
                    cb_shared
                        .lost
                        .fetch_add((frames - n) as u64, Ordering::Relaxed);
                }
            };
            device.build_input_stream::<f32, _, _>(config, data_cb, err_cb, None)
        })?;
        Ok(LiveRecorder {
            core,
            consumer,
            clock: 0,
            sequence: 0,
        })
    }

    /// The device's name.
    pub fn device_name(&self) -> &str {
        &self.core.device_name
    }

    /// The channel count of the stream opened (one of them is recorded).
    pub fn channels(&self) -> u16 {
        self.core.channels
    }

    /// xrun reports of the backend so far.
    pub fn xruns(&self) -> u64 {
        self.core.xruns()
    }

    /// Pauses the device stream (samples stop arriving; `read` times out).
    ///
    /// # Errors
    /// [`HwError::Backend`] and others mapped from cpal.
    pub fn pause(&self) -> Result<()> {
        self.core.pause()
    }

    /// Resumes a paused stream.
    ///
    /// # Errors
    /// As [`LiveRecorder::pause`].
    pub fn resume(&self) -> Result<()> {
        self.core.resume()
    }
}

impl ErrorType for LiveRecorder {
    type Error = HwError;
}

impl Recorder for LiveRecorder {
    fn sample_rate(&self) -> u32 {
        self.core.sample_rate
    }

    /// Waits until `buf` can be filled completely, then drains the ring into it.
    fn read(&mut self, buf: &mut [f32]) -> Result<BlockInfo> {
        self.core.wait_for(buf.len(), || self.consumer.slots())?;
        let shared = &self.core.shared;
        let dropped = shared.lost.swap(0, Ordering::AcqRel) + shared.gap.swap(0, Ordering::AcqRel);
        let (head, tail) = self.consumer.pop_partial_slice(buf);
        let len = head.len() + tail.len();
        self.clock += dropped;
        let rate = self.core.sample_rate;
        let info = BlockInfo {
            sample_rate: rate,
            sequence: self.sequence,
            first_sample: self.clock,
            len,
            timestamp: BlockInfo::clock_time(self.clock, rate),
            dropped,
        };
        self.clock += len as u64;
        self.sequence += 1;
        Ok(info)
    }
}

/// Settings of a [`LiveExciter`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LiveOutputConfig {
    /// Output device: `None` for the default; otherwise an id or a name substring, as
    /// in [`LiveConfig::device`].
    pub device: Option<String>,
    /// Sample rate, Hz. Default: the paper's 96 kHz.
    pub sample_rate: u32,
    /// Which output channel carries the signal (0-based); the others are silent.
    pub channel: u16,
    /// Fixed device buffer, frames (clamped into the device's range). Default 960.
    pub buffer_frames: u32,
    /// Ring buffer between writer and callback, s of audio (> 0). Default 0.2: the
    /// latency between `write` and the DAC when the ring is kept full.
    pub ring_s: f64,
    /// Longest wait for room in the ring in `write`, s (> 0). Default 1.
    pub write_timeout_s: f64,
}

impl Default for LiveOutputConfig {
    fn default() -> Self {
        LiveOutputConfig {
            device: None,
            sample_rate: lsw_core::PAPER_SAMPLE_RATE_HZ,
            channel: 0,
            buffer_frames: 960,
            ring_s: 0.2,
            write_timeout_s: 1.0,
        }
    }
}

impl LiveOutputConfig {
    /// Checks the fields.
    ///
    /// # Errors
    /// [`HwError::InvalidParameter`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        self.as_live().validate().map_err(|e| match e {
            HwError::InvalidParameter {
                name: "read_timeout_s",
                value,
                reason,
            } => HwError::InvalidParameter {
                name: "write_timeout_s",
                value,
                reason,
            },
            other => other,
        })
    }

    /// The same settings as a [`LiveConfig`] (`write_timeout_s` as `read_timeout_s`).
    fn as_live(&self) -> LiveConfig {
        LiveConfig {
            device: self.device.clone(),
            sample_rate: self.sample_rate,
            channel: self.channel,
            buffer_frames: self.buffer_frames,
            ring_s: self.ring_s,
            read_timeout_s: self.write_timeout_s,
        }
    }
}

/// An [`Exciter`] on a live sound-card output: `write` queues samples in a wait-free
/// ring buffer that the audio callback drains into the DAC.
///
/// `write` waits until the whole buffer fits in the ring, then queues it at once, so
/// a [`HwError::Timeout`] means nothing was queued and the same call can be retried.
/// When the ring runs empty after playback started, the callback plays silence and
/// counts the missing samples ([`LiveExciter::underruns`]). A generator keeps the
/// signal phase-continuous across writes (see [`crate::play`]).
///
/// ```no_run
/// use lsw_hw::live::{LiveExciter, LiveOutputConfig};
/// use lsw_hw::{play, ToneConfig, ToneSource};
/// let mut dac = LiveExciter::open(&LiveOutputConfig::default())?;
/// let mut tone = ToneSource::new(&ToneConfig::default())?; // 19 kHz carrier
/// play(&mut dac, &mut tone, 96_000 * 10, &mut vec![0.0; 960])?; // 10 s
/// dac.drain(std::time::Duration::from_secs(1))?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct LiveExciter {
    core: LiveStream,
    producer: rtrb::Producer<f32>,
}

impl std::fmt::Debug for LiveExciter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.core
            .debug_struct(f, "LiveExciter")
            .finish_non_exhaustive()
    }
}

impl LiveExciter {
    /// Opens the output device with an f32 config at `cfg.sample_rate` and starts the
    /// stream (playing silence until the first write).
    ///
    /// # Errors
    /// As [`LiveRecorder::open`].
    pub fn open(cfg: &LiveOutputConfig) -> Result<Self> {
        cfg.validate()?;
        let (producer, mut consumer) =
            rtrb::RingBuffer::<f32>::new(ring_len(cfg.ring_s, cfg.sample_rate));
        let shared = Arc::new(Shared::default());
        let cb_shared = Arc::clone(&shared);
        let err_cb = error_callback(Arc::clone(&shared));
        let ch = usize::from(cfg.channel);
        let mut primed = false;
        let core = LiveStream::open(
            &cfg.as_live(),
            Direction::Output,
            shared,
            |device, config| {
                let nch = usize::from(config.channels);
                let data_cb = move |data: &mut [f32], _info: &cpal::OutputCallbackInfo| {
                    data.fill(0.0);
                    let frames = data.len() / nch;
                    let n = frames.min(consumer.slots());
                    if let Ok(chunk) = consumer.read_chunk(n) {
                        let (a, b) = chunk.as_slices();
                        for (frame, &v) in data.chunks_exact_mut(nch).zip(a.iter().chain(b)) {
                            frame[ch] = v;
                        }
                        chunk.commit_all();
                    }
                    primed |= n > 0;
                    if primed && n < frames {
                        cb_shared
                            .lost
                            .fetch_add((frames - n) as u64, Ordering::Relaxed);
                    }
                };
                device.build_output_stream::<f32, _, _>(config, data_cb, err_cb, None)
            },
        )?;
        Ok(LiveExciter { core, producer })
    }

    /// The device's name.
    pub fn device_name(&self) -> &str {
        &self.core.device_name
    }

    /// Samples of silence played because the ring ran empty after playback started.
    pub fn underruns(&self) -> u64 {
        self.core.shared.lost.load(Ordering::Relaxed)
    }

    /// xrun reports of the backend so far.
    pub fn xruns(&self) -> u64 {
        self.core.xruns()
    }

    /// Waits until every queued sample has gone to the device (or `timeout`).
    ///
    /// # Errors
    /// [`HwError::Timeout`] if samples are still queued after `timeout`;
    /// [`HwError::Disconnected`].
    pub fn drain(&self, timeout: Duration) -> Result<()> {
        let start = Instant::now();
        let cap = self.producer.buffer().capacity();
        loop {
            if self.core.shared.disconnected.load(Ordering::Acquire) {
                return Err(self.core.gone());
            }
            if self.producer.slots() == cap {
                return Ok(());
            }
            if start.elapsed() >= timeout {
                return Err(HwError::Timeout {
                    after: start.elapsed(),
                });
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Pauses the device stream.
    ///
    /// # Errors
    /// Mapped from cpal.
    pub fn pause(&self) -> Result<()> {
        self.core.pause()
    }

    /// Resumes a paused stream.
    ///
    /// # Errors
    /// Mapped from cpal.
    pub fn resume(&self) -> Result<()> {
        self.core.resume()
    }
}

impl ErrorType for LiveExciter {
    type Error = HwError;
}

impl Exciter for LiveExciter {
    fn sample_rate(&self) -> u32 {
        self.core.sample_rate
    }

    fn write(&mut self, buf: &[f32]) -> Result<()> {
        check_finite("buf", buf)?;
        let cap = self.producer.buffer().capacity();
        if buf.len() > cap {
            return Err(HwError::LengthMismatch {
                name: "buf",
                expected: cap,
                got: buf.len(),
            });
        }
        self.core.wait_for(buf.len(), || self.producer.slots())?;
        let (_, rest) = self.producer.push_partial_slice(buf);
        debug_assert!(rest.is_empty());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gap_detector_counts_skipped_frames_only() {
        let mut g = GapDetector::default();
        let fs = 96_000;
        let ns = |frames: u64| u128::from(frames) * 1_000_000_000 / 96_000;
        assert_eq!(g.gap(0, 960, fs), 0);
        // on time, with jitter
        assert_eq!(g.gap(ns(960) + 20_000, 960, fs), 0);
        assert_eq!(g.gap(ns(1920), 960, fs), 0);
        // 4800 frames skipped before this callback
        assert_eq!(g.gap(ns(2880 + 4800), 960, fs), 4800);
        // back on time
        assert_eq!(g.gap(ns(2880 + 4800 + 960), 960, fs), 0);
    }

    #[test]
    fn config_validation() {
        assert!(LiveConfig::default().validate().is_ok());
        assert!(LiveOutputConfig::default().validate().is_ok());
        assert!(matches!(
            LiveOutputConfig {
                write_timeout_s: 0.0,
                ..LiveOutputConfig::default()
            }
            .validate(),
            Err(HwError::InvalidParameter {
                name: "write_timeout_s",
                ..
            })
        ));
        let bad = LiveConfig {
            ring_s: 0.001,
            ..LiveConfig::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(HwError::InvalidParameter { name: "ring_s", .. })
        ));
        assert!(LiveConfig {
            buffer_frames: 0,
            ..LiveConfig::default()
        }
        .validate()
        .is_err());
    }
}
