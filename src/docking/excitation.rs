//! The autonomous excitation system, eq. (9), with Π and Σ as in Remark III.3.
//!
//! ρ_{k+1} = Π(ρ_k), σ_k = Σ(ρ_k). Π rotates ρ ∈ ℝ² by 2π/a, so σ_{k+a/2} = −σ_k (τ₀ = a/2,
//! Assumption III.2). In 3-D, Σ(ρ) = [b₁ρ₁, b₁ρ₂, b₂(4ρ₁³ − 3ρ₁)]ᵀ / (b₁² + b₂²): the third
//! component is cos 3θ, odd in ρ, so the half-period sign flip survives and the span is ℝ³.

use crate::geometry::{Dimension, Ned};

/// Parameters of the excitation system.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExcitationParams {
    /// a: steps per revolution of ρ (even, ≥ 4; ≥ 6 in 3-D so that σ spans ℝ³).
    pub period_steps: u32,
    /// ρ₀ (unit vector).
    pub rho0: [f64; 2],
    /// b₁ (3-D only).
    pub b1: f64,
    /// b₂ (3-D only).
    pub b2: f64,
}

/// State of (9).
#[derive(Debug, Clone, PartialEq)]
pub struct Excitation {
    dimension: Dimension,
    rho: [f64; 2],
    /// cos(2π/a), sin(2π/a): the rotation Π.
    rotation: (f64, f64),
    b1: f64,
    b2: f64,
}

impl Excitation {
    pub fn new(dimension: Dimension, params: &ExcitationParams) -> Self {
        let angle = std::f64::consts::TAU / f64::from(params.period_steps);
        Self {
            dimension,
            rho: params.rho0,
            rotation: (angle.cos(), angle.sin()),
            b1: params.b1,
            b2: params.b2,
        }
    }

    /// ρ_k.
    pub fn rho(&self) -> [f64; 2] {
        self.rho
    }

    /// σ_k = Σ(ρ_k) (Remark III.3).
    pub fn sigma(&self) -> Ned {
        let [r1, r2] = self.rho;
        match self.dimension {
            Dimension::Two => Ned::new(r1, r2, 0.0),
            Dimension::Three => {
                let scale = self.b1 * self.b1 + self.b2 * self.b2;
                Ned::new(
                    self.b1 * r1,
                    self.b1 * r2,
                    self.b2 * (4.0 * r1 * r1 * r1 - 3.0 * r1),
                ) / scale
            }
        }
    }

    /// ρ_{k+1} = Π(ρ_k).
    pub fn advance(&mut self) {
        let (c, s) = self.rotation;
        let [r1, r2] = self.rho;
        self.rho = [c * r1 - s * r2, s * r1 + c * r2];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    fn paper_params(period_steps: u32) -> ExcitationParams {
        ExcitationParams {
            period_steps,
            rho0: [1.0, 0.0],
            b1: 1.0,
            b2: 1.0,
        }
    }

    fn sequence(dimension: Dimension, params: &ExcitationParams, steps: usize) -> Vec<Ned> {
        let mut e = Excitation::new(dimension, params);
        (0..steps)
            .map(|_| {
                let s = e.sigma();
                e.advance();
                s
            })
            .collect()
    }

    #[test]
    fn sigma_flips_sign_after_half_a_period() {
        for dimension in [Dimension::Two, Dimension::Three] {
            for a in [4u32, 6, 36, 50] {
                let params = paper_params(a);
                let tau0 = (a / 2) as usize;
                let s = sequence(dimension, &params, 4 * a as usize);
                for k in 0..(s.len() - tau0) {
                    assert!(
                        (s[k + tau0] + s[k]).norm() < 1e-9,
                        "{dimension:?} a={a} k={k}: σ_(k+τ0) = {:?}, σ_k = {:?}",
                        s[k + tau0],
                        s[k]
                    );
                }
            }
        }
    }

    #[test]
    fn sigma_norm_never_exceeds_one() {
        for dimension in [Dimension::Two, Dimension::Three] {
            let s = sequence(dimension, &paper_params(36), 1000);
            assert!(s.iter().all(|v| v.norm() <= 1.0 + 1e-12));
        }
    }

    #[test]
    fn sigma_spans_the_space_over_half_a_period() {
        for (dimension, a) in [
            (Dimension::Two, 4u32),
            (Dimension::Two, 36),
            (Dimension::Three, 6),
            (Dimension::Three, 36),
        ] {
            let n = dimension.n();
            let s = sequence(dimension, &paper_params(a), (a / 2) as usize);
            let m = DMatrix::from_fn(n, s.len(), |r, c| s[c][r]);
            assert_eq!(m.rank(1e-9), n, "{dimension:?} a={a}");
        }
    }

    #[test]
    fn three_d_with_a_equal_four_does_not_span() {
        // Why validation requires a ≥ 6 in 3-D: with a = 4 the half period holds only 2 vectors.
        let s = sequence(Dimension::Three, &paper_params(4), 2);
        let m = DMatrix::from_fn(3, 2, |r, c| s[c][r]);
        assert!(m.rank(1e-9) < 3);
    }

    #[test]
    fn two_d_sigma_is_the_rotated_unit_vector() {
        let s = sequence(Dimension::Two, &paper_params(36), 10);
        for (k, v) in s.iter().enumerate() {
            let theta = std::f64::consts::TAU * k as f64 / 36.0;
            assert!((v - Ned::new(theta.cos(), theta.sin(), 0.0)).norm() < 1e-12);
        }
    }
}
