//! The UWB range measurement: truth plus a constant bias, Gaussian noise, NLOS outliers (a
//! positive excess delay, uniform in [min, max]), dropouts and a sample rate of its own (the
//! control loop sees the latest sample, which may be older than one period). A stuck-value fault
//! for tests.
//!
//! The bias is what an uncalibrated two-way-ranging pair shows: a per-pair constant (antenna
//! delays), of −0.02 … +0.18 m in a public DWM1000 data set, with only a few centimetres of
//! scatter around it.

use super::range_error::{FittedRangeError, FittedRangeModel};
use crate::rng::SimRng;

/// Parameters of the range model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeModelParams {
    /// Constant bias added to every sample (m); 0 for a calibrated tag.
    pub bias_m: f64,
    /// Std of the Gaussian noise (m).
    pub noise_std_m: f64,
    /// Probability that one sample is an NLOS outlier.
    pub outlier_probability: f64,
    /// Outlier excess range, uniform in [min, max] (m), added to the true range.
    pub outlier_min_m: f64,
    pub outlier_max_m: f64,
    /// Probability that one sample is lost.
    pub dropout_probability: f64,
    /// Sample rate of the tag (Hz); `None` means one fresh sample per control step.
    pub rate_hz: Option<f64>,
    /// The fitted model of [`super::range_error`], added on top of the terms above (a mission
    /// that sets it leaves those at 0); `None` draws exactly what the model drew before it.
    pub fitted: Option<FittedRangeModel>,
}

impl Default for RangeModelParams {
    fn default() -> Self {
        Self {
            bias_m: 0.0,
            noise_std_m: 0.0,
            outlier_probability: 0.0,
            outlier_min_m: 1.0,
            outlier_max_m: 5.0,
            dropout_probability: 0.0,
            rate_hz: None,
            fitted: None,
        }
    }
}

/// One delivered range sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeReading {
    /// Measured range (m), never negative.
    pub range_m: f64,
    /// Simulation time at which it was measured (s).
    pub measured_at_s: f64,
    /// Whether this sample was drawn as an outlier (ground truth for evaluation only).
    pub is_outlier: bool,
}

/// State of the range sensor.
#[derive(Debug, Clone)]
pub struct RangeModel {
    params: RangeModelParams,
    rng: SimRng,
    next_sample_s: f64,
    latest: Option<RangeReading>,
    stuck: Option<f64>,
    fitted: Option<FittedRangeError>,
}

impl RangeModel {
    /// A pair's sensor; with a fitted model, its bias line is drawn from `rng` first.
    pub fn new(params: RangeModelParams, mut rng: SimRng) -> Self {
        let fitted = params
            .fitted
            .map(|model| FittedRangeError::new(model, &mut rng));
        Self {
            params,
            rng,
            next_sample_s: 0.0,
            latest: None,
            stuck: None,
            fitted,
        }
    }

    /// The fitted model's b₀ (m) and b₁ (m/m) drawn for this pair.
    pub fn bias_line(&self) -> Option<(f64, f64)> {
        self.fitted.as_ref().map(FittedRangeError::bias_line)
    }

    /// Draws one measurement of `true_range_m` at time `t_s`; `None` if it dropped out.
    pub fn measure(&mut self, true_range_m: f64, t_s: f64) -> Option<RangeReading> {
        let p = self.params;
        if p.dropout_probability > 0.0 && self.rng.bernoulli(p.dropout_probability) {
            return None;
        }
        if let Some(value) = self.stuck {
            return Some(RangeReading {
                range_m: value,
                measured_at_s: t_s,
                is_outlier: false,
            });
        }
        let mut range_m = true_range_m + p.bias_m + self.rng.normal(p.noise_std_m);
        let mut is_outlier = false;
        if let Some(fitted) = &mut self.fitted {
            let (error, outlier) = fitted.draw(true_range_m, t_s, &mut self.rng);
            range_m += error;
            is_outlier = outlier;
        }
        if p.outlier_probability > 0.0 && self.rng.bernoulli(p.outlier_probability) {
            range_m += self.rng.uniform_in(p.outlier_min_m, p.outlier_max_m);
            is_outlier = true;
        }
        Some(RangeReading {
            range_m: range_m.abs(),
            measured_at_s: t_s,
            is_outlier,
        })
    }

