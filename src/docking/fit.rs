//! Landmark fits from logged (position, range) pairs, shared by the `robust` and `survey`
//! estimators.
//!
//! The linear fit is the squared-range regression behind (7), taken over every logged sample
//! instead of one step: d_i² − ‖s_i‖² = −2 s_iᵀθ + c with c = ‖θ‖² (+ the range-noise variance,
//! which c absorbs, so the bias noisy ranges put into squared ranges does not bias θ). It needs no
//! initial guess. The robust fit then minimises Σ ρ(d_i − ‖s_i − θ‖) by Gauss–Newton with Huber
//! weights and a final hard rejection of residuals beyond `reject_sigma` robust standard
//! deviations (NLOS outliers are large and one-sided, so Huber alone would still lean on them).

use nalgebra::{Matrix3, Matrix4, Matrix5, Vector4, Vector5};

use crate::geometry::{Dimension, Ned};

/// One logged measurement: where the vehicle thought it was, and the range it measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeObservation {
    /// Position in the estimator's frame (m, NED).
    pub position_m: Ned,
    /// Measured range (m).
    pub range_m: f64,
}

/// Result of a robust fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandmarkFit {
    /// θ̂: landmark position in the estimator's frame (m, NED).
    pub landmark_m: Ned,
    /// Approximate covariance of θ̂ (m²); the down row and column are 0 in 2-D.
    pub covariance_m2: Matrix3<f64>,
    /// Samples kept after rejection.
    pub inliers: usize,
    /// Robust standard deviation of the inlier residuals (m).
    pub residual_std_m: f64,
    /// The range noise σ the covariance is scaled with (m).
    pub noise_std_m: f64,
}

impl LandmarkFit {
    /// Largest standard deviation of θ̂ over all directions (m).
    pub fn max_std_m(&self) -> f64 {
        max_std(&self.covariance_m2)
    }
}

/// √λ_max of a 3×3 covariance (m); +∞ for a matrix that is not finite.
pub fn max_std(covariance: &Matrix3<f64>) -> f64 {
    if covariance.iter().any(|v| !v.is_finite()) {
        return f64::INFINITY;
    }
    covariance
        .symmetric_eigenvalues()
        .iter()
        .fold(0.0f64, |m, &v| m.max(v.abs()))
        .sqrt()
}

fn mean_position(samples: &[RangeObservation]) -> Ned {
    let sum: Ned = samples.iter().map(|s| s.position_m).sum();
    sum / samples.len().max(1) as f64
}

/// The linear squared-range fit (no initial guess). `None` if the positions do not span the
/// space (n + 1 affinely independent points are needed).
pub fn linear_fit(samples: &[RangeObservation], dimension: Dimension) -> Option<Ned> {
    if samples.len() < dimension.n() + 1 {
        return None;
    }
    // Centre the positions: the normal equations are far better conditioned.
    let centre = mean_position(samples);
    let mut normal = Matrix4::<f64>::zeros();
    let mut rhs = Vector4::<f64>::zeros();
    let mut scale = 0.0f64;
    for s in samples {
        let p = dimension.project(s.position_m - centre);
        scale = scale.max(p.norm_squared());
        let a = Vector4::new(-2.0 * p.x, -2.0 * p.y, -2.0 * p.z, 1.0);
        let y = s.range_m * s.range_m - p.norm_squared();
        normal += a * a.transpose();
        rhs += a * y;
    }
    if dimension == Dimension::Two {
        // θ_down is not estimated in 2-D; pin it to 0.
        normal[(2, 2)] += 1.0;
    }
    // Reject geometry that does not span the space: smallest eigenvalue of the position part
    // relative to the spread.
    let spread = normal.fixed_view::<3, 3>(0, 0).into_owned();
    let (smallest, _) = thinnest_direction(&spread, dimension);
    let floor = 1e-9 * (1.0 + 4.0 * scale * samples.len() as f64);
    if smallest.is_nan() || smallest <= floor {
        return None;
    }
    let solution = normal.cholesky()?.solve(&rhs);
    let theta = Ned::new(solution[0], solution[1], solution[2]);
    Some(dimension.project(theta + centre))
}

