//! A range-error model fitted to recorded UWB data (`[sim] range_model = "…"`), in three parts:
//!
//! - **a per-pair bias that grows with distance**, b(d) = b₀ + b₁·d, with b₀ and b₁ drawn once
//!   per anchor–tag pair (once per run for the single-anchor mission) from normal distributions
//!   whose means and spreads are the fit's;
//! - **AR(1) noise**: e_k = ρ·e_{k−1} + √(1 − ρ²)·σ·w_k, the stationary std σ and the lag-1
//!   correlation ρ_fit measured at the recording's sample interval Δt_fit. The model's samples
//!   come at other intervals (the mission's tag rate or control period), so ρ is converted per
//!   sample as a sampled Gauss–Markov process: ρ = ρ_fit^(Δt/Δt_fit), Δt the time since the
//!   previous sample;
//! - **outlier bursts**, two kinds, as the hardware shows them: short readings (DWM1001: runs
//!   of ≈ 3 samples that read the same amount short, by metres) and long readings (DW1000 NLOS:
//!   a positive tail). A burst starts at a sample with its probability, lasts a geometric number
//!   of samples with the fitted mean length, and offsets every sample of it by one excess
//!   = onset + Exp(mean excess), onset being where the fit starts calling a residual an outlier.
//!
//! The presets are the fits of the recordings shipped with the project (`range_fit` computes
//! them; a test refits each recording and compares).

use serde::Serialize;

use crate::rng::SimRng;

/// The distance-dependent bias b(d) = b₀ + b₁·d and how it varies between pairs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DistanceBias {
    /// Mean of b₀ over pairs (m).
    pub intercept_m: f64,
    /// Std of b₀ over pairs (m).
    pub intercept_spread_m: f64,
    /// Mean of b₁ over pairs (m per m of distance).
    pub slope: f64,
    /// Std of b₁ over pairs (m/m).
    pub slope_spread: f64,
}

/// AR(1) range noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CorrelatedNoise {
    /// Stationary std σ (m).
    pub std_m: f64,
    /// ρ_fit: correlation of consecutive samples `fit_interval_s` apart, in [0, 1).
    pub lag1_correlation: f64,
    /// Δt_fit: the sample interval ρ_fit was measured at (s).
    pub fit_interval_s: f64,
}

/// One kind of outlier burst.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OutlierBursts {
    /// Probability that a burst starts at a sample outside a burst.
    pub start_probability: f64,
    /// Mean number of samples in a burst (≥ 1).
    pub mean_length_samples: f64,
    /// Smallest excess of a burst (m).
    pub onset_m: f64,
    /// Mean excess beyond the onset (m), exponentially distributed.
    pub mean_excess_m: f64,
}

impl OutlierBursts {
    /// No bursts.
    pub const NONE: Self = Self {
        start_probability: 0.0,
        mean_length_samples: 1.0,
        onset_m: 0.0,
        mean_excess_m: 0.0,
    };
}

/// The fitted model's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FittedRangeModel {
    pub bias: DistanceBias,
    pub noise: CorrelatedNoise,
    /// Bursts that read short (subtracted from the range).
    pub short_bursts: OutlierBursts,
    /// Bursts that read long (added to the range).
    pub long_bursts: OutlierBursts,
}

/// The fitted presets, named after the recordings they were fitted to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RangePreset {
    /// DW1000 SS-TWR, one static tag outdoors at 2–60 m, LOS and NLOS (`hanyang-static`).
    Dw1000OutdoorStatic,
    /// DWM1001, a tag on a ground vehicle outdoors, 4 anchors (`hanyang-dynamic`).
    Dwm1001OutdoorMoving,
    /// 8 anchors around an indoor arena, a tag on a trolley, motion-capture truth
    /// (`cuhksz-planar`, tag 0; the hardware is not named by the recording).
    IndoorTrolleyMoving,
}

impl RangePreset {
    pub const ALL: [Self; 3] = [
        Self::Dw1000OutdoorStatic,
        Self::Dwm1001OutdoorMoving,
        Self::IndoorTrolleyMoving,
    ];

