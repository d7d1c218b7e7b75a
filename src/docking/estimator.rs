//! The adaptive estimator, eq. (8).
//!
//! From (7), d²_{k+1} − d²_k = ‖φ_k‖² + 2φ_kᵀ(q_k + x*): one new range and one displacement give
//! one linear measurement of q_k along φ_k. The estimator corrects q̂ along φ_k by the innovation
//! ε_{k+1}, with Γ = γ·I.

use crate::geometry::Ned;

/// State of the adaptive estimator (8): the estimate q̂_k of q_k = p_k − (p* + x*).
#[derive(Debug, Clone, PartialEq)]
pub struct AdaptiveEstimator {
    /// q̂_k (m, local NED).
    q_hat: Ned,
    /// γ in Γ = γ·I.
    gamma: f64,
}

/// What one update of (8) computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorUpdate {
    /// ε_{k+1} = ½(d²_{k+1} − d²_k − ‖φ_k‖²) − φ_kᵀ(q̂_k + x*) (m²).
    pub innovation_m2: f64,
    /// q̂_{k+1} (m).
    pub q_hat: Ned,
}

impl AdaptiveEstimator {
    /// Starts from q̂_0 = `initial_q_hat` (the paper uses 0).
    pub fn new(initial_q_hat: Ned, gamma: f64) -> Self {
        Self {
            q_hat: initial_q_hat,
            gamma,
        }
    }

    /// q̂_k (m).
    pub fn q_hat(&self) -> Ned {
        self.q_hat
    }

    /// The innovation ε_{k+1} of (8) (m²).
    pub fn innovation(&self, previous_range_m: f64, range_m: f64, phi: &Ned, offset: &Ned) -> f64 {
        0.5 * (range_m * range_m - previous_range_m * previous_range_m - phi.norm_squared())
            - phi.dot(&(self.q_hat + offset))
    }

    /// Eq. (8): q̂_{k+1} = q̂_k + φ_k + Γ φ_k ε_{k+1}.
    ///
    /// `previous_range_m` is d_k, `range_m` is d_{k+1}, `phi` is φ_k = p_{k+1} − p_k as measured,
    /// `offset` is x*.
    pub fn update(
        &mut self,
        previous_range_m: f64,
        range_m: f64,
        phi: &Ned,
        offset: &Ned,
    ) -> EstimatorUpdate {
        let innovation_m2 = self.innovation(previous_range_m, range_m, phi, offset);
        self.q_hat += phi + phi * (self.gamma * innovation_m2);
        EstimatorUpdate {
            innovation_m2,
            q_hat: self.q_hat,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Ranges consistent with the true geometry: p* = landmark, q = p − (p* + x*).
    fn range(p: &Ned, landmark: &Ned) -> f64 {
        (p - landmark).norm()
    }

    #[test]
    fn innovation_is_zero_when_the_estimate_is_exact() {
        let landmark = Ned::new(5.0, 5.0, 0.0);
        let offset = Ned::new(3.0, -1.0, 0.0);
        let p = Ned::new(0.0, 0.0, 0.0);
        let q = p - (landmark + offset);
        let est = AdaptiveEstimator::new(q, 10.0);
        let phi = Ned::new(0.05, -0.02, 0.0);
        let eps = est.innovation(
            range(&p, &landmark),
            range(&(p + phi), &landmark),
            &phi,
            &offset,
        );
        assert!(eps.abs() < 1e-12, "ε = {eps}");
    }

    #[test]
    fn innovation_equals_minus_phi_dot_estimate_error() {
        // ε_{k+1} = −φ_kᵀ q̃_k (Appendix A)
        let landmark = Ned::new(5.0, 5.0, 5.0);
        let offset = Ned::new(1.0, 2.0, -3.0);
        let p = Ned::new(0.3, -0.4, 0.1);
        let q = p - (landmark + offset);
        let q_tilde = Ned::new(0.7, -2.0, 1.5);
        let est = AdaptiveEstimator::new(q + q_tilde, 10.0);
        let phi = Ned::new(0.04, 0.03, -0.05);
        let eps = est.innovation(
            range(&p, &landmark),
            range(&(p + phi), &landmark),
            &phi,
            &offset,
        );
        assert!((eps + phi.dot(&q_tilde)).abs() < 1e-9);
    }

    proptest! {
        /// Appendix A, (29)–(30): with V = q̃ᵀΓ⁻¹q̃, ΔV = −ε²(2 − γ‖φ‖²) ≤ 0 under (14).
        #[test]
        fn lyapunov_function_decreases_as_in_eq_30(
            px in -20.0..20.0f64, py in -20.0..20.0f64, pz in -20.0..20.0f64,
            ex in -10.0..10.0f64, ey in -10.0..10.0f64, ez in -10.0..10.0f64,
            ux in -1.0..1.0f64, uy in -1.0..1.0f64, uz in -1.0..1.0f64,
            gamma in 0.1..100.0f64,
        ) {
            let landmark = Ned::new(5.0, 5.0, 5.0);
            let offset = Ned::new(6.1, -3.5, 7.1);
            let p = Ned::new(px, py, pz);
            // Scale φ so that γ‖φ‖² < 2, the condition (14) guarantees.
            let direction = Ned::new(ux, uy, uz);
            prop_assume!(direction.norm() > 1e-3);
            let phi = direction.normalize() * (1.9 / gamma).sqrt() * direction.norm().min(1.0);
            let q = p - (landmark + offset);
            let q_tilde = Ned::new(ex, ey, ez);
            let mut est = AdaptiveEstimator::new(q + q_tilde, gamma);
            let v_before = q_tilde.norm_squared() / gamma;
            let update = est.update(range(&p, &landmark), range(&(p + phi), &landmark), &phi, &offset);
            let q_next = q + phi;
            let q_tilde_next = update.q_hat - q_next;
            let v_after = q_tilde_next.norm_squared() / gamma;
            let expected = -update.innovation_m2.powi(2) * (2.0 - gamma * phi.norm_squared());
            let scale = 1.0 + v_before;
            prop_assert!(v_after - v_before <= 1e-9 * scale);
            prop_assert!(((v_after - v_before) - expected).abs() <= 1e-8 * scale);
        }

        /// (29): q̃_{k+1} = (I − Γφφᵀ) q̃_k.
        #[test]
        fn estimate_error_evolves_as_in_eq_29(
            ex in -10.0..10.0f64, ey in -10.0..10.0f64,
            phx in -0.1..0.1f64, phy in -0.1..0.1f64,
        ) {
            let landmark = Ned::new(5.0, 5.0, 0.0);
            let offset = Ned::new(8.66, -5.0, 0.0);
            let p = Ned::new(1.0, -2.0, 0.0);
            let phi = Ned::new(phx, phy, 0.0);
            let q = p - (landmark + offset);
            let q_tilde = Ned::new(ex, ey, 0.0);
            let gamma = 10.0;
            let mut est = AdaptiveEstimator::new(q + q_tilde, gamma);
            let update = est.update(range(&p, &landmark), range(&(p + phi), &landmark), &phi, &offset);
            let predicted = q_tilde - phi * (gamma * phi.dot(&q_tilde));
            prop_assert!((update.q_hat - (q + phi) - predicted).norm() < 1e-9);
        }
    }
}
