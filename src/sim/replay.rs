//! A docking estimator replayed on a recorded flight (`rangedock estimate`): the recorded
//! ranges to one anchor are the law's d_k, the recorded (true) tag trajectory is the vehicle's
//! displacement φ, optionally through the mission's drifting position estimate, and the law's
//! setpoints are ignored (the recording's vehicle went where it went). One step per range of
//! that anchor, so range and position belong to the same instant; the law's period is the
//! median interval of those ranges.
//!
//! The anchor estimate at step k is where the law would dock minus x*: p_k − q̂_k − x*, with p_k
//! the true tag position. A 2-D mission is given the anchor's height: it is fed the horizontal
//! range √(d² − Δh²), Δh the surveyed height difference of tag and anchor, and its estimate
//! takes the anchor's surveyed height (a 3-D mission must find the height itself, which a
//! ground vehicle's nearly planar trajectory does not show). Beside it, the offline reference: the least-squares anchor from all
//! of that anchor's ranges and the true trajectory, min Σ(d_i − ‖a − p_i‖)² by Gauss–Newton from
//! the trajectory's centroid moved 5 m along each axis and along all three (seven starts, the
//! lowest cost wins: planar trajectories have a mirror minimum on the other side of their plane).

use nalgebra::Matrix3;

use crate::docking::{Docking, DockingParams, EstimatorParams, StepError, StepInput};
use crate::geometry::{Dimension, Ned};
use crate::plant::recording::FlightRow;
use crate::plant::{Odometry, PositionErrorParams, PositionEstimate};
use crate::rng::SimRng;

/// What to replay and how.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplaySetup {
    /// The anchor, as the recording's `anchor` column spells it.
    pub anchor: String,
    pub docking: DockingParams,
    pub estimator: EstimatorParams,
    /// The position estimate's error model and its seed; `None` replays perfect odometry.
    pub drift: Option<(PositionErrorParams, u64)>,
}

/// The anchor estimate at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayPoint {
    /// Recording time (s).
    pub t_s: f64,
    /// p_k − q̂_k − x* and its errors.
    pub anchor: AnchorEstimate,
    /// The robust and survey estimators' landmark std (m); `None` before they have one.
    pub landmark_std_m: Option<f64>,
}

/// An anchor position estimate and its errors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnchorEstimate {
    /// The estimated anchor position (m, NED).
    pub estimate_m: Ned,
    /// Its distance to the surveyed anchor (m) and the horizontal part of that (m).
    pub error_m: f64,
    pub horizontal_error_m: f64,
}

/// The whole replay.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayOutcome {
    /// The anchor's surveyed position (m, NED).
    pub anchor_m: Ned,
    /// The law's period: the median interval of the anchor's ranges (s).
    pub period_s: f64,
    pub points: Vec<ReplayPoint>,
    /// The offline least-squares reference.
    pub least_squares: AnchorEstimate,
}

impl ReplayOutcome {
    /// The estimate at the last range.
    pub fn last(&self) -> Option<AnchorEstimate> {
        self.points.last().map(|p| p.anchor)
    }
}

/// Why a recording cannot be replayed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplayError {
    #[error("anchor {anchor:?} is not in the recording (it has {known})")]
    UnknownAnchor { anchor: String, known: String },
    #[error("anchor {0:?} has fewer than 10 ranges")]
    TooFewRanges(String),
    #[error("the recording's range interval gives gains that fail (14)/(15): {0}")]
    Gains(String),
    #[error("the docking law refused step {step}: {source}")]
    Core { step: usize, source: StepError },
}

fn anchor_estimate(estimate_m: Ned, anchor_m: &Ned) -> AnchorEstimate {
    let delta = estimate_m - anchor_m;
    AnchorEstimate {
        estimate_m,
        error_m: delta.norm(),
        horizontal_error_m: delta.xy().norm(),
    }
}

