//! The UDP heartbeat stop transport, over 127.0.0.1 only (port 0 everywhere).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::{SocketAddr, UdpSocket};
use std::thread::sleep;
use std::time::{Duration, Instant};

use lsw_hw::{StopKind, StopReason, StopSink};

use lsw_core::ErrorKind;
use lsw_runtime::{
    HeartbeatConfig, HeartbeatDatagram, HeartbeatError, HeartbeatMonitor, HeartbeatState,
    MonitorConfig, MonitorCounters, MonitorStatus, UdpHeartbeat,
};
use proptest::prelude::*;
use serde_json::Value;

const OBSTACLE: StopReason = StopReason::new(StopKind::Obstacle, "obstacle");

fn any_port() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

fn monitor(timeout_ms: u64, expected_source: Option<SocketAddr>) -> HeartbeatMonitor {
    HeartbeatMonitor::bind(&MonitorConfig {
        bind: any_port(),
        timeout: Duration::from_millis(timeout_ms),
        expected_source,
    })
    .unwrap()
}

fn sender(target: SocketAddr, period_ms: u64) -> UdpHeartbeat {
    UdpHeartbeat::new(&HeartbeatConfig {
        target,
        bind: any_port(),
        period: Duration::from_millis(period_ms),
    })
    .unwrap()
}

/// A raw socket standing in for a sender (legitimate or not).
fn raw() -> UdpSocket {
    UdpSocket::bind(any_port()).unwrap()
}

fn raw_send(s: &UdpSocket, to: SocketAddr, bytes: &[u8]) {
    assert_eq!(s.send_to(bytes, to).unwrap(), bytes.len());
}

/// A raw socket the sender talks to, with a read timeout so no test can hang.
fn raw_target() -> UdpSocket {
    let s = raw();
    s.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
    s
}

fn recv_datagram(s: &UdpSocket) -> Vec<u8> {
    let mut buf = [0u8; 2048];
    let (n, _) = s.recv_from(&mut buf).unwrap();
    buf[..n].to_vec()
}

fn clear_bytes(seq: u64, time_s: f64) -> Vec<u8> {
    HeartbeatDatagram::clear(seq, time_s).to_bytes()
}

fn stop_bytes(seq: u64, reason: &str, time_s: f64) -> Vec<u8> {
    HeartbeatDatagram::stop(seq, reason, time_s).to_bytes()
}

/// Polls until the monitor has received `n` datagrams in all (bounded: 2 s).
fn poll_until_received(m: &mut HeartbeatMonitor, n: u64) -> MonitorStatus {
    let start = Instant::now();
    loop {
        let st = m.poll().unwrap();
        if st.counters.received >= n || start.elapsed() > Duration::from_secs(2) {
            return st;
        }
        sleep(Duration::from_millis(1));
    }
}

fn sum(c: &MonitorCounters) -> u64 {
    c.valid + c.malformed + c.replayed + c.foreign
}

// ---------------------------------------------------------------------------------
// 1. format

#[test]
fn datagram_round_trip_and_exact_format() {
    let stop = HeartbeatDatagram::stop(7, "fault:carrier-loss", 1.5);
    let bytes = stop.to_bytes();
    assert_eq!(
        std::str::from_utf8(&bytes).unwrap(),
        r#"{"seq":7,"state":"stop","reason":"fault:carrier-loss","time_s":1.5}"#
    );
    assert_eq!(HeartbeatDatagram::parse(&bytes).unwrap(), stop);

    let clear = HeartbeatDatagram::clear(0, 0.0);
    let bytes = clear.to_bytes();
    assert_eq!(
        std::str::from_utf8(&bytes).unwrap(),
        r#"{"seq":0,"state":"clear","reason":null,"time_s":0.0}"#
    );
    assert_eq!(HeartbeatDatagram::parse(&bytes).unwrap(), clear);

    // the keys and types, as a generic JSON reader sees them
    let v: Value = serde_json::from_slice(&stop.to_bytes()).unwrap();
    let obj = v.as_object().unwrap();
    let mut keys: Vec<&str> = obj.keys().map(String::as_str).collect();
    keys.sort_unstable();
    assert_eq!(keys, ["reason", "seq", "state", "time_s"]);
    assert_eq!(obj["seq"], Value::from(7u64));
    assert_eq!(obj["state"], Value::from("stop"));
    assert_eq!(obj["reason"], Value::from("fault:carrier-loss"));
    assert_eq!(obj["time_s"], Value::from(1.5));
    let v: Value = serde_json::from_slice(&clear.to_bytes()).unwrap();
    assert_eq!(v["reason"], Value::Null);
    assert_eq!(v["state"], Value::from("clear"));

    // write_to appends to a caller buffer
    let mut buf = b"xx".to_vec();
    clear.write_to(&mut buf);
    assert_eq!(&buf[2..], &clear.to_bytes()[..]);

    // escapes and non-ASCII survive
    let odd = HeartbeatDatagram::stop(u64::MAX, "a \"quoted\" \\ é ✓ \n", 1e300);
    assert_eq!(HeartbeatDatagram::parse(&odd.to_bytes()).unwrap(), odd);
    assert_eq!(HeartbeatState::Clear.to_string(), "clear");
    assert_eq!(HeartbeatState::Stop.to_string(), "stop");
}

