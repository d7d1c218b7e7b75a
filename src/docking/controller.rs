//! The saturated motion controller, eqs. (10)–(12).

use crate::geometry::Ned;

/// The function f of (10). Every variant satisfies Assumption III.1: f(0) = 0 and 0 < f(x) ≤ x
/// for x > 0.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Shaping {
    /// f(x) = x (Remark III.3, the paper's choice).
    #[default]
    Identity,
    /// f(x) = s·tanh(x/s): linear near the target, bounded by s (m) far away, so a large ξ
    /// does not let the excitation swamp −βq̂.
    Tanh { scale_m: f64 },
}

impl Shaping {
    /// f(ξ).
    pub fn apply(&self, xi_m: f64) -> f64 {
        match *self {
            Shaping::Identity => xi_m,
            Shaping::Tanh { scale_m } => scale_m * (xi_m / scale_m).tanh(),
        }
    }
}

/// Eq. (11): proj_U u = U / max(U, ‖u‖) · u. Returns (ū, s) with s ∈ (0, 1].
pub fn project_to_speed_bound(u: &Ned, max_speed_m_s: f64) -> (Ned, f64) {
    let norm = u.norm();
    let s = max_speed_m_s / max_speed_m_s.max(norm);
    (u * s, s)
}

/// Eq. (10): u_k = −β q̂_k + C f(ξ_k) σ_k (before saturation).
pub fn control_input(q_hat: &Ned, beta: f64, c: f64, f_xi: f64, sigma: &Ned) -> Ned {
    -q_hat * beta + sigma * (c * f_xi)
}

/// One triggering instant's data as (12) uses it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriggerPoint {
    /// k_χ: the sampling instant at which this trigger was taken.
    pub step: u64,
    /// d_{k_χ}: the range measured at k_χ (m).
    pub range_m: f64,
    /// Σ_{t=k_χ}^{k} φ_t = p_k − p_{k_χ}: measured displacement since the trigger (m, NED).
    pub displacement_since_m: Ned,
}

impl TriggerPoint {
    /// |‖x* − Σφ‖ − d_{k_χ}|, one term of ζ_k in (12) (m).
    pub fn constraint_residual(&self, offset: &Ned) -> f64 {
        ((offset - self.displacement_since_m).norm() - self.range_m).abs()
    }
}

/// Terms of (12).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorIndicator {
    /// ξ_k = max(ζ_k, |d_k − ‖x*‖|) (m).
    pub xi_m: f64,
    /// ζ_k = max_χ |‖x* − Σ_{t=k_χ}^k φ_t‖ − d_{k_χ}| (m); 0 with no trigger yet.
    pub zeta_m: f64,
    /// |d_k − ‖x*‖| (m).
    pub range_residual_m: f64,
}

