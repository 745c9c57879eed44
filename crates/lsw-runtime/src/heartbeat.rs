//! The UDP heartbeat stop transport: [`UdpHeartbeat`] (the sensing side, a
//! [`StopSink`]) and [`HeartbeatMonitor`] (the robot side).
//!
//! # Fail-safe by absence
//!
//! The robot may move only while it keeps hearing fresh `clear` heartbeats. A `stop`
//! datagram, a datagram that is too old, or no datagram at all all mean *stop*. Nothing
//! the sender does can make the monitor report clear without sending valid, fresh
//! `clear` datagrams, and there is no background thread on the sending side: if the
//! sensing pipeline stalls, the beats stop and the robot stops.
//!
//! # Wire format
//!
//! One compact JSON object per UDP datagram, at most
//! [`HeartbeatDatagram::MAX_DATAGRAM_BYTES`] (512) bytes, keys in this order:
//!
//! ```text
//! {"seq":41,"state":"clear","reason":null,"time_s":12.34}
//! {"seq":42,"state":"stop","reason":"obstacle","time_s":12.36}
//! ```
//!
//! - `seq`: `u64`, strictly increasing per sender, starting at 0 (gaps allowed);
//! - `state`: `"clear"` or `"stop"`;
//! - `reason`: for a stop, a non-empty string of at most
//!   [`HeartbeatDatagram::MAX_REASON_CHARS`] characters (the
//!   [`StopReason::message`] verbatim, e.g. `"obstacle"` or `"fault:carrier-loss"`);
//!   `null` for a clear;
//! - `time_s`: the sender's stream time of its latest state report, seconds (finite,
//!   non-negative; [`UdpHeartbeat`] writes whole microseconds).

use std::fmt::Write as _;
use std::io;
use std::net::{IpAddr, Ipv4Addr, SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use lsw_hw::{ErrorType, StopReason, StopSink};

use lsw_core::ErrorKind;
use serde::{Deserialize, Serialize};

/// The size of the monitor's receive buffer, bytes. Longer datagrams are truncated by
/// the OS to this length, which is over the datagram limit, so they count as malformed.
const RECV_BUFFER_BYTES: usize = 1024;

/// The most datagrams one [`HeartbeatMonitor::poll`] reads (a flood cannot keep a poll
/// busy forever; the rest is read by the next poll).
const MAX_DRAIN: usize = 1024;

/// Everything that can go wrong in the heartbeat transport.
///
/// [`kind`](HeartbeatError::kind) (also through [`lsw_hw::Error`]) classifies it:
/// configuration and datagram errors are
/// [`InvalidInput`](ErrorKind::InvalidInput), socket errors map the
/// [`io::ErrorKind`] (`ConnectionRefused` and friends are
/// [`Disconnected`](ErrorKind::Disconnected), `WouldBlock`/`TimedOut` are
/// [`Timeout`](ErrorKind::Timeout), the rest [`Io`](ErrorKind::Io)).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum HeartbeatError {
    /// A configuration value is outside its valid range.
    #[error("invalid heartbeat config `{name}` = {value}: {reason}")]
    InvalidConfig {
        /// The field's name.
        name: &'static str,
        /// The offending value, as text (durations in ms, addresses as `ip:port`).
        value: String,
        /// The rule it breaks.
        reason: &'static str,
    },
    /// A socket operation failed.
    #[error("heartbeat socket {op} {addr}: {cause}")]
    Io {
        /// What was done: `"bind"`, `"connect"`, `"send"`, `"recv"`, ...
        op: &'static str,
        /// The address involved (the target for a send, the local address otherwise).
        addr: SocketAddr,
        /// The operating system's error.
        cause: io::Error,
    },
    /// A datagram is longer than [`HeartbeatDatagram::MAX_DATAGRAM_BYTES`].
    #[error("heartbeat datagram of {len} bytes exceeds the limit of {max} bytes")]
    TooLong {
        /// Its length, bytes (as received: a truncated datagram has the buffer's length).
        len: usize,
        /// The limit, bytes.
        max: usize,
    },
    /// A datagram is not UTF-8.
    #[error("heartbeat datagram is not UTF-8 (valid up to byte {valid_up_to})")]
    InvalidUtf8 {
        /// The length of the valid UTF-8 prefix, bytes.
        valid_up_to: usize,
    },
    /// A datagram is not a JSON object of the heartbeat format (syntax, missing or
    /// unknown field, wrong type, number out of range).
    #[error("heartbeat datagram is not valid JSON: {cause}")]
    Json {
        /// serde_json's error (with line and column).
        cause: serde_json::Error,
    },
    /// A datagram is well-formed JSON but a field breaks a rule of the format.
    #[error("heartbeat datagram field `{field}`: {reason}")]
    InvalidField {
        /// The field: `"time_s"` or `"reason"`.
        field: &'static str,
        /// The rule it breaks.
        reason: &'static str,
    },
}

