//! The relative-docking law of Cao, Qiu & Xie (IEEE TCNS 2020), Section III, as a pure,
//! deterministic, step-driven core: no clock, no I/O, no logging. One [`DockingLaw::step`] is one
//! sampling instant k.
//!
//! | paper | here | unit |
//! |---|---|---|
//! | k | `StepOutput::step` | sampling instant |
//! | d_k | `StepInput::range_m` | m |
//! | φ_{k−1} = p_k − p_{k−1} | `StepInput::displacement_m` | m, NED |
//! | x* | `DockingParams::offset_m` | m, NED |
//! | q_k = p_k − (p* + x*) | (unknown to the robot) | m |
//! | q̂_k | `StepOutput::q_hat_m` | m |
//! | ε_k | `StepOutput::innovation_m2` | m² |
//! | ρ_k, σ_k, Π, Σ, a, b₁, b₂ | [`excitation`] | — |
//! | ξ_k, ζ_k, k_χ, n̄ | `StepOutput::xi_m`, `zeta_m`, [`triggers`] | m |
//! | u_k, ū_k, s_k | `unsaturated_m_s`, `velocity_m_s`, `saturation` | m/s, m/s, — |
//! | γ (Γ = γI), β, C, T, U | [`Gains`] | |
//! | f | [`Shaping`] | |
//!
//! Order within one step k: (8) updates q̂_{k−1} → q̂_k from d_{k−1}, d_k and φ_{k−1}; the
//! running sums of (12) absorb φ_{k−1}; a trigger may be taken at k; (12) gives ξ_k; (9) gives
//! σ_k; (10)–(11) give ū_k; finally ρ advances to ρ_{k+1}.

pub mod controller;
pub mod estimator;
pub mod excitation;
pub mod fit;
pub mod gains;
pub mod robust;
pub mod survey;
pub mod triggers;

pub use controller::{ErrorIndicator, Shaping, TriggerPoint};
pub use estimator::AdaptiveEstimator;
pub use excitation::{Excitation, ExcitationParams};
pub use gains::{GainError, Gains};
pub use robust::{RobustLaw, RobustParams};
pub use survey::{SurveyLaw, SurveyParams};
pub use triggers::{RankFailureAction, TriggerParams, TriggerPolicy, TriggerSet, TriggerStatus};

use crate::geometry::{Dimension, Ned};

/// Everything that defines one docking law instance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DockingParams {
    pub dimension: Dimension,
    /// x*: desired docking position relative to the landmark (m, NED).
    pub offset_m: Ned,
    pub gains: Gains,
    pub excitation: ExcitationParams,
    pub triggers: TriggerParams,
    pub shaping: Shaping,
    /// q̂₀ (m, NED); the paper uses 0.
    pub initial_q_hat_m: Ned,
}

/// The measurements of one sampling instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInput {
    /// d_k: range to the landmark (m).
    pub range_m: f64,
    /// φ_{k−1} = p_k − p_{k−1}: displacement since the previous step, measured by the vehicle's
    /// own position estimate (m, NED). Ignored at k = 0.
    pub displacement_m: Ned,
    /// Whether `range_m` is a new sample since the previous step (a tag slower than the loop, or
    /// a dropout, repeats the last one). The paper's law assumes a fresh range every step and
    /// ignores this; the other estimators do not count a repeated sample twice.
    pub range_is_new: bool,
    /// 2-D: how far the range moves per metre of error of the vehicle's height estimate, when
    /// the caller made it horizontal with that estimate (|Δz|/d_h,
    /// [`crate::geometry::horizontal_range_with_sensitivity`]); 0 when the range is horizontal
    /// already. The robust estimator weighs the range with it (`estimator.height_std_m`); in 3-D
    /// the line of sight gives the sensitivity and this is ignored.
    pub height_sensitivity: f64,
}

