//! Fits the [`FittedRangeModel`] to recorded ranges with ground truth (`rangedock
//! fit-range-model`). Every statistic is robust where outliers would spoil a mean:
//!
//! 1. **Distance law.** The error e = measured − true of every sample, regressed on the true
//!    distance by least squares over the samples within 3 robust σ (1.4826 × MAD) of the line,
//!    repeated until the line settles: b₀ + b₁·d.
//! 2. **Per-pair spread.** A series (one link in one recording) that spans at least
//!    [`MIN_SLOPE_SPAN_M`] of distance gets a line of its own (the same trimmed fit); one that
//!    does not (a static geometry: one distance) gets the pooled slope moved by its offset, the
//!    median of its residuals. b₀'s mean and spread are the median and robust σ of the series'
//!    intercepts; b₁'s spread is the robust σ of the own slopes (0 when fewer than three series
//!    have one), its mean the pooled slope.
//! 3. **Noise.** What is left, r = e − line − offset: σ is its robust σ; ρ_fit the lag-1
//!    correlation of consecutive non-outlier residuals of a series at most 2.5 sample intervals
//!    apart; Δt_fit the median interval.
//! 4. **Outliers.** A residual beyond [`OUTLIER_SIGMAS`] σ is an outlier; consecutive outliers
//!    of one sign are one burst. Per sign: bursts per sample outside bursts, outliers per burst,
//!    the onset (smallest |median residual| of a burst) and the mean excess beyond it.

use serde::Serialize;

use super::range_error::{CorrelatedNoise, DistanceBias, FittedRangeModel, OutlierBursts};
use super::recording::RangeSeries;

/// A residual beyond this many robust σ is an outlier.
pub const OUTLIER_SIGMAS: f64 = 5.0;

/// A series needs this span of distance (5th to 95th percentile, m) for a slope of its own.
pub const MIN_SLOPE_SPAN_M: f64 = 2.0;

/// The fit and how much data it rests on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RangeFit {
    pub model: FittedRangeModel,
    /// Samples fitted.
    pub samples: usize,
    /// Series (links × recordings) fitted.
    pub series: usize,
    /// Series with a slope of their own (the spread of b₁ rests on these).
    pub sloped_series: usize,
}

/// Why there is no fit.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("{0} samples: at least 20 are needed")]
    TooFewSamples(usize),
}

pub use crate::stats::{median, robust_std};

/// The least-squares line through `points` (x, y) within 3 robust σ of itself: (intercept,
/// slope). Flat (slope 0 through the median) when the x values do not spread.
pub fn trimmed_line(points: &[(f64, f64)]) -> (f64, f64) {
    let mut ys: Vec<f64> = points.iter().map(|p| p.1).collect();
    let mut line = (median(&mut ys), 0.0);
    for _ in 0..10 {
        let residuals: Vec<f64> = points
            .iter()
            .map(|(x, y)| y - line.0 - line.1 * x)
            .collect();
        let limit = 3.0 * robust_std(&residuals);
        let kept: Vec<&(f64, f64)> = points
            .iter()
            .zip(&residuals)
            .filter(|(_, r)| r.abs() <= limit)
            .map(|(p, _)| p)
            .collect();
        let n = kept.len() as f64;
        let (mx, my) = kept
            .iter()
            .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
        let sxx: f64 = kept.iter().map(|(x, _)| (x - mx).powi(2)).sum();
        let sxy: f64 = kept.iter().map(|(x, y)| (x - mx) * (y - my)).sum();
        if kept.is_empty() || sxx <= 1e-9 * n {
            return line;
        }
        let next = (my - sxy / sxx * mx, sxy / sxx);
        let settled = (next.0 - line.0).abs() < 1e-9 && (next.1 - line.1).abs() < 1e-12;
        line = next;
        if settled {
            break;
        }
    }
    line
}

/// The 5th–95th percentile span of the true distances of `series` (m).
fn distance_span(series: &RangeSeries) -> f64 {
    let mut d: Vec<f64> = series.samples.iter().map(|s| s.true_m).collect();
    d.sort_by(f64::total_cmp);
    let at = |q: f64| d[((d.len() - 1) as f64 * q).round() as usize];
    at(0.95) - at(0.05)
}

/// Per series: (offset from the pooled line, own line if its distances spread).
fn per_series(series: &[&RangeSeries], line: (f64, f64)) -> Vec<(f64, Option<(f64, f64)>)> {
    series
        .iter()
        .map(|s| {
            let mut r: Vec<f64> = s
                .samples
                .iter()
                .map(|x| x.measured_m - x.true_m - line.0 - line.1 * x.true_m)
                .collect();
            let offset = median(&mut r);
            let slope = (distance_span(s) >= MIN_SLOPE_SPAN_M).then(|| {
                let points: Vec<(f64, f64)> = s
                    .samples
                    .iter()
                    .map(|x| (x.true_m, x.measured_m - x.true_m))
                    .collect();
                trimmed_line(&points)
            });
            (offset, slope)
        })
        .collect()
}