/// The rows of `anchor`, or which anchors there are.
fn rows_of<'a>(rows: &'a [FlightRow], anchor: &str) -> Result<Vec<&'a FlightRow>, ReplayError> {
    let mine: Vec<&FlightRow> = rows.iter().filter(|r| r.anchor == anchor).collect();
    if mine.is_empty() {
        let mut known: Vec<&str> = rows.iter().map(|r| r.anchor.as_str()).collect();
        known.sort_unstable();
        known.dedup();
        return Err(ReplayError::UnknownAnchor {
            anchor: anchor.to_owned(),
            known: known.join(", "),
        });
    }
    if mine.len() < 10 {
        return Err(ReplayError::TooFewRanges(anchor.to_owned()));
    }
    Ok(mine)
}

/// The median interval between consecutive rows (s).
fn median_interval(rows: &[&FlightRow]) -> f64 {
    let mut gaps: Vec<f64> = rows
        .windows(2)
        .map(|w| w[1].t_s - w[0].t_s)
        .filter(|g| *g > 0.0)
        .collect();
    gaps.sort_by(f64::total_cmp);
    gaps.get(gaps.len() / 2).copied().unwrap_or(0.1)
}

/// Σ(d_i − ‖a − p_i‖)² over `rows` (m²).
fn squared_residuals(rows: &[&FlightRow], a: &Ned) -> f64 {
    rows.iter()
        .map(|r| (r.range_m - (r.tag_m - a).norm()).powi(2))
        .sum()
}