impl StepOutput {
    /// Step k's output for the control input `unsaturated` (u_k of (10)), saturated to
    /// ‖ū_k‖ ≤ `max_speed_m_s` by (11); the estimator's own fields empty (ξ, ζ zero, no
    /// triggers), for the caller to fill in.
    pub(crate) fn saturated(step: u64, unsaturated: Ned, max_speed_m_s: f64, q_hat_m: Ned) -> Self {
        let (velocity, saturation) =
            controller::project_to_speed_bound(&unsaturated, max_speed_m_s);
        StepOutput {
            step,
            velocity_m_s: velocity,
            unsaturated_m_s: unsaturated,
            saturation,
            q_hat_m,
            innovation_m2: None,
            range_innovation_m: None,
            landmark_std_m: None,
            range_bias_m: None,
            range_bias_std_m: None,
            xi_m: 0.0,
            zeta_m: 0.0,
            sigma: Ned::zeros(),
            triggers: TriggerStatus {
                taken: 0,
                required: 0,
                triggered_now: false,
                conditioning: None,
                is_rank_ok: None,
                retriggers: 0,
            },
        }
    }
}

impl StepInput {
    /// A fresh range and the displacement since the last step.
    pub fn fresh(range_m: f64, displacement_m: Ned) -> Self {
        Self {
            range_m,
            displacement_m,
            range_is_new: true,
            height_sensitivity: 0.0,
        }
    }
}

/// Everything observable about one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput {
    /// k.
    pub step: u64,
    /// ū_k: the saturated velocity setpoint, ‖ū_k‖ ≤ U (m/s, NED).
    pub velocity_m_s: Ned,
    /// u_k before saturation (m/s, NED).
    pub unsaturated_m_s: Ned,
    /// s_k ∈ (0, 1] of (11).
    pub saturation: f64,
    /// q̂_k (m, NED). The estimated docking point is at −q̂_k from the vehicle.
    pub q_hat_m: Ned,
    /// ε_k of (8) (m²); `None` at k = 0 and for the other estimators.
    pub innovation_m2: Option<f64>,
    /// Range innovation d_k − ‖s_k − θ̂‖ (m) of the `robust`/`survey` estimators when a range
    /// was used; `None` for the paper's law.
    pub range_innovation_m: Option<f64>,
    /// Largest std of the landmark estimate (m) of the `robust`/`survey` estimators.
    pub landmark_std_m: Option<f64>,
    /// The constant range bias b̂ (m) and its std, when the `robust` estimator estimates it
    /// (`range_bias_std_m` > 0) and is tracking.
    pub range_bias_m: Option<f64>,
    pub range_bias_std_m: Option<f64>,
    /// ξ_k of (12) (m).
    pub xi_m: f64,
    /// ζ_k of (12) (m).
    pub zeta_m: f64,
    /// σ_k of (9).
    pub sigma: Ned,
    pub triggers: TriggerStatus,
}

/// Inputs the core refuses; the state is left untouched.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StepError {
    #[error("range {range_m} m is not a finite non-negative number")]
    InvalidRange { range_m: f64 },
    #[error("displacement ({n}, {e}, {d}) m is not finite")]
    InvalidDisplacement { n: f64, e: f64, d: f64 },
    #[error("height sensitivity {sensitivity} is not a finite non-negative number")]
    InvalidHeightSensitivity { sensitivity: f64 },
}

/// The docking law's state between sampling instants.
#[derive(Debug, Clone, PartialEq)]
pub struct DockingLaw {
    params: DockingParams,
    estimator: AdaptiveEstimator,
    excitation: Excitation,
    triggers: TriggerSet,
    /// d_{k−1}, once a step has been taken.
    previous_range_m: Option<f64>,
    next_step: u64,
}

impl DockingLaw {
    pub fn new(params: DockingParams) -> Self {
        let dimension = params.dimension;
        Self {
            estimator: AdaptiveEstimator::new(
                dimension.project(params.initial_q_hat_m),
                params.gains.gamma,
            ),
            excitation: Excitation::new(dimension, &params.excitation),
            triggers: TriggerSet::new(dimension, params.triggers),
            previous_range_m: None,
            next_step: 0,
            params,
        }
    }

    pub fn params(&self) -> &DockingParams {
        &self.params
    }

