//! `kind = "robust"`: the paper's structure — the squared-range regression behind (7), the
//! controller (10)–(12) with saturation at U — with an estimator that survives real sensors.
//! The method and its reasoning are in `docs/robust-estimator.md`.
//!
//! What changes against the paper, and why:
//! 1. **Estimate the landmark, not q directly, over the whole baseline.** The state is θ̂, the
//!    landmark's position in the vehicle's own position-estimate frame (positions s_k = Σφ since
//!    the start). q̂_k = s_k − θ̂ − x* is then exactly the paper's q̂ (q is frame-free). One-step
//!    differences d²_{k+1} − d²_k carry ~2dσ of noise against a signal of ‖φ‖·d; the whole
//!    baseline carries the same noise against a signal of ‖s_k − s_j‖·d.
//! 2. **Initialise by the linear squared-range fit** over the excitation phase (no initial guess,
//!    no mirror ambiguity once the positions span the space), refined by a robust Gauss–Newton fit.
//! 3. **Track with a Kalman gain** (an EKF on θ with the range measurement d = ‖s − θ‖) instead
//!    of the fixed Γ = γI. Process noise models the position estimate's random-walk drift, which
//!    moves θ in the vehicle's frame; measurement noise adds the position error to the range noise.
//! 4. **Gate ranges** whose innovation exceeds `gate_sigma`·√S, which removes NLOS outliers (one-
//!    sided, metres) without touching ordinary noise. A long run of rejections (a real jump of the
//!    position estimate, or a track in the wrong place) drops the track and acquires again, so the
//!    filter cannot lock itself out.
//! 5. **Excite only while uncertain.** The excitation amplitude of (10) is C·f(min(ξ̂, κ·σ_θ)):
//!    ξ̂ is (12) evaluated with ranges predicted from θ̂ (so noise does not keep the vehicle
//!    circling), and σ_θ is the estimate's largest standard deviation.
//! 6. **Optionally, a range bias in the state**: a constant b₀ (`range_bias_std_m` > 0) and a
//!    share b₁ of the distance (`range_bias_slope_std` > 0, the bias real tags show growing
//!    with distance): the measurement becomes d = (1 + b₁)·‖s − θ‖ + b₀. b₀ is observable only
//!    as far as the lines of sight spread (the approach, weakly the acquisition circle's
//!    curvature), b₁ only as far as the distance changes (the approach); (12) and the
//!    controller keep using the geometric range ‖s − θ̂‖.

use nalgebra::{Matrix3, Matrix5, Vector5};

use super::controller::{self, TriggerPoint};
use super::excitation::Excitation;
use super::fit::{self, RangeObservation, RobustFitParams};
use super::triggers::TriggerSet;
use super::{DockingParams, StepError, StepInput, StepOutput};
use crate::geometry::{Dimension, Ned};