/// The bursts of one sign in a residual series: (length, median |residual|) of each.
fn bursts(residuals: &[f64], limit: f64, sign: f64) -> Vec<(usize, f64)> {
    let mut found = Vec::new();
    let mut current: Vec<f64> = Vec::new();
    for r in residuals.iter().chain(std::iter::once(&0.0)) {
        if sign * r > limit {
            current.push(r.abs());
        } else if !current.is_empty() {
            found.push((current.len(), median(&mut current)));
            current.clear();
        }
    }
    found
}

/// The burst process of one sign from every series' residuals.
fn burst_process(residuals: &[Vec<f64>], limit: f64, sign: f64) -> OutlierBursts {
    let all: Vec<(usize, f64)> = residuals
        .iter()
        .flat_map(|r| bursts(r, limit, sign))
        .collect();
    if all.is_empty() {
        return OutlierBursts::NONE;
    }
    let samples: usize = residuals.iter().map(Vec::len).sum();
    let in_bursts: usize = all.iter().map(|b| b.0).sum();
    let onset_m = all.iter().map(|b| b.1).fold(f64::INFINITY, f64::min);
    let mean_m = all.iter().map(|b| b.1).sum::<f64>() / all.len() as f64;
    OutlierBursts {
        start_probability: all.len() as f64 / (samples - in_bursts).max(1) as f64,
        mean_length_samples: in_bursts as f64 / all.len() as f64,
        onset_m,
        mean_excess_m: mean_m - onset_m,
    }
}

/// ρ_fit and Δt_fit from consecutive non-outlier residuals.
fn lag1(series: &[&RangeSeries], residuals: &[Vec<f64>], limit: f64) -> (f64, f64) {
    let mut gaps: Vec<f64> = series
        .iter()
        .flat_map(|s| s.samples.windows(2).map(|w| w[1].t_s - w[0].t_s))
        .filter(|g| *g > 0.0)
        .collect();
    let interval = median(&mut gaps);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (s, r) in series.iter().zip(residuals) {
        for (w, rr) in s.samples.windows(2).zip(r.windows(2)) {
            let gap = w[1].t_s - w[0].t_s;
            let usable = gap > 0.0 && gap <= 2.5 * interval;
            if usable && rr[0].abs() <= limit && rr[1].abs() <= limit {
                sxy += rr[0] * rr[1];
                sxx += rr[0] * rr[0];
                syy += rr[1] * rr[1];
            }
        }
    }
    let rho = if sxx > 0.0 && syy > 0.0 {
        sxy / (sxx * syy).sqrt()
    } else {
        0.0
    };
    (rho.clamp(0.0, 0.999), interval)
}