    /// The name `[sim] range_model` takes.
    pub fn name(self) -> &'static str {
        match self {
            Self::Dw1000OutdoorStatic => "dw1000-outdoor-static",
            Self::Dwm1001OutdoorMoving => "dwm1001-outdoor-moving",
            Self::IndoorTrolleyMoving => "indoor-trolley-moving",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The fitted parameters (see the constants for the recording and fit behind each).
    pub fn model(self) -> FittedRangeModel {
        match self {
            Self::Dw1000OutdoorStatic => DW1000_OUTDOOR_STATIC,
            Self::Dwm1001OutdoorMoving => DWM1001_OUTDOOR_MOVING,
            Self::IndoorTrolleyMoving => INDOOR_TROLLEY_MOVING,
        }
    }
}

/// `rangedock fit-range-model hanyang-static/ranges.csv` (67,082 ranges in 752 static
/// geometries of one DW1000 pair, LOS and NLOS): b₀, b₁ the trimmed line through all errors;
/// b₀'s spread that of the per-geometry offsets around it (b₁'s is not measurable: each
/// geometry is one distance); σ the MAD σ of what is left within a geometry, nearly white; a
/// thin positive (NLOS) tail and almost no short readings.
pub const DW1000_OUTDOOR_STATIC: FittedRangeModel = FittedRangeModel {
    bias: DistanceBias {
        intercept_m: 0.09814,
        intercept_spread_m: 0.05451,
        slope: 0.004456,
        slope_spread: 0.0,
    },
    noise: CorrelatedNoise {
        std_m: 0.02787,
        lag1_correlation: 0.04516,
        fit_interval_s: 0.14,
    },
    short_bursts: OutlierBursts {
        start_probability: 2.982e-5,
        mean_length_samples: 2.0,
        onset_m: 0.2252,
        mean_excess_m: 0.00935,
    },
    long_bursts: OutlierBursts {
        start_probability: 3.579e-4,
        mean_length_samples: 1.208,
        onset_m: 0.1501,
        mean_excess_m: 0.2166,
    },
};

/// `rangedock fit-range-model hanyang-dynamic/flight-*.csv` (all 8 runs, 61,605 ranges in 32
/// anchor-run series, a DWM1001 tag on a ground vehicle): as above, with b₀ and b₁ the
/// median of the 32 series' own lines and their spreads; strongly correlated noise at 10 Hz
/// and bursts of ≈ 3 samples reading metres short.
pub const DWM1001_OUTDOOR_MOVING: FittedRangeModel = FittedRangeModel {
    bias: DistanceBias {
        intercept_m: -0.006202,
        intercept_spread_m: 0.06787,
        slope: 0.004603,
        slope_spread: 0.001205,
    },
    noise: CorrelatedNoise {
        std_m: 0.07273,
        lag1_correlation: 0.959,
        fit_interval_s: 0.1,
    },
    short_bursts: OutlierBursts {
        start_probability: 0.002419,
        mean_length_samples: 2.811,
        onset_m: 0.3642,
        mean_excess_m: 5.593,
    },
    long_bursts: OutlierBursts {
        start_probability: 5.368e-4,
        mean_length_samples: 3.758,
        onset_m: 0.3672,
        mean_excess_m: 1.516,
    },
};

/// `rangedock fit-range-model cuhksz-planar/flight-*.csv` (both runs, tag 0, 37,589 ranges in
/// 16 anchor-run series at ≈ 18 Hz, indoors): the largest per-pair bias and slope of the
/// three, correlated noise, rare single outliers of either sign.
pub const INDOOR_TROLLEY_MOVING: FittedRangeModel = FittedRangeModel {
    bias: DistanceBias {
        intercept_m: 0.1633,
        intercept_spread_m: 0.08853,
        slope: 0.009413,
        slope_spread: 0.008103,
    },
    noise: CorrelatedNoise {
        std_m: 0.07331,
        lag1_correlation: 0.7677,
        fit_interval_s: 0.055,
    },
    short_bursts: OutlierBursts {
        start_probability: 2.395e-4,
        mean_length_samples: 1.0,
        onset_m: 0.4594,
        mean_excess_m: 1.239,
    },
    long_bursts: OutlierBursts {
        start_probability: 3.46e-4,
        mean_length_samples: 1.0,
        onset_m: 0.3679,
        mean_excess_m: 0.9391,
    },
};

/// Exponential sample with mean `mean` (0 and no draw when the mean is 0).
fn exponential(rng: &mut SimRng, mean: f64) -> f64 {
    if mean == 0.0 {
        0.0
    } else {
        // 1 − u lies in (0, 1]: the logarithm is finite.
        -mean * (1.0 - rng.uniform()).ln()
    }
}

/// A burst in progress: its signed offset (m).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Burst {
    offset_m: f64,
    continue_probability: f64,
}

/// One pair's state under the fitted model: its drawn bias, the AR(1) state, the current burst.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedRangeError {
    model: FittedRangeModel,
    intercept_m: f64,
    slope: f64,
    noise_m: Option<(f64, f64)>,
    burst: Option<Burst>,
}

impl FittedRangeError {
    /// A pair with b₀, b₁ drawn from `rng` (two normal draws, in that order).
    pub fn new(model: FittedRangeModel, rng: &mut SimRng) -> Self {
        let b = model.bias;
        let intercept_m = b.intercept_m + rng.normal(b.intercept_spread_m);
        let slope = b.slope + rng.normal(b.slope_spread);
        Self {
            model,
            intercept_m,
            slope,
            noise_m: None,
            burst: None,
        }
    }

    /// This pair's b₀ (m) and b₁ (m/m).
    pub fn bias_line(&self) -> (f64, f64) {
        (self.intercept_m, self.slope)
    }

    /// The AR(1) noise at `t_s`, converted from ρ_fit to this sample's interval.
    fn noise(&mut self, t_s: f64, rng: &mut SimRng) -> f64 {
        let n = self.model.noise;
        let value = match self.noise_m {
            None => rng.normal(n.std_m),
            Some((previous_t_s, previous)) => {
                let dt = (t_s - previous_t_s).max(0.0);
                let rho = n.lag1_correlation.powf(dt / n.fit_interval_s);
                rho * previous + rng.normal(n.std_m * (1.0 - rho * rho).max(0.0).sqrt())
            }
        };
        self.noise_m = Some((t_s, value));
        value
    }

