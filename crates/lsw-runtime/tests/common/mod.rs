//! What the lsw-runtime tests share: a tiny CNN model at 9.6 kHz.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

pub mod signal;

use lsw_detect::DetectorConfig;
use lsw_dsp::frontend::FrontEndConfig;
use lsw_nn::{CnnConfig, CnnModel, Device, Feature, Normalisation};
use lsw_runtime::{DetectorInfo, Model, ThresholdSource};

/// The tests' sample rate, Hz.
pub const FS: u32 = 9600;
/// The tests' carrier, Hz.
pub const CARRIER: f64 = 1900.0;

/// A tiny untrained CNN at 9.6 kHz (96-sample, 0.01 s windows; 0.1 s context; 5 ms
/// warm-up) with the detector at `threshold`.
pub fn tiny_model(threshold: f64, seed: u64) -> Model {
    tiny_model_of(
        CnnConfig::paper().features,
        Normalisation::ZScore,
        threshold,
        seed,
    )
}

/// [`tiny_model`] with other input channels and normalisation.
pub fn tiny_model_of(
    features: Vec<Feature>,
    normalisation: Normalisation,
    threshold: f64,
    seed: u64,
) -> Model {
    let fe = FrontEndConfig {
        warmup_s: 0.005,
        ..FrontEndConfig::for_signal(f64::from(FS), CARRIER)
    };
    let cfg = CnnConfig {
        sample_rate_hz: f64::from(FS),
        carrier_hz: CARRIER,
        front_end: Some(fe),
        window: 96,
        context: 960,
        layers: 2,
        channels: 4,
        features,
        normalisation,
        ..CnnConfig::paper()
    };
    let cnn = CnnModel::new(&cfg, seed, &Device::Cpu).unwrap();
    let det = DetectorInfo {
        detector: DetectorConfig {
            threshold,
            ..DetectorConfig::default()
        },
        threshold_source: ThresholdSource::Given,
        ..DetectorInfo::default()
    };
    Model::new(cnn.weights().unwrap(), det).unwrap()
}