#[test]
fn the_sender_writes_the_exact_format() {
    let target = raw_target();
    let mut hb = sender(target.local_addr().unwrap(), 1000);
    hb.stop(
        &StopReason::new(StopKind::Fault, "fault:carrier-loss"),
        Duration::from_millis(2500),
    )
    .unwrap();
    assert_eq!(
        recv_datagram(&target),
        br#"{"seq":0,"state":"stop","reason":"fault:carrier-loss","time_s":2.5}"#
    );
    hb.resume(Duration::from_millis(2750)).unwrap();
    assert_eq!(
        recv_datagram(&target),
        br#"{"seq":1,"state":"clear","reason":null,"time_s":2.75}"#
    );
    assert_eq!(hb.sent(), 2);
    assert_eq!(hb.next_seq(), 2);
    assert_eq!(hb.state(), Some(HeartbeatState::Clear));
}

#[test]
fn the_sender_sends_reason_changes_at_once_and_sanitises_reasons() {
    let target = raw_target();
    let mut hb = sender(target.local_addr().unwrap(), 1000);
    let t = Duration::from_secs(1);
    hb.stop(&OBSTACLE, t).unwrap();
    hb.stop(&OBSTACLE, t).unwrap(); // same: within the period, nothing sent
    assert_eq!(hb.sent(), 1);
    // another reason is a change: sent at once
    hb.stop(&StopReason::new(StopKind::Contact, "contact"), t)
        .unwrap();
    assert_eq!(hb.sent(), 2);
    // the same message under another kind is the same wire reason: not a change
    hb.stop(&StopReason::new(StopKind::Manual, "contact"), t)
        .unwrap();
    assert_eq!(hb.sent(), 2);
    // an empty message falls back to the kind's name
    hb.stop(&StopReason::new(StopKind::Watchdog, ""), t)
        .unwrap();
    // control characters become spaces, long messages are cut
    hb.stop(&StopReason::new(StopKind::Fault, "a\nb\tc"), t)
        .unwrap();
    let long = "é".repeat(300);
    hb.stop(&StopReason::with_message(StopKind::Fault, long), t)
        .unwrap();
    let quotes = "\"".repeat(300);
    hb.stop(&StopReason::with_message(StopKind::Fault, quotes), t)
        .unwrap();
    assert_eq!(hb.sent(), 6);

    let reasons: Vec<String> = (0..6)
        .map(|_| {
            let d = HeartbeatDatagram::parse(&recv_datagram(&target)).unwrap();
            assert_eq!(d.state, HeartbeatState::Stop);
            d.reason.unwrap()
        })
        .collect();
    assert_eq!(reasons[0], "obstacle");
    assert_eq!(reasons[1], "contact");
    assert_eq!(reasons[2], "watchdog");
    assert_eq!(reasons[3], "a b c");
    assert_eq!(reasons[4], "é".repeat(HeartbeatDatagram::MAX_REASON_CHARS));
    assert_eq!(
        reasons[5],
        "\"".repeat(HeartbeatDatagram::MAX_REASON_BYTES / 2)
    );
}

#[test]
fn the_sender_works_through_the_stop_sink_trait() {
    fn drive<S: StopSink>(sink: &mut S) -> Result<(), S::Error> {
        sink.stop(&OBSTACLE, Duration::ZERO)?;
        sink.resume(Duration::from_millis(10))
    }
    let target = raw_target();
    let mut hb = sender(target.local_addr().unwrap(), 20);
    drive(&mut hb).unwrap();
    drive(&mut &mut hb).unwrap();
    assert_eq!(hb.sent(), 4);
    assert!(hb.send_now().unwrap());
    assert_eq!(hb.sent(), 5);
    assert_eq!(hb.target(), target.local_addr().unwrap());
    assert_eq!(hb.period(), Duration::from_millis(20));
    assert_ne!(hb.local_addr().port(), 0);

    // nothing to send before the first report
    let mut fresh = sender(target.local_addr().unwrap(), 20);
    assert!(!fresh.send_now().unwrap());
    assert_eq!(fresh.sent(), 0);
}

