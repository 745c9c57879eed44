//! What the pipeline reports: per-window scores, per-hop decisions and stop / clear
//! events, all on one time base, the sample index on the recorder's clock.

use std::borrow::Cow;

use lsw_core::StreamTime;
pub use lsw_detect::EventKind;
use lsw_hw::{StopKind, StopReason};
use serde::{Deserialize, Serialize};

/// Why the pipeline asks the robot to stop.
///
/// Serialised as a short token: `"obstacle"`, `"starting"`, `"fault:<what>"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Reason {
    /// The pipeline has not made its first decision yet (the first 0.3 s context and
    /// the first 0.3 s of scores): no evidence of a clear surface, so not clear.
    Starting,
    /// The detector's mean score reached the threshold: an obstacle is near.
    Obstacle,
    /// The sensing chain failed: the watchdog or the recorder found a fault.
    Fault(Fault),
}

/// A failure of the sensing chain that stops the robot (see [`crate::Watchdog`] for
/// how each is detected).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Fault {
    /// The recorder returned an error it cannot recover from.
    Recorder,
    /// The recorder lost samples, or delivered a block twice or out of order.
    DroppedBlocks,
    /// The samples could not be processed (a front-end or scorer error).
    Processing,
    /// The stop sink failed (the robot may not have heard a stop).
    Sink,
    /// The carrier is too weak: transmitter detached, amplifier off.
    CarrierLoss,
    /// The carrier is stronger than any healthy recording.
    CarrierHigh,
    /// The input is dead: receiver disconnected (or the device went away).
    Disconnect,
    /// Samples at full scale: the input is overdriven.
    Clipping,
    /// NaN or infinite samples.
    NonFinite,
    /// The input's DC level left its band.
    DcDrift,
    /// No block for longer than the limit (wall clock), or a recorder time-out.
    Stall,
    /// A block's processing ended later than the limit (wall clock).
    Deadline,
}

/// Every fault, in the order of [`Fault`]'s variants.
pub const ALL_FAULTS: [Fault; 12] = [
    Fault::Recorder,
    Fault::DroppedBlocks,
    Fault::Processing,
    Fault::Sink,
    Fault::CarrierLoss,
    Fault::CarrierHigh,
    Fault::Disconnect,
    Fault::Clipping,
    Fault::NonFinite,
    Fault::DcDrift,
    Fault::Stall,
    Fault::Deadline,
];

impl Fault {
    /// The token after `fault:`: `"recorder"`, `"dropped-blocks"`, `"processing"`,
    /// `"sink"`, `"carrier-loss"`, `"carrier-high"`, `"disconnect"`, `"clipping"`,
    /// `"non-finite"`, `"dc-drift"`, `"stall"`, `"deadline"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Fault::Recorder => "recorder",
            Fault::DroppedBlocks => "dropped-blocks",
            Fault::Processing => "processing",
            Fault::Sink => "sink",
            Fault::CarrierLoss => "carrier-loss",
            Fault::CarrierHigh => "carrier-high",
            Fault::Disconnect => "disconnect",
            Fault::Clipping => "clipping",
            Fault::NonFinite => "non-finite",
            Fault::DcDrift => "dc-drift",
            Fault::Stall => "stall",
            Fault::Deadline => "deadline",
        }
    }

    /// The reason token, `"fault:<token>"`.
    pub fn reason_str(self) -> &'static str {
        match self {
            Fault::Recorder => "fault:recorder",
            Fault::DroppedBlocks => "fault:dropped-blocks",
            Fault::Processing => "fault:processing",
            Fault::Sink => "fault:sink",
            Fault::CarrierLoss => "fault:carrier-loss",
            Fault::CarrierHigh => "fault:carrier-high",
            Fault::Disconnect => "fault:disconnect",
            Fault::Clipping => "fault:clipping",
            Fault::NonFinite => "fault:non-finite",
            Fault::DcDrift => "fault:dc-drift",
            Fault::Stall => "fault:stall",
            Fault::Deadline => "fault:deadline",
        }
    }
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Reason {
    /// The token: `"starting"`, `"obstacle"`, or `"fault:<what>"` ([`Fault::reason_str`]).
    pub fn as_str(self) -> &'static str {
        match self {
            Reason::Starting => "starting",
            Reason::Obstacle => "obstacle",
            Reason::Fault(f) => f.reason_str(),
        }
    }

    /// The reason as the hardware layer's [`StopReason`] (no allocation): the kind is
    /// `Obstacle` or `Fault`, the message the token.
    pub fn stop_reason(self) -> StopReason {
        let kind = match self {
            Reason::Obstacle => StopKind::Obstacle,
            Reason::Starting | Reason::Fault(_) => StopKind::Fault,
        };
        StopReason {
            kind,
            message: Cow::Borrowed(self.as_str()),
        }
    }
}

