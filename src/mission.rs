//! Mission files: TOML → [`MissionFile`] (serde DTO, unknown keys rejected) → [`Mission`]
//! (validated domain types). Validation happens once, here; nothing else reads configuration.
//!
//! Key names follow the paper's symbols: `offset_m` is x*, `period_s` is T, `max_speed_m_s` is
//! U, `gains.gamma/beta/c` are γ, β, C, `excitation.period_steps` is a, `triggers.count` is n̄;
//! `[sim]` holds the world the vehicle cannot see (p*, p₀, noise) and is read only by simulation.

use std::path::Path;

use serde::Deserialize;

use crate::docking::{
    DockingParams, ExcitationParams, GainError, Gains, RankFailureAction, Shaping, TriggerParams,
    TriggerPolicy,
};
use crate::geometry::{Dimension, Ned};

/// Why a mission file was not accepted. Messages are one line and name the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MissionError {
    #[error("{path}: {message}")]
    Load { path: String, message: String },
    #[error("{key} = {value}: {reason}")]
    Invalid {
        key: String,
        value: String,
        reason: String,
    },
}

fn invalid(key: &str, value: impl std::fmt::Display, reason: impl Into<String>) -> MissionError {
    MissionError::Invalid {
        key: key.to_owned(),
        value: value.to_string(),
        reason: reason.into(),
    }
}