// ---------------------------------------------------------------------------------
// 2. parse rejects bad input

fn reject(bytes: &[u8]) -> HeartbeatError {
    match HeartbeatDatagram::parse(bytes) {
        Ok(d) => panic!("{:?} parsed as {d:?}", String::from_utf8_lossy(bytes)),
        Err(e) => {
            assert_eq!(e.kind(), ErrorKind::InvalidInput);
            assert!(!e.is_retryable());
            e
        }
    }
}

fn field_of(e: &HeartbeatError) -> &'static str {
    match e {
        HeartbeatError::InvalidField { field, .. } => field,
        other => panic!("expected InvalidField, got {other:?}"),
    }
}

#[test]
fn parse_rejects_each_bad_input_class() {
    // too long: a valid object padded with whitespace to 513 bytes; 512 is fine
    let base = br#"{"seq":1,"state":"clear","reason":null,"time_s":1.0}"#;
    let mut padded = base.to_vec();
    padded.resize(HeartbeatDatagram::MAX_DATAGRAM_BYTES, b' ');
    assert!(HeartbeatDatagram::parse(&padded).is_ok());
    padded.push(b' ');
    assert!(matches!(
        reject(&padded),
        HeartbeatError::TooLong { len: 513, max: 512 }
    ));

    // not UTF-8
    let mut bad = base.to_vec();
    bad[30] = 0xff;
    assert!(matches!(
        reject(&bad),
        HeartbeatError::InvalidUtf8 { valid_up_to: 30 }
    ));
    assert!(matches!(
        reject(b"\xc3"),
        HeartbeatError::InvalidUtf8 { .. }
    ));

    // not JSON, or not the right JSON
    for text in [
        "",
        "{",
        "null",
        "[]",
        "{}",
        r#"{"seq":1,"state":"clear","reason":null,"time_s":1.0} x"#,
        r#"{"seq":1,"state":"clear","reason":null,"time_s":1.0,"extra":1}"#, // unknown
        r#"{"seq":1,"seq":2,"state":"clear","reason":null,"time_s":1.0}"#,   // duplicate
        r#"{"seq":-1,"state":"clear","reason":null,"time_s":1.0}"#,
        r#"{"seq":1.5,"state":"clear","reason":null,"time_s":1.0}"#,
        r#"{"seq":18446744073709551616,"state":"clear","reason":null,"time_s":1.0}"#,
        r#"{"seq":"1","state":"clear","reason":null,"time_s":1.0}"#,
        r#"{"state":"clear","reason":null,"time_s":1.0}"#, // no seq
        r#"{"seq":1,"reason":null,"time_s":1.0}"#,         // no state
        r#"{"seq":1,"state":"clear","reason":null}"#,      // no time
        r#"{"seq":1,"state":"go","reason":null,"time_s":1.0}"#,
        r#"{"seq":1,"state":"Clear","reason":null,"time_s":1.0}"#,
        r#"{"seq":1,"state":"stop","reason":7,"time_s":1.0}"#,
        r#"{"seq":1,"state":"clear","reason":null,"time_s":null}"#,
        r#"{"seq":1,"state":"clear","reason":null,"time_s":NaN}"#,
        r#"{"seq":1,"state":"clear","reason":null,"time_s":Infinity}"#,
        r#"{"seq":1,"state":"clear","reason":null,"time_s":1e400}"#,
    ] {
        assert!(
            matches!(reject(text.as_bytes()), HeartbeatError::Json { .. }),
            "{text}"
        );
    }

    // JSON-valid, rule-invalid
    let e = reject(br#"{"seq":1,"state":"clear","reason":null,"time_s":-0.5}"#);
    assert_eq!(field_of(&e), "time_s");
    for text in [
        r#"{"seq":1,"state":"stop","reason":null,"time_s":1.0}"#,
        r#"{"seq":1,"state":"stop","time_s":1.0}"#,
        r#"{"seq":1,"state":"stop","reason":"","time_s":1.0}"#,
        r#"{"seq":1,"state":"clear","reason":"obstacle","time_s":1.0}"#,
    ] {
        assert_eq!(field_of(&reject(text.as_bytes())), "reason", "{text}");
    }
    let at_limit = HeartbeatDatagram::stop(1, "r".repeat(200), 1.0);
    assert!(HeartbeatDatagram::parse(&at_limit.to_bytes()).is_ok());
    let over = HeartbeatDatagram::stop(1, "r".repeat(201), 1.0);
    assert_eq!(field_of(&reject(&over.to_bytes())), "reason");
    // 100 characters but 600 encoded bytes: over the byte budget of the reason
    let controls = HeartbeatDatagram::stop(1, "\u{1}".repeat(100), 1.0);
    assert!(controls.to_bytes().len() > HeartbeatDatagram::MAX_DATAGRAM_BYTES);
    assert_eq!(field_of(&controls.validate().unwrap_err()), "reason");
    let quotes = HeartbeatDatagram::stop(1, "\"".repeat(201), 1.0);
    assert_eq!(field_of(&quotes.validate().unwrap_err()), "reason");
    // 200 characters, 400 encoded bytes: accepted
    let quotes = HeartbeatDatagram::stop(1, "\"".repeat(200), 1.0);
    assert!(HeartbeatDatagram::parse(&quotes.to_bytes()).is_ok());
    // 200 two-byte characters: 400 bytes, accepted
    let accents = HeartbeatDatagram::stop(1, "é".repeat(200), 1.0);
    assert!(HeartbeatDatagram::parse(&accents.to_bytes()).is_ok());

    // non-finite times cannot be encoded: they come out as null and are rejected
    for t in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let d = HeartbeatDatagram::clear(1, t);
        assert_eq!(field_of(&d.validate().unwrap_err()), "time_s");
        assert!(HeartbeatDatagram::parse(&d.to_bytes()).is_err());
    }

    // accepted variations: whitespace, key order, a missing null reason
    for text in [
        " { \"time_s\" : 2 , \"state\" : \"clear\" , \"seq\" : 3 } \n",
        r#"{"seq":3,"state":"clear","time_s":2}"#,
        r#"{"seq":3,"state":"clear","reason":null,"time_s":2e0}"#,
    ] {
        assert_eq!(
            HeartbeatDatagram::parse(text.as_bytes()).unwrap(),
            HeartbeatDatagram::clear(3, 2.0)
        );
    }
}