fn huber_weight(residual_m: f64, threshold_m: f64) -> f64 {
    let a = residual_m.abs();
    if a <= threshold_m {
        1.0
    } else {
        threshold_m / a
    }
}

fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// The robust fit's covariance is scaled with the residuals' own scale, but never below this
/// fraction of the assumed noise. Real ranges never come near it (their residuals are the
/// noise, and the scale is measured over at least 2(n + 1) of them); exact ranges do, and a
/// floor at a tenth of the noise kept an exact noise-free fit waiting a second (ten samples) to
/// be trusted while the vehicle flew its pattern away from the docking point.
pub const NOISE_FLOOR_FRACTION: f64 = 0.01;

/// Parameters of the robust fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustFitParams {
    /// Huber threshold (m).
    pub huber_m: f64,
    /// Range noise the covariance is scaled with when the residuals are smaller (m).
    pub range_std_m: f64,
    /// Residuals beyond this many robust standard deviations are dropped (and at least
    /// beyond 3 × `range_std_m`).
    pub reject_sigma: f64,
    /// Gauss–Newton iterations.
    pub iterations: usize,
}

/// Robust nonlinear fit of θ starting from `initial` (or from the linear fit when `None`).
pub fn robust_fit(
    samples: &[RangeObservation],
    dimension: Dimension,
    initial: Option<Ned>,
    params: &RobustFitParams,
) -> Option<LandmarkFit> {
    let mut theta = match initial {
        Some(t) => dimension.project(t),
        None => linear_fit(samples, dimension)?,
    };
    let mut keep = vec![true; samples.len()];
    let mut information = Matrix3::identity();
    let mut scale_m = params.range_std_m;
    for pass in 0..2 {
        for _ in 0..params.iterations {
            let (normal, gradient) =
                huber_normal_equations(samples, &keep, dimension, theta, params.huber_m);
            information = normal;
            let step = normal.cholesky().map(|c| c.solve(&gradient))?;
            // r(θ + δ) ≈ r + uᵀδ, so the least-squares step is δ = −(Σwuuᵀ)⁻¹Σwur.
            theta = dimension.project(theta - step);
            if step.norm() < 1e-6 {
                break;
            }
        }
        let mut residuals: Vec<f64> = samples
            .iter()
            .map(|s| s.range_m - dimension.project(s.position_m - theta).norm())
            .collect();
        let mut absolute: Vec<f64> = residuals.iter().map(|r| r.abs()).collect();
        scale_m = (1.4826 * median(&mut absolute)).max(1e-6);
        if pass == 0 {
            let limit = (params.reject_sigma * scale_m).max(3.0 * params.range_std_m);
            for (k, r) in keep.iter_mut().zip(residuals.iter_mut()) {
                *k = r.abs() <= limit;
            }
        }
    }
    let inliers = keep.iter().filter(|k| **k).count();
    // The noise level the covariance is scaled with: the assumed range noise until there are
    // enough samples to measure it (twice the unknowns), then the residuals' own robust scale
    // (floored, so that a lucky run of small residuals does not make the fit overconfident).
    let sigma = if inliers >= 2 * (dimension.n() + 1) {
        scale_m.max(NOISE_FLOOR_FRACTION * params.range_std_m)
    } else {
        scale_m.max(params.range_std_m)
    };
    // A fit that does not explain its own inliers (a far-away spurious solution of the linear
    // system) is no fit.
    if scale_m > 5.0 * params.range_std_m {
        return None;
    }
    // Invert through Cholesky: an information matrix that is not positive definite means the
    // geometry does not determine θ, whatever a general inverse would return.
    let mut covariance = information.cholesky()?.inverse() * (sigma * sigma);
    if dimension == Dimension::Two {
        covariance[(2, 2)] = 0.0;
        covariance[(0, 2)] = 0.0;
        covariance[(1, 2)] = 0.0;
        covariance[(2, 0)] = 0.0;
        covariance[(2, 1)] = 0.0;
    }
    Some(LandmarkFit {
        landmark_m: theta,
        covariance_m2: covariance,
        inliers,
        residual_std_m: scale_m,
        noise_std_m: sigma,
    })
}

