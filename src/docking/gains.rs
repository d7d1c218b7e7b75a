//! Controller and estimator gains, with the paper's conditions (14) and (15) checked on
//! construction.

/// Gains of the docking law. Build one from its named fields and pass it through
/// [`Gains::checked`], which enforces the paper's sufficient conditions for boundedness and
/// convergence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// γ: estimator gain, Γ = γ·I in (8) (dimensionless per m²·s⁰; enters as γ‖φ‖²).
    pub gamma: f64,
    /// β: feedback gain on the estimate in (10) (1/s).
    pub beta: f64,
    /// C: excitation amplitude gain in (10) (1/s).
    pub c: f64,
    /// T: sampling period (s).
    pub period_s: f64,
    /// U: speed bound of the saturation (11) (m/s).
    pub max_speed_m_s: f64,
}

/// Why a set of gains was rejected. Each variant names the paper condition it violates.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GainError {
    #[error("the sampling period T must be finite and > 0 (T = {period_s} s)")]
    NonPositivePeriod { period_s: f64 },
    #[error("the speed bound U must be finite and > 0 (U = {max_speed_m_s} m/s)")]
    NonPositiveSpeed { max_speed_m_s: f64 },
    #[error("the estimator gain must be finite and > 0, 0 < Γ in (8) (γ = {gamma})")]
    NonPositiveGamma { gamma: f64 },
    #[error("violates (14) γ(TU)² < 2: γ(TU)² = {value:.6} with γ = {gamma}")]
    Condition14 { gamma: f64, value: f64 },
    #[error("C must be finite and > 0 so that the excitation C f(ξ)σ of (10) acts (C = {c})")]
    NonPositiveC { c: f64 },
    #[error("violates (15) C < β < 1/T: β = {beta} is not above C = {c}")]
    Condition15Lower { beta: f64, c: f64 },
    #[error(
        "violates (15) C < β < 1/T: β = {beta} is not below 1/T = {inverse_period} (T = {period_s} s)"
    )]
    Condition15Upper {
        beta: f64,
        period_s: f64,
        inverse_period: f64,
    },
}

impl Gains {
    /// Validates (14) γ(TU)² < 2 and (15) C < β < 1/T, plus positivity of every gain.
    pub fn checked(self) -> Result<Self, GainError> {
        let Gains {
            gamma,
            beta,
            c,
            period_s,
            max_speed_m_s,
        } = self;
        if !(period_s.is_finite() && period_s > 0.0) {
            return Err(GainError::NonPositivePeriod { period_s });
        }
        if !(max_speed_m_s.is_finite() && max_speed_m_s > 0.0) {
            return Err(GainError::NonPositiveSpeed { max_speed_m_s });
        }
        if !(gamma.is_finite() && gamma > 0.0) {
            return Err(GainError::NonPositiveGamma { gamma });
        }
        let value = condition_14_value(gamma, period_s, max_speed_m_s);
        if value >= 2.0 {
            return Err(GainError::Condition14 { gamma, value });
        }
        if !(c.is_finite() && c > 0.0) {
            return Err(GainError::NonPositiveC { c });
        }
        if !(beta.is_finite() && c < beta) {
            return Err(GainError::Condition15Lower { beta, c });
        }
        if beta >= 1.0 / period_s {
            return Err(GainError::Condition15Upper {
                beta,
                period_s,
                inverse_period: 1.0 / period_s,
            });
        }
        Ok(Self {
            gamma,
            beta,
            c,
            period_s,
            max_speed_m_s,
        })
    }

    /// γ(TU)², the left side of (14); must be < 2.
    pub fn condition_14(&self) -> f64 {
        condition_14_value(self.gamma, self.period_s, self.max_speed_m_s)
    }

    /// 1/T, the upper end of (15).
    pub fn inverse_period(&self) -> f64 {
        1.0 / self.period_s
    }
}

fn condition_14_value(gamma: f64, period_s: f64, max_speed_m_s: f64) -> f64 {
    gamma * (period_s * max_speed_m_s).powi(2)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sec. V's gains, unchecked.
    fn paper_gains() -> Gains {
        Gains {
            gamma: 10.0,
            beta: 2.0,
            c: 1.0,
            period_s: 0.1,
            max_speed_m_s: 0.75,
        }
    }

    #[test]
    fn accepts_the_papers_section_v_gains() {
        let g = paper_gains().checked().unwrap();
        assert!((g.condition_14() - 0.05625).abs() < 1e-12);
        assert!((g.inverse_period() - 10.0).abs() < 1e-12);
    }

    #[test]
    fn rejects_gamma_violating_condition_14() {
        // γ(TU)² = 400 · 0.075² = 2.25 ≥ 2
        let err = Gains {
            gamma: 400.0,
            ..paper_gains()
        }
        .checked()
        .unwrap_err();
        assert!(matches!(err, GainError::Condition14 { .. }), "{err}");
        assert!(err.to_string().contains("(14)"));
    }

    #[test]
    fn rejects_beta_not_above_c() {
        let err = Gains {
            beta: 1.0,
            ..paper_gains()
        }
        .checked()
        .unwrap_err();
        assert!(matches!(err, GainError::Condition15Lower { .. }), "{err}");
    }

    #[test]
    fn rejects_beta_not_below_inverse_period() {
        let err = Gains {
            beta: 10.0,
            ..paper_gains()
        }
        .checked()
        .unwrap_err();
        assert!(matches!(err, GainError::Condition15Upper { .. }), "{err}");
    }

    #[test]
    fn rejects_non_positive_or_non_finite_values() {
        assert!(
            Gains {
                period_s: 0.0,
                ..paper_gains()
            }
            .checked()
            .is_err()
        );
        assert!(
            Gains {
                max_speed_m_s: -1.0,
                ..paper_gains()
            }
            .checked()
            .is_err()
        );
        assert!(
            Gains {
                gamma: f64::NAN,
                ..paper_gains()
            }
            .checked()
            .is_err()
        );
        assert!(
            Gains {
                c: 0.0,
                ..paper_gains()
            }
            .checked()
            .is_err()
        );
        assert!(
            Gains {
                beta: f64::INFINITY,
                ..paper_gains()
            }
            .checked()
            .is_err()
        );
    }
}
