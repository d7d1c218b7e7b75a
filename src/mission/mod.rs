//! Mission files: TOML → [`MissionFile`] (serde DTO, unknown keys rejected) → [`Mission`]
//! (validated domain types). Validation happens once, here; nothing else reads configuration.
//!
//! Key names follow the paper's symbols: `offset_m` is x*, `period_s` is T, `max_speed_m_s` is
//! U, `gains.gamma/beta/c` are γ, β, C, `excitation.period_steps` is a, `triggers.count` is n̄;
//! `[sim]` holds the world the vehicle cannot see (p*, p₀, noise) and is read only by simulation.

use std::path::Path;

use serde::Deserialize;

use crate::docking::robust::AcquisitionWeave;
use crate::docking::{
    DockingParams, EstimatorParams, ExcitationParams, GainError, Gains, RankFailureAction,
    RobustParams, Shaping, SurveyParams, TriggerParams, TriggerPolicy,
};
use crate::geometry::{Dimension, Ned};

/// `estimator.acquisition_advance` at most: a helix tilted further is hardly a helix.
const MAX_ACQUISITION_ADVANCE: f64 = 0.9;

/// `estimator.range_bias_slope_std` at most (m per m): the recorded tags' bias grows by
/// 4.5–11 mm per metre; a prior of 5 % would let b₁ absorb the range itself.
const MAX_RANGE_BIAS_SLOPE: f64 = 0.05;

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
    #[serde(default)]
    pub autopilot: AutopilotSection,
    #[serde(default)]
    pub uwb: Option<UwbSection>,
    #[serde(default)]
    pub service: ServiceSection,
}

/// Parses the closed set of names of a mission enum, with a message listing them.
macro_rules! named_choice {
    ($type:ident { $($name:literal => $variant:ident),+ $(,)? }) => {
        impl TryFrom<String> for $type {
            type Error = String;

            fn try_from(name: String) -> Result<Self, String> {
                match name.as_str() {
                    $($name => Ok($type::$variant),)+
                    other => Err(format!(
                        "\"{other}\" is not one of {}",
                        [$(concat!("\"", $name, "\"")),+].join(", ")
                    )),
                }
            }
        }
    };
}

mod sim;
use sim::sim_world;
pub use sim::{PlantKind, SimSection, SimWorld};
pub mod params;
mod service;
pub use service::*;
use service::{known_range_bias, range_bias, service_settings};

/// A TOML file's contents already read, as a configuration source that parses them as
/// `config::File` does when it reads the file: the UTF-8 byte-order mark skipped, invalid UTF-8
/// replaced, and values and errors located at the path relative to the working directory.
#[derive(Debug, Clone)]
struct ReadFile {
    uri: String,
    text: String,
}

impl ReadFile {
    fn new(path: &Path, contents: &[u8]) -> Self {
        let cwd = std::env::current_dir().ok();
        let absolute = match &cwd {
            Some(base) if !path.is_absolute() => base.join(path),
            _ => path.to_owned(),
        };
        let uri = cwd
            .and_then(|base| pathdiff::diff_paths(&absolute, base))
            .unwrap_or(absolute);
        let contents = contents.strip_prefix(b"\xef\xbb\xbf").unwrap_or(contents);
        Self {
            uri: uri.to_string_lossy().into_owned(),
            text: String::from_utf8_lossy(contents).into_owned(),
        }
    }
}

impl config::Source for ReadFile {
    fn clone_into_box(&self) -> Box<dyn config::Source + Send + Sync> {
        Box::new(self.clone())
    }

    fn collect(&self) -> Result<config::Map<String, config::Value>, config::ConfigError> {
        use config::Format;
        let uri = Some(self.uri.clone());
        config::FileFormat::Toml
            .parse(uri.as_ref(), &self.text)
            .map_err(|cause| config::ConfigError::FileParse { uri, cause })
    }
}

