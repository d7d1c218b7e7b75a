//! Triggering points k_χ for (12), and the check of Assumption III.4.
//!
//! The paper leaves the choice of k_χ open (Sec. III-B, Remark III.6); it only needs the n̄
//! triggering positions to satisfy Assumption III.4: Rank[…, p_{k_χ} − p* + x*, …] = n.
//!
//! **Default policy (`Spaced`).** The first trigger is taken at k = 0 and the others every
//! `spacing_steps` (default a/4). Under (10) with q̂₀ = 0 the vehicle starts by following the
//! excitation σ_k, which turns by a quarter revolution in a/4 steps, so consecutive triggering
//! positions differ in directions that span the plane (or space); the vectors
//! p_{k_χ} − p* + x* then have full rank unless the start geometry is exactly degenerate.
//! `Initial` is Remark III.6 literally: the first n̄ instants.
//!
//! **What can be checked.** The robot does not know p*, so the rank condition cannot be checked
//! exactly. With the current estimate it can: p_{k_χ} − p* + x* = q_{k_χ} + 2x* and
//! q_{k_χ} = q_k − (p_k − p_{k_χ}), so v̂_χ = q̂_k − Σ_{t=k_χ}^k φ_t + 2x*. The check reports the
//! conditioning of [v̂_χ] (square root of the ratio of the extreme eigenvalues of Σ v̂v̂ᵀ with
//! unit-normalised v̂_χ; 1 = orthogonal, 0 = rank-deficient) and compares it with
//! `min_conditioning`. Because the estimate can be poor early on, the default action on failure
//! is to report it; `Retrigger` replaces the oldest trigger by the current position, at most once
//! per `spacing_steps` and at most `max_retriggers` times, so the triggers are eventually fixed
//! as the convergence proof (Theorem III.11) assumes.

use nalgebra::Matrix3;

use super::controller::TriggerPoint;
use crate::geometry::{Dimension, Ned};

/// When triggers are taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TriggerPolicy {
    /// k_χ = 0, 1, …, n̄ − 1 (Remark III.6).
    Initial,
    /// k_χ = 0, s, 2s, …, (n̄ − 1)s with s = `spacing_steps`.
    Spaced { spacing_steps: u32 },
}

/// What to do when the estimated rank check of Assumption III.4 fails.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RankFailureAction {
    /// Only report it in the step diagnostics.
    Report,
    /// Replace the oldest trigger by the current position (bounded, see module doc).
    Retrigger { max_retriggers: u32 },
}

/// Configuration of the triggering points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriggerParams {
    /// n̄ ≥ n.
    pub count: usize,
    pub policy: TriggerPolicy,
    /// Threshold on the estimated conditioning in (0, 1).
    pub min_conditioning: f64,
    pub on_rank_failure: RankFailureAction,
}

/// What the trigger logic reports each step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriggerStatus {
    /// Triggers taken so far (≤ n̄).
    pub taken: usize,
    /// n̄.
    pub required: usize,
    /// Whether a trigger was taken (or retaken) at this step.
    pub triggered_now: bool,
    /// Estimated conditioning of [v̂_χ]; `None` until all n̄ triggers are taken.
    pub conditioning: Option<f64>,
    /// `conditioning ≥ min_conditioning`; `None` until all n̄ triggers are taken.
    pub is_rank_ok: Option<bool>,
    /// How many times a trigger was replaced after a failed check.
    pub retriggers: u32,
}

/// The set of triggering points and its policy state.
#[derive(Debug, Clone, PartialEq)]
pub struct TriggerSet {
    params: TriggerParams,
    dimension: Dimension,
    points: Vec<TriggerPoint>,
    last_trigger_step: Option<u64>,
    retriggers: u32,
}

impl TriggerSet {
    pub fn new(dimension: Dimension, params: TriggerParams) -> Self {
        Self {
            params,
            dimension,
            points: Vec::with_capacity(params.count),
            last_trigger_step: None,
            retriggers: 0,
        }
    }

    pub fn points(&self) -> &[TriggerPoint] {
        &self.points
    }

