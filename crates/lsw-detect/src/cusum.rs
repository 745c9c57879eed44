//! The training-free detector: two-sided CUSUM on the envelope, behind [`Detector`].
//!
//! The envelope (the analytic signal's magnitude, at `sample_rate_hz`) goes sample by
//! sample into [`lsw_dsp::cusum::StreamingCusum`]. An alarm in an enabled direction
//! stops the robot; the detector clears once `hold_s` has passed since the last such
//! alarm. The CUSUM `threshold` and `drift` are in envelope units and must be tuned on
//! the rig (the paper gives no values): drift about half the expected change per
//! sample, then raise the threshold until false alarms on still and moving recordings
//! are rare.
//!
//! [`Event::statistic`] of a Stop is the cumulative sum that crossed the threshold (in
//! envelope units, always `> threshold`), of a Clear 0.

use lsw_dsp::cusum::{ChangeDirection, CusumConfig, StreamingCusum};
use serde::{Deserialize, Serialize};

use crate::detector::{Detector, DetectorState, Event, EventKind};
use crate::error::{DetectError, Result};
use lsw_core::check_finite_f64;

/// Which CUSUM alarms stop the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Directions {
    /// Increases and decreases of the envelope (an obstacle can move the standing wave
    /// either way).
    #[default]
    Both,
    /// Only increases.
    Increase,
    /// Only decreases.
    Decrease,
}

/// Configuration of [`CusumDetector`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CusumDetectorConfig {
    /// The CUSUM's threshold and drift, in envelope units (`ending` must be false).
    pub cusum: CusumConfig,
    /// Sample rate of the envelope input in hertz (96 000 at the recorder's rate).
    pub sample_rate_hz: f64,
    /// Seconds a Stop is held after the last alarm before a Clear (default 0.3 s, the
    /// span of the score detector; the paper states none). At least one sample.
    pub hold_s: f64,
    /// Which alarms stop.
    pub directions: Directions,
}

impl Default for CusumDetectorConfig {
    fn default() -> Self {
        Self {
            cusum: CusumConfig::default(),
            sample_rate_hz: f64::from(lsw_core::PAPER_SAMPLE_RATE_HZ),
            hold_s: 0.3,
            directions: Directions::Both,
        }
    }
}

impl CusumDetectorConfig {
    /// Checks every field.
    ///
    /// # Errors
    /// [`DetectError::InvalidParameter`] for a bad rate or hold,
    /// [`DetectError::Dsp`] for a bad CUSUM config.
    pub fn validate(&self) -> Result<()> {
        self.cusum.validate()?;
        if !(self.sample_rate_hz.is_finite() && self.sample_rate_hz > 0.0) {
            return Err(DetectError::invalid(
                "sample_rate_hz",
                self.sample_rate_hz,
                "must be finite and > 0",
            ));
        }
        if !(self.hold_s.is_finite() && self.hold_s >= 0.0) {
            return Err(DetectError::invalid(
                "hold_s",
                self.hold_s,
                "must be finite and >= 0",
            ));
        }
        Ok(())
    }

    /// The hold in samples, rounded up, at least 1.
    pub fn hold_samples(&self) -> u64 {
        let h = self.hold_s * self.sample_rate_hz;
        ((h - 1e-9).ceil().max(1.0)) as u64
    }
}

/// CUSUM on the envelope as a stop detector.
#[derive(Debug, Clone)]
pub struct CusumDetector {
    config: CusumDetectorConfig,
    cusum: StreamingCusum,
    hold_samples: u64,
    consumed: u64,
    prev: f64,
    last_alarm: Option<u64>,
}

impl CusumDetector {
    /// Builds the detector.
    ///
    /// # Errors
    /// As [`CusumDetectorConfig::validate`]; [`DetectError::Dsp`] when `cusum.ending`
    /// is set (the streaming CUSUM cannot look ahead).
    pub fn new(config: &CusumDetectorConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            cusum: StreamingCusum::new(&config.cusum)?,
            config: config.clone(),
            hold_samples: config.hold_samples(),
            consumed: 0,
            prev: 0.0,
            last_alarm: None,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &CusumDetectorConfig {
        &self.config
    }

    fn enabled(&self, d: ChangeDirection) -> bool {
        matches!(
            (self.config.directions, d),
            (Directions::Both, _)
                | (Directions::Increase, ChangeDirection::Increase)
                | (Directions::Decrease, ChangeDirection::Decrease)
        )
    }
}

impl Detector for CusumDetector {
    fn push(&mut self, x: f32) -> Result<Option<Event>> {
        let x = f64::from(x);
        check_finite_f64("x", std::slice::from_ref(&x))?;
        let (gp, gn) = (self.cusum.gp(), self.cusum.gn());
        let alarm = self.cusum.push(x)?;
        let s = x - self.prev;
        self.prev = x;
        self.consumed += 1;
        let k = self.consumed;
        let time_s = k as f64 / self.config.sample_rate_hz;
        if let Some(a) = alarm {
            if self.enabled(a.direction) {
                let was_armed = self.last_alarm.is_none();
                self.last_alarm = Some(k);
                if was_armed {
                    // The sum that fired, with the same operation order as the CUSUM.
                    let drift = self.config.cusum.drift;
                    let statistic = match a.direction {
                        ChangeDirection::Increase => gp + s - drift,
                        ChangeDirection::Decrease => gn - s - drift,
                    };
                    return Ok(Some(Event {
                        kind: EventKind::Stop,
                        index: k,
                        time_s,
                        statistic,
                    }));
                }
                return Ok(None);
            }
        }
        if let Some(last) = self.last_alarm {
            if k - last >= self.hold_samples {
                self.last_alarm = None;
                return Ok(Some(Event {
                    kind: EventKind::Clear,
                    index: k,
                    time_s,
                    statistic: 0.0,
                }));
            }
        }
        Ok(None)
    }

    fn check_block(&self, input: &[f32]) -> Result<()> {
        match input.iter().position(|v| !v.is_finite()) {
            Some(index) => Err(DetectError::NonFiniteScore {
                index,
                value: f64::from(input[index]),
            }),
            None => Ok(()),
        }
    }

    fn reset(&mut self) {
        self.cusum.reset();
        self.consumed = 0;
        self.prev = 0.0;
        self.last_alarm = None;
    }

    fn state(&self) -> DetectorState {
        if self.last_alarm.is_some() {
            DetectorState::Stopped
        } else {
            DetectorState::Armed
        }
    }

    fn consumed(&self) -> u64 {
        self.consumed
    }

    fn period_s(&self) -> f64 {
        1.0 / self.config.sample_rate_hz
    }
}
