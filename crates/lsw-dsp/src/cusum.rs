//! Two-sided CUSUM change detection (Page), batch and streaming.
//!
//! The paper monitors the analytic signal's envelope with the CUSUM control chart of
//! Granjon's tutorial (the paper's reference); this module implements exactly the
//! algorithm of the `detecta` Python package's `detect_cusum` with its default
//! `reference='previous'`, and is checked against it sample by sample in
//! `tests/cusum.rs`.
//!
//! # Algorithm
//!
//! With `s[i] = x[i] - x[i-1]` (the deviation from the previous sample), two sums are
//! kept, one for increases and one for decreases:
//!
//! ```text
//! gp[0] = gn[0] = 0
//! gp[i] = max(0, gp[i-1] + s[i] - drift)      (a restart at 0 records start⁺ = i)
//! gn[i] = max(0, gn[i-1] - s[i] - drift)      (a restart at 0 records start⁻ = i)
//! alarm at i when gp[i] > threshold or gn[i] > threshold; then gp[i] = gn[i] = 0
//! ```
//!
//! An alarm reports its index (`alarm`), the index where the sum that fired last left
//! zero (`start`, the change's beginning) and its [`ChangeDirection`] (an increase wins
//! when both sums fire at once). The sums are in the units of `x`: `threshold` is the
//! accumulated deviation that raises an alarm, `drift` is subtracted every sample so a
//! slow wander does not accumulate (Gustafsson's tuning: drift about half the expected
//! change, then raise the threshold until false alarms are rare).
//!
//! # The end of a change (batch only)
//!
//! With [`CusumConfig::ending`] set, [`cusum`] also estimates where each change ends,
//! as detecta does: alarms with the same `start` are merged (the first is kept, the
//! alarms sorted by start), then for each change the algorithm runs backwards in time
//! over the data from the next change's start (or the end of the data) down to the
//! previous change's end (or 0); the closest backward alarm of the opposite sign at or
//! after the start is the end (else the alarm index, clamped to the segment). The
//! amplitude is the mean of the data from the end to the next change minus the mean of
//! the data from the previous end to the start (inclusive). This needs the data after
//! the alarm, so it is only offered by the batch [`cusum`]; [`StreamingCusum`] rejects
//! `ending = true`.
//!
//! # Example
//!
//! ```
//! use lsw_dsp::cusum::{cusum, CusumConfig, StreamingCusum};
//!
//! let mut x = vec![0.0_f32; 100];
//! for v in &mut x[50..] {
//!     *v = 2.0;
//! }
//! let cfg = CusumConfig { threshold: 1.0, drift: 0.1, ending: false };
//! let batch = cusum(&x, &cfg)?;
//! assert_eq!(batch.alarms.len(), 1);
//! assert_eq!(batch.alarms[0].alarm, 50);
//!
//! // The same alarm, sample by sample.
//! let mut streaming = StreamingCusum::new(&cfg)?;
//! let mut alarms = Vec::with_capacity(8);
//! streaming.process(&x, &mut alarms)?;
//! assert_eq!(alarms, batch.alarms);
//! # Ok::<(), lsw_dsp::DspError>(())
//! ```

use serde::{Deserialize, Serialize};

use crate::error::{DspError, Result};

/// Default alarm threshold, in the units of the signal (detecta's default; the paper
/// gives none).
pub const DEFAULT_THRESHOLD: f64 = 1.0;
/// Default drift, in the units of the signal per sample (detecta's default).
pub const DEFAULT_DRIFT: f64 = 0.0;

/// Parameters of the two-sided CUSUM.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CusumConfig {
    /// Alarm threshold on the cumulative sums, in the units of the signal; `>= 0`.
    pub threshold: f64,
    /// Drift subtracted from the sums every sample, in signal units per sample; `>= 0`.
    pub drift: f64,
    /// Estimate the end and amplitude of each change (batch [`cusum`] only).
    pub ending: bool,
}