    /// Adds φ_{k−1} to every running sum Σ_{t=k_χ}^k φ_t.
    pub fn accumulate(&mut self, phi: &Ned) {
        for point in &mut self.points {
            point.displacement_since_m += phi;
        }
    }

    fn spacing(&self) -> u64 {
        match self.params.policy {
            TriggerPolicy::Initial => 1,
            TriggerPolicy::Spaced { spacing_steps } => u64::from(spacing_steps.max(1)),
        }
    }

    /// Decides on triggering at step `k` with range d_k, and checks Assumption III.4 with the
    /// current estimate q̂_k. Call after [`Self::accumulate`].
    pub fn update(&mut self, step: u64, range_m: f64, q_hat: &Ned, offset: &Ned) -> TriggerStatus {
        let due = match self.last_trigger_step {
            None => true,
            Some(last) => step >= last + self.spacing(),
        };
        let mut triggered_now = false;
        if self.points.len() < self.params.count && due {
            self.points.push(TriggerPoint {
                step,
                range_m,
                displacement_since_m: Ned::zeros(),
            });
            self.last_trigger_step = Some(step);
            triggered_now = true;
        }

        let mut conditioning = self.estimated_conditioning(q_hat, offset);
        let mut is_rank_ok = conditioning.map(|c| c >= self.params.min_conditioning);
        if let (Some(false), RankFailureAction::Retrigger { max_retriggers }) =
            (is_rank_ok, self.params.on_rank_failure)
            && !triggered_now
            && due
            && self.retriggers < max_retriggers
            && let Some(oldest) = self.points.iter_mut().min_by_key(|p| p.step)
        {
            *oldest = TriggerPoint {
                step,
                range_m,
                displacement_since_m: Ned::zeros(),
            };
            self.last_trigger_step = Some(step);
            self.retriggers += 1;
            triggered_now = true;
            conditioning = self.estimated_conditioning(q_hat, offset);
            is_rank_ok = conditioning.map(|c| c >= self.params.min_conditioning);
        }

        TriggerStatus {
            taken: self.points.len(),
            required: self.params.count,
            triggered_now,
            conditioning,
            is_rank_ok,
            retriggers: self.retriggers,
        }
    }

    /// Conditioning of [v̂_χ], v̂_χ = q̂_k − Σφ + 2x* (see module doc); `None` before n̄ triggers.
    fn estimated_conditioning(&self, q_hat: &Ned, offset: &Ned) -> Option<f64> {
        if self.points.len() < self.params.count {
            return None;
        }
        let mut gram = Matrix3::zeros();
        for point in &self.points {
            let v = self
                .dimension
                .project(q_hat - point.displacement_since_m + offset * 2.0);
            let norm = v.norm();
            if norm > 0.0 {
                let unit = v / norm;
                gram += unit * unit.transpose();
            }
        }
        let (min, max) = match self.dimension {
            Dimension::Two => extreme_eigenvalues_2(&gram),
            Dimension::Three => extreme_eigenvalues_3(&gram),
        };
        if max <= 0.0 {
            return Some(0.0);
        }
        Some((min.max(0.0) / max).sqrt())
    }
}

/// Smallest and largest eigenvalue of the symmetric upper-left 2×2 block, in closed form
/// (this runs every step; an iterative solver costs several times more).
fn extreme_eigenvalues_2(m: &Matrix3<f64>) -> (f64, f64) {
    let (a, b, d) = (m[(0, 0)], m[(0, 1)], m[(1, 1)]);
    let mean = 0.5 * (a + d);
    let radius = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    (mean - radius, mean + radius)
}

