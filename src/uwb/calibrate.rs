//! `rangedock uwb --calibrate-at-m D`: the constant bias of a tag–anchor pair from ranges taken
//! with the tag held at a tape-measured distance D.
//!
//! Two-way ranging of an uncalibrated pair reads long or short by a per-pair constant (antenna
//! delays; a public DWM1000 data set shows −0.02 … +0.18 m with a few centimetres of scatter
//! around it). Held still, the samples are D + b + noise, plus the occasional NLOS or multipath
//! sample that reads long by decimetres to metres. The estimate is robust: samples further than
//! [`REJECT_SIGMAS`] robust standard deviations (1.4826 × the median absolute deviation) from the
//! median are dropped, then b = mean − D of the rest with its standard error s/√n. The standard
//! error assumes independent samples; a tag whose noise is correlated over seconds (multipath at a
//! fixed pose) makes it optimistic, so hold the tag for tens of seconds and, better, repeat at a
//! second distance and orientation.

use crate::stats::{median, robust_std};

/// Largest |bias| a mission accepts for `uwb.range_bias_m` and `sim.range_bias_m` (m), and so
/// the largest a calibration calls plausible. Uncalibrated two-way ranging is off by decimetres
/// (antenna delays); a metre means a wrong calibration distance or the wrong peer, not a bias.
pub const MAX_RANGE_BIAS_M: f64 = 1.0;
/// Samples further than this many robust standard deviations from the median are rejected.
pub const REJECT_SIGMAS: f64 = 4.0;
/// Fewest samples a bias is computed from.
pub const MIN_SAMPLES: usize = 10;
/// Floor of the robust scale (m): quantised or noise-free ranges must not reject every sample
/// that differs from the median by one millimetre step.
const MIN_SCALE_M: f64 = 0.005;

/// The result of a calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BiasEstimate {
    /// The tape-measured distance D (m).
    pub distance_m: f64,
    /// Samples received.
    pub samples: usize,
    /// Samples rejected as outliers.
    pub rejected: usize,
    /// b = mean of the kept ranges − D (m).
    pub bias_m: f64,
    /// Standard error of b (m).
    pub std_error_m: f64,
    /// Standard deviation of the kept ranges (m).
    pub scatter_m: f64,
}

impl BiasEstimate {
    /// The line to put in the mission's `[uwb]` section.
    pub fn mission_line(&self) -> String {
        format!("range_bias_m = {:.3}", self.bias_m)
    }

    /// Whether the mission would accept it (`uwb.range_bias_m` is bounded).
    pub fn is_plausible(&self) -> bool {
        self.bias_m.abs() <= MAX_RANGE_BIAS_M
    }

    /// The report `rangedock uwb --calibrate-at-m` prints, one `#` comment line per fact and the
    /// mission lines to copy.
    pub fn report(&self, peer: impl std::fmt::Display) -> String {
        let mut text = format!(
            "# calibration: peer {peer} at {:.3} m: {} samples, {} rejected as outliers\n\
             # range bias {:+.3} m ± {:.3} m (standard error; scatter {:.3} m)\n",
            self.distance_m,
            self.samples,
            self.rejected,
            self.bias_m,
            self.std_error_m,
            self.scatter_m
        );
        if self.is_plausible() {
            text.push_str(&format!(
                "# add to the mission, in its [uwb] section:\n[uwb]\n{}\n",
                self.mission_line()
            ));
        } else {
            text.push_str(&format!(
                "# |bias| > {MAX_RANGE_BIAS_M} m: not a bias; check the distance, the peer id and \
                 the line of sight\n"
            ));
        }
        text
    }

    /// The same as one JSON object (`"type": "calibration"`).
    pub fn to_json(&self, peer: u32) -> serde_json::Value {
        serde_json::json!({
            "type": "calibration",
            "peer": peer,
            "distance_m": self.distance_m,
            "samples": self.samples,
            "rejected": self.rejected,
            "bias_m": self.bias_m,
            "std_error_m": self.std_error_m,
            "scatter_m": self.scatter_m,
            "mission_line": self.is_plausible().then(|| self.mission_line()),
        })
    }
}

/// The bias of `ranges` (m) taken at the true distance `distance_m`; `None` with fewer than
/// [`MIN_SAMPLES`] samples (before or after rejection).
pub fn estimate_bias(ranges: &[f64], distance_m: f64) -> Option<BiasEstimate> {
    let mut sorted: Vec<f64> = ranges.iter().copied().filter(|r| r.is_finite()).collect();
    if sorted.len() < MIN_SAMPLES {
        return None;
    }
    sorted.sort_by(f64::total_cmp);
    let centre = median(&mut sorted);
    let scale = robust_std(&sorted).max(MIN_SCALE_M);
    let kept: Vec<f64> = sorted
        .iter()
        .copied()
        .filter(|r| (r - centre).abs() <= REJECT_SIGMAS * scale)
        .collect();
    if kept.len() < MIN_SAMPLES {
        return None;
    }
    let n = kept.len() as f64;
    let mean = kept.iter().sum::<f64>() / n;
    let variance = kept.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let scatter_m = variance.sqrt();
    Some(BiasEstimate {
        distance_m,
        samples: ranges.len(),
        rejected: ranges.len() - kept.len(),
        bias_m: mean - distance_m,
        std_error_m: scatter_m / n.sqrt(),
        scatter_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SimRng;

    #[test]
    fn recovers_the_bias_and_its_standard_error_despite_nlos_outliers() {
        let mut rng = SimRng::seed_from(11);
        let ranges: Vec<f64> = (0..500)
            .map(|i| {
                let r = 4.0 + 0.12 + rng.normal(0.05);
                if i % 20 == 0 {
                    r + rng.uniform_in(1.0, 5.0)
                } else {
                    r
                }
            })
            .collect();
        let e = estimate_bias(&ranges, 4.0).unwrap();
        assert_eq!(e.rejected, 25, "{e:?}");
        assert!((e.bias_m - 0.12).abs() < 3.0 * e.std_error_m, "{e:?}");
        // σ/√n with σ = 0.05, n = 475.
        assert!(
            (e.std_error_m - 0.05 / 475f64.sqrt()).abs() < 0.0005,
            "{e:?}"
        );
        assert!((e.scatter_m - 0.05).abs() < 0.005, "{e:?}");
        assert_eq!(e.mission_line(), format!("range_bias_m = {:.3}", e.bias_m));
    }

    #[test]
    fn a_noise_free_or_quantised_tag_keeps_its_samples() {
        let ranges: Vec<f64> = (0..40).map(|i| 2.5 + 0.001 * f64::from(i % 3)).collect();
        let e = estimate_bias(&ranges, 2.4).unwrap();
        assert_eq!(e.rejected, 0);
        assert!((e.bias_m - 0.101).abs() < 1e-3, "{e:?}");
    }

    #[test]
    fn too_few_samples_or_an_implausible_bias_are_refused() {
        assert_eq!(estimate_bias(&[3.0; 9], 3.0), None);
        let e = estimate_bias(&[5.0; 20], 3.0).unwrap();
        assert!(!e.is_plausible());
        assert!(e.report(0).contains("not a bias"), "{}", e.report(0));
        assert!(e.to_json(0)["mission_line"].is_null());
    }
}
