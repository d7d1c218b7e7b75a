//! What a PX4 multicopter does in z that the symmetric point mass of [`super::vehicle`] does not:
//! its vertical velocity is tracked by a PI loop of its own, with asymmetric climb and sink limits
//! (`px4-multicopter` plant), and its height estimate carries a slowly varying, barometer-like
//! error that the horizontal estimate does not ([`HeightError`]).
//!
//! Every default below is a PX4 default; the parameter it comes from is named beside it
//! (`mc_pos_control`'s parameter files and EKF2's barometer parameters in current PX4; older
//! releases had `MPC_Z_VEL_MAX_DN` = 1 m/s).

use crate::rng::SimRng;

/// PX4's vertical velocity loop as seen from outside: a_z = P·(v_sp − v) + I·∫(v_sp − v) dt, the
/// setpoint clamped to the climb and sink limits and the acceleration to the up and down limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VerticalParams {
    /// P (1/s): `MPC_Z_VEL_P_ACC`, corrective acceleration per m/s of velocity error.
    pub velocity_p_per_s: f64,
    /// I (1/s²): `MPC_Z_VEL_I_ACC`, corrective acceleration per metre of integrated error.
    pub velocity_i_per_s2: f64,
    /// Largest climb rate (m/s): `MPC_Z_VEL_MAX_UP`.
    pub max_up_m_s: f64,
    /// Largest sink rate (m/s): `MPC_Z_VEL_MAX_DN`.
    pub max_down_m_s: f64,
    /// Largest upward acceleration (m/s²): `MPC_ACC_UP_MAX`.
    pub max_accel_up_m_s2: f64,
    /// Largest downward acceleration (m/s²): `MPC_ACC_DOWN_MAX`.
    pub max_accel_down_m_s2: f64,
}

impl VerticalParams {
    /// PX4's defaults: `MPC_Z_VEL_P_ACC` 4, `MPC_Z_VEL_I_ACC` 2, `MPC_Z_VEL_MAX_UP` 3 m/s,
    /// `MPC_Z_VEL_MAX_DN` 1.5 m/s, `MPC_ACC_UP_MAX` 4 m/s², `MPC_ACC_DOWN_MAX` 3 m/s².
    pub const PX4_DEFAULT: Self = Self {
        velocity_p_per_s: 4.0,
        velocity_i_per_s2: 2.0,
        max_up_m_s: 3.0,
        max_down_m_s: 1.5,
        max_accel_up_m_s2: 4.0,
        max_accel_down_m_s2: 3.0,
    };
}

/// The state of the vertical loop: velocity down (m/s) and the loop's integral (m/s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VerticalState {
    /// v_z (m/s, positive down).
    pub velocity_m_s: f64,
    /// ∫(v_sp − v) dt (m): the integrator of the PI loop.
    pub integral_m: f64,
}

impl VerticalState {
    /// Advances by `dt_s` under the commanded down velocity `command_m_s`; returns the distance
    /// moved down (m). The integrator stops winding up while the acceleration is clamped, as
    /// PX4's velocity controller does when its thrust saturates.
    pub fn step(&mut self, params: &VerticalParams, command_m_s: f64, dt_s: f64) -> f64 {
        let setpoint = command_m_s.clamp(-params.max_up_m_s, params.max_down_m_s);
        let error = setpoint - self.velocity_m_s;
        let wanted = params.velocity_p_per_s * error + params.velocity_i_per_s2 * self.integral_m;
        // Down is positive: the upward limit bounds negative accelerations.
        let accel = wanted.clamp(-params.max_accel_up_m_s2, params.max_accel_down_m_s2);
        if accel == wanted {
            self.integral_m += error * dt_s;
        }
        let previous = self.velocity_m_s;
        self.velocity_m_s += accel * dt_s;
        (previous + self.velocity_m_s) * (0.5 * dt_s)
    }
}