/// Parameters of the robust estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustParams {
    /// Assumed std of the range noise (m).
    pub range_std_m: f64,
    /// Assumed std of the position estimate's short-term error (m).
    pub position_std_m: f64,
    /// Assumed random-walk drift of the position estimate (m/√s); the EKF's process noise.
    pub drift_m_per_sqrt_s: f64,
    /// Innovation gate in standard deviations.
    pub gate_sigma: f64,
    /// The initial fit is accepted once its largest std is below this (m) …
    pub init_max_std_m: f64,
    /// … and the logged positions spread, in their thinnest direction, by at least this many
    /// residual standard deviations. A short arc with noisy ranges can yield a fit whose
    /// linearised covariance looks small while it sits in the wrong basin (measured: 4.5 m off
    /// with 10 % outliers); with noise-free ranges the residuals vanish and so does the wait.
    pub init_min_spread_sigmas: f64,
    /// κ: excitation bounded by κ·σ_θ.
    pub excitation_uncertainty_gain: f64,
    /// Radius of the circle (2-D) or helix (3-D) flown while acquiring (m). The paper's σ
    /// scales with T, and in 3-D its Σ moves the vehicle very little vertically; a landmark seen
    /// from nearly coplanar positions is ambiguous (mirror image, and later rotation about a
    /// straight flight line), so acquisition flies the survey's pattern instead.
    pub acquisition_radius_m: f64,
    /// Prior std of a constant range bias b₀ estimated online (m); 0 leaves b₀ out of the
    /// state (b₀ = 0 exactly, the filter of earlier versions).
    pub range_bias_std_m: f64,
    /// Prior std of the bias's share of the distance b₁ (m per m of distance), estimated
    /// online; 0 (the default) leaves it out of the state.
    pub range_bias_slope_std: f64,
    /// σ_h: assumed std of the height estimate's slowly varying (barometer-like) error (m);
    /// 0 (the default) models none. A range moves by s·e_h when the height is off by e_h: in
    /// 3-D s = u_z (the line of sight's down component), in 2-D s is the sensitivity of the
    /// range the caller made horizontal with that height ([`StepInput::height_sensitivity`]).
    /// So σ_h adds (s·σ_h)² to each range's variance in the filter, and the acquisition's
    /// spread test compares the positions' spread with the range part of the residuals alone:
    /// the height error inflates the residuals but does not make a short arc's fit ambiguous
    /// the way range noise does.
    pub height_std_m: f64,
    /// How long the 3-D acquisition pattern weaves vertically.
    pub acquisition_weave: AcquisitionWeave,
    /// The share of the speed bound with which the 3-D acquisition helix's centre advances
    /// toward x* (0, the default: the helix closes on itself, so the vehicle ends its
    /// acquisition near where it began). The advance reverses every ‖x*‖ (at least four
    /// radii), so the pattern stays bounded however long the acquisition lasts.
    pub acquisition_advance: f64,
}

/// The 3-D acquisition pattern's shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AcquisitionShape {
    pub weave: AcquisitionWeave,
    pub radius_m: f64,
    /// `RobustParams::acquisition_advance`.
    pub advance: f64,
}

/// How long the 3-D acquisition helix carries its vertical weave cos 3φ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AcquisitionWeave {
    /// Over the first quarter turn only (the default): it lifts the first positions off the
    /// plane, then the helix alone spreads them.
    #[default]
    FirstQuarterTurn,
    /// On every turn. A helix that reverses its climb every turn keeps close to one tilted
    /// plane (measured on realistic-3d-px4: the positions' thinnest spread stays at 0.25–0.31 m
    /// from 16 s to 44 s), so the spread test waits whenever the residuals exceed ~0.1 m, as
    /// a barometer-like height error makes them; weaving all along keeps leaving that plane.
    EveryTurn,
}

impl Default for RobustParams {
    fn default() -> Self {
        Self {
            range_std_m: 0.1,
            position_std_m: 0.03,
            drift_m_per_sqrt_s: 0.005,
            gate_sigma: 3.5,
            init_max_std_m: 1.0,
            init_min_spread_sigmas: 3.0,
            excitation_uncertainty_gain: 1.0,
            acquisition_radius_m: 1.0,
            range_bias_std_m: 0.0,
            range_bias_slope_std: 0.0,
            height_std_m: 0.0,
            acquisition_weave: AcquisitionWeave::FirstQuarterTurn,
            acquisition_advance: 0.0,
        }
    }
}

/// Consecutive gated ranges after which the track is dropped and acquired again (a real jump,
/// not outliers).
const MAX_CONSECUTIVE_REJECTIONS: u32 = 20;
/// The initial-fit buffer (the excitation phase lasts a few seconds).
const MAX_INIT_SAMPLES: usize = 600;
/// The mirror image must explain the ranges worse by this much (≈ Δχ², i.e. 4σ) before the
/// initial fit is trusted.
const MIRROR_MARGIN: f64 = 16.0;
#[derive(Debug, Clone, PartialEq)]
enum Phase {
    /// No estimate yet: excite and log.
    Acquire {
        samples: Vec<RangeObservation>,
        /// Each sample's [`StepInput::height_sensitivity`] (2-D; unused in 3-D).
        height_sensitivities: Vec<f64>,
    },
    /// EKF on x = (θ, b₀, b₁): the landmark and the range bias's constant (index 3) and its
    /// share of the distance (index 4), each held at 0 with zero variance when not estimated.
    Track {
        state: Vector5<f64>,
        covariance: Matrix5<f64>,
    },
}

