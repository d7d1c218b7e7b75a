//! Sanity limits applied to every decoded range before it becomes a [`RangeSample`].
//!
//! [`RangeSample`]: super::RangeSample

use super::error::UwbError;
use super::sample::RawRange;

/// Accepted range interval. Values outside it, zero, negative, non-finite and marker values are
/// rejected and counted; the controller never sees them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeLimits {
    min_m: f64,
    max_m: f64,
}

impl RangeLimits {
    /// Default minimum, metres: below this UWB two-way ranging is not meaningful.
    pub const DEFAULT_MIN_M: f64 = 0.01;
    /// Default maximum, metres (ArduPilot's beacon drivers also reject more than 200 m).
    pub const DEFAULT_MAX_M: f64 = 200.0;

    /// Limits `[min_m, max_m]`, metres; needs `0 <= min_m < max_m`, both finite.
    pub fn new(min_m: f64, max_m: f64) -> Result<Self, UwbError> {
        if min_m.is_finite() && max_m.is_finite() && min_m >= 0.0 && min_m < max_m {
            Ok(Self { min_m, max_m })
        } else {
            Err(UwbError::InvalidLimits { min_m, max_m })
        }
    }

    /// Minimum accepted range, metres.
    pub fn min_m(&self) -> f64 {
        self.min_m
    }

    /// Maximum accepted range, metres.
    pub fn max_m(&self) -> f64 {
        self.max_m
    }

    /// Converts a raw range to metres, or says why it is rejected.
    pub fn check(&self, raw: RawRange) -> Result<f64, LimitViolation> {
        let range_m = match raw {
            RawRange::Marker => return Err(LimitViolation::InvalidMarker),
            RawRange::NotMeasured => return Err(LimitViolation::NotMeasured),
            RawRange::Mm(mm) => mm as f64 / 1000.0,
            RawRange::Metres(m) => m,
        };
        if !range_m.is_finite() {
            return Err(LimitViolation::NonFinite);
        }
        if range_m == 0.0 {
            return Err(LimitViolation::Zero);
        }
        if range_m < 0.0 {
            return Err(LimitViolation::Negative { range_m });
        }
        if range_m < self.min_m {
            return Err(LimitViolation::BelowMin {
                range_m,
                min_m: self.min_m,
            });
        }
        if range_m > self.max_m {
            return Err(LimitViolation::AboveMax {
                range_m,
                max_m: self.max_m,
            });
        }
        Ok(range_m)
    }
}

impl Default for RangeLimits {
    fn default() -> Self {
        Self {
            min_m: Self::DEFAULT_MIN_M,
            max_m: Self::DEFAULT_MAX_M,
        }
    }
}

/// Why a decoded range was not delivered.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum LimitViolation {
    /// The protocol's "unavailable" marker value.
    #[error("invalid-value marker")]
    InvalidMarker,
    /// Slot flagged as not measured.
    #[error("not measured")]
    NotMeasured,
    /// Exactly zero (used as "not measured" by several modules).
    #[error("zero range")]
    Zero,
    /// Negative range (signed fields, hobby-firmware outliers).
    #[error("negative range {range_m} m")]
    Negative {
        /// Offending range, metres.
        range_m: f64,
    },
    /// NaN or infinite.
    #[error("non-finite range")]
    NonFinite,
    /// Below the configured minimum.
    #[error("range {range_m} m below minimum {min_m} m")]
    BelowMin {
        /// Offending range, metres.
        range_m: f64,
        /// Configured minimum, metres.
        min_m: f64,
    },
    /// Above the configured maximum.
    #[error("range {range_m} m above maximum {max_m} m")]
    AboveMax {
        /// Offending range, metres.
        range_m: f64,
        /// Configured maximum, metres.
        max_m: f64,
    },
}

/// Count of rejected ranges per reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LimitCounters {
    /// Marker values.
    pub invalid_marker: u64,
    /// Not-measured slots.
    pub not_measured: u64,
    /// Zero ranges.
    pub zero: u64,
    /// Negative ranges.
    pub negative: u64,
    /// Non-finite ranges.
    pub non_finite: u64,
    /// Below minimum.
    pub below_min: u64,
    /// Above maximum.
    pub above_max: u64,
}

impl LimitCounters {
    /// Counts one rejection.
    pub fn record(&mut self, v: &LimitViolation) {
        let c = match v {
            LimitViolation::InvalidMarker => &mut self.invalid_marker,
            LimitViolation::NotMeasured => &mut self.not_measured,
            LimitViolation::Zero => &mut self.zero,
            LimitViolation::Negative { .. } => &mut self.negative,
            LimitViolation::NonFinite => &mut self.non_finite,
            LimitViolation::BelowMin { .. } => &mut self.below_min,
            LimitViolation::AboveMax { .. } => &mut self.above_max,
        };
        *c = c.saturating_add(1);
    }

    /// All rejections except "not measured" slots, which are normal operation.
    pub fn rejected(&self) -> u64 {
        [
            self.invalid_marker,
            self.zero,
            self.negative,
            self.non_finite,
            self.below_min,
            self.above_max,
        ]
        .iter()
        .fold(0u64, |a, b| a.saturating_add(*b))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn rejects_zero_marker_negative_and_out_of_range_values() {
        let l = RangeLimits::new(0.1, 50.0).unwrap();
        assert_eq!(l.check(RawRange::Mm(2500)), Ok(2.5));
        assert_eq!(l.check(RawRange::Mm(0)), Err(LimitViolation::Zero));
        assert_eq!(
            l.check(RawRange::Marker),
            Err(LimitViolation::InvalidMarker)
        );
        assert!(matches!(
            l.check(RawRange::Mm(-33)),
            Err(LimitViolation::Negative { .. })
        ));
        assert!(matches!(
            l.check(RawRange::Mm(50)),
            Err(LimitViolation::BelowMin { .. })
        ));
        assert!(matches!(
            l.check(RawRange::Metres(50.5)),
            Err(LimitViolation::AboveMax { .. })
        ));
        assert_eq!(
            l.check(RawRange::Metres(f64::NAN)),
            Err(LimitViolation::NonFinite)
        );
    }

    #[test]
    fn refuses_limits_that_admit_nothing() {
        assert!(RangeLimits::new(5.0, 1.0).is_err());
        assert!(RangeLimits::new(-1.0, 1.0).is_err());
        assert!(RangeLimits::new(0.0, f64::INFINITY).is_err());
    }

    #[test]
    fn counts_each_rejection_reason() {
        let mut c = LimitCounters::default();
        c.record(&LimitViolation::Zero);
        c.record(&LimitViolation::InvalidMarker);
        c.record(&LimitViolation::NotMeasured);
        assert_eq!(c.rejected(), 2);
        assert_eq!(c.not_measured, 1);
    }
}
