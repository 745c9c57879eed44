//! Live audio on ALSA's `null` device (part of every alsa-lib install: capture yields
//! zeros, playback discards), so the cpal path runs without a sound card. Only built
//! with `--features live-audio`.

#![cfg(feature = "live-audio")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use lsw_hw::live::{LiveConfig, LiveExciter, LiveOutputConfig, LiveRecorder};
use lsw_hw::{play, Exciter, HwError, Recorder, ToneConfig, ToneSource};

#[test]
fn recorder_on_the_null_device_delivers_chained_blocks() {
    let cfg = LiveConfig {
        device: Some("null".into()),
        read_timeout_s: 2.0,
        ..LiveConfig::default()
    };
    let mut rec = LiveRecorder::open(&cfg).unwrap();
    assert_eq!(rec.sample_rate(), 96_000);
    let mut buf = vec![1.0f32; 960];
    let mut prev_end = 0u64;
    for seq in 0..20u64 {
        let info = rec.read(&mut buf).unwrap();
        assert_eq!(info.sequence, seq);
        assert_eq!(info.len, 960);
        assert_eq!(info.sample_rate, 96_000);
        // the sample clock counts every loss: nothing is unaccounted for
        assert_eq!(info.first_sample, prev_end + info.dropped);
        prev_end = info.end_sample();
        assert!(buf.iter().all(|&v| v == 0.0)); // null capture is silence
    }
}

#[test]
fn exciter_on_the_null_device_accepts_a_tone() {
    let mut dac = LiveExciter::open(&LiveOutputConfig {
        device: Some("null".into()),
        ..LiveOutputConfig::default()
    })
    .unwrap();
    assert_eq!(dac.sample_rate(), 96_000);
    let mut tone = ToneSource::new(&ToneConfig::default()).unwrap();
    play(&mut dac, &mut tone, 48_000, &mut vec![0.0; 960]).unwrap();
    dac.drain(Duration::from_secs(2)).unwrap();
    // a buffer larger than the ring can never fit: refused, not deadlocked
    let too_big = vec![0.0f32; 96_000];
    assert!(matches!(
        dac.write(&too_big),
        Err(HwError::LengthMismatch { .. })
    ));
    assert!(matches!(
        dac.write(&[f32::NAN]),
        Err(HwError::NonFinite { .. })
    ));
}

#[test]
fn unknown_device_is_a_typed_error() {
    let err = LiveRecorder::open(&LiveConfig {
        device: Some("no-such-card-xyz".into()),
        ..LiveConfig::default()
    })
    .unwrap_err();
    assert!(matches!(err, HwError::Disconnected { .. }), "{err:?}");
}