/// A barometer-like error of the height estimate (m): white noise on every reading plus a
/// Gauss–Markov component that wanders over tens of seconds. EKF2 weighs the barometer with
/// `EKF2_BARO_NOISE` = 3.5 m by default, i.e. it expects metres of slowly varying baro error
/// (temperature, pressure changes, prop wash) and follows such an error instead of rejecting it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HeightErrorParams {
    /// Std of the white part (m). PX4's simulated barometer (`sensor_baro_sim`) adds 1 Pa RMS,
    /// ≈ 0.08 m at about 12 Pa per metre near sea level.
    pub white_std_m: f64,
    /// Stationary std of the Gauss–Markov part (m).
    pub markov_std_m: f64,
    /// Its correlation time (s).
    pub markov_tau_s: f64,
    /// ω (rad/s) of the estimator's height fusion the correlated part passes through: the
    /// height estimate follows the barometer's slow wander, not its every step (an EKF that
    /// propagates height with the accelerometer and corrects it with the barometer is, in
    /// steady state, a second-order low-pass of the barometer with natural frequency
    /// ω = (q·f/R)^¼ and damping 1/√2, q the accelerometer noise's variance, R the barometer's,
    /// f its fusion rate). 0 (the default) passes the wander straight through.
    pub filter_rad_s: f64,
}

impl HeightErrorParams {
    /// Whether the model adds anything (no draws are made when it does not).
    pub fn is_active(&self) -> bool {
        self.white_std_m > 0.0 || (self.markov_std_m > 0.0 && self.markov_tau_s > 0.0)
    }
}

/// The height estimate's error process; seeded from a stream of its own, so that turning it
/// on leaves every other draw of a run unchanged.
#[derive(Debug, Clone)]
pub struct HeightError {
    params: HeightErrorParams,
    markov_m: f64,
    /// The correlated part as the height estimate follows it, and its rate (m, m/s).
    followed_m: f64,
    followed_m_s: f64,
    rng: SimRng,
    white_rng: SimRng,
}

impl HeightError {
    /// The Gauss–Markov part starts in its stationary distribution.
    pub fn new(params: HeightErrorParams, mut rng: SimRng) -> Self {
        let white_rng = SimRng::seed_from(rng.next_u64());
        let markov_m = rng.normal(params.markov_std_m);
        Self {
            params,
            markov_m,
            followed_m: markov_m,
            followed_m_s: 0.0,
            rng,
            white_rng,
        }
    }

    /// Advances the correlated part by `dt_s` (exact discretisation).
    pub fn advance(&mut self, dt_s: f64) {
        let p = self.params;
        if p.markov_std_m > 0.0 && p.markov_tau_s > 0.0 {
            let decay = (-dt_s / p.markov_tau_s).exp();
            let innovation = self
                .rng
                .normal(p.markov_std_m * (1.0 - decay * decay).sqrt());
            self.markov_m = self.markov_m * decay + innovation;
        }
        let w = p.filter_rad_s;
        if w > 0.0 {
            // Semi-implicit Euler in sub-steps of at most 0.05/ω, well inside its stability.
            let steps = (dt_s * w / 0.05).ceil().max(1.0);
            let h = dt_s / steps;
            for _ in 0..steps as u32 {
                let accel = w * w * (self.markov_m - self.followed_m)
                    - std::f64::consts::SQRT_2 * w * self.followed_m_s;
                self.followed_m_s += accel * h;
                self.followed_m += self.followed_m_s * h;
            }
        } else {
            self.followed_m = self.markov_m;
        }
    }

    /// One reading's error, down positive (m): the correlated part as followed plus fresh
    /// white noise.
    pub fn read_m(&mut self) -> f64 {
        self.followed_m + self.white_rng.normal(self.params.white_std_m)
    }