fn theta_of(state: &Vector5<f64>) -> Ned {
    Ned::new(state[0], state[1], state[2])
}

fn theta_covariance(covariance: &Matrix5<f64>) -> Matrix3<f64> {
    covariance.fixed_view::<3, 3>(0, 0).into_owned()
}

/// Diagnostics specific to the robust estimator.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RobustStatus {
    /// Whether the EKF has been initialised.
    pub is_tracking: bool,
    /// Largest std of θ̂ (m); `None` while acquiring.
    pub landmark_std_m: Option<f64>,
    /// Ranges rejected by the gate so far.
    pub rejected_ranges: u64,
    /// b̂ and its std (m) when the range bias is estimated and the filter is tracking: at the
    /// current distance, b̂₀ + b̂₁·‖s − θ̂‖.
    pub range_bias_m: Option<f64>,
    pub range_bias_std_m: Option<f64>,
}

/// The robust docking law's state.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustLaw {
    params: DockingParams,
    robust: RobustParams,
    phase: Phase,
    excitation: Excitation,
    triggers: TriggerSet,
    /// s_k: position in the estimate frame since the start (m).
    position_m: Ned,
    next_step: u64,
    rejected: u64,
    consecutive_rejections: u32,
}

impl RobustLaw {
    pub fn new(params: DockingParams, robust: RobustParams) -> Self {
        Self {
            excitation: Excitation::new(params.dimension, &params.excitation),
            triggers: TriggerSet::new(params.dimension, params.triggers),
            params,
            robust,
            phase: Phase::Acquire {
                samples: Vec::new(),
                height_sensitivities: Vec::new(),
            },
            position_m: Ned::zeros(),
            next_step: 0,
            rejected: 0,
            consecutive_rejections: 0,
        }
    }

    pub fn status(&self) -> RobustStatus {
        let (bias, bias_std) = self.range_bias().unzip();
        match &self.phase {
            Phase::Acquire { .. } => RobustStatus {
                is_tracking: false,
                landmark_std_m: None,
                rejected_ranges: self.rejected,
                range_bias_m: None,
                range_bias_std_m: None,
            },
            Phase::Track { covariance, .. } => RobustStatus {
                is_tracking: true,
                landmark_std_m: Some(fit::max_std(&theta_covariance(covariance))),
                rejected_ranges: self.rejected,
                range_bias_m: bias,
                range_bias_std_m: bias_std,
            },
        }
    }

    /// (b̂, std) of the range bias (m) at the current distance while tracking with the bias
    /// estimated.
    fn range_bias(&self) -> Option<(f64, f64)> {
        match &self.phase {
            Phase::Track { state, covariance } if self.estimates_bias() => {
                let distance = self
                    .params
                    .dimension
                    .project(self.position_m - theta_of(state))
                    .norm();
                let bias = state[3] + state[4] * distance;
                let variance = covariance[(3, 3)]
                    + 2.0 * distance * covariance[(3, 4)]
                    + distance * distance * covariance[(4, 4)];
                Some((bias, variance.max(0.0).sqrt()))
            }
            _ => None,
        }
    }

    fn estimates_bias(&self) -> bool {
        self.robust.range_bias_std_m > 0.0 || self.robust.range_bias_slope_std > 0.0
    }

    fn fit_params(&self) -> RobustFitParams {
        RobustFitParams {
            huber_m: 1.5 * self.measurement_std_m(),
            range_std_m: self.measurement_std_m(),
            reject_sigma: 4.0,
            iterations: 8,
        }
    }