impl lsw_hw::Error for HeartbeatError {
    fn kind(&self) -> ErrorKind {
        match self {
            HeartbeatError::InvalidConfig { .. }
            | HeartbeatError::TooLong { .. }
            | HeartbeatError::InvalidUtf8 { .. }
            | HeartbeatError::Json { .. }
            | HeartbeatError::InvalidField { .. } => ErrorKind::InvalidInput,
            HeartbeatError::Io { cause, .. } => match cause.kind() {
                io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut => ErrorKind::Timeout,
                io::ErrorKind::ConnectionRefused
                | io::ErrorKind::ConnectionReset
                | io::ErrorKind::ConnectionAborted
                | io::ErrorKind::NotConnected
                | io::ErrorKind::BrokenPipe => ErrorKind::Disconnected,
                io::ErrorKind::Unsupported => ErrorKind::Unsupported,
                _ => ErrorKind::Io,
            },
        }
    }
}

impl HeartbeatError {
    /// The generic kind (same as [`lsw_hw::Error::kind`], callable without importing
    /// the trait).
    pub fn kind(&self) -> ErrorKind {
        <Self as lsw_hw::Error>::kind(self)
    }

    /// Whether retrying may succeed (see [`ErrorKind::is_retryable`]).
    pub fn is_retryable(&self) -> bool {
        self.kind().is_retryable()
    }

    fn io(op: &'static str, addr: SocketAddr, cause: io::Error) -> Self {
        HeartbeatError::Io { op, addr, cause }
    }

    fn config(name: &'static str, value: impl std::fmt::Display, reason: &'static str) -> Self {
        HeartbeatError::InvalidConfig {
            name,
            value: value.to_string(),
            reason,
        }
    }

    fn field(field: &'static str, reason: &'static str) -> Self {
        HeartbeatError::InvalidField { field, reason }
    }
}

/// The state a heartbeat reports (and the state a [`MonitorStatus`] evaluates to).
///
/// Serialised as `"clear"` / `"stop"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeartbeatState {
    /// The robot may move.
    Clear,
    /// The robot must stop.
    Stop,
}

impl std::fmt::Display for HeartbeatState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            HeartbeatState::Clear => "clear",
            HeartbeatState::Stop => "stop",
        })
    }
}

/// One heartbeat datagram (see the wire format in the module docs).
///
/// [`parse`](HeartbeatDatagram::parse) is the validating decoder; the derived
/// `Deserialize` only checks the shape. For every datagram `d` with
/// `d.validate().is_ok()`, `HeartbeatDatagram::parse(&d.to_bytes())` returns `d`
/// (the limits on the reason guarantee the encoding fits the datagram limit).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeartbeatDatagram {
    /// The sender's sequence number: strictly increasing, starting at 0.
    pub seq: u64,
    /// Clear or stop.
    pub state: HeartbeatState,
    /// Why the robot must stop (for [`HeartbeatState::Stop`], required and non-empty);
    /// `None` for [`HeartbeatState::Clear`].
    pub reason: Option<String>,
    /// The sender's stream time of its latest state report, seconds (finite, >= 0).
    pub time_s: f64,
}

/// The encoder shared by [`HeartbeatDatagram`] and [`UdpHeartbeat`] (borrows the
/// reason, so the sender does not clone it). Same field names and order as
/// [`HeartbeatDatagram`].
#[derive(Serialize)]
struct WireOut<'a> {
    seq: u64,
    state: HeartbeatState,
    reason: Option<&'a str>,
    time_s: f64,
}

impl WireOut<'_> {
    /// Appends the compact JSON encoding to `buf` (never allocates when `buf` has room).
    fn encode(&self, buf: &mut Vec<u8>) -> Result<(), HeartbeatError> {
        serde_json::to_writer(buf, self).map_err(|cause| HeartbeatError::Json { cause })
    }
}

/// The length of `c` inside a JSON string as serde_json writes it, bytes.
fn escaped_char_len(c: char) -> usize {
    match c {
        '"' | '\\' | '\u{8}' | '\u{c}' | '\n' | '\r' | '\t' => 2,
        c if (c as u32) < 0x20 => 6,
        c => c.len_utf8(),
    }
}

/// The length of `s` inside a JSON string as serde_json writes it (quotes excluded),
/// bytes.
fn escaped_len(s: &str) -> usize {
    s.chars().map(escaped_char_len).sum()
}

impl HeartbeatDatagram {
    /// The longest datagram accepted, bytes.
    pub const MAX_DATAGRAM_BYTES: usize = 512;
    /// The longest stop reason accepted, characters (Unicode scalar values).
    pub const MAX_REASON_CHARS: usize = 200;
    /// The longest stop reason accepted, bytes of its JSON string encoding (escapes
    /// counted, quotes not): with it, the encoding of every valid datagram fits
    /// [`MAX_DATAGRAM_BYTES`](Self::MAX_DATAGRAM_BYTES).
    pub const MAX_REASON_BYTES: usize = 400;

    /// A clear datagram.
    pub fn clear(seq: u64, time_s: f64) -> Self {
        HeartbeatDatagram {
            seq,
            state: HeartbeatState::Clear,
            reason: None,
            time_s,
        }
    }

