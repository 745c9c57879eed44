//! A model folder: the CNN checkpoint (with the front end it was trained with) and the
//! detector that turns its scores into stops (with the threshold chosen at training).
//!
//! ```text
//! MODEL_DIR/
//!   model.safetensors   weights (lsw-nn checkpoint format, docs/checkpoint-format.md)
//!   config.json         CnnConfig, including `front_end` (FrontEndConfig)
//!   training.json       TrainingMeta (epochs, checksums)
//!   detector.json       DetectorInfo: DetectorConfig (threshold, N, hop) and where the
//!                       threshold came from
//!   watchdog.json       optional: WatchdogConfig calibrated from healthy training
//!                       recordings (without it the pipeline uses the wide defaults)
//!   int8.json           optional: the int8 path's activation ranges
//!                       (lsw_nn::engine::Int8Calibration), measured on training
//!                       windows; `Precision::Int8` needs it
//!   report.json         optional: the training report of whoever made the model
//! ```

use std::path::{Path, PathBuf};
use std::sync::Arc;

use lsw_detect::DetectorConfig;
use lsw_dsp::frontend::FrontEndConfig;
use lsw_nn::checkpoint::TrainingMeta;
use lsw_nn::engine::{Engine, EngineConfig, Int8Calibration};
use lsw_nn::{CnnConfig, CnnWeights, FeatureSeries};
use serde::{Deserialize, Serialize};

use crate::error::{Result, RuntimeError};
use crate::watchdog::WatchdogConfig;

/// The detector file of a model folder.
pub const DETECTOR_FILE: &str = "detector.json";
/// The optional training report of a model folder.
pub const REPORT_FILE: &str = "report.json";
/// The optional calibrated watchdog of a model folder.
pub const WATCHDOG_FILE: &str = "watchdog.json";
/// Most windows [`Model::calibrate_int8`] holds (about 0.5 GB with the paper's four
/// feature channels).
pub const MAX_CALIBRATION_WINDOWS: usize = 65_536;
/// The optional int8 calibration of a model folder.
pub const INT8_FILE: &str = "int8.json";
/// Version of `detector.json`.
pub const DETECTOR_FORMAT_VERSION: u32 = 1;

/// Where a model's threshold came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ThresholdSource {
    /// The knee (closest point to (0, 1)) of the ROC of the 0.3 s datapoints of the
    /// training day's validation recordings: chosen without the test day.
    ValidationKnee,
    /// The lowest threshold at which the training day's validation datapoints reach a
    /// target TNR (a false-stop budget): chosen without the test day.
    ValidationTnr,
    /// The paper's 0.717.
    Paper,
    /// Set by hand.
    Given,
}

/// The contents of `detector.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectorInfo {
    /// [`DETECTOR_FORMAT_VERSION`].
    pub format_version: u32,
    /// The detector: N, hop, threshold, hold, re-arm.
    pub detector: DetectorConfig,
    /// Where `detector.threshold` came from.
    pub threshold_source: ThresholdSource,
}

impl Default for DetectorInfo {
    fn default() -> Self {
        Self {
            format_version: DETECTOR_FORMAT_VERSION,
            detector: DetectorConfig::default(),
            threshold_source: ThresholdSource::Paper,
        }
    }
}

/// A CNN with its front end and detector: everything [`crate::Pipeline`] needs.
///
/// It holds the network as plain [`CnnWeights`] (shared, so a clone is cheap): loading,
/// saving and scoring need no candle.
#[derive(Debug, Clone)]
pub struct Model {
    weights: Arc<CnnWeights>,
    front_end: FrontEndConfig,
    detector: DetectorInfo,
    watchdog: Option<WatchdogConfig>,
    int8: Option<Int8Calibration>,
}

fn io(path: &Path, cause: std::io::Error) -> RuntimeError {
    RuntimeError::Io {
        path: path.to_path_buf(),
        cause,
    }
}

impl Model {
    /// Joins a CNN (its weights; with lsw-nn's `train` feature, `CnnModel::weights`
    /// gives them) and a detector.
    ///
    /// # Errors
    /// [`RuntimeError::Model`] when the CNN's config records no front end, the detector
    /// config is invalid, or its window is not the CNN's window.
    pub fn new(weights: CnnWeights, detector: DetectorInfo) -> Result<Self> {
        let front_end = weights.config().front_end.clone().ok_or_else(|| {
            RuntimeError::model(
                "",
                "the CNN config records no front end (config.json has no `front_end`): \
                 retrain it with this version",
            )
        })?;
        detector.detector.validate()?;
        let cfg = weights.config();
        let window_s = cfg.window as f64 / cfg.sample_rate_hz;
        if (window_s - detector.detector.window_s).abs() > 1e-9 {
            return Err(RuntimeError::model(
                "",
                format!(
                    "detector window {} s differs from the CNN window {} s",
                    detector.detector.window_s, window_s
                ),
            ));
        }
        Ok(Self {
            weights: Arc::new(weights),
            front_end,
            detector,
            watchdog: None,
            int8: None,
        })
    }