/// The Huber-weighted normal equations Σwuuᵀ and Σwur of the kept samples' range residuals
/// r = d − ‖s − θ‖ at θ (u the unit line of sight); in 2-D the unused z made invertible.
fn huber_normal_equations(
    samples: &[RangeObservation],
    keep: &[bool],
    dimension: Dimension,
    theta: Ned,
    huber_m: f64,
) -> (Matrix3<f64>, Ned) {
    let mut normal = Matrix3::<f64>::zeros();
    let mut gradient = Ned::zeros();
    for (s, &kept) in samples.iter().zip(keep) {
        if !kept {
            continue;
        }
        let delta = dimension.project(s.position_m - theta);
        let distance = delta.norm();
        if distance < 1e-9 {
            continue;
        }
        let u = delta / distance;
        let r = s.range_m - distance;
        let w = huber_weight(r, huber_m);
        normal += u * u.transpose() * w;
        gradient += u * (w * r);
    }
    if dimension == Dimension::Two {
        normal[(2, 2)] += 1.0;
    }
    (normal, gradient)
}

/// The state of a filter that also estimates a range bias b₀ + b₁·d that grows with the
/// distance d, the measurement being d̃ = (1 + b₁)·‖s − θ‖ + b₀, started from a fit that
/// assumed no bias: (θ, b₀, b₁) as a `Vector5` and its covariance. A prior std of 0 leaves
/// that term out (held at 0 with zero variance); with both 0 there is nothing to add.
///
/// On a short arc b₀ is nearly indistinguishable from moving θ along the line of sight (both
/// change every range by about the same amount): the fit has absorbed an unknown bias as a
/// radial shift of θ. b₁ is more so, until the distance has changed. One Gauss–Newton step of
/// the joint problem from (θ_fit, 0, 0), over the fit's inliers with the priors
/// b₀ ~ N(0, `prior_std_m`²) and b₁ ~ N(0, `slope_prior_std`²), gives the joint estimate and
/// the covariance that carries those correlations; the information about b left after θ is
/// marginalised is what the curvature of the ranges along the arc contributes.
pub fn with_range_bias(
    samples: &[RangeObservation],
    dimension: Dimension,
    fit: &LandmarkFit,
    (prior_std_m, slope_prior_std): (f64, f64),
    params: &RobustFitParams,
) -> Option<(Vector5<f64>, Matrix5<f64>)> {
    let theta = fit.landmark_m;
    let sigma2 = fit.noise_std_m.max(1e-6).powi(2);
    let limit = (params.reject_sigma * fit.residual_std_m).max(3.0 * params.range_std_m);
    let mut information = Matrix5::<f64>::zeros();
    let mut gradient = Vector5::<f64>::zeros();
    for s in samples {
        let delta = dimension.project(theta - s.position_m);
        let distance = delta.norm();
        let r = s.range_m - distance;
        if distance < 1e-9 || r.abs() > limit {
            continue;
        }
        // ∂d/∂θ = (θ − s)/‖θ − s‖, ∂d/∂b₀ = 1, ∂d/∂b₁ = ‖θ − s‖ (at b₁ = 0).
        let u = delta / distance;
        let h = Vector5::new(u.x, u.y, u.z, 1.0, distance);
        let w = huber_weight(r, params.huber_m);
        information += h * h.transpose() * (w / sigma2);
        gradient += h * (w * r / sigma2);
    }
    // A term left out, and z in 2-D (whose row is zero: u_z = 0), gets unit information
    // decoupled from the rest, and zero covariance after the inverse: the other terms come out
    // as without it.
    let mut fixed = Vec::with_capacity(3);
    if dimension == Dimension::Two {
        fixed.push(2);
    }
    for (index, prior) in [(3, prior_std_m), (4, slope_prior_std)] {
        if prior > 0.0 {
            information[(index, index)] += 1.0 / prior.max(1e-6).powi(2);
        } else {
            fixed.push(index);
        }
    }
    for &i in &fixed {
        for j in 0..5 {
            if j != i {
                information[(i, j)] = 0.0;
                information[(j, i)] = 0.0;
            }
        }
        information[(i, i)] = 1.0;
        gradient[i] = 0.0;
    }
    let mut covariance = information.cholesky()?.inverse();
    for &i in &fixed {
        for j in 0..5 {
            covariance[(i, j)] = 0.0;
            covariance[(j, i)] = 0.0;
        }
    }
    let step = covariance * gradient;
    let mut state = Vector5::new(theta.x, theta.y, theta.z, 0.0, 0.0) + step;
    if dimension == Dimension::Two {
        state[2] = 0.0;
    }
    Some((state, covariance))
}