/// A mission file that group or others may write could be edited into steering the vehicle
/// elsewhere: refused, naming the file, its mode and the fix.
pub fn check_mission_file_mode(path: &Path) -> Result<(), MissionError> {
    use std::os::unix::fs::PermissionsExt;
    let Ok(meta) = std::fs::metadata(path) else {
        return Ok(()); // A missing file is reported by the loader.
    };
    let mode = meta.permissions().mode() & 0o7777;
    if mode & 0o022 != 0 {
        return Err(MissionError::Load {
            path: path.display().to_string(),
            message: format!(
                "the mission file has mode {mode:04o}, writable by group or others; run `chmod go-w {}` (e.g. `chmod 644` or `chmod 600`)",
                path.display()
            ),
        });
    }
    Ok(())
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
    Paper,
    /// The engineered estimator (`docking::robust`), the default for new missions.
    #[default]
    Robust,
    /// Survey pattern, robust fit, then fly (`docking::survey`).
    Survey,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorSection {
    /// "robust" (default), "paper" or "survey".
    pub kind: EstimatorKind,
    /// q̂₀ (m); default 0 as in Sec. V. Paper only.
    pub initial_q_hat_m: Option<Vec<f64>>,
    /// Assumed range noise std (m); robust and survey. Default 0.1.
    pub range_std_m: Option<f64>,
    /// Assumed short-term position-estimate error std (m); robust. Default 0.03.
    pub position_std_m: Option<f64>,
    /// Assumed position-estimate drift (m/√s); robust. Default 0.005.
    pub drift_m_per_sqrt_s: Option<f64>,
    /// Innovation gate (standard deviations); robust. Default 3.5.
    pub gate_sigma: Option<f64>,
    /// Prior std of a constant range bias estimated online (m); robust. Default 0 (off).
    pub range_bias_std_m: Option<f64>,
    /// Prior std of the range bias's share of the distance, estimated online (m per m);
    /// robust. Default 0 (off).
    pub range_bias_slope_std: Option<f64>,
    /// Std below which the initial fit is accepted (m); robust. Default 1.0.
    pub init_max_std_m: Option<f64>,
    /// Minimum spread of the acquisition positions, in residual standard deviations, before the
    /// initial fit is trusted; robust. Default 3.
    pub init_min_spread_sigmas: Option<f64>,
    /// κ: excitation bounded by κ × the estimate's std; robust. Default 1.0.
    pub excitation_uncertainty_gain: Option<f64>,
    /// Acquisition circle's radius (the helix's in 3-D) (m); robust. Default 1.
    pub acquisition_radius_m: Option<f64>,
    /// σ_h: assumed std of the height estimate's slowly varying error (m); robust, in 3-D
    /// along each line of sight, in 2-D through the projection onto the horizontal. Default 0
    /// (none modelled).
    pub height_std_m: Option<f64>,
    /// "first-quarter-turn" (default) or "every-turn": how long the 3-D acquisition helix
    /// weaves vertically; robust.
    pub acquisition_weave: Option<WeaveKind>,
    /// Share of U with which the 3-D acquisition helix advances toward x*, in [0, 0.9];
    /// robust. Default 0.
    pub acquisition_advance: Option<f64>,
    /// Survey pattern radius (m). Default 2.
    pub survey_radius_m: Option<f64>,
    /// Survey pattern turns. Default 1.
    pub survey_turns: Option<f64>,
}

/// `estimator.acquisition_weave`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WeaveKind {
    FirstQuarterTurn,
    EveryTurn,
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
#[serde(default, deny_unknown_fields)]
pub struct TriggersSection {
    /// n̄ ≥ n; default n.
    pub count: Option<u32>,
    /// "spaced" (default) or "initial".
    pub policy: PolicyKind,
    /// Steps between triggers for "spaced"; default a/4.
    pub spacing_steps: Option<u32>,
    /// Threshold of the estimated rank check, in (0, 1); default 0.001.
    pub min_conditioning: Option<f64>,
    /// "report" (default) or "retrigger".
    pub on_rank_failure: RankFailureKind,
    /// Bound on re-triggers; default 4.
    pub max_retriggers: Option<u32>,
}

/// A validated mission.
#[derive(Debug, Clone, PartialEq)]
pub struct Mission {
    pub docking: DockingParams,
    pub estimator: EstimatorParams,
    pub sim: Option<SimWorld>,
    pub service: ServiceSettings,
    /// `uwb.range_bias_m` (m): the known bias subtracted from every range, by the service where
    /// the tag is read and by the simulator, whether or not the mission names a tag port.
    pub range_bias_m: f64,
}

impl Mission {
    /// Reads and validates a mission file.
    pub fn load(path: &Path) -> Result<Self, MissionError> {
        Self::load_with_overrides(path, &[])
    }

    /// Reads a mission file, applies `key=value` overrides (dotted keys as in the file, e.g.
    /// `sim.outlier_probability=0.1`; values are TOML scalars or arrays), then validates the
    /// result as a whole, so an override is checked exactly like a value in the file.
    pub fn load_with_overrides(path: &Path, overrides: &[String]) -> Result<Self, MissionError> {
        let label = Self::check_file(path)?;
        let source = config::File::from(path).format(config::FileFormat::Toml);
        Self::build(source, overrides, label)
    }

    /// [`Self::load_with_overrides`] on the contents of the file at `path`, already read by the
    /// caller (which reads a mission file once): the same checks in the same order, and errors
    /// worded and located as when the loader reads the file itself.
    pub fn load_read_with_overrides(
        path: &Path,
        contents: &[u8],
        overrides: &[String],
    ) -> Result<Self, MissionError> {
        let label = Self::check_file(path)?;
        Self::build(ReadFile::new(path, contents), overrides, label)
    }

    /// The file's label for errors, once it is known to exist and to have a safe mode.
    fn check_file(path: &Path) -> Result<String, MissionError> {
        let label = path.display().to_string();
        if !path.is_file() {
            return Err(MissionError::Load {
                path: label,
                message: "no such file".to_owned(),
            });
        }
        check_mission_file_mode(path)?;
        Ok(label)
    }

    /// Parses and validates a mission from TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, MissionError> {
        Self::from_toml_with_overrides(text, &[])
    }

    /// [`Self::from_toml_str`] with `key=value` overrides, as [`Self::load_with_overrides`].
    pub fn from_toml_with_overrides(
        text: &str,
        overrides: &[String],
    ) -> Result<Self, MissionError> {
        let source = config::File::from_str(text, config::FileFormat::Toml);
        Self::build(source, overrides, "<string>".to_owned())
    }

    fn build<S>(source: S, overrides: &[String], label: String) -> Result<Self, MissionError>
    where
        S: config::Source + Send + Sync + 'static,
    {
        let load_error = |message: String| MissionError::Load {
            path: label.clone(),
            message,
        };
        let mut builder = config::Config::builder().add_source(source);
        for item in overrides {
            let (key, value) = parse_override(item)?;
            builder = builder
                .set_override(key.as_str(), value)
                .map_err(|e| load_error(e.to_string()))?;
        }
        let file: MissionFile = builder
            .build()
            .and_then(|c| c.try_deserialize())
            .map_err(|e| load_error(e.to_string()))?;
        Self::try_from(file)
    }

    pub fn dimension(&self) -> Dimension {
        self.docking.dimension
    }
}