/// Levenberg–Marquardt on Σ(d_i − ‖a − p_i‖)² from `start`.
fn least_squares_from(rows: &[&FlightRow], start: Ned) -> Ned {
    let mut a = start;
    let mut cost = squared_residuals(rows, &a);
    let mut lambda = 1e-3;
    for _ in 0..500 {
        let mut normal = Matrix3::<f64>::zeros();
        let mut gradient = Ned::zeros();
        for r in rows {
            let delta = a - r.tag_m;
            let distance = delta.norm().max(1e-9);
            // r_i = d_i − ‖a − p_i‖, ∂r_i/∂a = −u_i: the step solves (JᵀJ + λ·diag) δ = −Jᵀr.
            let u = delta / distance;
            normal += u * u.transpose();
            gradient += u * (r.range_m - distance);
        }
        let damped = normal + Matrix3::from_diagonal(&normal.diagonal()) * lambda;
        let Some(step) = damped.cholesky().map(|c| c.solve(&gradient)) else {
            break;
        };
        let trial = a + step;
        let trial_cost = squared_residuals(rows, &trial);
        if trial_cost < cost {
            (a, cost, lambda) = (trial, trial_cost, lambda * 0.1);
            if step.norm() < 1e-9 {
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e12 {
                break;
            }
        }
    }
    a
}

/// The least-squares anchor from `rows` (true positions, measured ranges), best of 7 starts.
pub fn least_squares_anchor(rows: &[&FlightRow]) -> Ned {
    let centroid = rows.iter().map(|r| r.tag_m).sum::<Ned>() / rows.len().max(1) as f64;
    let mut starts = vec![centroid + Ned::new(5.0, 5.0, 5.0)];
    for axis in 0..3 {
        for offset in [-5.0, 5.0] {
            let mut start = centroid;
            start[axis] += offset;
            starts.push(start);
        }
    }
    starts
        .into_iter()
        .map(|s| least_squares_from(rows, s))
        .min_by(|a, b| squared_residuals(rows, a).total_cmp(&squared_residuals(rows, b)))
        .unwrap_or(centroid)
}

/// Replays `setup`'s estimator on the rows of a flight recording.
pub fn replay(rows: &[FlightRow], setup: &ReplaySetup) -> Result<ReplayOutcome, ReplayError> {
    let mine = rows_of(rows, &setup.anchor)?;
    let anchor_m = mine[0].anchor_m;
    let period_s = median_interval(&mine);
    let mut docking = setup.docking;
    docking.gains.period_s = period_s;
    docking.gains = docking
        .gains
        .checked()
        .map_err(|e| ReplayError::Gains(e.to_string()))?;
    let dimension = docking.dimension;
    let (errors, seed) = setup.drift.unwrap_or_default();
    let mut position = PositionEstimate::new(
        errors,
        dimension,
        SimRng::derive(seed, super::POSITION_STREAM),
    );
    let mut odometry = Odometry::new(0.0, dimension, SimRng::seed_from(seed));
    let mut law = Docking::new(docking, setup.estimator);
    let mut points = Vec::with_capacity(mine.len());
    let mut previous_t = mine[0].t_s;
    for (k, row) in mine.iter().enumerate() {
        position.advance(row.t_s - previous_t);
        previous_t = row.t_s;
        let range_m = match dimension {
            Dimension::Three => row.range_m,
            Dimension::Two => {
                let height_m = row.tag_m.z - anchor_m.z;
                (row.range_m * row.range_m - height_m * height_m)
                    .max(0.0)
                    .sqrt()
            }
        };
        let displacement = odometry.displacement(position.read(&row.tag_m));
        let input = StepInput::fresh(range_m, displacement);
        let output = law
            .step(input)
            .map_err(|source| ReplayError::Core { step: k, source })?;
        let mut estimate_m = row.tag_m - output.q_hat_m - docking.offset_m;
        if dimension == Dimension::Two {
            estimate_m.z = anchor_m.z;
        }
        points.push(ReplayPoint {
            t_s: row.t_s,
            anchor: anchor_estimate(estimate_m, &anchor_m),
            landmark_std_m: output.landmark_std_m,
        });
    }
    let ls = least_squares_anchor(&mine);
    Ok(ReplayOutcome {
        anchor_m,
        period_s,
        points,
        least_squares: anchor_estimate(ls, &anchor_m),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::Mission;

    const ANCHOR: Ned = Ned::new(9.0, 3.0, -4.0);

    /// A tag circling 6 m around the origin at about 1 m height (±0.8 m), ranging `ANCHOR` at
    /// 10 Hz with exact ranges.
    fn circling() -> Vec<FlightRow> {
        (0..1200)
            .map(|k| {
                let t_s = f64::from(k) * 0.1;
                let angle = t_s * std::f64::consts::TAU / 60.0;
                let tag_m = Ned::new(
                    6.0 * angle.cos(),
                    6.0 * angle.sin(),
                    -1.0 + 0.8 * (3.0 * angle).sin(),
                );
                let true_range_m = (tag_m - ANCHOR).norm();
                FlightRow {
                    t_s,
                    tag_m,
                    anchor: "a".into(),
                    anchor_m: ANCHOR,
                    range_m: true_range_m,
                    true_range_m,
                }
            })
            .collect()
    }

    fn setup(mission: &str, kind: &str) -> ReplaySetup {
        let m = Mission::from_toml_with_overrides(mission, &[format!("estimator.kind={kind}")])
            .unwrap_or_else(|e| panic!("{e}"));
        ReplaySetup {
            anchor: "a".into(),
            docking: m.docking,
            estimator: m.estimator,
            drift: None,
        }
    }

    #[test]
    fn least_squares_finds_the_anchor_from_exact_ranges() {
        let rows = circling();
        let refs: Vec<&FlightRow> = rows.iter().collect();
        let a = least_squares_anchor(&refs);
        assert!((a - ANCHOR).norm() < 1e-6, "{a:?}");
    }

    #[test]
    fn a_two_d_replay_is_given_the_anchor_height() {
        let rows = circling();
        let mission = include_str!("../../config/realistic-2d.toml");
        let outcome = replay(&rows, &setup(mission, "robust")).unwrap_or_else(|e| panic!("{e}"));
        let last = outcome.last().unwrap_or_else(|| unreachable!());
        // WHEN the 2-D law sees horizontal ranges THEN it finds the anchor, at its own height
        assert!(last.horizontal_error_m < 0.01, "{last:?}");
        assert_eq!(last.estimate_m.z, ANCHOR.z);
        assert!((outcome.period_s - 0.1).abs() < 1e-9);
    }

    #[test]
    fn an_unknown_anchor_lists_the_known_ones() {
        let rows = circling();
        let mut s = setup(include_str!("../../config/realistic-3d.toml"), "survey");
        s.anchor = "b".into();
        assert_eq!(
            replay(&rows, &s),
            Err(ReplayError::UnknownAnchor {
                anchor: "b".into(),
                known: "a".into()
            })
        );
    }
}