/// Centre of the positions and Σ (sᵢ − centre)(sᵢ − centre)ᵀ over the n dimensions.
fn position_scatter(samples: &[RangeObservation], dimension: Dimension) -> (Ned, Matrix3<f64>) {
    let centre = mean_position(samples);
    let mut scatter = Matrix3::<f64>::zeros();
    for s in samples {
        let p = dimension.project(s.position_m - centre);
        scatter += p * p.transpose();
    }
    (centre, scatter)
}

/// Smallest eigenvalue of the n × n block of a symmetric matrix and its unit eigenvector.
fn thinnest_direction(matrix: &Matrix3<f64>, dimension: Dimension) -> (f64, Ned) {
    match dimension {
        Dimension::Two => {
            let eig = matrix
                .fixed_view::<2, 2>(0, 0)
                .into_owned()
                .symmetric_eigen();
            let i = eig.eigenvalues.imin();
            (
                eig.eigenvalues[i],
                Ned::new(eig.eigenvectors[(0, i)], eig.eigenvectors[(1, i)], 0.0),
            )
        }
        Dimension::Three => {
            let eig = matrix.symmetric_eigen();
            let i = eig.eigenvalues.imin();
            (eig.eigenvalues[i], eig.eigenvectors.column(i).into_owned())
        }
    }
}

/// The smallest standard deviation of the positions over the n directions (m): how far the
/// logged positions spread in their thinnest direction.
pub fn thinnest_spread_m(samples: &[RangeObservation], dimension: Dimension) -> f64 {
    if samples.is_empty() {
        return 0.0;
    }
    let (_, scatter) = position_scatter(samples, dimension);
    let (smallest, _) = thinnest_direction(&(scatter / samples.len() as f64), dimension);
    smallest.max(0.0).sqrt()
}

/// ⟨u_z²⟩: the mean square of the lines of sight's down components at `fit` — how much, on
/// average over `samples`, a 3-D range moves per metre of height-estimate error, squared.
pub fn mean_square_down(samples: &[RangeObservation], fit: &LandmarkFit) -> f64 {
    if samples.is_empty() {
        return 0.0;
    }
    samples
        .iter()
        .map(|s| {
            let delta = s.position_m - fit.landmark_m;
            let distance = delta.norm();
            if distance < 1e-9 {
                0.0
            } else {
                (delta.z / distance).powi(2)
            }
        })
        .sum::<f64>()
        / samples.len() as f64
}