impl Default for CusumConfig {
    fn default() -> Self {
        Self {
            threshold: DEFAULT_THRESHOLD,
            drift: DEFAULT_DRIFT,
            ending: false,
        }
    }
}

impl CusumConfig {
    /// Checks every field.
    ///
    /// # Errors
    /// [`DspError::InvalidParameter`] when `threshold` or `drift` is negative, NaN or
    /// infinite.
    pub fn validate(&self) -> Result<()> {
        for (name, value) in [("threshold", self.threshold), ("drift", self.drift)] {
            if !value.is_finite() || value < 0.0 {
                return Err(DspError::invalid(
                    name,
                    value,
                    "must be finite and non-negative",
                ));
            }
        }
        Ok(())
    }
}

/// Which way the signal changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ChangeDirection {
    /// The positive sum `gp` fired.
    Increase,
    /// The negative sum `gn` fired.
    Decrease,
}

/// One detected change. Indices are sample indices into the signal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CusumAlarm {
    /// The sample at which a sum crossed the threshold.
    pub alarm: usize,
    /// The estimated beginning of the change: where the firing sum last left zero.
    pub start: usize,
    /// The estimated end of the change (batch with `ending` only, else `None`).
    pub end: Option<usize>,
    /// Mean after the change minus mean before it, in signal units (batch with
    /// `ending` only, else `None`).
    pub amplitude: Option<f64>,
    /// Which sum fired.
    pub direction: ChangeDirection,
}

/// The output of the batch [`cusum`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CusumResult {
    /// The alarms in order of detection (with `ending`: one per distinct start, sorted
    /// by start).
    pub alarms: Vec<CusumAlarm>,
    /// The positive cumulative sum after each sample (0 at an alarm), signal units.
    pub gp: Vec<f64>,
    /// The negative cumulative sum after each sample (0 at an alarm), signal units.
    pub gn: Vec<f64>,
}

/// The recursion shared by the batch and streaming forms.
#[derive(Debug, Clone, PartialEq)]
struct Core {
    threshold: f64,
    drift: f64,
    prev: f64,
    gp: f64,
    gn: f64,
    tap: usize,
    tan: usize,
    index: usize,
}

impl Core {
    fn new(threshold: f64, drift: f64) -> Self {
        Self {
            threshold,
            drift,
            prev: 0.0,
            gp: 0.0,
            gn: 0.0,
            tap: 0,
            tan: 0,
            index: 0,
        }
    }

    /// Feeds sample number `self.index`; returns `(alarm, start, direction)`.
    #[inline]
    fn step(&mut self, x: f64) -> Option<(usize, usize, ChangeDirection)> {
        let i = self.index;
        self.index += 1;
        if i == 0 {
            self.prev = x;
            return None;
        }
        let s = x - self.prev;
        self.prev = x;
        // Same operation order as detecta, so the sums agree to the last bit.
        self.gp = self.gp + s - self.drift;
        self.gn = self.gn - s - self.drift;
        if self.gp < 0.0 {
            self.gp = 0.0;
            self.tap = i;
        }
        if self.gn < 0.0 {
            self.gn = 0.0;
            self.tan = i;
        }
        if self.gp > self.threshold || self.gn > self.threshold {
            let up = self.gp > self.threshold;
            self.gp = 0.0;
            self.gn = 0.0;
            return Some(if up {
                (i, self.tap, ChangeDirection::Increase)
            } else {
                (i, self.tan, ChangeDirection::Decrease)
            });
        }
        None
    }
}

/// Converts and checks the input; reports the first NaN or infinity.
fn to_f64<T: Copy + Into<f64>>(x: &[T]) -> Result<Vec<f64>> {
    let mut out = Vec::with_capacity(x.len());
    for (index, v) in x.iter().enumerate() {
        let v: f64 = (*v).into();
        if !v.is_finite() {
            return Err(DspError::NonFinite {
                index,
                value: v as f32,
            });
        }
        out.push(v);
    }
    Ok(out)
}