/// Equal, except that `time_s` may differ in the last bits: serde_json's default float
/// parser (without its `float_roundtrip` feature) is exact only up to about 15
/// significant digits. The sender writes whole microseconds, which parse exactly.
fn assert_same(a: &HeartbeatDatagram, b: &HeartbeatDatagram) {
    assert_eq!((a.seq, a.state, &a.reason), (b.seq, b.state, &b.reason));
    let tol = 4.0 * f64::EPSILON * a.time_s.abs().max(b.time_s.abs());
    assert!(
        (a.time_s - b.time_s).abs() <= tol,
        "time_s {} vs {}",
        a.time_s,
        b.time_s
    );
}

/// Parses `bytes`; if it parses, the re-encoding parses to the same value.
fn check_round_trip(bytes: &[u8]) -> Option<HeartbeatDatagram> {
    let d = HeartbeatDatagram::parse(bytes).ok()?;
    let again = d.to_bytes();
    assert!(again.len() <= HeartbeatDatagram::MAX_DATAGRAM_BYTES);
    assert_same(&HeartbeatDatagram::parse(&again).unwrap(), &d);
    Some(d)
}

fn json_fragment() -> impl Strategy<Value = String> {
    prop_oneof![
        Just(r#"{"seq":"#.to_string()),
        Just(r#""state":"stop""#.to_string()),
        Just(r#""state":"clear""#.to_string()),
        Just(r#""reason":"#.to_string()),
        Just(r#""time_s":"#.to_string()),
        Just("null".to_string()),
        Just(",".to_string()),
        Just("}".to_string()),
        Just("\"".to_string()),
        "[0-9.e-]{1,6}",
        ".{0,8}",
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn parse_of_random_bytes_never_panics_and_round_trips(
        bytes in proptest::collection::vec(any::<u8>(), 0..700)
    ) {
        check_round_trip(&bytes);
    }

    #[test]
    fn parse_of_random_json_pieces_never_panics_and_round_trips(
        parts in proptest::collection::vec(json_fragment(), 0..12)
    ) {
        check_round_trip(parts.concat().as_bytes());
    }

    #[test]
    fn parse_follows_the_rules_on_structured_input(
        seq in any::<u64>(),
        stop in any::<bool>(),
        reason in proptest::option::of(proptest::collection::vec(any::<char>(), 0..260)),
        time_s in prop_oneof![any::<f64>(), 0.0..1e7f64, Just(0.0), Just(-0.0)],
    ) {
        let reason: Option<String> = reason.map(|r| r.into_iter().collect());
        let d = HeartbeatDatagram {
            seq,
            state: if stop { HeartbeatState::Stop } else { HeartbeatState::Clear },
            reason: reason.clone(),
            time_s,
        };
        let text = serde_json::json!({
            "seq": seq,
            "state": if stop { "stop" } else { "clear" },
            "reason": reason,
            "time_s": time_s,
        })
        .to_string();
        let expect_ok = time_s.is_finite()
            && time_s >= 0.0
            && text.len() <= HeartbeatDatagram::MAX_DATAGRAM_BYTES
            && match (stop, &reason) {
                (false, None) => true,
                (true, Some(r)) => {
                    !r.is_empty() && r.chars().count() <= HeartbeatDatagram::MAX_REASON_CHARS
                        && serde_json::to_string(r).unwrap().len() - 2
                            <= HeartbeatDatagram::MAX_REASON_BYTES
                }
                _ => false,
            };
        let got = check_round_trip(text.as_bytes());
        prop_assert_eq!(got.is_some(), expect_ok, "{}", text);
        if let Some(g) = got {
            assert_same(&g, &d);
        }
        // a valid datagram always encodes within the limit and parses back
        if d.validate().is_ok() {
            prop_assert!(d.to_bytes().len() <= HeartbeatDatagram::MAX_DATAGRAM_BYTES);
            assert_same(&HeartbeatDatagram::parse(&d.to_bytes()).unwrap(), &d);
        }
        // times as the sender writes them (whole microseconds) parse back exactly
        let us = HeartbeatDatagram::clear(seq, (seq % (1u64 << 50)) as f64 / 1e6);
        prop_assert_eq!(HeartbeatDatagram::parse(&us.to_bytes()).unwrap(), us);
    }
}

// ---------------------------------------------------------------------------------
// 3. end to end

#[test]
fn end_to_end_rate_limited_beats_immediate_stop_then_timeout() {
    let period = Duration::from_millis(20);
    let timeout = Duration::from_millis(100);
    let mut m = monitor(100, None);
    let st = m.poll().unwrap();
    assert_eq!(st.state, HeartbeatState::Stop);
    assert_eq!(st.reason.as_deref(), Some(MonitorStatus::NO_HEARTBEAT));
    assert_eq!((st.last_seq, st.since_last), (None, None));

    let mut hb = sender(m.local_addr(), 20);

    // clear, reported every ~5 ms for ~200 ms
    let start = Instant::now();
    let (mut calls, mut clear_polls, mut polls) = (0u64, 0u64, 0u64);
    while start.elapsed() < Duration::from_millis(200) {
        hb.resume(start.elapsed()).unwrap();
        calls += 1;
        sleep(Duration::from_millis(5));
        let st = m.poll().unwrap();
        polls += 1;
        clear_polls += u64::from(st.is_clear());
    }
    let elapsed = start.elapsed();
    let sent = hb.sent();
    let bound = (elapsed.as_secs_f64() / period.as_secs_f64()).floor() as u64 + 1;
    assert!(sent >= 3, "only {sent} beats in {elapsed:?}");
    assert!(
        sent <= bound,
        "{sent} beats in {elapsed:?} from {calls} calls: more than one per period"
    );
    assert!(
        clear_polls * 2 >= polls,
        "clear in only {clear_polls} of {polls} polls"
    );
    let st = poll_until_received(&mut m, sent);
    assert_eq!(st.counters.received, sent);
    assert_eq!(st.counters.valid, sent);
    assert_eq!(m.peer(), Some(hb.local_addr()));

    // a beat now, so the stop below falls well inside a period
    assert!(hb.send_now().unwrap());
    let st = m.wait(Duration::from_millis(500)).unwrap();
    assert!(st.is_clear(), "{st:?}");
    assert_eq!(st.reason, None);

    // stop: on the wire at once, not a period later
    let before = hb.sent();
    let t_stop = Instant::now();
    hb.stop(&OBSTACLE, start.elapsed()).unwrap();
    assert_eq!(hb.sent(), before + 1, "the stop was not sent at once");
    hb.stop(&OBSTACLE, start.elapsed()).unwrap();
    if t_stop.elapsed() < period / 2 {
        assert_eq!(hb.sent(), before + 1, "a repeated stop was sent at once");
    }
    let w = Instant::now();
    let st = m.wait(Duration::from_millis(1000)).unwrap();
    assert!(
        w.elapsed() < Duration::from_millis(500),
        "{:?}",
        w.elapsed()
    );
    assert_eq!(st.state, HeartbeatState::Stop);
    assert_eq!(st.reason.as_deref(), Some("obstacle"));
    assert_eq!(st.last_seq, Some(hb.next_seq() - 1));

    // clear again, then silence
    hb.resume(start.elapsed()).unwrap();
    let st = m.wait(Duration::from_millis(1000)).unwrap();
    assert!(st.is_clear(), "{st:?}");
    let last_seq = hb.next_seq() - 1;
    assert_eq!(st.last_seq, Some(last_seq));
    let now = Instant::now();
    let arrival = now - m.poll_at(now).unwrap().since_last.unwrap();

    // the evaluation rule, at exact instants relative to the arrival
    let at = |m: &mut HeartbeatMonitor, ms: u64| m.poll_at(arrival + Duration::from_millis(ms));
    let st = at(&mut m, 30).unwrap();
    assert!(st.is_clear());
    assert_eq!(st.since_last, Some(Duration::from_millis(30)));
    assert!(at(&mut m, 99).unwrap().is_clear());
    let st = at(&mut m, 100).unwrap();
    assert_eq!(st.state, HeartbeatState::Stop);
    assert_eq!(st.reason.as_deref(), Some(MonitorStatus::HEARTBEAT_TIMEOUT));

    // and in real time: clear at ~30 ms (if the machine kept up), stopped at 250 ms
    sleep((arrival + Duration::from_millis(30)).saturating_duration_since(Instant::now()));
    let st = m.poll().unwrap();
    if st.since_last.unwrap() < timeout - Duration::from_millis(20) {
        assert!(st.is_clear(), "{st:?}");
    }
    sleep((arrival + Duration::from_millis(250)).saturating_duration_since(Instant::now()));
    let st = m.poll().unwrap();
    assert_eq!(st.state, HeartbeatState::Stop);
    assert_eq!(st.reason.as_deref(), Some(MonitorStatus::HEARTBEAT_TIMEOUT));
    assert_eq!(st.last_seq, Some(last_seq));
    assert!(st.since_last.unwrap() >= Duration::from_millis(250));
    assert_eq!(st.counters.received, hb.sent());
    assert_eq!(m.last_sender_time_s().map(|t| t >= 0.2), Some(true));
}

#[test]
fn wait_returns_when_the_clear_expires_not_at_max() {
    let mut m = monitor(80, None);
    let mut hb = sender(m.local_addr(), 20);
    hb.resume(Duration::ZERO).unwrap();
    assert!(m.wait(Duration::from_secs(2)).unwrap().is_clear());
    let t = Instant::now();
    let st = m.wait(Duration::from_secs(3)).unwrap();
    let waited = t.elapsed();
    assert_eq!(st.reason.as_deref(), Some(MonitorStatus::HEARTBEAT_TIMEOUT));
    assert!(waited < Duration::from_millis(1500), "{waited:?}");
    // while stopped, wait honours max (here short) and still says stop
    let t = Instant::now();
    let st = m.wait(Duration::from_millis(30)).unwrap();
    assert!(t.elapsed() >= Duration::from_millis(25));
    assert_eq!(st.state, HeartbeatState::Stop);
    assert_eq!(m.wait(Duration::ZERO).unwrap().state, HeartbeatState::Stop);
}

// ---------------------------------------------------------------------------------
// 4. malformed, replayed, foreign

#[test]
fn malformed_replayed_and_foreign_datagrams_are_counted_and_ignored() {
    let legit = raw();
    let intruder = raw();
    let mut m = monitor(10_000, Some(legit.local_addr().unwrap()));
    let to = m.local_addr();

    // malformed from the expected source: no state change
    raw_send(&legit, to, b"not json");
    raw_send(
        &legit,
        to,
        br#"{"seq":1,"state":"clear","reason":null,"time_s":-1}"#,
    );
    let st = poll_until_received(&mut m, 2);
    assert_eq!(st.counters.malformed, 2);
    assert_eq!(st.reason.as_deref(), Some(MonitorStatus::NO_HEARTBEAT));

    // a valid clear: clear
    raw_send(&legit, to, &clear_bytes(5, 1.0));
    let st = poll_until_received(&mut m, 3);
    assert!(st.is_clear(), "{st:?}");
    assert_eq!(st.last_seq, Some(5));

    // a valid stop
    raw_send(&legit, to, &stop_bytes(6, "contact", 1.1));
    let st = poll_until_received(&mut m, 4);
    assert_eq!(st.reason.as_deref(), Some("contact"));

    // replays of the old clear, and an older seq: ignored, still stopped
    raw_send(&legit, to, &clear_bytes(5, 1.0));
    raw_send(&legit, to, &clear_bytes(6, 1.2));
    raw_send(&legit, to, &clear_bytes(0, 1.3));
    let st = poll_until_received(&mut m, 7);
    assert_eq!(st.counters.replayed, 3);
    assert_eq!(st.state, HeartbeatState::Stop);
    assert_eq!(st.reason.as_deref(), Some("contact"));
    assert_eq!(st.last_seq, Some(6));

    // a forged clear from another socket, even with a fresh seq: ignored
    raw_send(&intruder, to, &clear_bytes(100, 2.0));
    let st = poll_until_received(&mut m, 8);
    assert_eq!(st.counters.foreign, 1);
    assert_eq!(st.state, HeartbeatState::Stop);
    assert_eq!(st.last_seq, Some(6));

    // the legitimate sender can still clear
    raw_send(&legit, to, &clear_bytes(7, 2.1));
    let st = poll_until_received(&mut m, 9);
    assert!(st.is_clear());
    assert_eq!(
        st.counters,
        MonitorCounters {
            received: 9,
            valid: 3,
            malformed: 2,
            replayed: 3,
            foreign: 1,
        }
    );
    assert_eq!(sum(&st.counters), st.counters.received);
}

#[test]
fn ignored_datagrams_do_not_refresh_the_timeout() {
    let legit = raw();
    let mut m = monitor(100, Some(legit.local_addr().unwrap()));
    let to = m.local_addr();
    raw_send(&legit, to, &clear_bytes(1, 0.0));
    let st = poll_until_received(&mut m, 1);
    assert!(st.is_clear());
    let now = Instant::now();
    let arrival = now - m.poll_at(now).unwrap().since_last.unwrap();
    // only junk, replays and foreign datagrams from here on
    let intruder = raw();
    raw_send(&legit, to, &clear_bytes(1, 0.0));
    raw_send(&legit, to, b"{}");
    raw_send(&intruder, to, &clear_bytes(2, 0.0));
    let st = poll_until_received(&mut m, 4);
    assert_eq!(sum(&st.counters), 4);
    let later = m.poll_at(arrival + Duration::from_millis(100)).unwrap();
    assert_eq!(
        later.reason.as_deref(),
        Some(MonitorStatus::HEARTBEAT_TIMEOUT)
    );
    assert_eq!(later.since_last, Some(Duration::from_millis(100)));
}

#[test]
fn a_forged_clear_from_a_foreign_socket_does_not_clear_a_never_heard_monitor() {
    let legit = raw();
    let intruder = raw();
    let mut m = monitor(1000, Some(legit.local_addr().unwrap()));
    raw_send(&intruder, m.local_addr(), &clear_bytes(0, 0.0));
    raw_send(&intruder, m.local_addr(), &clear_bytes(1, 0.0));
    let st = poll_until_received(&mut m, 2);
    assert_eq!(st.state, HeartbeatState::Stop);
    assert_eq!(st.reason.as_deref(), Some(MonitorStatus::NO_HEARTBEAT));
    assert_eq!(st.counters.foreign, 2);
    assert_eq!(st.counters.valid, 0);
    assert_eq!(m.peer(), Some(legit.local_addr().unwrap()));
}

#[test]
fn without_expected_source_the_first_valid_sender_is_latched() {
    let first = raw();
    let second = raw();
    let mut m = monitor(1000, None);
    let to = m.local_addr();
    // junk does not latch a sender
    raw_send(&second, to, b"junk");
    poll_until_received(&mut m, 1);
    assert_eq!(m.peer(), None);
    raw_send(&first, to, &stop_bytes(0, "manual", 0.0));
    let st = poll_until_received(&mut m, 2);
    assert_eq!(st.reason.as_deref(), Some("manual"));
    assert_eq!(m.peer(), Some(first.local_addr().unwrap()));
    raw_send(&second, to, &clear_bytes(1, 0.0));
    let st = poll_until_received(&mut m, 3);
    assert_eq!(st.counters.foreign, 1);
    assert_eq!(st.state, HeartbeatState::Stop);

    // a restarted sender (seq from 0 again, new port) needs a reset
    m.reset();
    assert_eq!(m.peer(), None);
    assert_eq!(
        m.poll().unwrap().reason.as_deref(),
        Some(MonitorStatus::NO_HEARTBEAT)
    );
    raw_send(&second, to, &clear_bytes(0, 0.0));
    let st = poll_until_received(&mut m, 4);
    assert!(st.is_clear());
    assert_eq!(m.peer(), Some(second.local_addr().unwrap()));
}

#[test]
fn oversized_datagrams_count_as_malformed() {
    let legit = raw();
    let mut m = monitor(1000, Some(legit.local_addr().unwrap()));
    let to = m.local_addr();
    // 513 bytes of an otherwise valid clear, and one beyond the receive buffer
    let mut long = clear_bytes(1, 0.0);
    long.resize(513, b' ');
    raw_send(&legit, to, &long);
    let mut huge = clear_bytes(2, 0.0);
    huge.resize(4000, b' ');
    raw_send(&legit, to, &huge);
    let st = poll_until_received(&mut m, 2);
    assert_eq!(st.counters.malformed, 2);
    assert_eq!(st.state, HeartbeatState::Stop);
    assert_eq!(st.reason.as_deref(), Some(MonitorStatus::NO_HEARTBEAT));
}

// ---------------------------------------------------------------------------------
// 5. configuration

fn config_field(e: HeartbeatError) -> &'static str {
    assert_eq!(e.kind(), ErrorKind::InvalidInput);
    match e {
        HeartbeatError::InvalidConfig { name, .. } => name,
        other => panic!("expected InvalidConfig, got {other:?}"),
    }
}

#[test]
fn config_validation_rejects_bad_values() {
    let d = HeartbeatConfig::default();
    assert_eq!(d.target, "127.0.0.1:9870".parse().unwrap());
    assert_eq!(d.bind, "127.0.0.1:0".parse().unwrap());
    assert_eq!(d.period, Duration::from_millis(20));
    d.validate().unwrap();
    let m = MonitorConfig::default();
    assert_eq!(m.bind, "127.0.0.1:9870".parse().unwrap());
    assert_eq!(m.timeout, Duration::from_millis(60));
    assert_eq!(m.expected_source, None);
    m.validate().unwrap();

    for period in [
        Duration::ZERO,
        Duration::from_micros(999),
        Duration::from_millis(1001),
    ] {
        let c = HeartbeatConfig {
            period,
            ..HeartbeatConfig::default()
        };
        assert_eq!(config_field(c.validate().unwrap_err()), "period");
        assert_eq!(config_field(UdpHeartbeat::new(&c).unwrap_err()), "period");
    }
    for target in ["127.0.0.1:0", "0.0.0.0:9870"] {
        let c = HeartbeatConfig {
            target: target.parse().unwrap(),
            ..HeartbeatConfig::default()
        };
        assert_eq!(config_field(c.validate().unwrap_err()), "target");
    }
    let c = HeartbeatConfig {
        target: "[::1]:9870".parse().unwrap(),
        ..HeartbeatConfig::default()
    };
    assert_eq!(config_field(c.validate().unwrap_err()), "bind");

    for timeout in [Duration::ZERO, Duration::from_secs(61)] {
        let c = MonitorConfig {
            timeout,
            bind: any_port(),
            ..MonitorConfig::default()
        };
        assert_eq!(config_field(c.validate().unwrap_err()), "timeout");
        assert_eq!(
            config_field(HeartbeatMonitor::bind(&c).unwrap_err()),
            "timeout"
        );
    }
    let c = MonitorConfig {
        expected_source: Some("127.0.0.1:0".parse().unwrap()),
        ..MonitorConfig::default()
    };
    assert_eq!(config_field(c.validate().unwrap_err()), "expected_source");
}

#[test]
fn configs_serialise_with_millisecond_durations() {
    let c = HeartbeatConfig::default();
    let v = serde_json::to_value(&c).unwrap();
    assert_eq!(
        v,
        serde_json::json!({"target": "127.0.0.1:9870", "bind": "127.0.0.1:0", "period_ms": 20})
    );
    assert_eq!(serde_json::from_value::<HeartbeatConfig>(v).unwrap(), c);
    let partial: HeartbeatConfig = serde_json::from_str(r#"{"period_ms": 5}"#).unwrap();
    assert_eq!(partial.period, Duration::from_millis(5));
    assert_eq!(partial.target, c.target);
    assert!(serde_json::from_str::<HeartbeatConfig>(r#"{"period": 5}"#).is_err());

    let m = MonitorConfig {
        expected_source: Some("127.0.0.1:4000".parse().unwrap()),
        ..MonitorConfig::default()
    };
    let v = serde_json::to_value(&m).unwrap();
    assert_eq!(
        v,
        serde_json::json!({"bind": "127.0.0.1:9870", "timeout_ms": 60, "expected_source": "127.0.0.1:4000"})
    );
    assert_eq!(serde_json::from_value::<MonitorConfig>(v).unwrap(), m);
    assert!(serde_json::from_str::<MonitorConfig>(r#"{"timeout": 5}"#).is_err());
}

#[test]
fn socket_errors_are_classified() {
    // binding an address in use is an Io error (not retryable)
    let taken = raw();
    let e = HeartbeatMonitor::bind(&MonitorConfig {
        bind: taken.local_addr().unwrap(),
        ..MonitorConfig::default()
    })
    .unwrap_err();
    assert!(matches!(e, HeartbeatError::Io { op: "bind", .. }), "{e:?}");
    assert_eq!(e.kind(), ErrorKind::Io);
    let e = HeartbeatError::Io {
        op: "send",
        addr: any_port(),
        cause: std::io::Error::from(std::io::ErrorKind::ConnectionRefused),
    };
    assert_eq!(e.kind(), ErrorKind::Disconnected);
    assert_eq!(lsw_hw::Error::kind(&e), ErrorKind::Disconnected);
    assert!(e.to_string().contains("send"));
}