    fn measurement_std_m(&self) -> f64 {
        self.robust
            .range_std_m
            .hypot(self.robust.position_std_m)
            .max(1e-3)
    }

    /// EKF measurement update with gating; returns the innovation (m) when accepted.
    fn update_track(&mut self, range_m: f64, height_sensitivity: f64) -> Option<f64> {
        let dimension = self.params.dimension;
        let r = self.measurement_std_m().powi(2);
        let gate = self.robust.gate_sigma;
        let height_std_m = self.robust.height_std_m;
        let position = self.position_m;
        let Phase::Track { state, covariance } = &mut self.phase else {
            return None;
        };
        let delta = dimension.project(position - theta_of(state));
        let distance = delta.norm();
        if distance < 1e-6 {
            return None;
        }
        // d = (1 + b₁)‖s − θ‖ + b₀ ⇒ ∂d/∂θ = −(1 + b₁)u with u = (s − θ)/‖s − θ‖,
        // ∂d/∂b₀ = 1, ∂d/∂b₁ = ‖s − θ‖ (a term not estimated stays 0 with zero variance, and
        // the update is exactly the one without it).
        let u = -delta / distance;
        let scale = 1.0 + state[4];
        let h = Vector5::new(u.x * scale, u.y * scale, u.z * scale, 1.0, distance);
        // The height estimate's error moves the range by u_z per metre in 3-D, by the
        // caller's projection onto the horizontal in 2-D.
        let r = if height_std_m > 0.0 {
            let sensitivity = match dimension {
                Dimension::Two => height_sensitivity,
                Dimension::Three => u.z,
            };
            r + (sensitivity * height_std_m).powi(2)
        } else {
            r
        };
        let innovation = range_m - (distance * scale + state[3]);
        let s = (h.transpose() * *covariance * h)[(0, 0)] + r;
        if innovation.abs() > gate * s.sqrt() {
            self.rejected += 1;
            self.consecutive_rejections += 1;
            if self.consecutive_rejections < MAX_CONSECUTIVE_REJECTIONS {
                return None;
            }
            // Persistent disagreement: the geometry changed (a jump of the position estimate),
            // or the track is in the wrong place. Start over from a fresh fit: widening the
            // covariance instead let a wrong track run off with the vehicle (realistic-3d-px4,
            // seed 18: 100 m away after 300 s).
            self.consecutive_rejections = 0;
            self.phase = Phase::Acquire {
                samples: Vec::new(),
                height_sensitivities: Vec::new(),
            };
            return None;
        }
        self.consecutive_rejections = 0;
        let gain = *covariance * h / s;
        *state += gain * innovation;
        if dimension == Dimension::Two {
            state[2] = 0.0;
        }
        let i_kh = Matrix5::identity() - gain * h.transpose();
        // Joseph form keeps the covariance symmetric positive semi-definite.
        *covariance = i_kh * *covariance * i_kh.transpose() + gain * gain.transpose() * r;
        project_covariance(covariance, dimension);
        Some(innovation)
    }

    /// One sampling instant.
    /// Process noise: the drift of the position estimate moves θ in the vehicle's frame.
    fn diffuse(&mut self, period_s: f64) {
        let q = self.robust.drift_m_per_sqrt_s.powi(2) * period_s;
        if let Phase::Track { covariance, .. } = &mut self.phase {
            for i in 0..3 {
                covariance[(i, i)] += q;
            }
            project_covariance(covariance, self.params.dimension);
        }
    }