/// Parses `key=value` where value is a TOML scalar or array.
fn parse_override(item: &str) -> Result<(String, config::Value), MissionError> {
    let Some((key, raw)) = item.split_once('=') else {
        return Err(invalid("--set", item, "expected KEY=VALUE"));
    };
    let key = key.trim();
    let document = format!("value = {}", raw.trim());
    let parsed: toml::Value = match toml::from_str::<toml::Table>(&document) {
        Ok(mut table) => table.remove("value").unwrap_or(toml::Value::Boolean(false)),
        // A bare word is taken as a string: --set estimator.kind=paper.
        Err(_) => toml::Value::String(raw.trim().to_owned()),
    };
    Ok((key.to_owned(), toml_to_config(parsed)))
}

fn toml_to_config(value: toml::Value) -> config::Value {
    let kind = match value {
        toml::Value::String(s) => config::ValueKind::String(s),
        toml::Value::Integer(i) => config::ValueKind::I64(i),
        toml::Value::Float(f) => config::ValueKind::Float(f),
        toml::Value::Boolean(b) => config::ValueKind::Boolean(b),
        toml::Value::Array(items) => {
            config::ValueKind::Array(items.into_iter().map(toml_to_config).collect())
        }
        toml::Value::Datetime(d) => config::ValueKind::String(d.to_string()),
        toml::Value::Table(t) => {
            config::ValueKind::Table(t.into_iter().map(|(k, v)| (k, toml_to_config(v))).collect())
        }
    };
    config::Value::new(None, kind)
}