/// The part of `fit`'s residual scale (m) that the range noise accounts for, when the height
/// estimate's error puts `height_variance_m2` into the ranges besides (⟨s²⟩σ_h², s the ranges'
/// sensitivity to it: [`mean_square_down`] in 3-D, the projection's in 2-D):
/// √(σ_res² − ⟨s²⟩σ_h²), never below the assumed range noise `range_std_m` nor above the
/// residual scale. With no height variance it is the residual scale itself.
pub fn range_residual_std_m(fit: &LandmarkFit, height_variance_m2: f64, range_std_m: f64) -> f64 {
    if height_variance_m2 <= 0.0 {
        return fit.residual_std_m;
    }
    let range_part = fit.residual_std_m.powi(2) - height_variance_m2;
    // Never stricter than the test without a height error.
    range_part
        .max(range_std_m.powi(2))
        .sqrt()
        .min(fit.residual_std_m)
}

/// How clearly the data prefer `fit` over its mirror image through the plane (3-D) or line
/// (2-D) that the positions lie closest to — the ambiguity range-only localisation has when the
/// vehicle has not yet moved enough across that plane. Returns the cost gap in units of the
/// noise variance (2ΔHuber/σ², ≈ Δχ²); `None` if the mirror refines back into the same basin.
pub fn mirror_margin(
    samples: &[RangeObservation],
    dimension: Dimension,
    fit: &LandmarkFit,
    params: &RobustFitParams,
) -> Option<f64> {
    let (centre, scatter) = position_scatter(samples, dimension);
    let (_, normal) = thinnest_direction(&scatter, dimension);
    let offset = (fit.landmark_m - centre).dot(&normal);
    let mirrored = fit.landmark_m - normal * (2.0 * offset);
    let refined = robust_fit(samples, dimension, Some(mirrored), params)?;
    let separation = (refined.landmark_m - fit.landmark_m).norm();
    if separation < 3.0 * fit.max_std_m().max(params.range_std_m) {
        return None;
    }
    let huber = params.huber_m;
    let sigma2 = fit
        .residual_std_m
        .max(params.range_std_m * NOISE_FLOOR_FRACTION)
        .powi(2);
    let gap = robust_cost(samples, dimension, &refined.landmark_m, huber)
        - robust_cost(samples, dimension, &fit.landmark_m, huber);
    Some(2.0 * gap / sigma2)
}

