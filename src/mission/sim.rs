//! `[sim]`: the world the vehicle cannot see (p*, p₀, the noise of its sensors, its plant),
//! read only by simulation, validated into [`SimWorld`].

use serde::Deserialize;

use super::{MissionError, invalid, non_negative, positive, range_bias, vector};
use crate::geometry::{Dimension, Ned};
use crate::plant::{
    HeightErrorParams, PlantParams, PositionErrorParams, RangeModelParams, RangePreset,
    VerticalParams,
};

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
    /// 2-D: the vehicle's height above the landmark (m), held; default 0 (the ranges are
    /// horizontal). Above 0 the tag measures the slant range, and the law gets it made
    /// horizontal with the vehicle's height estimate, as the service does, height error and all.
    #[serde(default)]
    pub altitude_m: Option<f64>,
    /// "integrator" (the paper's plant (1), default), "multicopter" or "px4-multicopter".
    #[serde(default)]
    pub plant: PlantKind,
    // px4-multicopter only: the vertical loop and its limits, each defaulting to PX4's
    // default (the PX4 parameter in brackets).
    /// P of the vertical velocity loop (1/s) (`MPC_Z_VEL_P_ACC`); default 4.
    #[serde(default)]
    pub vertical_velocity_p_per_s: Option<f64>,
    /// I of the vertical velocity loop (1/s²) (`MPC_Z_VEL_I_ACC`); default 2.
    #[serde(default)]
    pub vertical_velocity_i_per_s2: Option<f64>,
    /// Climb-rate limit (m/s) (`MPC_Z_VEL_MAX_UP`); default 3.
    #[serde(default)]
    pub max_climb_m_s: Option<f64>,
    /// Sink-rate limit (m/s) (`MPC_Z_VEL_MAX_DN`); default 1.5.
    #[serde(default)]
    pub max_sink_m_s: Option<f64>,
    /// Upward acceleration limit (m/s²) (`MPC_ACC_UP_MAX`); default 4.
    #[serde(default)]
    pub max_accel_up_m_s2: Option<f64>,
    /// Downward acceleration limit (m/s²) (`MPC_ACC_DOWN_MAX`); default 3.
    #[serde(default)]
    pub max_accel_down_m_s2: Option<f64>,
    /// Barometer-like height-estimate error (3-D): white std (m); default 0.
    #[serde(default)]
    pub height_white_std_m: Option<f64>,
    /// Its Gauss–Markov std (m); default 0, or the preset's value with "px4-multicopter".
    #[serde(default)]
    pub height_markov_std_m: Option<f64>,
    /// Its correlation time (s); default 5.
    #[serde(default)]
    pub height_markov_tau_s: Option<f64>,
    /// ω of the height fusion that part passes through (rad/s); default 0 (none), or the
    /// preset's value with "px4-multicopter".
    #[serde(default)]
    pub height_filter_rad_s: Option<f64>,
    /// Multicopter velocity-tracking time constant (s); default 0.3.
    #[serde(default)]
    pub velocity_lag_s: Option<f64>,
    /// Multicopter acceleration limit (m/s²); default 3.
    #[serde(default)]
    pub max_accel_m_s2: Option<f64>,
    /// Constant bias of every range the simulated tag reports (m), as an uncalibrated tag has;
    /// default 0.
    #[serde(default)]
    pub range_bias_m: f64,
    /// Probability that a range sample is an NLOS outlier; default 0.
    #[serde(default)]
    pub outlier_probability: f64,
    /// Outlier excess range, uniform in [min, max] (m); default [1, 5].
    #[serde(default)]
    pub outlier_min_m: Option<f64>,
    #[serde(default)]
    pub outlier_max_m: Option<f64>,
    /// Tag sample rate (Hz); default one fresh sample per control period.
    #[serde(default)]
    pub range_rate_hz: Option<f64>,
    /// A range-error model fitted to a recording ("dw1000-outdoor-static",
    /// "dwm1001-outdoor-moving", "indoor-trolley-moving"); it replaces range_bias_m,
    /// range_noise_std_m and the uniform outliers, which must then stay unset (or 0).
    #[serde(default)]
    pub range_model: Option<String>,
    /// Position-estimate white error std (m); default 0.
    #[serde(default)]
    pub position_white_std_m: f64,
    /// Position-estimate Gauss–Markov error std (m); default 0.
    #[serde(default)]
    pub position_markov_std_m: f64,
    /// Gauss–Markov correlation time (s); default 2.
    #[serde(default)]
    pub position_markov_tau_s: Option<f64>,
    /// Position-estimate random-walk drift (m/√s); default 0.
    #[serde(default)]
    pub position_drift_m_per_sqrt_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PlantKind {
    #[default]
    Integrator,
    Multicopter,
    /// The multicopter across, PX4's vertical loop along z and a barometer-like height error.
    #[serde(rename = "px4-multicopter")]
    Px4Multicopter,
}