impl std::fmt::Display for Reason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Serialize for Reason {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for Reason {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = Cow::<'de, str>::deserialize(d)?;
        match s.as_ref() {
            "starting" => return Ok(Reason::Starting),
            "obstacle" => return Ok(Reason::Obstacle),
            _ => {}
        }
        ALL_FAULTS
            .iter()
            .find(|f| f.reason_str() == s.as_ref())
            .map(|&f| Reason::Fault(f))
            .ok_or_else(|| serde::de::Error::custom(format!("unknown reason {s:?}")))
    }
}

/// Whether the robot may move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum State {
    /// Nothing near and the chain healthy: the robot may move.
    Clear,
    /// Stop, for the reason given.
    Stop(Reason),
}

impl State {
    /// Whether this is a stop.
    pub fn is_stop(self) -> bool {
        matches!(self, State::Stop(_))
    }
}

/// One 0.01 s window's score.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WindowScore {
    /// The window's number, 0 for the first window of the stream.
    pub index: u64,
    /// The first sample of the window on the recorder's clock.
    pub start_sample: u64,
    /// One past the last sample of the window (its exclusive end).
    pub end: StreamTime,
    /// p(obstacle) in `[0, 1]`.
    pub score: f32,
    /// The arm's own-link clearance during the window (m, its least value over the
    /// window's samples), when the pipeline has that input ([`crate::Pipeline::with_own`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clearance_m: Option<f64>,
}

/// One 0.1 s decision of the detector over the last 0.3 s of window scores.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DecisionInfo {
    /// The decision's number, 0 for the first.
    pub index: u64,
    /// The window whose score completed it.
    pub window: u64,
    /// The first sample averaged (start of the oldest window).
    pub start_sample: u64,
    /// One past the last sample averaged (the decision's time).
    pub end: StreamTime,
    /// The mean score of the averaged windows.
    pub mean: f64,
    /// The threshold it was taken at: the detector's, or its own-link guard's while
    /// the guard applied ([`lsw_detect::OwnGuard`]).
    pub threshold: f64,
    /// Whether `mean >= threshold`.
    pub positive: bool,
}

/// A change of the pipeline's [`State`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Stop or clear.
    pub kind: EventKind,
    /// Why (for a clear: the reason of the stop it ends).
    pub reason: Reason,
    /// When: the end of the decision that caused it, or for a fault the end of the
    /// samples that showed it (the check chunk, the block, or the gap).
    pub at: StreamTime,
    /// The decision's mean score (NaN for a fault before any decision).
    pub score: f64,
    /// The 0.1 s decision that caused it, if it was a decision.
    pub decision: Option<DecisionInfo>,
}

impl Event {
    /// Seconds on the recorder's clock.
    pub fn time_s(&self) -> f64 {
        self.at.seconds()
    }

    /// Writes the event as one JSON line, exactly
    /// `{"event":"stop"|"clear","time_s":T,"reason":"...","score":S}` (`score` is
    /// `null` when not finite). Writes into a caller-owned buffer (cleared first), so a
    /// caller that reuses it allocates nothing once it is large enough.
    pub fn write_json_line(&self, out: &mut String) {
        use std::fmt::Write;
        out.clear();
        let kind = match self.kind {
            EventKind::Stop => "stop",
            EventKind::Clear => "clear",
        };
        let _ = write!(
            out,
            "{{\"event\":\"{kind}\",\"time_s\":{},\"reason\":\"{}\",\"score\":",
            json_f64(self.time_s()),
            self.reason.as_str()
        );
        if self.score.is_finite() {
            let _ = write!(out, "{}", json_f64(self.score));
        } else {
            out.push_str("null");
        }
        out.push_str("}\n");
    }
}

/// A finite f64 formatted so that JSON parsers read it back exactly (Rust's shortest
/// round-trip form, which never uses exponents JSON rejects).
fn json_f64(x: f64) -> JsonF64 {
    JsonF64(x)
}

struct JsonF64(f64);

impl std::fmt::Display for JsonF64 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.0.is_finite() {
            // `{:?}` always includes a decimal point or exponent, both valid JSON.
            write!(f, "{:?}", self.0)
        } else {
            f.write_str("null")
        }
    }
}

/// One output of [`crate::Pipeline::step`], in stream order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Output<'a> {
    /// A window was scored.
    Window(&'a WindowScore),
    /// The detector decided.
    Decision(&'a DecisionInfo),
    /// The state changed.
    Event(&'a Event),
}