    /// Loads a model folder (see the module docs) onto the CPU.
    ///
    /// # Errors
    /// [`RuntimeError::Model`] for a path that is not a folder, a folder without
    /// `config.json` / `detector.json` (not a model), a checkpoint that fails to load
    /// (corrupt, truncated, mismatched), or one without a front end.
    pub fn load(dir: &Path) -> Result<Self> {
        if !dir.is_dir() {
            return Err(RuntimeError::model(dir, "not a folder"));
        }
        if !dir.join(lsw_nn::checkpoint::CONFIG_FILE).is_file() {
            return Err(RuntimeError::model(
                dir,
                format!(
                    "not a model folder (no {})",
                    lsw_nn::checkpoint::CONFIG_FILE
                ),
            ));
        }
        let det_path = dir.join(DETECTOR_FILE);
        let text = std::fs::read_to_string(&det_path)
            .map_err(|e| RuntimeError::model(dir, format!("cannot read {DETECTOR_FILE}: {e}")))?;
        let detector: DetectorInfo = serde_json::from_str(&text)
            .map_err(|e| RuntimeError::model(&det_path, format!("invalid JSON: {e}")))?;
        if detector.format_version != DETECTOR_FORMAT_VERSION {
            return Err(RuntimeError::model(
                &det_path,
                format!(
                    "format version {} (this build reads {DETECTOR_FORMAT_VERSION})",
                    detector.format_version
                ),
            ));
        }
        let wd_path = dir.join(WATCHDOG_FILE);
        let watchdog = if wd_path.is_file() {
            let text = std::fs::read_to_string(&wd_path).map_err(|e| {
                RuntimeError::model(dir, format!("cannot read {WATCHDOG_FILE}: {e}"))
            })?;
            let cfg: WatchdogConfig = serde_json::from_str(&text)
                .map_err(|e| RuntimeError::model(&wd_path, format!("invalid JSON: {e}")))?;
            cfg.validate()
                .map_err(|e| RuntimeError::model(&wd_path, e.to_string()))?;
            Some(cfg)
        } else {
            None
        };
        let (weights, _) = lsw_nn::checkpoint::load_weights(dir)
            .map_err(|e| RuntimeError::model(dir, e.to_string()))?;
        let model = Model::new(weights, detector).map_err(|e| match e {
            RuntimeError::Model { reason, .. } => RuntimeError::model(dir, reason),
            other => other,
        })?;
        let int8_path = dir.join(INT8_FILE);
        let model = Self { watchdog, ..model };
        if int8_path.is_file() {
            let text = std::fs::read_to_string(&int8_path)
                .map_err(|e| RuntimeError::model(dir, format!("cannot read {INT8_FILE}: {e}")))?;
            let calib = Int8Calibration::from_json(&text)
                .map_err(|e| RuntimeError::model(&int8_path, e.to_string()))?;
            return model
                .with_int8(calib)
                .map_err(|e| RuntimeError::model(&int8_path, e.to_string()));
        }
        Ok(model)
    }