/// The px4-multicopter preset's height error. EKF2 weighs the barometer with
/// `EKF2_BARO_NOISE` = 3.5 m, so its height estimate averages out a barometer's white noise
/// (SIH's simulated one adds 1 Pa RMS, ≈ 0.08 m) and follows its slow wander instead: the preset
/// has no white part and a Gauss–Markov part of 0.5 m with a 5 s correlation time. These two
/// numbers are an assumption within that 3.5 m scale, not a PX4 parameter; with them the
/// simulator shows the long wait for a first 3-D estimate that a PX4 SITL flight showed.
pub const PX4_HEIGHT_ERROR: HeightErrorParams = HeightErrorParams {
    white_std_m: 0.0,
    markov_std_m: 0.5,
    markov_tau_s: 5.0,
    filter_rad_s: PX4_HEIGHT_FILTER_RAD_S,
};

/// ω of EKF2's height fusion with its defaults: the accelerometer noise `EKF2_ACC_NOISE`
/// 0.35 m/s² (q = 0.1225 m²/s⁴), the barometer noise `EKF2_BARO_NOISE` 3.5 m (R = 12.25 m²),
/// fused at 20 Hz (an assumed rate): ω = (q·f/R)^¼ = 0.2^¼ ≈ 0.67 rad/s. The height estimate
/// then follows the barometer's wander with a lag of about 2 s instead of stepping with it.
pub const PX4_HEIGHT_FILTER_RAD_S: f64 = 0.67;

/// The simulated world: what the vehicle cannot see.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimWorld {
    /// p* (m, NED).
    pub landmark_m: Ned,
    /// p₀ (m, NED).
    pub start_m: Ned,
    /// Std of Gaussian range noise (m).
    pub range_noise_std_m: f64,
    /// Std of Gaussian noise added to each measured displacement, per axis (m) (Sec. V).
    pub odometry_noise_std_m: f64,
    pub seed: u64,
    pub duration_s: f64,
    pub plant: PlantParams,
    /// Constant bias of every simulated range (m).
    pub range_bias_m: f64,
    pub outlier_probability: f64,
    pub outlier_min_m: f64,
    pub outlier_max_m: f64,
    pub range_rate_hz: Option<f64>,
    /// The fitted range-error preset, if any (`sim.range_model`).
    pub range_model: Option<RangePreset>,
    pub position_error: PositionErrorParams,
    /// The height estimate's barometer-like error (3-D; in 2-D with `altitude_m` > 0).
    pub height_error: HeightErrorParams,
    /// 2-D: the vehicle's height above the landmark (m); 0: the ranges are horizontal.
    pub altitude_m: f64,
}

impl SimWorld {
    /// The simulated tag's range model: this world's bias, noise, outliers and rate, no dropouts.
    pub fn range_model_params(&self) -> RangeModelParams {
        RangeModelParams {
            bias_m: self.range_bias_m,
            noise_std_m: self.range_noise_std_m,
            outlier_probability: self.outlier_probability,
            outlier_min_m: self.outlier_min_m,
            outlier_max_m: self.outlier_max_m,
            dropout_probability: 0.0,
            rate_hz: self.range_rate_hz,
            fitted: self.range_model.map(RangePreset::model),
        }
    }

