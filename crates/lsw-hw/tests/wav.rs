//! Whole-file WAV reading and writing: round trips, integer scaling, typed errors.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use lsw_core::ErrorKind;
use lsw_hw::wav::{read_mono, read_mono_with_rate, write_mono};
use lsw_hw::HwError;

fn tmp(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("wav-tests");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn write_int(path: &PathBuf, bits: u16, rate: u32, channels: u16, values: &[i32]) {
    let spec = hound::WavSpec {
        channels,
        sample_rate: rate,
        bits_per_sample: bits,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(path, spec).unwrap();
    for &v in values {
        match bits {
            8 => w.write_sample(v as i8).unwrap(),
            16 => w.write_sample(v as i16).unwrap(),
            _ => w.write_sample(v).unwrap(),
        }
    }
    w.finalize().unwrap();
}

#[test]
fn float_round_trip_is_exact() {
    let p = tmp("float_rt.wav");
    let x: Vec<f32> = (0..1000)
        .map(|i| ((i as f32) * 0.37).sin() * 0.9 + 1e-7 * i as f32)
        .collect();
    write_mono(&p, &x, 96_000).unwrap();
    assert_eq!(read_mono(&p, Some(96_000)).unwrap(), x);
    let (y, rate) = read_mono_with_rate(&p).unwrap();
    assert_eq!((y, rate), (x, 96_000));
    // the header is a 32-bit float mono header
    let spec = hound::WavReader::open(&p).unwrap().spec();
    assert_eq!(spec.bits_per_sample, 32);
    assert_eq!(spec.sample_format, hound::SampleFormat::Float);
    assert_eq!(spec.channels, 1);
}

#[test]
fn empty_file_round_trips() {
    let p = tmp("empty.wav");
    write_mono(&p, &[], 48_000).unwrap();
    assert!(read_mono(&p, None).unwrap().is_empty());
}

#[test]
fn integer_formats_are_scaled_by_two_to_the_minus_bits_minus_one() {
    for bits in [8u16, 16, 24, 32] {
        let full = 1i64 << (bits - 1);
        let values: Vec<i32> = [-full, -full / 2, -1, 0, 1, full / 4, full - 1]
            .iter()
            .map(|&v| v as i32)
            .collect();
        let p = tmp(&format!("int{bits}.wav"));
        write_int(&p, bits, 96_000, 1, &values);
        let got = read_mono(&p, Some(96_000)).unwrap();
        let want: Vec<f32> = values
            .iter()
            .map(|&v| ((v as f64 / full as f64) as f32).min(1.0 - f32::EPSILON / 2.0))
            .collect();
        assert_eq!(got, want, "{bits}-bit");
        assert_eq!(got[0], -1.0);
        assert!(got.iter().all(|&v| (-1.0..1.0).contains(&v)));
    }
}

#[test]
fn wrong_rate_names_expected_and_actual() {
    let p = tmp("rate48.wav");
    write_mono(&p, &[0.0; 10], 48_000).unwrap();
    let err = read_mono(&p, Some(96_000)).unwrap_err();
    match &err {
        HwError::WavFormat {
            path,
            expected_rate,
            got_rate,
            expected_channels,
            got_channels,
        } => {
            assert_eq!(path, &p);
            assert_eq!(*expected_rate, Some(96_000));
            assert_eq!(*got_rate, 48_000);
            assert_eq!(*expected_channels, 1);
            assert_eq!(*got_channels, 1);
        }
        other => panic!("wrong error {other:?}"),
    }
    let msg = err.to_string();
    assert!(msg.contains("96000") && msg.contains("48000"), "{msg}");
    assert_eq!(err.kind(), ErrorKind::Unsupported);
    assert!(!err.is_retryable());
    // any rate accepted with None
    assert_eq!(read_mono(&p, None).unwrap().len(), 10);
}

#[test]
fn stereo_is_rejected_with_channel_counts() {
    let p = tmp("stereo.wav");
    write_int(&p, 16, 96_000, 2, &[1, 2, 3, 4]);
    match read_mono(&p, None).unwrap_err() {
        HwError::WavFormat {
            expected_channels,
            got_channels,
            got_rate,
            expected_rate,
            ..
        } => {
            assert_eq!((expected_channels, got_channels), (1, 2));
            assert_eq!((expected_rate, got_rate), (None, 96_000));
        }
        other => panic!("wrong error {other:?}"),
    }
}

#[test]
fn missing_file_names_the_path() {
    let p = tmp("does-not-exist.wav");
    let _ = std::fs::remove_file(&p);
    let err = read_mono(&p, None).unwrap_err();
    match &err {
        HwError::Io { path, cause } => {
            assert_eq!(path, &p);
            assert_eq!(cause.kind(), std::io::ErrorKind::NotFound);
        }
        other => panic!("wrong error {other:?}"),
    }
    assert!(err.to_string().contains("does-not-exist.wav"));
    assert_eq!(err.kind(), ErrorKind::Io);
}

#[test]
fn garbage_file_is_a_wav_error() {
    let p = tmp("garbage.wav");
    std::fs::write(&p, b"this is not a RIFF file at all, sorry").unwrap();
    let err = read_mono(&p, None).unwrap_err();
    assert!(matches!(err, HwError::Wav { .. }), "{err:?}");
    assert_eq!(err.kind(), ErrorKind::InvalidInput);
}

#[test]
fn unsupported_float64_is_typed() {
    // hound cannot write 64-bit float; patch a 32-bit float header to 64 bits instead.
    let p = tmp("f64.wav");
    write_mono(&p, &[0.0; 4], 96_000).unwrap();
    let mut bytes = std::fs::read(&p).unwrap();
    // canonical header: fmt chunk at 12; block_align at 32, bits at 34
    bytes[32] = 8;
    bytes[34] = 64;
    bytes[28..32].copy_from_slice(&(96_000u32 * 8).to_le_bytes());
    std::fs::write(&p, &bytes).unwrap();
    let err = read_mono(&p, None).unwrap_err();
    assert!(
        matches!(
            err,
            HwError::WavSampleFormat {
                bits: 64,
                format: "float",
                ..
            } | HwError::Wav { .. }
        ),
        "{err:?}"
    );
}

#[test]
fn non_finite_samples_are_reported() {
    let p = tmp("nan_write.wav");
    let err = write_mono(&p, &[0.0, 0.5, f32::NAN], 96_000).unwrap_err();
    assert!(
        matches!(err, HwError::NonFinite { index: 2, .. }),
        "{err:?}"
    );

    // a float file written by someone else that holds an infinity
    let p = tmp("inf_read.wav");
    let mut w = hound::WavWriter::create(
        &p,
        hound::WavSpec {
            channels: 1,
            sample_rate: 96_000,
            bits_per_sample: 32,
            sample_format: hound::SampleFormat::Float,
        },
    )
    .unwrap();
    for v in [0.0f32, 0.1, 0.2, f32::INFINITY] {
        w.write_sample(v).unwrap();
    }
    w.finalize().unwrap();
    let err = read_mono(&p, None).unwrap_err();
    assert!(
        matches!(err, HwError::NonFinite { index: 3, .. }),
        "{err:?}"
    );
}

#[test]
fn zero_rate_is_invalid() {
    let p = tmp("zero_rate.wav");
    let err = write_mono(&p, &[0.0], 0).unwrap_err();
    assert!(
        matches!(
            err,
            HwError::InvalidParameter {
                name: "sample_rate",
                ..
            }
        ),
        "{err:?}"
    );
}

#[test]
fn write_mono_is_atomic() {
    let path = tmp("atomic.wav");
    std::fs::write(&path, b"old").unwrap();
    write_mono(&path, &[0.25, -0.5], 96_000).unwrap();
    assert_eq!(read_mono(&path, Some(96_000)).unwrap(), vec![0.25, -0.5]);
    assert!(!lsw_hw::wav::partial_path(&path).exists());
    // the destination is a non-empty folder: the rename fails, nothing else changes
    let blocked = tmp("blocked.wav");
    std::fs::create_dir_all(blocked.join("inside")).unwrap();
    assert!(write_mono(&blocked, &[0.1], 96_000).is_err());
    assert!(blocked.join("inside").is_dir());
    assert!(!lsw_hw::wav::partial_path(&blocked).exists());
    // NaN: refused before anything is written
    assert!(write_mono(&path, &[f32::NAN], 96_000).is_err());
    assert_eq!(read_mono(&path, Some(96_000)).unwrap(), vec![0.25, -0.5]);
}