    /// Writes the model folder `dir` atomically: everything goes to a temporary sibling
    /// folder first, which then replaces `dir`. An existing `dir` must be a model folder
    /// or empty (it is replaced whole); anything else is refused.
    ///
    /// # Errors
    /// [`RuntimeError::Model`] for an existing non-model folder, I/O and checkpoint
    /// errors (the temporary folder is removed then, `dir` untouched).
    pub fn save(
        &self,
        dir: &Path,
        meta: &TrainingMeta,
        report: Option<&serde_json::Value>,
    ) -> Result<()> {
        if dir.exists() {
            let is_model = dir.join(lsw_nn::checkpoint::CONFIG_FILE).is_file();
            let empty = std::fs::read_dir(dir)
                .map_err(|e| io(dir, e))?
                .next()
                .is_none();
            if !(dir.is_dir() && (is_model || empty)) {
                return Err(RuntimeError::model(
                    dir,
                    "exists and is not a model folder: refusing to overwrite it",
                ));
            }
        }
        let tmp = sibling(dir, "tmp");
        let res = (|| -> Result<()> {
            if tmp.exists() {
                std::fs::remove_dir_all(&tmp).map_err(|e| io(&tmp, e))?;
            }
            lsw_nn::checkpoint::save_weights(&tmp, &self.weights, meta)?;
            let det = serde_json::to_string_pretty(&self.detector)
                .map_err(|e| RuntimeError::model(dir, e.to_string()))?;
            std::fs::write(tmp.join(DETECTOR_FILE), det).map_err(|e| io(&tmp, e))?;
            if let Some(w) = &self.watchdog {
                let w = serde_json::to_string_pretty(w)
                    .map_err(|e| RuntimeError::model(dir, e.to_string()))?;
                std::fs::write(tmp.join(WATCHDOG_FILE), w).map_err(|e| io(&tmp, e))?;
            }
            if let Some(q) = &self.int8 {
                std::fs::write(tmp.join(INT8_FILE), q.to_json()?).map_err(|e| io(&tmp, e))?;
            }
            if let Some(r) = report {
                let r = serde_json::to_string_pretty(r)
                    .map_err(|e| RuntimeError::model(dir, e.to_string()))?;
                std::fs::write(tmp.join(REPORT_FILE), r).map_err(|e| io(&tmp, e))?;
            }
            replace_dir(&tmp, dir)
        })();
        if res.is_err() && tmp.exists() {
            let _ = std::fs::remove_dir_all(&tmp);
        }
        res
    }

    /// The CNN's weights.
    pub fn weights(&self) -> &CnnWeights {
        &self.weights
    }

    /// The CNN's config (features, window, context, layers, front end).
    pub fn config(&self) -> &CnnConfig {
        self.weights.config()
    }

    /// The front end the CNN was trained with.
    pub fn front_end(&self) -> &FrontEndConfig {
        &self.front_end
    }

    /// The detector and its threshold's origin.
    pub fn detector(&self) -> &DetectorInfo {
        &self.detector
    }

    /// The calibrated watchdog, if the model has one.
    pub fn watchdog(&self) -> Option<&WatchdogConfig> {
        self.watchdog.as_ref()
    }

    /// The same model with a calibrated watchdog (saved as `watchdog.json`).
    ///
    /// # Errors
    /// The config's own [`WatchdogConfig::validate`] errors.
    pub fn with_watchdog(mut self, watchdog: WatchdogConfig) -> Result<Self> {
        watchdog.validate()?;
        self.watchdog = Some(watchdog);
        Ok(self)
    }

    /// The int8 calibration, if the model has one (`int8.json`).
    pub fn int8(&self) -> Option<&Int8Calibration> {
        self.int8.as_ref()
    }

    /// The same model with an int8 calibration (saved as `int8.json`).
    ///
    /// # Errors
    /// A calibration of another network or version.
    pub fn with_int8(mut self, calibration: Int8Calibration) -> Result<Self> {
        calibration.check_config(self.config())?;
        self.int8 = Some(calibration);
        Ok(self)
    }