    /// Acquiring: keeps the range with the position it was taken at and tracks from the first
    /// fit that is tight, spread wide enough and clear of its mirror image.
    fn acquire(&mut self, range_m: f64, height_sensitivity: f64) {
        let dimension = self.params.dimension;
        let fit_params = self.fit_params();
        let init_max_std_m = self.robust.init_max_std_m;
        let init_min_spread_sigmas = self.robust.init_min_spread_sigmas;
        let bias_priors = (
            self.robust.range_bias_std_m,
            self.robust.range_bias_slope_std,
        );
        let estimates_bias = self.estimates_bias();
        let height_std_m = self.robust.height_std_m;
        let Phase::Acquire {
            samples,
            height_sensitivities,
        } = &mut self.phase
        else {
            return;
        };
        if samples.len() >= MAX_INIT_SAMPLES {
            samples.remove(0);
            height_sensitivities.remove(0);
        }
        samples.push(RangeObservation {
            position_m: self.position_m,
            range_m,
        });
        height_sensitivities.push(height_sensitivity);
        let height_variance_m2 = |f: &fit::LandmarkFit| {
            if height_std_m <= 0.0 {
                return 0.0;
            }
            let mean_square_sensitivity = match dimension {
                Dimension::Two => {
                    height_sensitivities.iter().map(|s| s * s).sum::<f64>()
                        / height_sensitivities.len() as f64
                }
                Dimension::Three => fit::mean_square_down(samples, f),
            };
            mean_square_sensitivity * height_std_m.powi(2)
        };
        if samples.len() > dimension.n() + 2
            && let Some(f) = fit::robust_fit(samples, dimension, None, &fit_params)
            && f.max_std_m() < init_max_std_m
            && fit::thinnest_spread_m(samples, dimension)
                >= init_min_spread_sigmas
                    * fit::range_residual_std_m(&f, height_variance_m2(&f), fit_params.range_std_m)
            && fit::mirror_margin(samples, dimension, &f, &fit_params)
                .is_none_or(|margin| margin > MIRROR_MARGIN)
        {
            let theta = f.landmark_m;
            let theta_only = || {
                let mut covariance = Matrix5::zeros();
                covariance
                    .fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&f.covariance_m2);
                (
                    Vector5::new(theta.x, theta.y, theta.z, 0.0, 0.0),
                    covariance,
                )
            };
            let (state, covariance) = if estimates_bias {
                fit::with_range_bias(samples, dimension, &f, bias_priors, &fit_params)
                    .unwrap_or_else(theta_only)
            } else {
                theta_only()
            };
            self.phase = Phase::Track { state, covariance };
        }
    }

    /// The triggering points with their ranges predicted from θ̂ (the recorded ones before the
    /// first fit): (12) without the measurement noise.
    fn predicted_triggers(&self, theta: Option<Ned>) -> Vec<TriggerPoint> {
        let dimension = self.params.dimension;
        self.triggers
            .points()
            .iter()
            .map(|p| TriggerPoint {
                range_m: theta
                    .map(|t| {
                        dimension
                            .project(self.position_m - p.displacement_since_m - t)
                            .norm()
                    })
                    .unwrap_or(p.range_m),
                ..*p
            })
            .collect()
    }

    /// The acquisition pattern's command at step k. It sets off toward x*, where the docking
    /// point is on average over the directions the landmark may lie in (p* + x* with p*
    /// anywhere on the sphere of radius d₀ around the start): nothing else is known before the
    /// first fit.
    fn acquisition_command(&self, k: u64, offset: &Ned) -> Ned {
        let g = &self.params.gains;
        acquisition_velocity(
            self.params.dimension,
            AcquisitionShape {
                weave: self.robust.acquisition_weave,
                radius_m: self.robust.acquisition_radius_m,
                advance: self.robust.acquisition_advance,
            },
            g.max_speed_m_s,
            g.period_s,
            k,
            offset,
        )
    }

    pub fn step(&mut self, input: StepInput) -> Result<StepOutput, StepError> {
        super::validate_input(&input)?;
        let dimension = self.params.dimension;
        let k = self.next_step;
        let offset = dimension.project(self.params.offset_m);
        let period = self.params.gains.period_s;
        if k > 0 {
            let phi = dimension.project(input.displacement_m);
            self.position_m += phi;
            self.triggers.accumulate(&phi);
        }
        let mut innovation = None;
        self.diffuse(period);
        if input.range_is_new {
            match &self.phase {
                Phase::Acquire { .. } => self.acquire(input.range_m, input.height_sensitivity),
                Phase::Track { .. } => {
                    innovation = self.update_track(input.range_m, input.height_sensitivity)
                }
            }
        }

        let (q_hat, landmark_std, theta) = match &self.phase {
            Phase::Acquire { .. } => (Ned::zeros(), None, None),
            Phase::Track { state, covariance } => {
                let theta = theta_of(state);
                (
                    dimension.project(self.position_m - theta - offset),
                    Some(fit::max_std(&theta_covariance(covariance))),
                    Some(theta),
                )
            }
        };
        let (range_bias_m, range_bias_std_m) = self.range_bias().unzip();

        // Predicted ranges: (12) without the measurement noise.
        let predicted_range = theta
            .map(|t| dimension.project(self.position_m - t).norm())
            .unwrap_or(input.range_m);
        let trigger_status = self.triggers.update(k, predicted_range, &q_hat, &offset);
        let predicted_triggers = self.predicted_triggers(theta);
        let indicator = controller::error_indicator(predicted_range, &offset, &predicted_triggers);
        let excitation_level = match landmark_std {
            // Acquiring: excite at full strength, as the paper's law does from q̂₀ = 0.
            None => indicator.xi_m,
            Some(std) => indicator
                .xi_m
                .min(self.robust.excitation_uncertainty_gain * std),
        };
        let sigma = self.excitation.sigma();
        let g = &self.params.gains;
        // Acquiring: fly a circle (a helix in 3-D) of a fixed radius at U, so the baseline the
        // initial fit sees depends on time and speed, not on T (the paper's σ turns by 2π/a per
        // step: at T = 0.02 s its circle is 9 cm across).
        let unsaturated = if landmark_std.is_none() {
            self.acquisition_command(k, &offset)
        } else {
            controller::control_input(
                &q_hat,
                g.beta,
                g.c,
                self.params.shaping.apply(excitation_level),
                &sigma,
            )
        };
        self.excitation.advance();
        self.next_step = k + 1;
        Ok(StepOutput {
            range_innovation_m: innovation,
            landmark_std_m: landmark_std,
            range_bias_m,
            range_bias_std_m,
            xi_m: indicator.xi_m,
            zeta_m: indicator.zeta_m,
            sigma,
            triggers: trigger_status,
            ..StepOutput::saturated(k, unsaturated, g.max_speed_m_s, q_hat)
        })
    }
}