/// Smallest and largest eigenvalue of a symmetric 3×3 matrix by the trigonometric solution of
/// its characteristic cubic.
fn extreme_eigenvalues_3(m: &Matrix3<f64>) -> (f64, f64) {
    let off = m[(0, 1)].powi(2) + m[(0, 2)].powi(2) + m[(1, 2)].powi(2);
    let mean = m.trace() / 3.0;
    let spread = (m[(0, 0)] - mean).powi(2)
        + (m[(1, 1)] - mean).powi(2)
        + (m[(2, 2)] - mean).powi(2)
        + 2.0 * off;
    let p = (spread / 6.0).sqrt();
    if p <= f64::EPSILON * mean.abs().max(1.0) {
        return (mean, mean);
    }
    let b = (m - Matrix3::identity() * mean) / p;
    let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let largest = mean + 2.0 * p * phi.cos();
    let smallest = mean + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    (smallest, largest)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(policy: TriggerPolicy, on_rank_failure: RankFailureAction) -> TriggerParams {
        TriggerParams {
            count: 2,
            policy,
            min_conditioning: 0.01,
            on_rank_failure,
        }
    }

    /// A 2-D trigger set with the "initial" policy that reports a rank failure.
    fn initial_2d() -> TriggerSet {
        TriggerSet::new(
            Dimension::Two,
            params(TriggerPolicy::Initial, RankFailureAction::Report),
        )
    }

    #[test]
    fn initial_policy_triggers_at_the_first_n_bar_instants() {
        let mut set = initial_2d();
        let offset = Ned::new(1.0, 0.0, 0.0);
        let s0 = set.update(0, 3.0, &Ned::zeros(), &offset);
        let s1 = set.update(1, 3.1, &Ned::zeros(), &offset);
        let s2 = set.update(2, 3.2, &Ned::zeros(), &offset);
        assert!(s0.triggered_now && s1.triggered_now && !s2.triggered_now);
        assert_eq!(
            set.points().iter().map(|p| p.step).collect::<Vec<_>>(),
            vec![0, 1]
        );
    }

    #[test]
    fn spaced_policy_waits_spacing_steps_between_triggers() {
        let mut set = TriggerSet::new(
            Dimension::Two,
            params(
                TriggerPolicy::Spaced { spacing_steps: 9 },
                RankFailureAction::Report,
            ),
        );
        let offset = Ned::new(1.0, 0.0, 0.0);
        let taken: Vec<u64> = (0..30)
            .filter(|&k| set.update(k, 3.0, &Ned::zeros(), &offset).triggered_now)
            .collect();
        assert_eq!(taken, vec![0, 9]);
    }

    #[test]
    fn accumulate_sums_displacements_since_each_trigger() {
        let mut set = initial_2d();
        let offset = Ned::new(1.0, 0.0, 0.0);
        set.update(0, 3.0, &Ned::zeros(), &offset);
        set.accumulate(&Ned::new(0.1, 0.0, 0.0));
        set.update(1, 3.0, &Ned::zeros(), &offset);
        set.accumulate(&Ned::new(0.0, 0.2, 0.0));
        let sums: Vec<Ned> = set
            .points()
            .iter()
            .map(|p| p.displacement_since_m)
            .collect();
        assert!((sums[0] - Ned::new(0.1, 0.2, 0.0)).norm() < 1e-12);
        assert!((sums[1] - Ned::new(0.0, 0.2, 0.0)).norm() < 1e-12);
    }

    /// Conditioning after triggers at steps 0, 1, …, with `phis[i]` accumulated after trigger
    /// i. With q̂ = 0 and x* = 0, v̂_χ = −Σ_{t ≥ k_χ} φ_t.
    fn conditioning_after(dimension: Dimension, phis: &[Ned]) -> TriggerStatus {
        let mut set = TriggerSet::new(
            dimension,
            TriggerParams {
                count: phis.len(),
                ..params(TriggerPolicy::Initial, RankFailureAction::Report)
            },
        );
        let zero = Ned::zeros();
        for (k, phi) in phis.iter().enumerate() {
            set.update(k as u64, 1.0, &zero, &zero);
            set.accumulate(phi);
        }
        set.update(phis.len() as u64, 1.0, &zero, &zero)
    }

    #[test]
    fn conditioning_is_one_for_orthogonal_vectors_of_any_length() {
        // v̂_1 = −(2, 0), v̂_2 = −(0, 1): orthogonal, lengths 2 and 1.
        let phis = [Ned::new(2.0, -1.0, 0.0), Ned::new(0.0, 1.0, 0.0)];
        let status = conditioning_after(Dimension::Two, &phis);
        let c = status.conditioning.unwrap();
        assert!((c - 1.0).abs() < 1e-12, "{c}");
        assert_eq!(status.is_rank_ok, Some(true));

        // 3-D: v̂ = −(3, 0, 0), −(0, 1, 0), −(0, 0, 0.5).
        let phis = [
            Ned::new(3.0, -1.0, 0.0),
            Ned::new(0.0, 1.0, -0.5),
            Ned::new(0.0, 0.0, 0.5),
        ];
        let c = conditioning_after(Dimension::Three, &phis)
            .conditioning
            .unwrap();
        assert!((c - 1.0).abs() < 1e-12, "{c}");
    }

    #[test]
    fn conditioning_of_two_directions_is_the_tangent_of_half_their_angle() {
        // Unit vectors at angle θ: Gram eigenvalues 1 ± cos θ, so √((1 − cos θ)/(1 + cos θ))
        // = tan(θ/2). v̂_1 = −(1, 1) (length √2), v̂_2 = −(0, 1): θ = 45°.
        let phis = [Ned::new(1.0, 0.0, 0.0), Ned::new(0.0, 1.0, 0.0)];
        let c = conditioning_after(Dimension::Two, &phis)
            .conditioning
            .unwrap();
        let want = std::f64::consts::FRAC_PI_8.tan();
        assert!((c - want).abs() < 1e-12, "{c} vs tan 22.5° = {want}");
    }

    #[test]
    fn conditioning_is_zero_for_parallel_vectors() {
        let phis = [Ned::new(1.0, 0.0, 0.0), Ned::new(1.0, 0.0, 0.0)];
        let status = conditioning_after(Dimension::Two, &phis);
        assert!(status.conditioning.unwrap() < 1e-6);
        assert_eq!(status.is_rank_ok, Some(false));
    }

    #[test]
    fn retrigger_replaces_the_oldest_point_when_the_check_fails() {
        let mut set = TriggerSet::new(
            Dimension::Two,
            params(
                TriggerPolicy::Spaced { spacing_steps: 2 },
                RankFailureAction::Retrigger { max_retriggers: 1 },
            ),
        );
        let zero = Ned::zeros();
        let step_x = Ned::new(1.0, 0.0, 0.0);
        // All motion along north: every v̂ parallel, the check must fail.
        for k in 0..10 {
            set.update(k, 1.0, &zero, &zero);
            set.accumulate(&step_x);
        }
        let status = set.update(10, 1.0, &zero, &zero);
        assert_eq!(status.retriggers, 1, "bounded by max_retriggers");
        assert_eq!(status.is_rank_ok, Some(false));
        let steps: Vec<u64> = set.points().iter().map(|p| p.step).collect();
        assert_eq!(
            steps,
            vec![4, 2],
            "the oldest (k = 0) was replaced at k = 4"
        );
    }

    #[test]
    fn closed_form_eigenvalues_match_the_iterative_solver() {
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for _ in 0..1000 {
            let a = Matrix3::from_fn(|_, _| next());
            let sym = a * a.transpose();
            let reference = sym.symmetric_eigenvalues();
            let (lo, hi) = extreme_eigenvalues_3(&sym);
            assert!(
                (lo - reference.min()).abs() < 1e-9,
                "{lo} vs {}",
                reference.min()
            );
            assert!(
                (hi - reference.max()).abs() < 1e-9,
                "{hi} vs {}",
                reference.max()
            );
            let block = sym.fixed_view::<2, 2>(0, 0).into_owned();
            let reference = block.symmetric_eigenvalues();
            let (lo, hi) = extreme_eigenvalues_2(&sym);
            assert!((lo - reference.min()).abs() < 1e-9);
            assert!((hi - reference.max()).abs() < 1e-9);
        }
        assert_eq!(extreme_eigenvalues_3(&Matrix3::identity()), (1.0, 1.0));
    }
}