    /// A stop datagram with `reason`.
    pub fn stop(seq: u64, reason: impl Into<String>, time_s: f64) -> Self {
        HeartbeatDatagram {
            seq,
            state: HeartbeatState::Stop,
            reason: Some(reason.into()),
            time_s,
        }
    }

    fn wire(&self) -> WireOut<'_> {
        WireOut {
            seq: self.seq,
            state: self.state,
            reason: self.reason.as_deref(),
            time_s: self.time_s,
        }
    }

    /// The compact JSON encoding (see the module docs for the format).
    ///
    /// Encodes whatever the fields hold, valid or not (a non-finite `time_s` becomes
    /// `null`, which [`parse`](Self::parse) rejects).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut buf = Vec::with_capacity(Self::MAX_DATAGRAM_BYTES);
        self.write_to(&mut buf);
        buf
    }

    /// Appends the compact JSON encoding to `buf` (no allocation if `buf` has room:
    /// [`MAX_DATAGRAM_BYTES`](Self::MAX_DATAGRAM_BYTES) always suffices for a valid
    /// datagram).
    pub fn write_to(&self, buf: &mut Vec<u8>) {
        // Serialising plain numbers, an enum and a string into a Vec cannot fail.
        let _ = self.wire().encode(buf);
    }

    /// Checks the rules of the format that JSON typing does not: `time_s` finite and
    /// non-negative; a stop has a non-empty reason of at most
    /// [`MAX_REASON_CHARS`](Self::MAX_REASON_CHARS) characters and
    /// [`MAX_REASON_BYTES`](Self::MAX_REASON_BYTES) encoded bytes; a clear has none.
    ///
    /// # Errors
    /// [`HeartbeatError::InvalidField`] naming the field.
    pub fn validate(&self) -> Result<(), HeartbeatError> {
        if !self.time_s.is_finite() {
            return Err(HeartbeatError::field("time_s", "must be finite"));
        }
        if self.time_s < 0.0 {
            return Err(HeartbeatError::field("time_s", "must not be negative"));
        }
        match (self.state, self.reason.as_deref()) {
            (HeartbeatState::Clear, None) => Ok(()),
            (HeartbeatState::Clear, Some(_)) => {
                Err(HeartbeatError::field("reason", "must be null for a clear"))
            }
            (HeartbeatState::Stop, None) => {
                Err(HeartbeatError::field("reason", "a stop needs a reason"))
            }
            (HeartbeatState::Stop, Some(r)) => {
                if r.is_empty() {
                    Err(HeartbeatError::field("reason", "must not be empty"))
                } else if r.chars().count() > Self::MAX_REASON_CHARS {
                    Err(HeartbeatError::field(
                        "reason",
                        "longer than 200 characters",
                    ))
                } else if escaped_len(r) > Self::MAX_REASON_BYTES {
                    Err(HeartbeatError::field(
                        "reason",
                        "longer than 400 bytes when JSON-encoded",
                    ))
                } else {
                    Ok(())
                }
            }
        }
    }

    /// Decodes and validates one datagram.
    ///
    /// A missing `reason` key is read as `null`; whitespace around and inside the
    /// object is allowed; duplicate and unknown keys are not.
    ///
    /// # Errors
    /// [`TooLong`](HeartbeatError::TooLong) over
    /// [`MAX_DATAGRAM_BYTES`](Self::MAX_DATAGRAM_BYTES),
    /// [`InvalidUtf8`](HeartbeatError::InvalidUtf8),
    /// [`Json`](HeartbeatError::Json) for bad JSON or shape (unknown field, wrong type,
    /// `seq` not a `u64`, a number out of range), and the errors of
    /// [`validate`](Self::validate).
    pub fn parse(bytes: &[u8]) -> Result<Self, HeartbeatError> {
        if bytes.len() > Self::MAX_DATAGRAM_BYTES {
            return Err(HeartbeatError::TooLong {
                len: bytes.len(),
                max: Self::MAX_DATAGRAM_BYTES,
            });
        }
        let text = std::str::from_utf8(bytes).map_err(|e| HeartbeatError::InvalidUtf8 {
            valid_up_to: e.valid_up_to(),
        })?;
        let d: HeartbeatDatagram =
            serde_json::from_str(text).map_err(|cause| HeartbeatError::Json { cause })?;
        d.validate()?;
        Ok(d)
    }
}

/// A stream time on the wire: seconds, rounded down to whole microseconds, so that its
/// shortest decimal form has few enough digits for every JSON reader to parse it back
/// to the same `f64` (serde_json's default float parser is exact only up to about 15
/// significant digits).
fn wire_time_s(at: Duration) -> f64 {
    at.as_micros() as f64 / 1e6
}

/// Serialises a [`Duration`] as whole milliseconds (`u64`).
mod duration_ms {
    use std::time::Duration;

    use serde::{Deserialize, Deserializer, Serializer};

    pub(super) fn serialize<S: Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u64(u64::try_from(d.as_millis()).unwrap_or(u64::MAX))
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Duration, D::Error> {
        u64::deserialize(d).map(Duration::from_millis)
    }
}

fn loopback(port: u16) -> SocketAddr {
    SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), port)
}