/// Vertical weave of the 3-D acquisition pattern: over its first quarter turn, the down
/// component of the course, before normalising, is `climb / 2π + WEAVE · cos 3φ` at the
/// pattern's angle φ.
const WEAVE: f64 = 0.25;

/// The acquisition pattern's velocity at step k (m/s), at `speed_m_s`: a circle of `radius_m`
/// through the start that sets off toward `heading` (its horizontal part; north when it is
/// vertical). In 3-D, a helix climbing about one radius per turn, the way `heading` points
/// first (alternating on later turns, so it stays bounded), with a vertical weave cos 3φ as in
/// the third component of the paper's Σ (Remark III.3) over the first quarter turn. A helix
/// alone is nearly planar over its first fraction of a turn (its torsion is small), and
/// positions close to a plane leave the landmark's mirror image through that plane explaining
/// the ranges as well, so an exact fit had to wait seconds for the helix to leave the plane.
/// With an advance a > 0 the course is tilted toward `heading` by a before normalising, so
/// the helix's centre moves toward the docking point's expected place while it acquires;
/// the advance reverses every leg (`advance_direction`).
pub fn acquisition_velocity(
    dimension: Dimension,
    shape: AcquisitionShape,
    speed_m_s: f64,
    period_s: f64,
    k: u64,
    heading: &Ned,
) -> Ned {
    let radius = shape.radius_m.max(1e-3);
    let angle = speed_m_s / radius * k as f64 * period_s;
    let course = if heading.x.hypot(heading.y) > 1e-9 {
        heading.y.atan2(heading.x)
    } else {
        0.0
    };
    let (sin, cos) = (course + angle).sin_cos();
    let horizontal = Ned::new(cos, sin, 0.0);
    match dimension {
        Dimension::Two => horizontal * speed_m_s,
        Dimension::Three => {
            let first = if heading.z < 0.0 { -1.0 } else { 1.0 };
            let turn = (angle / std::f64::consts::TAU) as u64;
            let climb = if turn.is_multiple_of(2) {
                first
            } else {
                -first
            };
            // The weave over the first quarter turn only (it ends where cos 3φ = 0, so the
            // course is continuous): afterwards the helix alone spreads the positions widest.
            let weaving = match shape.weave {
                AcquisitionWeave::FirstQuarterTurn => angle < std::f64::consts::FRAC_PI_2,
                AcquisitionWeave::EveryTurn => true,
            };
            let weave = if weaving {
                first * WEAVE * (3.0 * angle).cos()
            } else {
                0.0
            };
            let down = climb / std::f64::consts::TAU + weave;
            let course = (horizontal + Ned::new(0.0, 0.0, down)).normalize();
            let advance = advance_direction(shape, speed_m_s, k as f64 * period_s, heading);
            (course + advance * shape.advance).normalize() * speed_m_s
        }
    }
}