/// Runs the two-sided CUSUM over a whole signal (`f32` or `f64`).
///
/// Returns the alarms and both cumulative sums; with [`CusumConfig::ending`] the
/// alarms are merged by start and carry the change's end and amplitude (see the
/// module docs). An empty or one-sample signal gives no alarm.
///
/// # Errors
/// [`DspError::InvalidParameter`] for a bad config; [`DspError::NonFinite`] naming the
/// first NaN or infinity in `x`.
pub fn cusum<T: Copy + Into<f64>>(x: &[T], cfg: &CusumConfig) -> Result<CusumResult> {
    cfg.validate()?;
    let x = to_f64(x)?;
    let mut core = Core::new(cfg.threshold, cfg.drift);
    let mut gp = Vec::with_capacity(x.len());
    let mut gn = Vec::with_capacity(x.len());
    let mut alarms = Vec::new();
    for &v in &x {
        if let Some((alarm, start, direction)) = core.step(v) {
            alarms.push(CusumAlarm {
                alarm,
                start,
                end: None,
                amplitude: None,
                direction,
            });
        }
        gp.push(core.gp);
        gn.push(core.gn);
    }
    if cfg.ending && !alarms.is_empty() {
        alarms = ending(&x, cfg, alarms);
    }
    Ok(CusumResult { alarms, gp, gn })
}

/// detecta's `_ending`: merges alarms by start and estimates each change's end and
/// amplitude by running the CUSUM backwards.
fn ending(x: &[f64], cfg: &CusumConfig, alarms: Vec<CusumAlarm>) -> Vec<CusumAlarm> {
    // np.unique(tai, return_index=True): sorted distinct starts, first occurrence.
    let mut order: Vec<usize> = (0..alarms.len()).collect();
    order.sort_by_key(|&k| (alarms[k].start, k));
    order.dedup_by_key(|k| alarms[*k].start);
    let mut merged: Vec<CusumAlarm> = order.iter().map(|&k| alarms[k].clone()).collect();

    let n = merged.len();
    let mut prev_end = 0usize;
    for k in 0..n {
        let start = merged[k].start;
        let seg_end = if k + 1 < n {
            merged[k + 1].start
        } else {
            x.len()
        };
        let begin = prev_end;
        let seg = &x[begin..seg_end];
        // Backwards, the change has the opposite sign; keep the closest one at or
        // after the start.
        let wanted = match merged[k].direction {
            ChangeDirection::Increase => ChangeDirection::Decrease,
            ChangeDirection::Decrease => ChangeDirection::Increase,
        };
        let mut core = Core::new(cfg.threshold, cfg.drift);
        let mut best: Option<usize> = None;
        for &v in seg.iter().rev() {
            if let Some((_, start2, dir2)) = core.step(v) {
                // start2 indexes the reversed segment.
                if dir2 == wanted && start2 < seg_end {
                    let f = seg_end - 1 - start2;
                    if f >= start {
                        best = Some(best.map_or(f, |b| b.min(f)));
                    }
                }
            }
        }
        let end = best.unwrap_or_else(|| merged[k].alarm.min(seg_end.saturating_sub(1)));
        let after = mean(&x[end.min(seg_end)..seg_end]);
        let before = mean(&x[begin..(start + 1).min(x.len()).max(begin)]);
        merged[k].end = Some(end);
        merged[k].amplitude = Some(after - before);
        prev_end = end;
    }
    merged
}

fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    x.iter().sum::<f64>() / x.len() as f64
}

/// The CUSUM one sample (or one block) at a time, with the same alarms as [`cusum`]
/// without `ending`.
///
/// Sample indices count from the construction or the last [`reset`](Self::reset).
/// Alarms carry `end: None` and `amplitude: None`: the change's end needs the data
/// after the alarm (see the module docs). Nothing allocates after construction except
/// growing the caller's alarm vector beyond its capacity.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamingCusum {
    config: CusumConfig,
    core: Core,
}