fn check_peer_addr(name: &'static str, addr: SocketAddr) -> Result<(), HeartbeatError> {
    if addr.port() == 0 {
        return Err(HeartbeatError::config(name, addr, "port must not be 0"));
    }
    if addr.ip().is_unspecified() {
        return Err(HeartbeatError::config(
            name,
            addr,
            "must be a concrete address, not unspecified",
        ));
    }
    Ok(())
}

/// Fails with [`HeartbeatError::InvalidConfig`] (the value in ms) unless `value` lies
/// within `range` (inclusive); `reason` states the range.
fn check_duration(
    name: &'static str,
    value: Duration,
    (min, max): (Duration, Duration),
    reason: &'static str,
) -> Result<(), HeartbeatError> {
    if value < min || value > max {
        return Err(HeartbeatError::config(
            name,
            format_args!("{} ms", value.as_secs_f64() * 1e3),
            reason,
        ));
    }
    Ok(())
}

/// Binds a UDP socket at `bind`, connects it to `target` if given, makes it
/// non-blocking, and returns it with its local address (read after the connect, which
/// may fix the local IP).
fn open_socket(
    bind: SocketAddr,
    target: Option<SocketAddr>,
) -> Result<(UdpSocket, SocketAddr), HeartbeatError> {
    let socket = UdpSocket::bind(bind).map_err(|e| HeartbeatError::io("bind", bind, e))?;
    if let Some(target) = target {
        socket
            .connect(target)
            .map_err(|e| HeartbeatError::io("connect", target, e))?;
    }
    socket
        .set_nonblocking(true)
        .map_err(|e| HeartbeatError::io("set_nonblocking", bind, e))?;
    let local = socket
        .local_addr()
        .map_err(|e| HeartbeatError::io("local_addr", bind, e))?;
    Ok((socket, local))
}

/// The configuration of a [`UdpHeartbeat`] (the sending side).
///
/// Serialised as `{"target": "127.0.0.1:9870", "bind": "127.0.0.1:0", "period_ms": 20}`
/// (the period in whole milliseconds).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeartbeatConfig {
    /// Where the datagrams go: the robot's [`HeartbeatMonitor`]
    /// (default `127.0.0.1:9870`).
    pub target: SocketAddr,
    /// The local address to send from (default `127.0.0.1:0`: loopback, any port).
    /// Give a fixed port where the monitor checks
    /// [`MonitorConfig::expected_source`].
    pub bind: SocketAddr,
    /// The longest wall-clock time between two datagrams while the caller keeps
    /// reporting the same state (default 20 ms; 1 ms to 1 s). Serialised as
    /// `period_ms`.
    #[serde(rename = "period_ms", with = "duration_ms")]
    pub period: Duration,
}

impl HeartbeatConfig {
    /// The default UDP port of the monitor.
    pub const DEFAULT_PORT: u16 = 9870;
    /// The shortest period allowed.
    pub const MIN_PERIOD: Duration = Duration::from_millis(1);
    /// The longest period allowed.
    pub const MAX_PERIOD: Duration = Duration::from_secs(1);

    /// Checks the configuration.
    ///
    /// # Errors
    /// [`HeartbeatError::InvalidConfig`] if `period` is outside 1 ms to 1 s, `target`
    /// has port 0 or an unspecified IP, or `bind` and `target` are of different IP
    /// families.
    pub fn validate(&self) -> Result<(), HeartbeatError> {
        check_duration(
            "period",
            self.period,
            (Self::MIN_PERIOD, Self::MAX_PERIOD),
            "must be between 1 ms and 1 s",
        )?;
        check_peer_addr("target", self.target)?;
        if self.bind.is_ipv4() != self.target.is_ipv4() {
            return Err(HeartbeatError::config(
                "bind",
                self.bind,
                "must be of the same IP family as target",
            ));
        }
        Ok(())
    }
}

impl Default for HeartbeatConfig {
    fn default() -> Self {
        HeartbeatConfig {
            target: loopback(Self::DEFAULT_PORT),
            bind: loopback(0),
            period: Duration::from_millis(20),
        }
    }
}