    /// The latest sample as seen at time `t_s`: the tag samples at its own rate, so this draws
    /// a new measurement only when one is due. `true_range_m` is the truth now.
    pub fn latest_at(&mut self, true_range_m: f64, t_s: f64) -> Option<RangeReading> {
        match self.params.rate_hz {
            None => {
                if let Some(r) = self.measure(true_range_m, t_s) {
                    self.latest = Some(r);
                }
            }
            Some(rate) => {
                // Sample times are on the tag's own grid; the truth at t is used for a sample
                // due at or before t (sub-period staleness is the point of the model, not the
                // truth's exact age).
                let interval = 1.0 / rate;
                while self.next_sample_s <= t_s + 1e-12 {
                    let at = self.next_sample_s;
                    if let Some(r) = self.measure(true_range_m, at) {
                        self.latest = Some(r);
                    }
                    self.next_sample_s += interval;
                }
            }
        }
        self.latest
    }

    /// Freezes every later sample at `value_m` (a stuck-sensor fault); `None` releases it.
    pub fn set_stuck(&mut self, value_m: Option<f64>) {
        self.stuck = value_m;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_free_model_reports_truth() {
        let mut m = RangeModel::new(RangeModelParams::default(), SimRng::seed_from(1));
        let r = m.latest_at(7.5, 0.0).unwrap();
        assert_eq!(r.range_m, 7.5);
        assert!(!r.is_outlier);
    }

    #[test]
    fn outliers_appear_at_their_probability_and_only_add_range() {
        let params = RangeModelParams {
            outlier_probability: 0.1,
            ..Default::default()
        };
        let mut m = RangeModel::new(params, SimRng::seed_from(2));
        let n = 20_000;
        let mut outliers = 0;
        for k in 0..n {
            let r = m.measure(10.0, k as f64).unwrap();
            if r.is_outlier {
                outliers += 1;
                assert!((11.0..=15.0).contains(&r.range_m), "{}", r.range_m);
            } else {
                assert_eq!(r.range_m, 10.0);
            }
        }
        let fraction = f64::from(outliers) / f64::from(n);
        assert!((fraction - 0.1).abs() < 0.01, "{fraction}");
    }

    #[test]
    fn bias_shifts_every_sample_by_the_same_amount() {
        let params = RangeModelParams {
            bias_m: 0.1,
            noise_std_m: 0.05,
            ..Default::default()
        };
        let mut biased = RangeModel::new(params, SimRng::seed_from(6));
        let mut plain = RangeModel::new(
            RangeModelParams {
                bias_m: 0.0,
                ..params
            },
            SimRng::seed_from(6),
        );
        for k in 0..100 {
            let t = f64::from(k);
            let b = biased.measure(8.0, t).unwrap().range_m;
            let p = plain.measure(8.0, t).unwrap().range_m;
            assert!((b - p - 0.1).abs() < 1e-12, "{b} vs {p}");
        }
    }

    #[test]
    fn slower_tag_holds_its_last_sample_between_updates() {
        let params = RangeModelParams {
            rate_hz: Some(5.0),
            ..Default::default()
        };
        let mut m = RangeModel::new(params, SimRng::seed_from(3));
        let first = m.latest_at(1.0, 0.0).unwrap();
        let held = m.latest_at(2.0, 0.1).unwrap();
        assert_eq!(held, first, "no new sample before 0.2 s");
        let fresh = m.latest_at(3.0, 0.2).unwrap();
        assert_eq!(fresh.range_m, 3.0);
        assert!((fresh.measured_at_s - 0.2).abs() < 1e-9);
    }

    #[test]
    fn dropouts_keep_the_previous_sample() {
        let params = RangeModelParams {
            dropout_probability: 1.0,
            ..Default::default()
        };
        let mut m = RangeModel::new(params, SimRng::seed_from(4));
        assert_eq!(m.latest_at(1.0, 0.0), None);
    }

    #[test]
    fn stuck_sensor_repeats_its_value() {
        let mut m = RangeModel::new(RangeModelParams::default(), SimRng::seed_from(5));
        m.set_stuck(Some(4.2));
        assert_eq!(m.latest_at(9.0, 0.0).unwrap().range_m, 4.2);
        m.set_stuck(None);
        assert_eq!(m.latest_at(9.0, 0.1).unwrap().range_m, 9.0);
    }
}