    /// q̂ after the last step (m, NED).
    pub fn q_hat_m(&self) -> Ned {
        self.estimator.q_hat()
    }

    /// One sampling instant: eqs. (8), (12), (9), (10), (11) in that order.
    pub fn step(&mut self, input: StepInput) -> Result<StepOutput, StepError> {
        validate_input(&input)?;
        let p = &self.params;
        let k = self.next_step;
        let range_m = input.range_m;
        let offset = p.dimension.project(p.offset_m);

        let innovation_m2 = self.previous_range_m.map(|previous_range_m| {
            let phi = p.dimension.project(input.displacement_m);
            self.triggers.accumulate(&phi);
            self.estimator
                .update(previous_range_m, range_m, &phi, &offset)
                .innovation_m2
        });
        let q_hat = self.estimator.q_hat();

        let trigger_status = self.triggers.update(k, range_m, &q_hat, &offset);
        let indicator = controller::error_indicator(range_m, &offset, self.triggers.points());

        let sigma = self.excitation.sigma();
        let unsaturated = controller::control_input(
            &q_hat,
            p.gains.beta,
            p.gains.c,
            p.shaping.apply(indicator.xi_m),
            &sigma,
        );
        self.excitation.advance();
        self.previous_range_m = Some(range_m);
        self.next_step = k + 1;

        Ok(StepOutput {
            innovation_m2,
            xi_m: indicator.xi_m,
            zeta_m: indicator.zeta_m,
            sigma,
            triggers: trigger_status,
            ..StepOutput::saturated(k, unsaturated, p.gains.max_speed_m_s, q_hat)
        })
    }
}

/// Rejects non-finite or negative inputs before any state changes.
pub(crate) fn validate_input(input: &StepInput) -> Result<(), StepError> {
    if !(input.range_m.is_finite() && input.range_m >= 0.0) {
        return Err(StepError::InvalidRange {
            range_m: input.range_m,
        });
    }
    let d = input.displacement_m;
    if !(d.x.is_finite() && d.y.is_finite() && d.z.is_finite()) {
        return Err(StepError::InvalidDisplacement {
            n: d.x,
            e: d.y,
            d: d.z,
        });
    }
    let s = input.height_sensitivity;
    if !(s.is_finite() && s >= 0.0) {
        return Err(StepError::InvalidHeightSensitivity { sensitivity: s });
    }
    Ok(())
}

/// Which estimator a mission flies with, and its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EstimatorParams {
    /// The paper's adaptive estimator (8), unchanged.
    Paper,
    /// The engineered estimator of [`robust`].
    Robust(RobustParams),
    /// The survey-then-fly baseline of [`survey`].
    Survey(SurveyParams),
}

/// A docking law of any kind, stepped the same way.
#[derive(Debug, Clone, PartialEq)]
pub enum Docking {
    Paper(DockingLaw),
    /// Boxed: its filter state (θ, b₀, b₁ and their covariance) makes it the largest by far.
    Robust(Box<RobustLaw>),
    Survey(SurveyLaw),
}

impl Docking {
    pub fn new(params: DockingParams, estimator: EstimatorParams) -> Self {
        match estimator {
            EstimatorParams::Paper => Docking::Paper(DockingLaw::new(params)),
            EstimatorParams::Robust(r) => Docking::Robust(Box::new(RobustLaw::new(params, r))),
            EstimatorParams::Survey(s) => Docking::Survey(SurveyLaw::new(params, s)),
        }
    }