/// The TOML document as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionFile {
    pub mission: MissionSection,
    #[serde(default)]
    pub estimator: EstimatorSection,
    pub gains: GainsSection,
    pub excitation: ExcitationSection,
    #[serde(default)]
    pub triggers: TriggersSection,
    #[serde(default)]
    pub sim: Option<SimSection>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum MissionMode {
    /// Single-vehicle relative docking (Sec. III).
    #[default]
    Docking,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionSection {
    #[serde(default)]
    pub mode: MissionMode,
    /// n: 2 or 3.
    pub dimension: u8,
    /// x* (m, local NED north/east[/down]).
    pub offset_m: Vec<f64>,
    /// T (s).
    pub period_s: f64,
    /// U (m/s).
    pub max_speed_m_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum EstimatorKind {
    /// The paper's adaptive estimator (8), unchanged.
    #[default]
    Paper,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct EstimatorSection {
    #[serde(default)]
    pub kind: EstimatorKind,
    /// q̂₀ (m); default 0 as in Sec. V.
    #[serde(default)]
    pub initial_q_hat_m: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ShapingKind {
    #[default]
    Identity,
    Tanh,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainsSection {
    /// γ, Γ = γI.
    pub gamma: f64,
    /// β (1/s).
    pub beta: f64,
    /// C (1/s).
    pub c: f64,
    /// f of (10): "identity" (default) or "tanh".
    #[serde(default)]
    pub shaping: ShapingKind,
    /// s in f(x) = s·tanh(x/s) (m); only with shaping = "tanh". Default 1 m.
    #[serde(default)]
    pub tanh_scale_m: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExcitationSection {
    /// a.
    pub period_steps: u32,
    /// ρ₀, default [1, 0].
    #[serde(default)]
    pub rho0: Option<Vec<f64>>,
    /// b₁, default 1 (3-D only).
    #[serde(default)]
    pub b1: Option<f64>,
    /// b₂, default 1 (3-D only).
    #[serde(default)]
    pub b2: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PolicyKind {
    Initial,
    #[default]
    Spaced,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum RankFailureKind {
    #[default]
    Report,
    Retrigger,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TriggersSection {
    /// n̄ ≥ n; default n.
    #[serde(default)]
    pub count: Option<u32>,
    /// "spaced" (default) or "initial".
    #[serde(default)]
    pub policy: PolicyKind,
    /// Steps between triggers for "spaced"; default a/4.
    #[serde(default)]
    pub spacing_steps: Option<u32>,
    /// Threshold of the estimated rank check, in (0, 1); default 0.001.
    #[serde(default)]
    pub min_conditioning: Option<f64>,
    /// "report" (default) or "retrigger".
    #[serde(default)]
    pub on_rank_failure: RankFailureKind,
    /// Bound on re-triggers; default 4.
    #[serde(default)]
    pub max_retriggers: Option<u32>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSection {
    /// p*: landmark position (m, NED).
    pub landmark_m: Vec<f64>,
    /// p₀: start position (m, NED); default the origin.
    #[serde(default)]
    pub start_m: Option<Vec<f64>>,
    /// Std of additive Gaussian range noise (m); default 0.
    #[serde(default)]
    pub range_noise_std_m: f64,
    /// Std of additive Gaussian noise per axis on each measured displacement (m); default 0.
    #[serde(default)]
    pub odometry_noise_std_m: f64,
    /// Seed of every random draw; default 0.
    #[serde(default)]
    pub seed: u64,
    /// Simulated duration (s); default 600.
    #[serde(default)]
    pub duration_s: Option<f64>,
}

/// The simulated world: what the vehicle cannot see.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimWorld {
    /// p* (m, NED).
    pub landmark_m: Ned,
    /// p₀ (m, NED).
    pub start_m: Ned,
    pub range_noise_std_m: f64,
    pub odometry_noise_std_m: f64,
    pub seed: u64,
    pub duration_s: f64,
}

impl SimWorld {
    /// Checks the values that flags may override.
    pub fn validate(&self) -> Result<(), MissionError> {
        non_negative("sim.range_noise_std_m", self.range_noise_std_m)?;
        non_negative("sim.odometry_noise_std_m", self.odometry_noise_std_m)?;
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err(invalid(
                "sim.duration_s",
                self.duration_s,
                "must be finite and > 0",
            ));
        }
        Ok(())
    }
}

/// A validated mission.
#[derive(Debug, Clone, PartialEq)]
pub struct Mission {
    pub docking: DockingParams,
    pub estimator: EstimatorKind,
    pub sim: Option<SimWorld>,
}

impl Mission {
    /// Reads and validates a mission file.
    pub fn load(path: &Path) -> Result<Self, MissionError> {
        let load_error = |message: String| MissionError::Load {
            path: path.display().to_string(),
            message,
        };
        if !path.is_file() {
            return Err(load_error("no such file".to_owned()));
        }
        let file: MissionFile = config::Config::builder()
            .add_source(config::File::from(path).format(config::FileFormat::Toml))
            .build()
            .and_then(|c| c.try_deserialize())
            .map_err(|e| load_error(e.to_string()))?;
        Self::try_from(file)
    }

    /// Parses and validates a mission from TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, MissionError> {
        let file: MissionFile = config::Config::builder()
            .add_source(config::File::from_str(text, config::FileFormat::Toml))
            .build()
            .and_then(|c| c.try_deserialize())
            .map_err(|e| MissionError::Load {
                path: "<string>".to_owned(),
                message: e.to_string(),
            })?;
        Self::try_from(file)
    }

    pub fn dimension(&self) -> Dimension {
        self.docking.dimension
    }
}

fn non_negative(key: &str, value: f64) -> Result<(), MissionError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(invalid(key, value, "must be finite and ≥ 0"))
    }
}

fn format_vector(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| x.to_string()).collect();
    format!("[{}]", parts.join(", "))
}

fn vector(key: &str, dimension: Dimension, components: &[f64]) -> Result<Ned, MissionError> {
    let v = dimension.vector_from(components).ok_or_else(|| {
        invalid(
            key,
            format_vector(components),
            format!(
                "has {} components, the mission dimension is {}",
                components.len(),
                dimension.n()
            ),
        )
    })?;
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err(invalid(key, format_vector(components), "must be finite"))
    }
}

fn gain_error(e: GainError, file: &MissionFile) -> MissionError {
    let g = &file.gains;
    let m = &file.mission;
    let reason = e.to_string();
    match e {
        GainError::NonPositivePeriod { .. } => invalid("mission.period_s", m.period_s, reason),
        GainError::NonPositiveSpeed { .. } => {
            invalid("mission.max_speed_m_s", m.max_speed_m_s, reason)
        }
        GainError::NonPositiveGamma { .. } | GainError::Condition14 { .. } => {
            invalid("gains.gamma", g.gamma, reason)
        }
        GainError::NonPositiveC { .. } => invalid("gains.c", g.c, reason),
        GainError::Condition15Lower { .. } | GainError::Condition15Upper { .. } => {
            invalid("gains.beta", g.beta, reason)
        }
    }
}

impl TryFrom<MissionFile> for Mission {
    type Error = MissionError;

    fn try_from(file: MissionFile) -> Result<Self, Self::Error> {
        let m = &file.mission;
        let dimension = Dimension::try_from(m.dimension)
            .map_err(|_| invalid("mission.dimension", m.dimension, "must be 2 or 3"))?;
        let n = dimension.n();
        let offset_m = vector("mission.offset_m", dimension, &m.offset_m)?;
        let gains = Gains::new(
            file.gains.gamma,
            file.gains.beta,
            file.gains.c,
            m.period_s,
            m.max_speed_m_s,
        )
        .map_err(|e| gain_error(e, &file))?;

        let shaping = match file.gains.shaping {
            ShapingKind::Identity => {
                if let Some(scale) = file.gains.tanh_scale_m {
                    return Err(invalid(
                        "gains.tanh_scale_m",
                        scale,
                        "only applies with gains.shaping = \"tanh\"",
                    ));
                }
                Shaping::Identity
            }
            ShapingKind::Tanh => {
                let scale_m = file.gains.tanh_scale_m.unwrap_or(1.0);
                if !(scale_m.is_finite() && scale_m > 0.0) {
                    return Err(invalid(
                        "gains.tanh_scale_m",
                        scale_m,
                        "must be finite and > 0 (Assumption III.1)",
                    ));
                }
                Shaping::Tanh { scale_m }
            }
        };

        let e = &file.excitation;
        let a = e.period_steps;
        let min_a = if dimension == Dimension::Three { 6 } else { 4 };
        if a < min_a || !a.is_multiple_of(2) {
            return Err(invalid(
                "excitation.period_steps",
                a,
                format!(
                    "a must be an even integer ≥ {min_a} (Remark III.3{})",
                    if min_a == 6 {
                        "; in 3-D a = 4 gives σ spanning only a plane, violating Assumption III.2"
                    } else {
                        ""
                    }
                ),
            ));
        }
        let rho0_components = e.rho0.clone().unwrap_or_else(|| vec![1.0, 0.0]);
        let rho0 = match rho0_components.as_slice() {
            [r1, r2] if ((r1 * r1 + r2 * r2).sqrt() - 1.0).abs() < 1e-9 => [*r1, *r2],
            _ => {
                return Err(invalid(
                    "excitation.rho0",
                    format_vector(&rho0_components),
                    "ρ₀ must have 2 components and ‖ρ₀‖ = 1 (Remark III.3)",
                ));
            }
        };
        let b1 = e.b1.unwrap_or(1.0);
        let b2 = e.b2.unwrap_or(1.0);
        if dimension == Dimension::Three {
            for (key, value) in [("excitation.b1", b1), ("excitation.b2", b2)] {
                if !(value.is_finite() && value != 0.0) {
                    return Err(invalid(
                        key,
                        value,
                        "must be finite and ≠ 0 so that σ spans ℝ³ (Assumption III.2)",
                    ));
                }
            }
            if b1 * b1 + b2 * b2 < 1.0 {
                return Err(invalid(
                    "excitation.b1",
                    b1,
                    format!(
                        "b₁² + b₂² = {} < 1 lets ‖σ‖ exceed 1, violating Assumption III.2",
                        b1 * b1 + b2 * b2
                    ),
                ));
            }
        } else if e.b1.is_some() || e.b2.is_some() {
            return Err(invalid(
                if e.b1.is_some() {
                    "excitation.b1"
                } else {
                    "excitation.b2"
                },
                e.b1.or(e.b2).unwrap_or_default(),
                "b₁, b₂ apply only to 3-D missions (Remark III.3)",
            ));
        }

        let t = &file.triggers;
        let count = t.count.unwrap_or(n as u32);
        if (count as usize) < n {
            return Err(invalid(
                "triggers.count",
                count,
                format!("(12) requires n̄ ≥ n = {n}"),
            ));
        }
        let policy = match t.policy {
            PolicyKind::Initial => {
                if let Some(s) = t.spacing_steps {
                    return Err(invalid(
                        "triggers.spacing_steps",
                        s,
                        "only applies with triggers.policy = \"spaced\"",
                    ));
                }
                TriggerPolicy::Initial
            }
            PolicyKind::Spaced => {
                let spacing_steps = t.spacing_steps.unwrap_or((a / 4).max(1));
                if spacing_steps == 0 {
                    return Err(invalid("triggers.spacing_steps", 0, "must be ≥ 1"));
                }
                TriggerPolicy::Spaced { spacing_steps }
            }
        };
        let min_conditioning = t.min_conditioning.unwrap_or(1e-3);
        if !(min_conditioning > 0.0 && min_conditioning < 1.0) {
            return Err(invalid(
                "triggers.min_conditioning",
                min_conditioning,
                "must lie in (0, 1)",
            ));
        }
        let on_rank_failure = match t.on_rank_failure {
            RankFailureKind::Report => {
                if let Some(r) = t.max_retriggers {
                    return Err(invalid(
                        "triggers.max_retriggers",
                        r,
                        "only applies with triggers.on_rank_failure = \"retrigger\"",
                    ));
                }
                RankFailureAction::Report
            }
            RankFailureKind::Retrigger => RankFailureAction::Retrigger {
                max_retriggers: t.max_retriggers.unwrap_or(4),
            },
        };

        let initial_q_hat_m = match &file.estimator.initial_q_hat_m {
            Some(v) => vector("estimator.initial_q_hat_m", dimension, v)?,
            None => Ned::zeros(),
        };

        let sim = match &file.sim {
            None => None,
            Some(s) => {
                let world = SimWorld {
                    landmark_m: vector("sim.landmark_m", dimension, &s.landmark_m)?,
                    start_m: match &s.start_m {
                        Some(v) => vector("sim.start_m", dimension, v)?,
                        None => Ned::zeros(),
                    },
                    range_noise_std_m: s.range_noise_std_m,
                    odometry_noise_std_m: s.odometry_noise_std_m,
                    seed: s.seed,
                    duration_s: s.duration_s.unwrap_or(600.0),
                };
                world.validate()?;
                Some(world)
            }
        };

        Ok(Mission {
            docking: DockingParams {
                dimension,
                offset_m,
                gains,
                excitation: ExcitationParams {
                    period_steps: a,
                    rho0,
                    b1,
                    b2,
                },
                triggers: TriggerParams {
                    count: count as usize,
                    policy,
                    min_conditioning,
                    on_rank_failure,
                },
                shaping,
                initial_q_hat_m,
            },
            estimator: file.estimator.kind,
            sim,
        })
    }
}