impl StreamingCusum {
    /// A detector for `cfg`.
    ///
    /// # Errors
    /// [`DspError::InvalidParameter`] for a bad config, or when `cfg.ending` is set
    /// (only the batch [`cusum`] estimates the end of a change).
    pub fn new(cfg: &CusumConfig) -> Result<Self> {
        cfg.validate()?;
        if cfg.ending {
            return Err(DspError::invalid(
                "ending",
                1.0,
                "the end of a change needs the data after it; use the batch cusum()",
            ));
        }
        Ok(Self {
            config: cfg.clone(),
            core: Core::new(cfg.threshold, cfg.drift),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &CusumConfig {
        &self.config
    }

    /// Feeds one sample; returns the alarm it raises, if any.
    ///
    /// # Errors
    /// [`DspError::NonFinite`] (index 0) for a NaN or infinite sample, which is not
    /// consumed: the state is unchanged.
    pub fn push(&mut self, x: f64) -> Result<Option<CusumAlarm>> {
        if !x.is_finite() {
            return Err(DspError::NonFinite {
                index: 0,
                value: x as f32,
            });
        }
        Ok(self.core.step(x).map(Self::alarm))
    }

    /// Feeds a block, appending its alarms to `alarms`; returns how many were added.
    ///
    /// # Errors
    /// [`DspError::NonFinite`] naming the first NaN or infinity of the block; the
    /// block is then not consumed at all.
    pub fn process<T: Copy + Into<f64>>(
        &mut self,
        input: &[T],
        alarms: &mut Vec<CusumAlarm>,
    ) -> Result<usize> {
        check_block(input)?;
        let before = alarms.len();
        for v in input {
            if let Some(a) = self.core.step((*v).into()) {
                alarms.push(Self::alarm(a));
            }
        }
        Ok(alarms.len() - before)
    }

    /// Like [`process`](Self::process), also writing the sums after each sample into
    /// `gp` and `gn` (each as long as `input`).
    ///
    /// # Errors
    /// [`DspError::LengthMismatch`] for a wrong `gp` or `gn` length;
    /// [`DspError::NonFinite`] as for [`process`](Self::process). On error nothing is
    /// consumed.
    pub fn process_with_sums<T: Copy + Into<f64>>(
        &mut self,
        input: &[T],
        gp: &mut [f64],
        gn: &mut [f64],
        alarms: &mut Vec<CusumAlarm>,
    ) -> Result<usize> {
        lsw_core::check_len("gp", input.len(), gp.len())?;
        lsw_core::check_len("gn", input.len(), gn.len())?;
        check_block(input)?;
        let before = alarms.len();
        for ((v, p), n) in input.iter().zip(gp.iter_mut()).zip(gn.iter_mut()) {
            if let Some(a) = self.core.step((*v).into()) {
                alarms.push(Self::alarm(a));
            }
            *p = self.core.gp;
            *n = self.core.gn;
        }
        Ok(alarms.len() - before)
    }

    /// The current positive sum, signal units.
    pub fn gp(&self) -> f64 {
        self.core.gp
    }

    /// The current negative sum, signal units.
    pub fn gn(&self) -> f64 {
        self.core.gn
    }

    /// How many samples were consumed since construction or [`reset`](Self::reset).
    pub fn samples_seen(&self) -> usize {
        self.core.index
    }

    /// Back to the freshly constructed state.
    pub fn reset(&mut self) {
        self.core = Core::new(self.config.threshold, self.config.drift);
    }

    fn alarm((alarm, start, direction): (usize, usize, ChangeDirection)) -> CusumAlarm {
        CusumAlarm {
            alarm,
            start,
            end: None,
            amplitude: None,
            direction,
        }
    }
}

fn check_block<T: Copy + Into<f64>>(input: &[T]) -> Result<()> {
    match input.iter().position(|v| !(*v).into().is_finite()) {
        Some(index) => Err(DspError::NonFinite {
            index,
            value: input[index].into() as f32,
        }),
        None => Ok(()),
    }
}
