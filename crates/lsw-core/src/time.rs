//! Stream time: a sample index on the recorder's clock.

use std::time::Duration;

use serde::{Deserialize, Serialize};

/// A point on a recorder's sample clock: the index of a sample counted from the start
/// of the stream (dropped samples included), and the clock's rate.
///
/// Every time in the pipeline is one of these underneath: a block's first sample, the
/// end of a scored window, a decision. The conversions to seconds and to a
/// [`Duration`] are the only place where the sample count turns into time, so every
/// crate reports the same instant for the same sample.
///
/// It is plain data: any pair is valid. A zero rate stands for a clock that has not
/// started (the [`Default`]); every time on it is zero.
///
/// ```
/// use lsw_core::StreamTime;
/// let t = StreamTime::new(30_720, 96_000); // the end of the first scored window
/// assert_eq!(t.seconds(), 0.32);
/// assert_eq!(t.duration(), std::time::Duration::from_millis(320));
/// assert_eq!(t.offset(9_600).map(|t| t.seconds()), Some(0.42));
/// ```
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
pub struct StreamTime {
    /// The sample index.
    pub sample: u64,
    /// The clock's rate, Hz.
    pub sample_rate: u32,
}

impl StreamTime {
    /// Sample number `sample` on a clock of `sample_rate` Hz.
    pub const fn new(sample: u64, sample_rate: u32) -> Self {
        StreamTime {
            sample,
            sample_rate,
        }
    }

    /// The time since the start of the stream, s: `sample / sample_rate`, rounded to
    /// the nearest `f64` (zero for a zero rate).
    pub fn seconds(self) -> f64 {
        if self.sample_rate == 0 {
            0.0
        } else {
            self.sample as f64 / f64::from(self.sample_rate)
        }
    }

    /// The time since the start of the stream, truncated to whole nanoseconds (exact
    /// integer arithmetic: no rounding drift over hours of samples; zero for a zero
    /// rate).
    pub fn duration(self) -> Duration {
        if self.sample_rate == 0 {
            return Duration::ZERO;
        }
        let rate = u64::from(self.sample_rate);
        let secs = self.sample / rate;
        let rem = self.sample % rate;
        // rem < rate <= u32::MAX, so rem * 1e9 < 2^32 * 2^30 fits in u64, and the
        // quotient is below 1e9, so it fits in u32.
        let nanos = (rem * 1_000_000_000 / rate) as u32;
        Duration::new(secs, nanos)
    }

    /// The time `samples` later on the same clock; `None` if the index overflows.
    pub fn offset(self, samples: u64) -> Option<StreamTime> {
        Some(StreamTime {
            sample: self.sample.checked_add(samples)?,
            sample_rate: self.sample_rate,
        })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// duration() is sample / rate truncated to nanoseconds: it never exceeds the
        /// exact quotient and is within 1 ns of it, and seconds() agrees with it.
        #[test]
        fn duration_is_the_truncated_quotient(sample in 0u64..u64::MAX / 2, rate in 1u32..=u32::MAX) {
            let t = StreamTime::new(sample, rate);
            let d = t.duration();
            let exact_ns = u128::from(sample) * 1_000_000_000 / u128::from(rate);
            prop_assert_eq!(d.as_nanos(), exact_ns);
            let rel = (d.as_secs_f64() - t.seconds()).abs() / t.seconds().max(1e-9);
            prop_assert!(rel < 1e-9 || (d.as_secs_f64() - t.seconds()).abs() < 1e-9);
        }
    }

    #[test]
    fn a_zero_rate_is_time_zero_and_offsets_check_overflow() {
        assert_eq!(StreamTime::new(5, 0).seconds(), 0.0);
        assert_eq!(StreamTime::new(5, 0).duration(), Duration::ZERO);
        assert_eq!(StreamTime::default(), StreamTime::new(0, 0));
        let t = StreamTime::new(u64::MAX - 1, 96_000);
        assert_eq!(t.offset(1).map(|t| t.sample), Some(u64::MAX));
        assert_eq!(t.offset(2), None);
    }
}