    /// The correlated part alone, as the height estimate follows it (m).
    pub fn followed_m(&self) -> f64 {
        self.followed_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settle(command_m_s: f64, seconds: f64) -> VerticalState {
        let mut state = VerticalState::default();
        let dt = 0.01;
        for _ in 0..(seconds / dt).round() as u64 {
            state.step(&VerticalParams::PX4_DEFAULT, command_m_s, dt);
        }
        state
    }

    #[test]
    fn vertical_loop_reaches_a_small_command_without_steady_error() {
        let state = settle(0.3, 10.0);
        assert!((state.velocity_m_s - 0.3).abs() < 1e-3, "{state:?}");
    }

    #[test]
    fn vertical_limits_are_asymmetric_sinking_slower_than_climbing() {
        let sink = settle(5.0, 10.0).velocity_m_s;
        let climb = settle(-5.0, 10.0).velocity_m_s;
        assert!((sink - 1.5).abs() < 1e-2, "{sink}");
        assert!((climb + 3.0).abs() < 1e-2, "{climb}");
    }

    #[test]
    fn vertical_acceleration_is_bounded_by_the_up_and_down_limits() {
        let p = VerticalParams::PX4_DEFAULT;
        for (command, limit) in [(-3.0, p.max_accel_up_m_s2), (1.5, p.max_accel_down_m_s2)] {
            let mut state = VerticalState::default();
            let dt = 0.01;
            state.step(&p, command, dt);
            let accel = state.velocity_m_s.abs() / dt;
            assert!((accel - limit).abs() < 1e-9, "{command}: {accel}");
        }
    }

    #[test]
    fn height_error_has_its_stationary_std_and_no_draws_when_off() {
        let params = HeightErrorParams {
            white_std_m: 0.0,
            markov_std_m: 0.3,
            markov_tau_s: 10.0,
            filter_rad_s: 0.0,
        };
        let mut squares = 0.0;
        let mut n = 0.0;
        for seed in 0..200 {
            let mut e = HeightError::new(params, SimRng::seed_from(seed));
            for _ in 0..100 {
                e.advance(1.0);
                squares += e.read_m().powi(2);
                n += 1.0;
            }
        }
        let std = (squares / n).sqrt();
        assert!((std - 0.3).abs() < 0.03, "{std}");
        assert!(!HeightErrorParams::default().is_active());
    }

    /// Std of the reading and RMS of its change over one 0.1-s step, over 100 seeds × 300 s.
    fn std_and_step_change(filter_rad_s: f64) -> (f64, f64) {
        let params = HeightErrorParams {
            white_std_m: 0.0,
            markov_std_m: 0.5,
            markov_tau_s: 5.0,
            filter_rad_s,
        };
        let (mut squares, mut changes, mut n) = (0.0, 0.0, 0.0);
        for seed in 0..100 {
            let mut e = HeightError::new(params, SimRng::seed_from(seed));
            let mut last = e.read_m();
            for _ in 0..3000 {
                e.advance(0.1);
                let now = e.read_m();
                squares += now * now;
                changes += (now - last).powi(2);
                last = now;
                n += 1.0;
            }
        }
        ((squares / n).sqrt(), (changes / n).sqrt())
    }

    #[test]
    fn the_followed_height_error_keeps_its_wander_and_loses_its_steps() {
        // Unfiltered, the Gauss–Markov part steps by σ·√(1 − e^(−2T/τ)) ≈ 0.1 m every 0.1 s
        // (a height rate of ~1 m/s no EKF would report); through the fusion's low-pass the
        // steps shrink by an order of magnitude while most of the wander stays.
        let (raw_std, raw_step) = std_and_step_change(0.0);
        let (std, step) = std_and_step_change(0.67);
        assert!((raw_std - 0.5).abs() < 0.03, "{raw_std}");
        assert!((raw_step - 0.099).abs() < 0.005, "{raw_step}");
        assert!(
            std > 0.8 * raw_std && std < raw_std,
            "{std} against {raw_std}"
        );
        assert!(step < 0.15 * raw_step, "{step} against {raw_step}");
    }
}