    /// A preset replaces the synthetic range terms; one set beside it is a conflict, named.
    fn check_range_model_alone(&self) -> Result<(), MissionError> {
        let Some(preset) = self.range_model else {
            return Ok(());
        };
        let replaced = [
            ("sim.range_bias_m", self.range_bias_m),
            ("sim.range_noise_std_m", self.range_noise_std_m),
            ("sim.outlier_probability", self.outlier_probability),
        ];
        match replaced.into_iter().find(|(_, v)| *v != 0.0) {
            None => Ok(()),
            Some((key, value)) => Err(invalid(
                key,
                value,
                format!(
                    "conflicts with sim.range_model = \"{}\", which models it: set it to 0 or leave it out",
                    preset.name()
                ),
            )),
        }
    }

    /// The px4-multicopter plant's vertical loop and the height error.
    fn validate_vertical(&self) -> Result<(), MissionError> {
        let h = &self.height_error;
        non_negative("sim.height_white_std_m", h.white_std_m)?;
        non_negative("sim.height_markov_std_m", h.markov_std_m)?;
        positive("sim.height_markov_tau_s", h.markov_tau_s)?;
        non_negative("sim.height_filter_rad_s", h.filter_rad_s)?;
        non_negative("sim.altitude_m", self.altitude_m)?;
        if let PlantParams::Px4Multicopter { vertical: v, .. } = self.plant {
            positive("sim.vertical_velocity_p_per_s", v.velocity_p_per_s)?;
            non_negative("sim.vertical_velocity_i_per_s2", v.velocity_i_per_s2)?;
            positive("sim.max_climb_m_s", v.max_up_m_s)?;
            positive("sim.max_sink_m_s", v.max_down_m_s)?;
            positive("sim.max_accel_up_m_s2", v.max_accel_up_m_s2)?;
            positive("sim.max_accel_down_m_s2", v.max_accel_down_m_s2)?;
        }
        Ok(())
    }