    /// One sampling instant of whichever law this is.
    pub fn step(&mut self, input: StepInput) -> Result<StepOutput, StepError> {
        match self {
            Docking::Paper(law) => law.step(input),
            Docking::Robust(law) => law.step(input),
            Docking::Survey(law) => law.step(input),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_2d() -> DockingParams {
        DockingParams {
            dimension: Dimension::Two,
            offset_m: Ned::new(5.0 * 3f64.sqrt(), -5.0, 0.0),
            gains: Gains {
                gamma: 10.0,
                beta: 2.0,
                c: 1.0,
                period_s: 0.1,
                max_speed_m_s: 0.75,
            }
            .checked()
            .unwrap(),
            excitation: ExcitationParams {
                period_steps: 36,
                rho0: [1.0, 0.0],
                b1: 1.0,
                b2: 1.0,
            },
            triggers: TriggerParams {
                count: 2,
                policy: TriggerPolicy::Spaced { spacing_steps: 9 },
                min_conditioning: 1e-3,
                on_rank_failure: RankFailureAction::Report,
            },
            shaping: Shaping::Identity,
            initial_q_hat_m: Ned::zeros(),
        }
    }

    #[test]
    fn first_step_follows_the_excitation_at_full_speed() {
        // q̂₀ = 0, so u₀ = C ξ₀ σ₀ with σ₀ = ρ₀ = north; ξ₀ = |d₀ − ‖x*‖| is large → saturated.
        let mut law = DockingLaw::new(paper_2d());
        let out = law
            .step(StepInput::fresh(50f64.sqrt(), Ned::zeros()))
            .unwrap();
        assert_eq!(out.step, 0);
        assert_eq!(out.innovation_m2, None);
        let expected_xi = (50f64.sqrt() - 10.0).abs();
        assert!((out.xi_m - expected_xi).abs() < 1e-12);
        assert!((out.unsaturated_m_s - Ned::new(expected_xi, 0.0, 0.0)).norm() < 1e-12);
        assert!((out.velocity_m_s.norm() - 0.75).abs() < 1e-12);
        assert!(out.triggers.triggered_now);
    }

    #[test]
    fn is_deterministic() {
        let run = || {
            let mut law = DockingLaw::new(paper_2d());
            (0..200)
                .map(|k| {
                    law.step(StepInput::fresh(
                        7.0 + 0.01 * k as f64,
                        Ned::new(0.01, -0.02, 0.0),
                    ))
                    .unwrap()
                    .velocity_m_s
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(), run());
    }

    #[test]
    fn rejects_non_finite_input_without_changing_state() {
        let mut law = DockingLaw::new(paper_2d());
        let before = law.clone();
        assert!(matches!(
            law.step(StepInput::fresh(f64::NAN, Ned::zeros())),
            Err(StepError::InvalidRange { .. })
        ));
        assert!(matches!(
            law.step(StepInput::fresh(3.0, Ned::new(0.0, f64::INFINITY, 0.0))),
            Err(StepError::InvalidDisplacement { .. })
        ));
        assert!(law.step(StepInput::fresh(-1.0, Ned::zeros())).is_err());
        for sensitivity in [f64::NAN, -0.5, f64::INFINITY] {
            assert!(matches!(
                law.step(StepInput {
                    height_sensitivity: sensitivity,
                    ..StepInput::fresh(3.0, Ned::zeros())
                }),
                Err(StepError::InvalidHeightSensitivity { .. })
            ));
        }
        assert_eq!(law, before);
    }

    #[test]
    fn holds_still_when_docked_with_an_exact_estimate() {
        // At p = p* + x* with q̂ = 0 and ξ = 0: u = −β·0 + C·0·σ = 0 (the equilibrium of (16)).
        let params = paper_2d();
        let landmark = Ned::new(5.0, 5.0, 0.0);
        let target = landmark + params.offset_m;
        let mut law = DockingLaw::new(params);
        for _ in 0..50 {
            let out = law
                .step(StepInput::fresh((target - landmark).norm(), Ned::zeros()))
                .unwrap();
            assert!(out.velocity_m_s.norm() < 1e-12);
            assert!(out.xi_m < 1e-12);
        }
    }

    #[test]
    fn two_d_law_never_commands_down() {
        let mut law = DockingLaw::new(paper_2d());
        for k in 0..100 {
            let out = law
                .step(StepInput::fresh(
                    6.0 + (k as f64 * 0.1).sin(),
                    Ned::new(0.01, 0.02, 0.5),
                ))
                .unwrap();
            assert_eq!(out.velocity_m_s.z, 0.0);
            assert_eq!(out.q_hat_m.z, 0.0);
        }
    }
}