/// Σ Huber(d_i − ‖s_i − θ‖): the robust cost a candidate fit is judged by.
pub fn robust_cost(
    samples: &[RangeObservation],
    dimension: Dimension,
    landmark_m: &Ned,
    huber_m: f64,
) -> f64 {
    samples
        .iter()
        .map(|s| {
            let r = (s.range_m - dimension.project(s.position_m - landmark_m).norm()).abs();
            if r <= huber_m {
                0.5 * r * r
            } else {
                huber_m * (r - 0.5 * huber_m)
            }
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SimRng;

    fn circle(landmark: Ned, radius: f64, count: usize, three_d: bool) -> Vec<RangeObservation> {
        (0..count)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / count as f64;
                let z = if three_d {
                    0.5 * radius * (3.0 * a).cos()
                } else {
                    0.0
                };
                let p = Ned::new(radius * a.cos(), radius * a.sin(), z);
                RangeObservation {
                    position_m: p,
                    range_m: (p - landmark).norm(),
                }
            })
            .collect()
    }

    const PARAMS: RobustFitParams = RobustFitParams {
        huber_m: 0.15,
        range_std_m: 0.1,
        reject_sigma: 4.0,
        iterations: 10,
    };

    #[test]
    fn linear_fit_is_exact_on_noise_free_ranges() {
        let landmark = Ned::new(5.0, 5.0, 0.0);
        let fit = linear_fit(&circle(landmark, 1.0, 8, false), Dimension::Two).unwrap();
        assert!((fit - landmark).norm() < 1e-9, "{fit:?}");
        let landmark = Ned::new(5.0, 5.0, 5.0);
        let fit = linear_fit(&circle(landmark, 1.0, 12, true), Dimension::Three).unwrap();
        assert!((fit - landmark).norm() < 1e-6, "{fit:?}");
    }

    #[test]
    fn linear_fit_refuses_collinear_positions() {
        let samples: Vec<RangeObservation> = (0..10)
            .map(|i| {
                let p = Ned::new(i as f64 * 0.1, 0.0, 0.0);
                RangeObservation {
                    position_m: p,
                    range_m: (p - Ned::new(5.0, 5.0, 0.0)).norm(),
                }
            })
            .collect();
        assert_eq!(linear_fit(&samples, Dimension::Two), None);
    }

    #[test]
    fn a_few_exact_ranges_are_scaled_by_the_noise_floor_not_the_assumed_noise() {
        // 2(n + 1) noise-free samples on a short arc: the residuals vanish, so the covariance is
        // scaled by the floor (a hundredth of the assumed noise) and the fit can be trusted
        // after a fraction of a second instead of waiting for twice as many samples.
        let landmark = Ned::new(5.0, 5.0, 0.0);
        let samples: Vec<RangeObservation> = circle(landmark, 1.0, 48, false)
            .into_iter()
            .take(6)
            .collect();
        let fit = robust_fit(&samples, Dimension::Two, None, &PARAMS).unwrap();
        assert!((fit.landmark_m - landmark).norm() < 1e-6, "{fit:?}");
        assert!(
            fit.noise_std_m <= 0.01 * PARAMS.range_std_m + 1e-12,
            "{}",
            fit.noise_std_m
        );
    }

    #[test]
    fn robust_fit_ignores_nlos_outliers() {
        let landmark = Ned::new(5.0, 5.0, 0.0);
        let mut samples = circle(landmark, 2.0, 200, false);
        let mut rng = SimRng::seed_from(9);
        for s in samples.iter_mut() {
            s.range_m += rng.normal(0.1);
        }
        for s in samples.iter_mut().step_by(10) {
            s.range_m += rng.uniform_in(1.0, 5.0);
        }
        let plain = linear_fit(&samples, Dimension::Two).unwrap();
        let fit = robust_fit(&samples, Dimension::Two, None, &PARAMS).unwrap();
        assert!(
            (fit.landmark_m - landmark).norm() < 0.2,
            "{:?}",
            fit.landmark_m
        );
        assert!((fit.landmark_m - landmark).norm() < (plain - landmark).norm());
        assert!(
            fit.inliers <= 180,
            "the 20 outliers were dropped: {}",
            fit.inliers
        );
        assert!(fit.max_std_m() < 0.3);
    }

    #[test]
    fn on_the_acquisition_circle_the_bias_slope_is_measured_loosely_and_left_out_is_zero() {
        // b(d) = 0.1 m + 0.01·d, σ = 0.1 m, on a 1-m circle 7 m from the landmark: the 2 m by
        // which the distance changes measure b₁ a little (b₀ trades with θ along the line of
        // sight, as without b₁); the estimate agrees with its own covariance. With b₁ left out
        // it is held at 0 with zero variance.
        let landmark = Ned::new(5.0, 5.0, 0.0);
        let mut rng = SimRng::seed_from(5);
        let samples: Vec<RangeObservation> = circle(landmark, 1.0, 200, false)
            .into_iter()
            .map(|s| RangeObservation {
                range_m: 1.01 * s.range_m + 0.1 + rng.normal(0.1),
                ..s
            })
            .collect();
        let fit = robust_fit(&samples, Dimension::Two, None, &PARAMS).unwrap();
        let (x, p) = with_range_bias(&samples, Dimension::Two, &fit, (0.2, 0.02), &PARAMS).unwrap();
        let slope_std = p[(4, 4)].sqrt();
        assert!(slope_std > 0.0 && slope_std < 0.02, "b₁ ± {slope_std}");
        assert!(
            (x[4] - 0.01).abs() < 3.0 * slope_std,
            "b₁ {} ± {slope_std}",
            x[4]
        );
        let (state, covariance) =
            with_range_bias(&samples, Dimension::Two, &fit, (0.2, 0.0), &PARAMS).unwrap();
        assert_eq!(state[4], 0.0);
        assert!((0..5).all(|i| covariance[(4, i)] == 0.0 && covariance[(i, 4)] == 0.0));
        assert!(covariance[(3, 3)] > 0.0);
    }

    #[test]
    fn a_short_arc_leaves_the_bias_to_the_prior_and_a_wide_one_measures_it() {
        // Ranges with a bias of 0.1 m and σ = 0.1 m: a fit that ignores the bias moves θ away
        // along the line of sight, and the joint step recovers b only if the lines of sight
        // spread (a circle around the landmark), not on a small circle far from it.
        let landmark = Ned::new(5.0, 5.0, 0.0);
        let mut rng = SimRng::seed_from(12);
        let mut bias = |samples: &mut Vec<RangeObservation>| {
            samples
                .iter_mut()
                .for_each(|s| s.range_m += 0.1 + rng.normal(0.1));
        };
        let joint = |samples: &[RangeObservation]| {
            let fit = robust_fit(samples, Dimension::Two, None, &PARAMS).unwrap();
            with_range_bias(samples, Dimension::Two, &fit, (0.2, 0.0), &PARAMS).unwrap()
        };
        let mut far: Vec<RangeObservation> = circle(landmark, 1.0, 200, false);
        bias(&mut far);
        let (_, covariance) = joint(&far);
        assert!(covariance[(3, 3)].sqrt() > 0.1, "{covariance}");
        let mut around: Vec<RangeObservation> = circle(Ned::zeros(), 5.0, 200, false)
            .into_iter()
            .map(|s| {
                let p = s.position_m + Ned::new(0.5, -0.3, 0.0);
                RangeObservation {
                    position_m: p,
                    range_m: p.norm(),
                }
            })
            .collect();
        bias(&mut around);
        let (state, covariance) = joint(&around);
        assert!((state[3] - 0.1).abs() < 0.04, "{state}");
        assert!(covariance[(3, 3)].sqrt() < 0.03, "{covariance}");
    }

    #[test]
    fn the_range_share_of_the_residuals_discounts_a_height_error_and_only_then() {
        // Ranges from a helix above a landmark on the ground, with σ = 0.1 m noise and the
        // heights read 0.4 m off in alternating blocks: the residuals grow, and the share left
        // to the ranges once σ_h = 0.4 m is discounted is back near the range noise.
        let landmark = Ned::new(5.0, 5.0, 0.0);
        let mut rng = SimRng::seed_from(3);
        let samples: Vec<RangeObservation> = (0..300)
            .map(|i| {
                let a = i as f64 * 0.05;
                let truth = Ned::new(2.0 * a.cos(), 2.0 * a.sin(), -2.5 - 0.3 * a);
                let height_error = if (i / 30) % 2 == 0 { 0.4 } else { -0.4 };
                RangeObservation {
                    position_m: truth + Ned::new(0.0, 0.0, height_error),
                    range_m: (truth - landmark).norm() + rng.normal(0.1),
                }
            })
            .collect();
        let fit = robust_fit(&samples, Dimension::Three, None, &PARAMS).unwrap();
        assert_eq!(range_residual_std_m(&fit, 0.0, 0.1), fit.residual_std_m);
        let height_variance = mean_square_down(&samples, &fit) * 0.4_f64.powi(2);
        let share = range_residual_std_m(&fit, height_variance, 0.1);
        assert!(fit.residual_std_m > 0.15, "{}", fit.residual_std_m);
        assert!(
            share < 0.8 * fit.residual_std_m,
            "{share} of {}",
            fit.residual_std_m
        );
        assert!(share >= 0.1, "{share}");
    }
}