/// The sending end of the heartbeat: a [`StopSink`] that reports the pipeline's
/// current state to a [`HeartbeatMonitor`] over UDP.
///
/// # Semantics: level-triggered, no background thread
///
/// The pipeline calls [`stop`](StopSink::stop) or [`resume`](StopSink::resume) after
/// **every** processed block with the current state (`at` = stream time). The sink
/// sends a datagram
///
/// - immediately when the state, or the stop reason, differs from the last call's
///   (and on the first call);
/// - otherwise only when at least [`HeartbeatConfig::period`] of wall-clock time
///   ([`Instant`]) has passed since its last successful send.
///
/// **There is no background thread.** Datagrams are sent only from inside these calls:
/// if the caller stalls, hangs or dies, the datagrams stop, and the robot-side monitor
/// stops the robot once its timeout has passed (fail-safe by absence). Do not wrap this
/// sink in a thread that keeps it beating on its own; that would defeat the design.
///
/// # Stop reasons
///
/// The datagram's `reason` is [`StopReason::message`] verbatim (e.g. `"obstacle"`,
/// `"fault:carrier-loss"`), with control characters replaced by spaces and cut to
/// [`HeartbeatDatagram::MAX_REASON_CHARS`] characters /
/// [`HeartbeatDatagram::MAX_REASON_BYTES`] encoded bytes; an empty message is replaced
/// by the [`StopKind`](lsw_hw::StopKind) name (`"obstacle"`, `"fault"`, ...).
///
/// # Errors and allocation
///
/// The socket is non-blocking: a send that would block is counted
/// ([`would_block`](Self::would_block)) and retried on the next call (a missing beat is
/// safe). Any other socket error is returned as [`HeartbeatError::Io`] (for example
/// `ConnectionRefused` after the monitor's port was unreachable; the next call retries).
/// All buffers are allocated in [`new`](Self::new): no call allocates, including
/// reason changes.
#[derive(Debug)]
pub struct UdpHeartbeat {
    socket: UdpSocket,
    local: SocketAddr,
    target: SocketAddr,
    period: Duration,
    next_seq: u64,
    /// The state of the last report, `None` before the first.
    state: Option<HeartbeatState>,
    /// The wire reason of the current stop (meaningful while `state` is stop).
    reason: String,
    /// Where the next report's wire reason is built before comparing.
    scratch: String,
    /// The stream time of the last report, s.
    time_s: f64,
    buf: Vec<u8>,
    last_sent: Option<Instant>,
    /// A change is not yet on the wire: send on the next call regardless of the period.
    force: bool,
    sent: u64,
    would_block: u64,
}

impl UdpHeartbeat {
    /// Binds a UDP socket at `config.bind`, connects it to `config.target` and makes it
    /// non-blocking. Nothing is sent until the first report.
    ///
    /// # Errors
    /// [`HeartbeatError::InvalidConfig`] from [`HeartbeatConfig::validate`];
    /// [`HeartbeatError::Io`] if the socket cannot be bound or connected.
    pub fn new(config: &HeartbeatConfig) -> Result<Self, HeartbeatError> {
        config.validate()?;
        let (socket, local) = open_socket(config.bind, Some(config.target))?;
        Ok(UdpHeartbeat {
            socket,
            local,
            target: config.target,
            period: config.period,
            next_seq: 0,
            state: None,
            // A wire reason is at most MAX_REASON_BYTES bytes (its escaped length bounds
            // its raw length) or a StopKind name: these never grow.
            reason: String::with_capacity(HeartbeatDatagram::MAX_REASON_BYTES),
            scratch: String::with_capacity(HeartbeatDatagram::MAX_REASON_BYTES),
            time_s: 0.0,
            buf: Vec::with_capacity(HeartbeatDatagram::MAX_DATAGRAM_BYTES),
            last_sent: None,
            force: false,
            sent: 0,
            would_block: 0,
        })
    }

    /// The local address the datagrams come from (with the actual port when bound to
    /// port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// Where the datagrams go.
    pub fn target(&self) -> SocketAddr {
        self.target
    }

    /// The heartbeat period (wall clock).
    pub fn period(&self) -> Duration {
        self.period
    }

    /// How many datagrams were handed to the OS.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// How many sends were skipped because the socket would block.
    pub fn would_block(&self) -> u64 {
        self.would_block
    }

    /// The `seq` of the next datagram (every send attempt uses one, successful or not).
    pub fn next_seq(&self) -> u64 {
        self.next_seq
    }

    /// The state of the last report, `None` before the first.
    pub fn state(&self) -> Option<HeartbeatState> {
        self.state
    }

    /// Sends the current state now, whatever the period. Returns whether a datagram
    /// went out: `false` before the first report, or if the socket would block.
    ///
    /// # Errors
    /// [`HeartbeatError::Io`] for a socket error other than `WouldBlock`.
    pub fn send_now(&mut self) -> Result<bool, HeartbeatError> {
        if self.state.is_none() {
            return Ok(false);
        }
        self.send(Instant::now())
    }

    /// Builds the wire reason of `reason` into `self.scratch` (no allocation: see the
    /// capacity reserved in `new`).
    fn build_reason(&mut self, reason: &StopReason) {
        let out = &mut self.scratch;
        out.clear();
        let mut bytes = 0;
        for c in reason
            .message
            .chars()
            .take(HeartbeatDatagram::MAX_REASON_CHARS)
        {
            let c = if c.is_control() { ' ' } else { c };
            let n = escaped_char_len(c);
            if bytes + n > HeartbeatDatagram::MAX_REASON_BYTES {
                break;
            }
            out.push(c);
            bytes += n;
        }
        if out.is_empty() {
            // Writing a short &'static str into a String with room cannot fail.
            let _ = write!(out, "{}", reason.kind);
        }
    }

    fn report(&mut self, state: HeartbeatState, at: Duration) -> Result<(), HeartbeatError> {
        let changed = match (self.state, state) {
            (Some(HeartbeatState::Stop), HeartbeatState::Stop) => self.scratch != self.reason,
            (old, new) => old != Some(new),
        };
        if state == HeartbeatState::Stop && changed {
            std::mem::swap(&mut self.reason, &mut self.scratch);
        }
        self.state = Some(state);
        self.time_s = wire_time_s(at);
        if changed {
            self.force = true;
        }
        let now = Instant::now();
        let due = self.force
            || self
                .last_sent
                .is_none_or(|t| now.saturating_duration_since(t) >= self.period);
        if due {
            self.send(now)?;
        }
        Ok(())
    }