/// The unit direction the acquisition helix's centre advances in, `t_s` into the acquisition:
/// along `heading` (zero when it is), reversing every leg of ‖heading‖ (at least four radii)
/// flown at the advance's nominal speed a·U.
fn advance_direction(shape: AcquisitionShape, speed_m_s: f64, t_s: f64, heading: &Ned) -> Ned {
    let nominal_m_s = shape.advance * speed_m_s;
    if nominal_m_s <= 0.0 || heading.norm() < 1e-9 {
        return Ned::zeros();
    }
    let leg_m = heading.norm().max(4.0 * shape.radius_m);
    let leg = (nominal_m_s * t_s / leg_m) as u64;
    let sign = if leg.is_multiple_of(2) { 1.0 } else { -1.0 };
    heading.normalize() * sign
}

fn project_covariance(covariance: &mut Matrix5<f64>, dimension: Dimension) {
    if dimension == Dimension::Two {
        for i in 0..5 {
            covariance[(2, i)] = 0.0;
            covariance[(i, 2)] = 0.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Positions of the acquisition pattern over `steps` steps from the origin.
    /// With `weave` (and the radius) `None`, the survey's plain helix of 1 m.
    fn pattern_positions(
        dimension: Dimension,
        heading: &Ned,
        weave: Option<(AcquisitionWeave, f64)>,
        steps: u64,
    ) -> Vec<Ned> {
        let mut p = Ned::zeros();
        (0..steps)
            .map(|k| {
                let v = match weave {
                    Some((weave, radius_m)) => acquisition_velocity(
                        dimension,
                        AcquisitionShape {
                            weave,
                            radius_m,
                            advance: 0.0,
                        },
                        0.75,
                        0.1,
                        k,
                        heading,
                    ),
                    None => super::super::survey::pattern_velocity(dimension, 1.0, 0.75, 0.1, k),
                };
                p += v * 0.1;
                p
            })
            .collect()
    }

    fn thinnest_spread(positions: &[Ned]) -> f64 {
        let samples: Vec<RangeObservation> = positions
            .iter()
            .map(|p| RangeObservation {
                position_m: *p,
                range_m: 1.0,
            })
            .collect();
        fit::thinnest_spread_m(&samples, Dimension::Three)
    }

    #[test]
    fn three_d_acquisition_leaves_the_plane_a_helix_stays_close_to() {
        // Heading north and level, the pattern is the helix plus the weave: over its first
        // 1.4 s the positions spread out of their best plane several times as far.
        let north = Ned::new(1.0, 0.0, 0.0);
        let first = Some((AcquisitionWeave::FirstQuarterTurn, 1.0));
        let weave = thinnest_spread(&pattern_positions(Dimension::Three, &north, first, 14));
        let helix = thinnest_spread(&pattern_positions(Dimension::Three, &north, None, 14));
        assert!(weave > 2.0 * helix, "weave {weave} m, helix {helix} m");
    }

    #[test]
    fn three_d_acquisition_stays_bounded() {
        for over in [
            AcquisitionWeave::FirstQuarterTurn,
            AcquisitionWeave::EveryTurn,
        ] {
            let heading = Ned::new(1.0, 1.0, 1.0);
            let positions = pattern_positions(Dimension::Three, &heading, Some((over, 1.0)), 3000);
            let far = positions.iter().map(|p| p.norm()).fold(0.0, f64::max);
            assert!(far < 4.0, "{over:?}: {far}");
        }
    }

    #[test]
    fn weaving_every_turn_keeps_the_positions_off_the_plane_the_helix_returns_to() {
        // A 2 m helix after 15 s: weaving on every turn spreads the positions out of their best
        // plane further than weaving over the first quarter turn only (0.225 against 0.184 m).
        let north = Ned::new(1.0, 0.0, 0.0);
        let spread = |over| {
            thinnest_spread(&pattern_positions(
                Dimension::Three,
                &north,
                Some((over, 2.0)),
                150,
            ))
        };
        let every = spread(AcquisitionWeave::EveryTurn);
        let first = spread(AcquisitionWeave::FirstQuarterTurn);
        assert!(
            every > 1.15 * first,
            "every turn {every} m, first quarter {first} m"
        );
    }

    fn advancing_positions(heading: &Ned, advance: f64, steps: u64) -> Vec<Ned> {
        let shape = AcquisitionShape {
            weave: AcquisitionWeave::EveryTurn,
            radius_m: 2.0,
            advance,
        };
        let mut p = Ned::zeros();
        (0..steps)
            .map(|k| {
                p += acquisition_velocity(Dimension::Three, shape, 0.75, 0.1, k, heading) * 0.1;
                p
            })
            .collect()
    }

    #[test]
    fn an_advancing_helix_gains_ground_toward_x_star_and_still_leaves_the_plane() {
        // realistic-3d-px4's x* and helix: after 12 s the closed helix is back within a few
        // metres of the start along x*; advancing at half the speed bound it is ≥ 3 m further
        // along, and its positions spread out of their best plane no less.
        let heading = Ned::new(6.0, -3.0, -4.0);
        let axis = heading.normalize();
        let closed = advancing_positions(&heading, 0.0, 120);
        let advancing = advancing_positions(&heading, 0.5, 120);
        let along = |p: &[Ned]| p.last().unwrap().dot(&axis);
        assert!(
            along(&advancing) > along(&closed) + 3.0,
            "advancing {} m, closed {} m",
            along(&advancing),
            along(&closed)
        );
        let (a, c) = (thinnest_spread(&advancing), thinnest_spread(&closed));
        assert!(a >= c, "advancing {a} m, closed {c} m");
    }

    #[test]
    fn an_advancing_helix_stays_bounded() {
        // An hour of acquisition: the advance reverses every leg, so the vehicle stays within a
        // leg and the helix's own extent of the start.
        for heading in [
            Ned::new(6.0, -3.0, -4.0),
            Ned::new(0.0, 0.0, 2.0),
            Ned::zeros(),
        ] {
            let positions = advancing_positions(&heading, 0.5, 36_000);
            let leg = heading.norm().max(8.0);
            let far = positions.iter().map(|p| p.norm()).fold(0.0, f64::max);
            assert!(far < leg + 6.0, "{heading:?}: {far} m");
        }
    }
}