    /// The outlier offset of this sample (m, signed) and whether it is one.
    fn outlier(&mut self, rng: &mut SimRng) -> Option<f64> {
        if self.burst.is_none() {
            for (kind, sign) in [
                (self.model.short_bursts, -1.0),
                (self.model.long_bursts, 1.0),
            ] {
                if kind.start_probability > 0.0 && rng.bernoulli(kind.start_probability) {
                    self.burst = Some(Burst {
                        offset_m: sign * (kind.onset_m + exponential(rng, kind.mean_excess_m)),
                        continue_probability: 1.0 - 1.0 / kind.mean_length_samples.max(1.0),
                    });
                    break;
                }
            }
        }
        let burst = self.burst?;
        if !rng.bernoulli(burst.continue_probability) {
            self.burst = None;
        }
        Some(burst.offset_m)
    }

    /// The error of a sample of `true_range_m` at `t_s` (m, never below −`true_range_m`) and
    /// whether it is an outlier.
    pub fn draw(&mut self, true_range_m: f64, t_s: f64, rng: &mut SimRng) -> (f64, bool) {
        let bias = self.intercept_m + self.slope * true_range_m;
        let noise = self.noise(t_s, rng);
        let outlier = self.outlier(rng);
        let error = bias + noise + outlier.unwrap_or(0.0);
        (error.max(-true_range_m), outlier.is_some())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quiet() -> FittedRangeModel {
        FittedRangeModel {
            bias: DistanceBias {
                intercept_m: 0.1,
                intercept_spread_m: 0.0,
                slope: 0.01,
                slope_spread: 0.0,
            },
            noise: CorrelatedNoise {
                std_m: 0.0,
                lag1_correlation: 0.0,
                fit_interval_s: 0.1,
            },
            short_bursts: OutlierBursts::NONE,
            long_bursts: OutlierBursts::NONE,
        }
    }

    #[test]
    fn bias_grows_with_distance_along_the_pairs_line() {
        let mut rng = SimRng::seed_from(1);
        let mut pair = FittedRangeError::new(quiet(), &mut rng);
        let (near, _) = pair.draw(2.0, 0.0, &mut rng);
        let (far, _) = pair.draw(52.0, 0.1, &mut rng);
        assert!((near - 0.12).abs() < 1e-12, "{near}");
        assert!((far - 0.62).abs() < 1e-12, "{far}");
    }

    #[test]
    fn correlation_is_converted_to_the_sample_interval() {
        let mut model = quiet();
        model.bias = DistanceBias {
            intercept_m: 0.0,
            intercept_spread_m: 0.0,
            slope: 0.0,
            slope_spread: 0.0,
        };
        model.noise = CorrelatedNoise {
            std_m: 1.0,
            lag1_correlation: 0.8,
            fit_interval_s: 0.1,
        };
        // WHEN sampled at half the fit's interval THEN consecutive samples correlate at √0.8
        let mut rng = SimRng::seed_from(2);
        let mut pair = FittedRangeError::new(model, &mut rng);
        let e: Vec<f64> = (0..200_000)
            .map(|k| pair.draw(10.0, f64::from(k) * 0.05, &mut rng).0)
            .collect();
        let var = e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64;
        let lag1 = e.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / (e.len() - 1) as f64;
        assert!((var - 1.0).abs() < 0.03, "{var}");
        assert!((lag1 / var - 0.8f64.sqrt()).abs() < 0.01, "{}", lag1 / var);
    }

    #[test]
    fn short_bursts_read_short_for_their_mean_length() {
        let mut model = quiet();
        model.short_bursts = OutlierBursts {
            start_probability: 0.01,
            mean_length_samples: 3.0,
            onset_m: 1.0,
            mean_excess_m: 4.0,
        };
        let mut rng = SimRng::seed_from(3);
        let mut pair = FittedRangeError::new(model, &mut rng);
        let flags: Vec<(f64, bool)> = (0..100_000)
            .map(|k| pair.draw(30.0, f64::from(k) * 0.1, &mut rng))
            .collect();
        let outliers = flags.iter().filter(|(_, o)| *o).count();
        let starts = flags.windows(2).filter(|w| w[1].1 && !w[0].1).count();
        let mean_length = outliers as f64 / starts as f64;
        assert!((mean_length - 3.0).abs() < 0.2, "{mean_length}");
        for (e, _) in flags.iter().filter(|(_, o)| *o) {
            assert!(*e <= 0.4 - 1.0 + 1e-9, "{e}");
        }
    }

    #[test]
    fn presets_are_found_by_name() {
        for p in RangePreset::ALL {
            assert_eq!(RangePreset::from_name(p.name()), Some(p));
        }
        assert_eq!(RangePreset::from_name("dw1000"), None);
    }
}