    fn send(&mut self, now: Instant) -> Result<bool, HeartbeatError> {
        let Some(state) = self.state else {
            return Ok(false);
        };
        let seq = self.next_seq;
        self.next_seq = self.next_seq.saturating_add(1);
        self.buf.clear();
        WireOut {
            seq,
            state,
            reason: match state {
                HeartbeatState::Stop => Some(self.reason.as_str()),
                HeartbeatState::Clear => None,
            },
            time_s: self.time_s,
        }
        .encode(&mut self.buf)?;
        match self.socket.send(&self.buf) {
            Ok(_) => {
                self.sent += 1;
                self.last_sent = Some(now);
                self.force = false;
                Ok(true)
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                self.would_block += 1;
                Ok(false)
            }
            Err(e) => Err(HeartbeatError::io("send", self.target, e)),
        }
    }
}

impl ErrorType for UdpHeartbeat {
    type Error = HeartbeatError;
}

impl StopSink for UdpHeartbeat {
    /// Reports "stop" with `reason` at stream time `at`: sends now if the state or the
    /// reason changed, otherwise only if a period has passed since the last send.
    fn stop(&mut self, reason: &StopReason, at: Duration) -> Result<(), HeartbeatError> {
        self.build_reason(reason);
        self.report(HeartbeatState::Stop, at)
    }

    /// Reports "clear" at stream time `at`: sends now if the state changed, otherwise
    /// only if a period has passed since the last send.
    fn resume(&mut self, at: Duration) -> Result<(), HeartbeatError> {
        self.report(HeartbeatState::Clear, at)
    }
}

/// The configuration of a [`HeartbeatMonitor`] (the robot side).
///
/// Serialised as `{"bind": "127.0.0.1:9870", "timeout_ms": 60, "expected_source": null}`
/// (the timeout in whole milliseconds).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MonitorConfig {
    /// The address to listen on (default `127.0.0.1:9870`; port 0 picks a free port,
    /// see [`HeartbeatMonitor::local_addr`]).
    pub bind: SocketAddr,
    /// How long a `clear` datagram keeps the robot clear (default 60 ms: three missed
    /// beats of the default 20 ms period; 1 ms to 60 s). Make it at least two or three
    /// sender periods. Serialised as `timeout_ms`.
    #[serde(rename = "timeout_ms", with = "duration_ms")]
    pub timeout: Duration,
    /// The only sender accepted (default `None`: the first sender of a valid datagram
    /// is accepted, and from then on datagrams from any other address are foreign).
    /// Set it in production: without it, whoever speaks first is trusted.
    pub expected_source: Option<SocketAddr>,
}

impl MonitorConfig {
    /// The shortest timeout allowed.
    pub const MIN_TIMEOUT: Duration = Duration::from_millis(1);
    /// The longest timeout allowed.
    pub const MAX_TIMEOUT: Duration = Duration::from_secs(60);

    /// Checks the configuration.
    ///
    /// # Errors
    /// [`HeartbeatError::InvalidConfig`] if `timeout` is outside 1 ms to 60 s, or
    /// `expected_source` has port 0 or an unspecified IP.
    pub fn validate(&self) -> Result<(), HeartbeatError> {
        check_duration(
            "timeout",
            self.timeout,
            (Self::MIN_TIMEOUT, Self::MAX_TIMEOUT),
            "must be between 1 ms and 60 s",
        )?;
        if let Some(src) = self.expected_source {
            check_peer_addr("expected_source", src)?;
        }
        Ok(())
    }
}

impl Default for MonitorConfig {
    fn default() -> Self {
        MonitorConfig {
            bind: loopback(HeartbeatConfig::DEFAULT_PORT),
            timeout: Duration::from_millis(60),
            expected_source: None,
        }
    }
}

/// What a [`HeartbeatMonitor`] received, by fate. Every received datagram is counted
/// in `received` and in exactly one of the other four, so
/// `received == valid + malformed + replayed + foreign`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct MonitorCounters {
    /// Datagrams read from the socket.
    pub received: u64,
    /// Datagrams accepted (they set the state and refresh the timeout).
    pub valid: u64,
    /// Datagrams that failed [`HeartbeatDatagram::parse`] (ignored).
    pub malformed: u64,
    /// Datagrams whose `seq` was not greater than the last valid one (ignored).
    pub replayed: u64,
    /// Datagrams from an address other than the expected or first sender (ignored,
    /// not parsed).
    pub foreign: u64,
}