/// `value` when it is finite and > 0; else the error naming `key`.
pub(crate) fn positive(key: &str, value: f64) -> Result<f64, MissionError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(invalid(key, value, "must be finite and > 0"))
    }
}

fn non_negative(key: &str, value: f64) -> Result<(), MissionError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(invalid(key, value, "must be finite and ≥ 0"))
    }
}

/// Finite, ≥ 0 and at most `max` (`unit` follows the bound in the message).
fn non_negative_at_most(key: &str, value: f64, max: f64, unit: &str) -> Result<f64, MissionError> {
    non_negative(key, value)?;
    if value > max {
        return Err(invalid(key, value, format!("must be ≤ {max}{unit}")));
    }
    Ok(value)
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

/// The parameters of the selected estimator kind. Keys that belong to the other kinds are
/// accepted and ignored, so that one mission file can be flown with any kind
/// (`--set estimator.kind=paper`).
fn estimator_params(e: &EstimatorSection) -> Result<EstimatorParams, MissionError> {
    let range_std_m = match e.range_std_m {
        Some(v) => positive("estimator.range_std_m", v)?,
        None => 0.1,
    };
    match e.kind {
        EstimatorKind::Paper => Ok(EstimatorParams::Paper),
        EstimatorKind::Robust => robust_params(e, range_std_m).map(EstimatorParams::Robust),
        EstimatorKind::Survey => {
            let d = SurveyParams::default();
            Ok(EstimatorParams::Survey(SurveyParams {
                radius_m: positive(
                    "estimator.survey_radius_m",
                    e.survey_radius_m.unwrap_or(d.radius_m),
                )?,
                turns: positive("estimator.survey_turns", e.survey_turns.unwrap_or(d.turns))?,
                range_std_m,
                refit_every_steps: d.refit_every_steps,
            }))
        }
    }
}

/// `[estimator]` of `kind = "robust"`.
fn robust_params(e: &EstimatorSection, range_std_m: f64) -> Result<RobustParams, MissionError> {
    let d = RobustParams::default();
    let position_std_m = e.position_std_m.unwrap_or(d.position_std_m);
    non_negative("estimator.position_std_m", position_std_m)?;
    let drift = e.drift_m_per_sqrt_s.unwrap_or(d.drift_m_per_sqrt_s);
    non_negative("estimator.drift_m_per_sqrt_s", drift)?;
    let kappa = e
        .excitation_uncertainty_gain
        .unwrap_or(d.excitation_uncertainty_gain);
    non_negative("estimator.excitation_uncertainty_gain", kappa)?;
    let height_std_m = e.height_std_m.unwrap_or(d.height_std_m);
    non_negative("estimator.height_std_m", height_std_m)?;
    let init_max_std_m = e.init_max_std_m.unwrap_or(d.init_max_std_m);
    let radius_m = e.acquisition_radius_m.unwrap_or(d.acquisition_radius_m);
    Ok(RobustParams {
        range_std_m,
        position_std_m,
        drift_m_per_sqrt_s: drift,
        gate_sigma: positive("estimator.gate_sigma", e.gate_sigma.unwrap_or(d.gate_sigma))?,
        init_max_std_m: positive("estimator.init_max_std_m", init_max_std_m)?,
        init_min_spread_sigmas: {
            let v = e.init_min_spread_sigmas.unwrap_or(d.init_min_spread_sigmas);
            non_negative("estimator.init_min_spread_sigmas", v)?;
            v
        },
        excitation_uncertainty_gain: kappa,
        acquisition_radius_m: positive("estimator.acquisition_radius_m", radius_m)?,
        range_bias_std_m: non_negative_at_most(
            "estimator.range_bias_std_m",
            e.range_bias_std_m.unwrap_or(d.range_bias_std_m),
            MAX_RANGE_BIAS_M,
            " m",
        )?,
        range_bias_slope_std: non_negative_at_most(
            "estimator.range_bias_slope_std",
            e.range_bias_slope_std.unwrap_or(d.range_bias_slope_std),
            MAX_RANGE_BIAS_SLOPE,
            " (m per m of distance)",
        )?,
        height_std_m,
        acquisition_weave: match e.acquisition_weave {
            None => d.acquisition_weave,
            Some(WeaveKind::FirstQuarterTurn) => AcquisitionWeave::FirstQuarterTurn,
            Some(WeaveKind::EveryTurn) => AcquisitionWeave::EveryTurn,
        },
        acquisition_advance: {
            let v = e.acquisition_advance.unwrap_or(d.acquisition_advance);
            if !(v.is_finite() && (0.0..=MAX_ACQUISITION_ADVANCE).contains(&v)) {
                return Err(invalid(
                    "estimator.acquisition_advance",
                    v,
                    format!("must be in [0, {MAX_ACQUISITION_ADVANCE}]"),
                ));
            }
            v
        },
    })
}

impl TryFrom<MissionFile> for Mission {
    type Error = MissionError;

    fn try_from(file: MissionFile) -> Result<Self, Self::Error> {
        let m = &file.mission;
        let dimension = Dimension::try_from(m.dimension)
            .map_err(|_| invalid("mission.dimension", m.dimension, "must be 2 or 3"))?;
        let n = dimension.n();
        let offset_m = vector("mission.offset_m", dimension, &m.offset_m)?;
        let gains = Gains {
            gamma: file.gains.gamma,
            beta: file.gains.beta,
            c: file.gains.c,
            period_s: m.period_s,
            max_speed_m_s: m.max_speed_m_s,
        }
        .checked()
        .map_err(|e| gain_error(e, &file))?;

        let shaping = shaping(&file.gains)?;

        let excitation = excitation(&file.excitation, dimension)?;
        let a = excitation.period_steps;

        let triggers = triggers(&file.triggers, n, a)?;

        let initial_q_hat_m = match &file.estimator.initial_q_hat_m {
            Some(v) => vector("estimator.initial_q_hat_m", dimension, v)?,
            None => Ned::zeros(),
        };
        let estimator = estimator_params(&file.estimator)?;
        let service = service_settings(&file)?;
        let range_bias_m = known_range_bias(file.uwb.as_ref())?;

        let sim = file
            .sim
            .as_ref()
            .map(|s| sim_world(s, dimension))
            .transpose()?;

        Ok(Mission {
            docking: DockingParams {
                dimension,
                offset_m,
                gains,
                excitation,
                triggers,
                shaping,
                initial_q_hat_m,
            },
            estimator,
            sim,
            service,
            range_bias_m,
        })
    }
}

/// `[gains] shaping` and its scale: f in (10), Assumption III.1.
fn shaping(g: &GainsSection) -> Result<Shaping, MissionError> {
    let shaping = match g.shaping {
        ShapingKind::Identity => {
            unused_unless(
                g.tanh_scale_m,
                "gains.tanh_scale_m",
                "gains.shaping = \"tanh\"",
            )?;
            Shaping::Identity
        }
        ShapingKind::Tanh => {
            let scale_m = g.tanh_scale_m.unwrap_or(1.0);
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
    Ok(shaping)
}

/// `[excitation]`: a, ρ₀, b₁, b₂ of (9) and Remark III.3.
fn excitation(
    e: &ExcitationSection,
    dimension: Dimension,
) -> Result<ExcitationParams, MissionError> {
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
    Ok(ExcitationParams {
        period_steps: a,
        rho0,
        b1,
        b2,
    })
}

/// `[triggers]`: n̄ of (12), the policy and the rank check.
/// Refuses a `key` that was given although it only applies with `setting`.
fn unused_unless(
    value: Option<impl std::fmt::Display>,
    key: &str,
    setting: &str,
) -> Result<(), MissionError> {
    match value {
        Some(v) => Err(invalid(key, v, format!("only applies with {setting}"))),
        None => Ok(()),
    }
}

fn triggers(t: &TriggersSection, n: usize, a: u32) -> Result<TriggerParams, MissionError> {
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
            unused_unless(
                t.spacing_steps,
                "triggers.spacing_steps",
                "triggers.policy = \"spaced\"",
            )?;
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
            unused_unless(
                t.max_retriggers,
                "triggers.max_retriggers",
                "triggers.on_rank_failure = \"retrigger\"",
            )?;
            RankFailureAction::Report
        }
        RankFailureKind::Retrigger => RankFailureAction::Retrigger {
            max_retriggers: t.max_retriggers.unwrap_or(4),
        },
    };
    Ok(TriggerParams {
        count: count as usize,
        policy,
        min_conditioning,
        on_rank_failure,
    })
}