    /// Checks the values that flags may override.
    pub fn validate(&self) -> Result<(), MissionError> {
        non_negative("sim.range_noise_std_m", self.range_noise_std_m)?;
        self.check_range_model_alone()?;
        non_negative("sim.odometry_noise_std_m", self.odometry_noise_std_m)?;
        range_bias("sim.range_bias_m", self.range_bias_m)?;
        if !(0.0..=1.0).contains(&self.outlier_probability) {
            return Err(invalid(
                "sim.outlier_probability",
                self.outlier_probability,
                "must lie in [0, 1]",
            ));
        }
        non_negative("sim.outlier_min_m", self.outlier_min_m)?;
        if !(self.outlier_max_m.is_finite() && self.outlier_max_m >= self.outlier_min_m) {
            return Err(invalid(
                "sim.outlier_max_m",
                self.outlier_max_m,
                "must be finite and ≥ sim.outlier_min_m",
            ));
        }
        if let Some(rate) = self.range_rate_hz
            && !(rate.is_finite() && rate > 0.0)
        {
            return Err(invalid("sim.range_rate_hz", rate, "must be finite and > 0"));
        }
        let e = &self.position_error;
        non_negative("sim.position_white_std_m", e.white_std_m)?;
        non_negative("sim.position_markov_std_m", e.markov_std_m)?;
        non_negative("sim.position_drift_m_per_sqrt_s", e.drift_m_per_sqrt_s)?;
        if !(e.markov_tau_s.is_finite() && e.markov_tau_s > 0.0) {
            return Err(invalid(
                "sim.position_markov_tau_s",
                e.markov_tau_s,
                "must be finite and > 0",
            ));
        }
        self.validate_vertical()?;
        if let PlantParams::Multicopter {
            velocity_lag_s,
            max_accel_m_s2,
            ..
        }
        | PlantParams::Px4Multicopter {
            velocity_lag_s,
            max_accel_m_s2,
            ..
        } = self.plant
        {
            if !(velocity_lag_s.is_finite() && velocity_lag_s > 0.0) {
                return Err(invalid(
                    "sim.velocity_lag_s",
                    velocity_lag_s,
                    "must be finite and > 0",
                ));
            }
            if !(max_accel_m_s2.is_finite() && max_accel_m_s2 > 0.0) {
                return Err(invalid(
                    "sim.max_accel_m_s2",
                    max_accel_m_s2,
                    "must be finite and > 0",
                ));
            }
        }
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

/// `sim.range_model`, looked up by name.
fn range_preset(name: Option<&str>) -> Result<Option<RangePreset>, MissionError> {
    let Some(name) = name else {
        return Ok(None);
    };
    RangePreset::from_name(name).map(Some).ok_or_else(|| {
        let names: Vec<&str> = RangePreset::ALL.iter().map(|p| p.name()).collect();
        invalid(
            "sim.range_model",
            format!("\"{name}\""),
            format!("must be one of {}", names.join(", ")),
        )
    })
}

/// `[sim]`: the offline world.
pub(super) fn sim_world(s: &SimSection, dimension: Dimension) -> Result<SimWorld, MissionError> {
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
        plant: plant(s),
        range_bias_m: s.range_bias_m,
        outlier_probability: s.outlier_probability,
        outlier_min_m: s.outlier_min_m.unwrap_or(1.0),
        outlier_max_m: s.outlier_max_m.unwrap_or(5.0),
        range_rate_hz: s.range_rate_hz,
        range_model: range_preset(s.range_model.as_deref())?,
        position_error: PositionErrorParams {
            white_std_m: s.position_white_std_m,
            markov_std_m: s.position_markov_std_m,
            markov_tau_s: s.position_markov_tau_s.unwrap_or(2.0),
            drift_m_per_sqrt_s: s.position_drift_m_per_sqrt_s,
        },
        height_error: height_error(s),
        altitude_m: s.altitude_m.unwrap_or(0.0),
    };
    if s.altitude_m.is_some() && dimension == Dimension::Three {
        return Err(invalid(
            "sim.altitude_m",
            world.altitude_m,
            "is for 2-D missions (in 3-D the height is sim.start_m's down component)",
        ));
    }
    world.validate()?;
    Ok(world)
}

/// `sim.plant` and its keys (unchecked; [`SimWorld::validate`] checks them).
fn plant(s: &SimSection) -> PlantParams {
    let velocity_lag_s = s.velocity_lag_s.unwrap_or(0.3);
    let max_accel_m_s2 = s.max_accel_m_s2.unwrap_or(3.0);
    let max_speed_m_s = 12.0;
    match s.plant {
        PlantKind::Integrator => PlantParams::Integrator,
        PlantKind::Multicopter => PlantParams::Multicopter {
            velocity_lag_s,
            max_accel_m_s2,
            max_speed_m_s,
        },
        PlantKind::Px4Multicopter => {
            let d = VerticalParams::PX4_DEFAULT;
            PlantParams::Px4Multicopter {
                velocity_lag_s,
                max_accel_m_s2,
                max_speed_m_s,
                vertical: VerticalParams {
                    velocity_p_per_s: s.vertical_velocity_p_per_s.unwrap_or(d.velocity_p_per_s),
                    velocity_i_per_s2: s.vertical_velocity_i_per_s2.unwrap_or(d.velocity_i_per_s2),
                    max_up_m_s: s.max_climb_m_s.unwrap_or(d.max_up_m_s),
                    max_down_m_s: s.max_sink_m_s.unwrap_or(d.max_down_m_s),
                    max_accel_up_m_s2: s.max_accel_up_m_s2.unwrap_or(d.max_accel_up_m_s2),
                    max_accel_down_m_s2: s.max_accel_down_m_s2.unwrap_or(d.max_accel_down_m_s2),
                },
            }
        }
    }
}

/// `sim.height_*`: off by default, the preset's barometer-like error with px4-multicopter.
fn height_error(s: &SimSection) -> HeightErrorParams {
    let d = match s.plant {
        PlantKind::Px4Multicopter => PX4_HEIGHT_ERROR,
        PlantKind::Integrator | PlantKind::Multicopter => HeightErrorParams {
            markov_tau_s: PX4_HEIGHT_ERROR.markov_tau_s,
            ..HeightErrorParams::default()
        },
    };
    HeightErrorParams {
        white_std_m: s.height_white_std_m.unwrap_or(d.white_std_m),
        markov_std_m: s.height_markov_std_m.unwrap_or(d.markov_std_m),
        markov_tau_s: s.height_markov_tau_s.unwrap_or(d.markov_tau_s),
        filter_rad_s: s.height_filter_rad_s.unwrap_or(d.filter_rad_s),
    }
}