/// The robot-side verdict of a [`HeartbeatMonitor`] at one instant.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MonitorStatus {
    /// [`HeartbeatState::Clear`] only if the last valid datagram says clear and arrived
    /// less than the timeout ago; [`HeartbeatState::Stop`] otherwise.
    pub state: HeartbeatState,
    /// Why stopped: [`NO_HEARTBEAT`](Self::NO_HEARTBEAT) before any valid datagram,
    /// [`HEARTBEAT_TIMEOUT`](Self::HEARTBEAT_TIMEOUT) when the last valid one is too
    /// old, else the sender's reason. `None` when clear.
    pub reason: Option<String>,
    /// The `seq` of the last valid datagram.
    pub last_seq: Option<u64>,
    /// The time since the last valid datagram was read (wall clock).
    pub since_last: Option<Duration>,
    /// The monitor's counters so far.
    pub counters: MonitorCounters,
}

impl MonitorStatus {
    /// The reason while no valid datagram was ever received.
    pub const NO_HEARTBEAT: &'static str = "no-heartbeat";
    /// The reason when the last valid datagram is older than the timeout.
    pub const HEARTBEAT_TIMEOUT: &'static str = "heartbeat-timeout";

    /// Whether the robot may move.
    pub fn is_clear(&self) -> bool {
        self.state == HeartbeatState::Clear
    }
}

/// The last valid datagram, as the monitor keeps it.
#[derive(Debug)]
struct LastBeat {
    seq: u64,
    state: HeartbeatState,
    reason: Option<String>,
    time_s: f64,
    at: Instant,
}

/// The receiving end of the heartbeat, on the robot side.
///
/// # Fail-safe by absence
///
/// [`poll`](Self::poll) reads every pending datagram without blocking and evaluates:
/// the robot is clear **only** if the most recent *valid* datagram says clear and was
/// read less than [`MonitorConfig::timeout`] ago; otherwise it must stop. The monitor
/// starts stopped (`"no-heartbeat"`). A datagram that is malformed, replayed (`seq` not
/// greater than the last valid one) or foreign (from another address than the
/// expected or first sender) is counted and changes nothing, not even the timeout.
///
/// Arrival times are taken when the monitor reads a datagram, so poll (or
/// [`wait`](Self::wait)) several times per timeout: a datagram left in the socket
/// buffer while the robot loop is stalled looks fresh when it is finally read.
///
/// Replay protection also rejects a restarted sender (its `seq` starts again at 0, and
/// with a new port it is foreign): call [`reset`](Self::reset) to accept it.
///
/// Valid stop datagrams and stopped statuses allocate their reason strings; the
/// receive buffer (1024 bytes) is allocated once.
#[derive(Debug)]
pub struct HeartbeatMonitor {
    socket: UdpSocket,
    local: SocketAddr,
    timeout: Duration,
    expected: Option<SocketAddr>,
    /// The latched sender (the expected source, or the first valid sender).
    peer: Option<SocketAddr>,
    buf: Vec<u8>,
    /// Whether the socket is in non-blocking mode now.
    nonblocking: bool,
    last: Option<LastBeat>,
    counters: MonitorCounters,
}

impl HeartbeatMonitor {
    /// Binds the monitor's UDP socket at `config.bind` (non-blocking).
    ///
    /// # Errors
    /// [`HeartbeatError::InvalidConfig`] from [`MonitorConfig::validate`];
    /// [`HeartbeatError::Io`] if the address cannot be bound.
    pub fn bind(config: &MonitorConfig) -> Result<Self, HeartbeatError> {
        config.validate()?;
        let (socket, local) = open_socket(config.bind, None)?;
        Ok(HeartbeatMonitor {
            socket,
            local,
            timeout: config.timeout,
            expected: config.expected_source,
            peer: config.expected_source,
            buf: vec![0; RECV_BUFFER_BYTES],
            nonblocking: true,
            last: None,
            counters: MonitorCounters::default(),
        })
    }

    /// The address the monitor listens on (with the actual port when bound to port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// The timeout after which a clear expires.
    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    /// The sender accepted: the expected source, or the first sender of a valid
    /// datagram; `None` before.
    pub fn peer(&self) -> Option<SocketAddr> {
        self.peer
    }

    /// The counters so far.
    pub fn counters(&self) -> MonitorCounters {
        self.counters
    }

    /// The `time_s` (sender's stream time, seconds) of the last valid datagram.
    pub fn last_sender_time_s(&self) -> Option<f64> {
        self.last.as_ref().map(|l| l.time_s)
    }

    /// Forgets the last valid datagram and the latched sender (back to
    /// `"no-heartbeat"`, stopped), so that a restarted sender is accepted. The counters
    /// are kept.
    pub fn reset(&mut self) {
        self.last = None;
        self.peer = self.expected;
    }

    /// Reads all pending datagrams without blocking and evaluates the state now.
    ///
    /// # Errors
    /// [`HeartbeatError::Io`] if the socket fails (not for an empty queue).
    pub fn poll(&mut self) -> Result<MonitorStatus, HeartbeatError> {
        self.drain()?;
        Ok(self.status_at(Instant::now()))
    }

    /// Reads all pending datagrams without blocking (their arrival is stamped with the
    /// real clock) and evaluates the state at `now` (for tests and for callers with
    /// their own clock reading).
    ///
    /// # Errors
    /// As [`poll`](Self::poll).
    pub fn poll_at(&mut self, now: Instant) -> Result<MonitorStatus, HeartbeatError> {
        self.drain()?;
        Ok(self.status_at(now))
    }