/// Eq. (12): the error indicator from the current range and the triggering points.
pub fn error_indicator(range_m: f64, offset: &Ned, triggers: &[TriggerPoint]) -> ErrorIndicator {
    let range_residual_m = (range_m - offset.norm()).abs();
    let zeta_m = triggers
        .iter()
        .map(|t| t.constraint_residual(offset))
        .fold(0.0, f64::max);
    ErrorIndicator {
        xi_m: zeta_m.max(range_residual_m),
        zeta_m,
        range_residual_m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Trigger taken at `p_trigger`, evaluated with the vehicle at `p_now`.
    fn trigger_at(p_trigger: Ned, p_now: Ned, landmark: &Ned, step: u64) -> TriggerPoint {
        TriggerPoint {
            step,
            range_m: (p_trigger - landmark).norm(),
            displacement_since_m: p_now - p_trigger,
        }
    }

    #[test]
    fn projection_leaves_small_inputs_unchanged() {
        let u = Ned::new(0.3, -0.2, 0.1);
        let (bar, s) = project_to_speed_bound(&u, 0.75);
        assert_eq!(s, 1.0);
        assert_eq!(bar, u);
    }

    #[test]
    fn projection_scales_large_inputs_onto_the_bound() {
        let u = Ned::new(3.0, 4.0, 0.0);
        let (bar, s) = project_to_speed_bound(&u, 0.75);
        assert!((bar.norm() - 0.75).abs() < 1e-12);
        assert!((s - 0.15).abs() < 1e-12);
        assert!((bar.normalize() - u.normalize()).norm() < 1e-12);
    }

    #[test]
    fn xi_is_zero_at_the_docking_point_with_any_triggers() {
        // Lemma III.7, forward direction: at p = p* + x*, every constraint of (12) holds exactly.
        let landmark = Ned::new(5.0, 5.0, 0.0);
        let offset = Ned::new(5.0 * 3f64.sqrt(), -5.0, 0.0);
        let target = landmark + offset;
        let triggers = [
            trigger_at(Ned::new(0.0, 0.0, 0.0), target, &landmark, 0),
            trigger_at(Ned::new(0.4, 0.3, 0.0), target, &landmark, 9),
        ];
        let range = (target - landmark).norm();
        let e = error_indicator(range, &offset, &triggers);
        assert!(e.xi_m < 1e-12, "ξ = {}", e.xi_m);
    }

    #[test]
    fn xi_is_positive_at_the_mirror_point_that_fools_a_single_range() {
        // Remark III.5: d = ‖x*‖ does not imply docking; the triggers must see the difference.
        let landmark = Ned::new(5.0, 5.0, 0.0);
        let offset = Ned::new(5.0 * 3f64.sqrt(), -5.0, 0.0);
        let on_circle = landmark - offset; // also at distance ‖x*‖ from p*
        let triggers = [
            trigger_at(Ned::new(0.0, 0.0, 0.0), on_circle, &landmark, 0),
            trigger_at(Ned::new(0.4, 0.3, 0.0), on_circle, &landmark, 9),
        ];
        let range = (on_circle - landmark).norm();
        let e = error_indicator(range, &offset, &triggers);
        assert!(e.range_residual_m < 1e-12);
        assert!(e.xi_m > 1.0, "ξ = {}", e.xi_m);
    }

    #[test]
    fn tanh_shaping_satisfies_assumption_iii_1() {
        let f = Shaping::Tanh { scale_m: 2.0 };
        assert_eq!(f.apply(0.0), 0.0);
        for x in [1e-6, 0.1, 1.0, 10.0, 1e6] {
            let y = f.apply(x);
            assert!(y > 0.0 && y <= x, "f({x}) = {y}");
        }
        assert_eq!(Shaping::Identity.apply(3.5), 3.5);
    }

    proptest! {
        #[test]
        fn projection_never_exceeds_the_speed_bound(
            x in -1e3..1e3f64, y in -1e3..1e3f64, z in -1e3..1e3f64, u_max in 0.01..10.0f64,
        ) {
            let (bar, s) = project_to_speed_bound(&Ned::new(x, y, z), u_max);
            prop_assert!(bar.norm() <= u_max * (1.0 + 1e-12));
            prop_assert!(s > 0.0 && s <= 1.0);
            // ‖·‖∞ ≤ ‖·‖₂, so (1)'s ‖ū‖∞ ≤ U holds too.
            prop_assert!(bar.amax() <= u_max * (1.0 + 1e-12));
        }

        /// (31): ξ_k ≤ ‖q_k‖ for exact measurements, whatever the triggers.
        #[test]
        fn xi_is_bounded_by_the_docking_error_as_in_eq_31(
            px in -20.0..20.0f64, py in -20.0..20.0f64, pz in -20.0..20.0f64,
            t1x in -20.0..20.0f64, t1y in -20.0..20.0f64, t1z in -20.0..20.0f64,
            t2x in -20.0..20.0f64, t2y in -20.0..20.0f64, t2z in -20.0..20.0f64,
        ) {
            let landmark = Ned::new(5.0, 5.0, 5.0);
            let offset = Ned::new(6.12, -3.54, 7.07);
            let p = Ned::new(px, py, pz);
            let triggers = [
                trigger_at(Ned::new(t1x, t1y, t1z), p, &landmark, 0),
                trigger_at(Ned::new(t2x, t2y, t2z), p, &landmark, 1),
            ];
            let e = error_indicator((p - landmark).norm(), &offset, &triggers);
            let q = p - (landmark + offset);
            prop_assert!(e.xi_m <= q.norm() + 1e-9);
        }
    }
}