/// Fits the model to `series` (each one link of one recording, in time order).
pub fn fit(series: &[RangeSeries]) -> Result<RangeFit, FitError> {
    let points: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| {
            s.samples
                .iter()
                .map(|x| (x.true_m, x.measured_m - x.true_m))
        })
        .collect();
    if points.len() < 20 {
        return Err(FitError::TooFewSamples(points.len()));
    }
    let line = trimmed_line(&points);
    let kept: Vec<&RangeSeries> = series.iter().filter(|s| !s.samples.is_empty()).collect();
    let each = per_series(&kept, line);
    // Each pair's own b₀: its line's intercept, or the pooled line moved by its offset.
    let intercepts: Vec<f64> = each
        .iter()
        .map(|(offset, own)| own.map_or(line.0 + offset, |l| l.0))
        .collect();
    let slopes: Vec<f64> = each.iter().filter_map(|e| e.1.map(|l| l.1)).collect();
    // The noise is what the pair's own line leaves; a series without one has the pooled slope.
    let residuals: Vec<Vec<f64>> = kept
        .iter()
        .zip(&each)
        .map(|(s, (offset, own))| {
            let (b0, b1) = own.unwrap_or((line.0 + offset, line.1));
            s.samples
                .iter()
                .map(|x| x.measured_m - x.true_m - b0 - b1 * x.true_m)
                .collect()
        })
        .collect();
    let flat: Vec<f64> = residuals.iter().flatten().copied().collect();
    let sigma = robust_std(&flat);
    let limit = OUTLIER_SIGMAS * sigma;
    let (rho, interval) = lag1(&kept, &residuals, limit);
    let spread = |v: &[f64], min: usize| if v.len() >= min { robust_std(v) } else { 0.0 };
    let model = FittedRangeModel {
        bias: DistanceBias {
            intercept_m: median(&mut intercepts.clone()),
            intercept_spread_m: spread(&intercepts, 2),
            slope: line.1,
            slope_spread: spread(&slopes, 3),
        },
        noise: CorrelatedNoise {
            std_m: sigma,
            lag1_correlation: rho,
            fit_interval_s: interval,
        },
        short_bursts: burst_process(&residuals, limit, -1.0),
        long_bursts: burst_process(&residuals, limit, 1.0),
    };
    Ok(RangeFit {
        model,
        samples: points.len(),
        series: kept.len(),
        sloped_series: slopes.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::range::{RangeModel, RangeModelParams};
    use crate::plant::recording::RangeSample;
    use crate::rng::SimRng;

    fn known() -> FittedRangeModel {
        FittedRangeModel {
            bias: DistanceBias {
                intercept_m: 0.12,
                intercept_spread_m: 0.05,
                slope: 0.006,
                slope_spread: 0.002,
            },
            noise: CorrelatedNoise {
                std_m: 0.08,
                lag1_correlation: 0.7,
                fit_interval_s: 0.1,
            },
            short_bursts: OutlierBursts {
                start_probability: 0.004,
                mean_length_samples: 3.0,
                onset_m: 1.0,
                mean_excess_m: 3.0,
            },
            long_bursts: OutlierBursts {
                start_probability: 0.01,
                mean_length_samples: 1.0,
                onset_m: 0.8,
                mean_excess_m: 0.5,
            },
        }
    }

    /// `pairs` links, each flown out and back between 13 and 53 m for 200 s at 10 Hz, measured
    /// by the simulator's range model with `model`.
    fn simulated(model: FittedRangeModel, pairs: u64) -> Vec<RangeSeries> {
        (0..pairs)
            .map(|pair| {
                let params = RangeModelParams {
                    fitted: Some(model),
                    ..RangeModelParams::default()
                };
                let mut sensor = RangeModel::new(params, SimRng::derive(7, pair));
                let samples = (0..2000)
                    .map(|k| {
                        let t_s = f64::from(k) * 0.1;
                        let true_m = 33.0 - 20.0 * (t_s * std::f64::consts::TAU / 200.0).cos();
                        let r = sensor
                            .measure(true_m, t_s)
                            .unwrap_or_else(|| unreachable!());
                        RangeSample {
                            t_s,
                            measured_m: r.range_m,
                            true_m,
                        }
                    })
                    .collect();
                RangeSeries {
                    id: pair.to_string(),
                    samples,
                }
            })
            .collect()
    }

    fn close(name: &str, got: f64, want: f64, tolerance: f64) {
        assert!(
            (got - want).abs() <= tolerance,
            "{name}: {got} vs {want} ± {tolerance}"
        );
    }

    #[test]
    fn fit_recovers_the_parameters_the_simulator_drew_from() {
        let truth = known();
        let fit = fit(&simulated(truth, 60)).unwrap();
        let m = fit.model;
        assert_eq!(
            (fit.series, fit.sloped_series, fit.samples),
            (60, 60, 120_000)
        );
        // Tolerances: a few standard errors of each statistic over 60 pairs × 2000 samples.
        close("b0", m.bias.intercept_m, 0.12, 0.02);
        close("b0 spread", m.bias.intercept_spread_m, 0.05, 0.015);
        close("b1", m.bias.slope, 0.006, 0.0008);
        close("b1 spread", m.bias.slope_spread, 0.002, 0.0008);
        close("sigma", m.noise.std_m, 0.08, 0.006);
        close("rho", m.noise.lag1_correlation, 0.7, 0.03);
        close("dt", m.noise.fit_interval_s, 0.1, 1e-9);
        let s = m.short_bursts;
        close("short start", s.start_probability, 0.004, 0.001);
        close("short length", s.mean_length_samples, 3.0, 0.4);
        // The onset is the smallest burst: the noise pulls it down by a few σ.
        close("short onset", s.onset_m, 1.0, 0.25);
        close("short size", s.onset_m + s.mean_excess_m, 4.0, 0.4);
        let l = m.long_bursts;
        close("long start", l.start_probability, 0.01, 0.002);
        close("long length", l.mean_length_samples, 1.0, 0.1);
        close("long onset", l.onset_m, 0.8, 0.25);
        close("long size", l.onset_m + l.mean_excess_m, 1.3, 0.13);
    }

    #[test]
    fn trimmed_line_ignores_a_few_wild_points() {
        let mut points: Vec<(f64, f64)> = (0..100)
            .map(|k| (f64::from(k), 0.1 + 0.01 * f64::from(k)))
            .collect();
        points[10].1 = 50.0;
        points[60].1 = -30.0;
        let (b0, b1) = trimmed_line(&points);
        close("b0", b0, 0.1, 1e-9);
        close("b1", b1, 0.01, 1e-12);
    }

    #[test]
    fn too_few_samples_is_an_error() {
        let one = RangeSeries {
            id: "a".into(),
            samples: vec![RangeSample {
                t_s: 0.0,
                measured_m: 1.0,
                true_m: 1.0,
            }],
        };
        assert_eq!(fit(&[one]), Err(FitError::TooFewSamples(1)));
    }
}