    /// Blocks until a valid datagram arrives, `max` has passed, or the current clear
    /// expires (whichever is first), then reads whatever else is pending and evaluates
    /// the state. So a robot loop on `wait` learns of a timeout when it happens, not
    /// at the end of `max`. `max == 0` is [`poll`](Self::poll).
    ///
    /// # Errors
    /// As [`poll`](Self::poll).
    pub fn wait(&mut self, max: Duration) -> Result<MonitorStatus, HeartbeatError> {
        let start = Instant::now();
        let mut until = start.checked_add(max);
        // A clear that has not yet expired ends the wait when it expires (only a valid
        // datagram, which ends the wait too, can move the expiry).
        if let Some(expiry) = self.clear_expiry().filter(|&e| e > start) {
            until = Some(until.map_or(expiry, |d| d.min(expiry)));
        }
        loop {
            let now = Instant::now();
            let remaining = match until {
                Some(u) => {
                    let r = u.saturating_duration_since(now);
                    if r.is_zero() {
                        break;
                    }
                    Some(r)
                }
                None => None,
            };
            self.set_nonblocking(false)?;
            self.socket
                .set_read_timeout(remaining)
                .map_err(|e| HeartbeatError::io("set_read_timeout", self.local, e))?;
            match self.socket.recv_from(&mut self.buf) {
                Ok((n, src)) => {
                    if self.handle(n, src, Instant::now()) {
                        break;
                    }
                }
                // The read timeout passed (or woke early): the loop re-checks the time.
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                    ) || Self::is_transient(&e) => {}
                Err(e) => return Err(HeartbeatError::io("recv", self.local, e)),
            }
        }
        self.poll()
    }

    /// Evaluates the state at `now` from what was read so far (no socket access).
    pub fn status_at(&self, now: Instant) -> MonitorStatus {
        let counters = self.counters;
        let Some(last) = &self.last else {
            return MonitorStatus {
                state: HeartbeatState::Stop,
                reason: Some(MonitorStatus::NO_HEARTBEAT.to_owned()),
                last_seq: None,
                since_last: None,
                counters,
            };
        };
        let since = now.saturating_duration_since(last.at);
        let (state, reason) = if since >= self.timeout {
            (
                HeartbeatState::Stop,
                Some(MonitorStatus::HEARTBEAT_TIMEOUT.to_owned()),
            )
        } else {
            (last.state, last.reason.clone())
        };
        MonitorStatus {
            state,
            reason,
            last_seq: Some(last.seq),
            since_last: Some(since),
            counters,
        }
    }

    /// When the current clear expires; `None` unless the last valid datagram is a
    /// clear.
    fn clear_expiry(&self) -> Option<Instant> {
        match &self.last {
            Some(l) if l.state == HeartbeatState::Clear => l.at.checked_add(self.timeout),
            _ => None,
        }
    }

    /// Errors of a UDP receive that say nothing about this socket's health (an ICMP
    /// report for an earlier send, on some platforms).
    fn is_transient(e: &io::Error) -> bool {
        matches!(
            e.kind(),
            io::ErrorKind::ConnectionRefused
                | io::ErrorKind::ConnectionReset
                | io::ErrorKind::Interrupted
        )
    }

    fn set_nonblocking(&mut self, on: bool) -> Result<(), HeartbeatError> {
        if self.nonblocking != on {
            self.socket
                .set_nonblocking(on)
                .map_err(|e| HeartbeatError::io("set_nonblocking", self.local, e))?;
            self.nonblocking = on;
        }
        Ok(())
    }

    /// Reads up to [`MAX_DRAIN`] pending datagrams without blocking.
    fn drain(&mut self) -> Result<(), HeartbeatError> {
        self.set_nonblocking(true)?;
        for _ in 0..MAX_DRAIN {
            match self.socket.recv_from(&mut self.buf) {
                Ok((n, src)) => {
                    self.handle(n, src, Instant::now());
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) if Self::is_transient(&e) => {}
                Err(e) => return Err(HeartbeatError::io("recv", self.local, e)),
            }
        }
        Ok(())
    }

    /// Classifies the datagram `self.buf[..n]` from `src`, read at `at`; returns
    /// whether it was valid.
    fn handle(&mut self, n: usize, src: SocketAddr, at: Instant) -> bool {
        let c = &mut self.counters;
        c.received += 1;
        if self.peer.is_some_and(|p| p != src) {
            c.foreign += 1;
            return false;
        }
        let d = match HeartbeatDatagram::parse(&self.buf[..n.min(self.buf.len())]) {
            Ok(d) => d,
            Err(_) => {
                c.malformed += 1;
                return false;
            }
        };
        if self.last.as_ref().is_some_and(|l| d.seq <= l.seq) {
            c.replayed += 1;
            return false;
        }
        c.valid += 1;
        self.peer = Some(src);
        self.last = Some(LastBeat {
            seq: d.seq,
            state: d.state,
            reason: d.reason,
            time_s: d.time_s,
            at,
        });
        true
    }
}