    /// Measures the int8 calibration of this model's network on recordings (raw
    /// samples at the model's rate, e.g. the training day's): the front end and the
    /// features of each, then every `stride`-th window (hop = one window; `stride >= 1`)
    /// after the first 0.3 s, up to `max_windows` in all, through
    /// [`Int8Calibration::from_windows`].
    ///
    /// # Errors
    /// [`RuntimeError::InvalidParameter`] for `stride` of 0, `max_windows` outside
    /// `1..=`[`MAX_CALIBRATION_WINDOWS`], or no window
    /// at all (recordings shorter than the context), the front end's and lsw-nn's errors.
    pub fn calibrate_int8<'a>(
        &self,
        recordings: impl IntoIterator<Item = &'a [f32]>,
        stride: usize,
        max_windows: usize,
    ) -> Result<Int8Calibration> {
        if stride == 0 {
            return Err(RuntimeError::invalid("stride", 0.0, "must be >= 1"));
        }
        if !(1..=MAX_CALIBRATION_WINDOWS).contains(&max_windows) {
            return Err(RuntimeError::invalid(
                "max_windows",
                max_windows as f64,
                format!("must lie in 1..={MAX_CALIBRATION_WINDOWS}"),
            ));
        }
        let cfg = self.config();
        if cfg.needs_own() {
            return Err(RuntimeError::model(
                "",
                "int8 calibration of a model with own-link channels is not supported yet: \
                 it would need each recording's own-link clearance",
            ));
        }
        let wl = cfg.in_channels() * cfg.window;
        let mut windows: Vec<f32> = Vec::new();
        let mut n = 0usize;
        for x in recordings {
            if n >= max_windows {
                break;
            }
            let z = lsw_dsp::frontend::FrontEnd::analytic(&self.front_end, x)?;
            if z.len() < cfg.context {
                continue;
            }
            let series = FeatureSeries::from_analytic(cfg, &z)?;
            for &end in series.window_ends(cfg, cfg.window).iter().step_by(stride) {
                if n >= max_windows {
                    break;
                }
                let start = windows.len();
                windows.resize(start + wl, 0.0);
                series.write_window(cfg, end, &mut windows[start..])?;
                n += 1;
            }
        }
        if n == 0 {
            return Err(RuntimeError::invalid(
                "recordings",
                0.0,
                format!(
                    "no window to calibrate on: every recording is shorter than the {} s context",
                    cfg.context as f64 / cfg.sample_rate_hz
                ),
            ));
        }
        let engine = Engine::new(&self.weights, EngineConfig::default())?;
        Ok(Int8Calibration::from_windows(&engine, &windows, n)?)
    }

    /// The same model with another detector threshold, and no own-link guard (a guard
    /// belongs to the threshold it was chosen with: see [`Model::with_own_guard`]).
    ///
    /// # Errors
    /// A threshold outside `[0, 1]`.
    pub fn with_threshold(mut self, threshold: f64, source: ThresholdSource) -> Result<Self> {
        self.detector.detector.threshold = threshold;
        self.detector.detector.own_guard = None;
        self.detector.detector.validate()?;
        self.detector.threshold_source = source;
        Ok(self)
    }

    /// The model with an own-link guard on its detector ([`lsw_detect::OwnGuard`]:
    /// a higher threshold while the arm's own links are near; `None` removes it).
    /// Set it after [`Model::with_threshold`], which removes it.
    ///
    /// # Errors
    /// [`RuntimeError::Detect`] for an invalid guard (a clearance outside
    /// `(0, MAX_GUARD_CLEARANCE_M]`, a threshold outside `[threshold, 1]`).
    pub fn with_own_guard(mut self, guard: Option<lsw_detect::OwnGuard>) -> Result<Self> {
        let mut det = self.detector.detector.clone();
        det.own_guard = guard;
        det.validate()?;
        self.detector.detector = det;
        Ok(self)
    }

    /// Checks that a signal of `sample_rate` Hz carrying `carrier_hz` suits the model.
    ///
    /// # Errors
    /// [`RuntimeError::SampleRateMismatch`], [`RuntimeError::CarrierMismatch`] (more
    /// than 1 Hz off).
    pub fn check_signal(&self, sample_rate: f64, carrier_hz: Option<f64>) -> Result<()> {
        if sample_rate != self.front_end.sample_rate {
            return Err(RuntimeError::SampleRateMismatch {
                expected: self.front_end.sample_rate,
                got: sample_rate,
            });
        }
        if let Some(c) = carrier_hz {
            let off = (c - self.front_end.carrier_hz).abs();
            if off.is_nan() || off > 1.0 {
                return Err(RuntimeError::CarrierMismatch {
                    expected: self.front_end.carrier_hz,
                    got: c,
                });
            }
        }
        Ok(())
    }
}

/// `.NAME.TAG-PID` beside `path`.
pub(crate) fn sibling(path: &Path, tag: &str) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "model".into());
    let s = format!(".{name}.{tag}-{}", std::process::id());
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.join(s),
        _ => PathBuf::from(s),
    }
}

/// Moves the folder `new` to `dir`, replacing `dir` if it exists (renamed aside first,
/// removed last).
pub(crate) fn replace_dir(new: &Path, dir: &Path) -> Result<()> {
    if let Some(p) = dir.parent() {
        if !p.as_os_str().is_empty() {
            std::fs::create_dir_all(p).map_err(|e| io(p, e))?;
        }
    }
    if dir.exists() {
        let old = sibling(dir, "old");
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(|e| io(&old, e))?;
        }
        std::fs::rename(dir, &old).map_err(|e| io(dir, e))?;
        if let Err(e) = std::fs::rename(new, dir) {
            let _ = std::fs::rename(&old, dir);
            return Err(io(dir, e));
        }
        std::fs::remove_dir_all(&old).map_err(|e| io(&old, e))?;
    } else {
        std::fs::rename(new, dir).map_err(|e| io(dir, e))?;
    }
    Ok(())
}
