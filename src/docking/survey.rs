//! `kind = "survey"`: the baseline a practical engineer would ship. Fly a short excitation
//! pattern (a circle in 2-D, a helix in 3-D), fit the landmark by robust nonlinear least squares
//! on the logged ranges and displacements (Huber loss, initial guess from the linear
//! squared-range system), then fly to θ̂ + x* under a saturated P-controller (the −βq̂ part of
//! (10) with proj_U of (11)) while refitting online.

use nalgebra::Matrix3;

use super::fit::{self, LandmarkFit, RangeObservation, RobustFitParams};
use super::{DockingParams, StepError, StepInput, StepOutput};
use crate::geometry::{Dimension, Ned};

/// Parameters of the survey baseline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurveyParams {
    /// Radius of the pattern (m).
    pub radius_m: f64,
    /// Turns of the pattern.
    pub turns: f64,
    /// Assumed range noise (m); scales the Huber threshold.
    pub range_std_m: f64,
    /// Refit every this many steps while flying.
    pub refit_every_steps: u32,
}

impl Default for SurveyParams {
    fn default() -> Self {
        Self {
            radius_m: 2.0,
            turns: 1.0,
            range_std_m: 0.1,
            refit_every_steps: 10,
        }
    }
}

/// The pattern's velocity at step k (m/s): a circle of `radius_m` through the start point at
/// `speed_m_s`; in 3-D a helix climbing one radius per turn (alternating up and down on later
/// turns, so it stays bounded), so that the positions are not coplanar.
pub fn pattern_velocity(
    dimension: Dimension,
    radius_m: f64,
    speed_m_s: f64,
    period_s: f64,
    k: u64,
) -> Ned {
    let radius = radius_m.max(1e-3);
    let omega = speed_m_s / radius;
    let angle = omega * k as f64 * period_s;
    let horizontal = Ned::new(angle.cos(), angle.sin(), 0.0);
    match dimension {
        Dimension::Two => horizontal * speed_m_s,
        Dimension::Three => {
            let vertical_speed = radius * omega / std::f64::consts::TAU;
            let rise = if ((angle / std::f64::consts::TAU) as u64).is_multiple_of(2) {
                1.0
            } else {
                -1.0
            };
            let v = horizontal * speed_m_s + Ned::new(0.0, 0.0, rise * vertical_speed);
            v * (speed_m_s / v.norm())
        }
    }
}

/// Samples kept for online refits beyond the pattern's own (bounded memory).
const MAX_RECENT_SAMPLES: usize = 3000;

/// The survey law's state.
#[derive(Debug, Clone, PartialEq)]
pub struct SurveyLaw {
    params: DockingParams,
    survey: SurveyParams,
    /// s_k (m, estimate frame since the start).
    position_m: Ned,
    pattern_samples: Vec<RangeObservation>,
    recent_samples: std::collections::VecDeque<RangeObservation>,
    fit: Option<LandmarkFit>,
    next_step: u64,
}

impl SurveyLaw {
    pub fn new(params: DockingParams, survey: SurveyParams) -> Self {
        Self {
            params,
            survey,
            position_m: Ned::zeros(),
            pattern_samples: Vec::new(),
            recent_samples: std::collections::VecDeque::new(),
            fit: None,
            next_step: 0,
        }
    }

    /// Steps the pattern lasts.
    pub fn pattern_steps(&self) -> u64 {
        let g = &self.params.gains;
        let length = std::f64::consts::TAU * self.survey.radius_m * self.survey.turns;
        (length / (g.max_speed_m_s * g.period_s)).ceil() as u64
    }

    fn fit_params(&self) -> RobustFitParams {
        RobustFitParams {
            huber_m: 1.5 * self.survey.range_std_m,
            range_std_m: self.survey.range_std_m,
            reject_sigma: 4.0,
            iterations: 6,
        }
    }

    fn refit(&mut self) {
        let mut all: Vec<RangeObservation> = self.pattern_samples.clone();
        all.extend(self.recent_samples.iter().copied());
        let initial = self.fit.map(|f| f.landmark_m);
        if let Some(f) = fit::robust_fit(&all, self.params.dimension, initial, &self.fit_params()) {
            self.fit = Some(f);
        }
    }

    pub fn step(&mut self, input: StepInput) -> Result<StepOutput, StepError> {
        super::validate_input(&input)?;
        let dimension = self.params.dimension;
        let k = self.next_step;
        let offset = dimension.project(self.params.offset_m);
        if k > 0 {
            self.position_m += dimension.project(input.displacement_m);
        }
        let in_pattern = k < self.pattern_steps();
        if input.range_is_new {
            let sample = RangeObservation {
                position_m: self.position_m,
                range_m: input.range_m,
            };
            if in_pattern {
                self.pattern_samples.push(sample);
            } else {
                if self.recent_samples.len() >= MAX_RECENT_SAMPLES {
                    self.recent_samples.pop_front();
                }
                self.recent_samples.push_back(sample);
            }
        }
        let every = u64::from(self.survey.refit_every_steps.max(1));
        if !in_pattern && (self.fit.is_none() || k.is_multiple_of(every)) {
            self.refit();
        }
        let g = &self.params.gains;
        let (q_hat, unsaturated) = match (&self.fit, in_pattern) {
            (Some(f), false) => {
                let q_hat = dimension.project(self.position_m - f.landmark_m - offset);
                (q_hat, -q_hat * g.beta)
            }
            _ => (
                Ned::zeros(),
                pattern_velocity(
                    dimension,
                    self.survey.radius_m,
                    g.max_speed_m_s,
                    g.period_s,
                    k,
                ),
            ),
        };
        let predicted_range = self
            .fit
            .map(|f| dimension.project(self.position_m - f.landmark_m).norm());
        self.next_step = k + 1;
        Ok(StepOutput {
            range_innovation_m: predicted_range.map(|d| input.range_m - d),
            landmark_std_m: self.fit.map(|f| fit::max_std(&f.covariance_m2)),
            xi_m: (predicted_range.unwrap_or(input.range_m) - offset.norm()).abs(),
            ..StepOutput::saturated(k, unsaturated, g.max_speed_m_s, q_hat)
        })
    }

    /// Current fit (landmark in the estimate frame) and its covariance, if any.
    pub fn landmark(&self) -> Option<(Ned, Matrix3<f64>)> {
        self.fit.map(|f| (f.landmark_m, f.covariance_m2))
    }
}
