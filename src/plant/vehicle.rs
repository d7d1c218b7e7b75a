//! Vehicle motion: the paper's exact integrator (1), or a multicopter point mass that tracks the
//! commanded velocity with a first-order lag, an acceleration limit and a speed limit (what a
//! PX4/ArduPilot velocity controller looks like from the outside), or that point mass across
//! and PX4's own vertical loop along z ([`super::vertical`]).

use super::vertical::{VerticalParams, VerticalState};
use crate::geometry::Ned;

/// Longest plant integration step (s); a control period is split into equal sub-steps.
pub const MAX_STEP_S: f64 = 0.02;

/// How many equal sub-steps of at most [`MAX_STEP_S`] integrate one control period of
/// `period_s` (at least one). The docking and formation simulators both step this way.
pub fn substeps(period_s: f64) -> u32 {
    (period_s / MAX_STEP_S).ceil().max(1.0) as u32
}

/// How the vehicle responds to a velocity command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlantParams {
    /// p ← p + v_cmd·dt exactly (1).
    Integrator,
    /// v̇ = (v_cmd − v)/τ, ‖v̇‖ ≤ a_max, ‖v‖ ≤ v_max.
    Multicopter {
        /// τ: velocity-tracking time constant (s).
        velocity_lag_s: f64,
        /// a_max (m/s²).
        max_accel_m_s2: f64,
        /// v_max (m/s).
        max_speed_m_s: f64,
    },
    /// The multicopter's lag, acceleration and speed limits across (north, east), and PX4's
    /// vertical velocity loop with its asymmetric limits along down.
    Px4Multicopter {
        /// τ across (s).
        velocity_lag_s: f64,
        /// a_max across (m/s²).
        max_accel_m_s2: f64,
        /// v_max across (m/s).
        max_speed_m_s: f64,
        vertical: VerticalParams,
    },
}

impl PlantParams {
    /// A typical small multicopter: τ = 0.3 s, 3 m/s², 12 m/s.
    pub fn default_multicopter() -> Self {
        PlantParams::Multicopter {
            velocity_lag_s: 0.3,
            max_accel_m_s2: 3.0,
            max_speed_m_s: 12.0,
        }
    }
}

/// True kinematic state of one vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vehicle {
    pub params: PlantParams,
    /// True position (m, NED).
    pub position_m: Ned,
    /// True velocity (m/s, NED).
    pub velocity_m_s: Ned,
    /// The vertical loop's integrator (`Px4Multicopter` only; zero otherwise).
    pub vertical_integral_m: f64,
}

impl Vehicle {
    pub fn new(params: PlantParams, position_m: Ned) -> Self {
        Self {
            params,
            position_m,
            velocity_m_s: Ned::zeros(),
            vertical_integral_m: 0.0,
        }
    }

    /// Advances the vehicle by `dt_s` under the velocity command `command_m_s`.
    pub fn step(&mut self, command_m_s: &Ned, dt_s: f64) {
        match self.params {
            PlantParams::Integrator => {
                self.velocity_m_s = *command_m_s;
                self.position_m += command_m_s * dt_s;
            }
            PlantParams::Multicopter {
                velocity_lag_s,
                max_accel_m_s2,
                max_speed_m_s,
            } => {
                let lag = Lag {
                    velocity_lag_s,
                    max_accel_m_s2,
                    max_speed_m_s,
                };
                let (next, moved) = lag.track(self.velocity_m_s, *command_m_s, dt_s);
                self.position_m += moved;
                self.velocity_m_s = next;
            }
            PlantParams::Px4Multicopter {
                velocity_lag_s,
                max_accel_m_s2,
                max_speed_m_s,
                vertical,
            } => self.step_px4(
                Lag {
                    velocity_lag_s,
                    max_accel_m_s2,
                    max_speed_m_s,
                },
                &vertical,
                command_m_s,
                dt_s,
            ),
        }
    }

    /// `Px4Multicopter`: the lag across, PX4's vertical loop along down.
    fn step_px4(&mut self, lag: Lag, vertical: &VerticalParams, command_m_s: &Ned, dt_s: f64) {
        let across = |v: &Ned| Ned::new(v.x, v.y, 0.0);
        let (next, moved) = lag.track(across(&self.velocity_m_s), across(command_m_s), dt_s);
        let mut state = VerticalState {
            velocity_m_s: self.velocity_m_s.z,
            integral_m: self.vertical_integral_m,
        };
        let down = state.step(vertical, command_m_s.z, dt_s);
        self.position_m += moved + Ned::new(0.0, 0.0, down);
        self.velocity_m_s = Ned::new(next.x, next.y, state.velocity_m_s);
        self.vertical_integral_m = state.integral_m;
    }
}

/// v̇ = (v_cmd − v)/τ with ‖v̇‖ ≤ a_max and ‖v‖ ≤ v_max.
#[derive(Debug, Clone, Copy)]
struct Lag {
    velocity_lag_s: f64,
    max_accel_m_s2: f64,
    max_speed_m_s: f64,
}

impl Lag {
    /// The velocity after `dt_s` under `command` and the displacement over the step.
    fn track(&self, velocity: Ned, command: Ned, dt_s: f64) -> (Ned, Ned) {
        let mut accel = (command - velocity) / self.velocity_lag_s.max(1e-6);
        let a = accel.norm();
        if a > self.max_accel_m_s2 {
            accel *= self.max_accel_m_s2 / a;
        }
        // Exact for constant acceleration over dt; an unlimited lag would overshoot the
        // command when dt > τ, so do not pass the command.
        let mut next = velocity + accel * dt_s;
        let towards = command - velocity;
        if (command - next).dot(&towards) < 0.0 {
            next = command;
        }
        let speed = next.norm();
        if speed > self.max_speed_m_s {
            next *= self.max_speed_m_s / speed;
        }
        (next, (velocity + next) * (0.5 * dt_s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A multicopter at rest at the origin: lag τ (s), acceleration and speed limits.
    fn multicopter_at_rest(
        velocity_lag_s: f64,
        max_accel_m_s2: f64,
        max_speed_m_s: f64,
    ) -> Vehicle {
        let params = PlantParams::Multicopter {
            velocity_lag_s,
            max_accel_m_s2,
            max_speed_m_s,
        };
        Vehicle::new(params, Ned::zeros())
    }

    #[test]
    fn integrator_moves_exactly_by_command_times_dt() {
        let mut v = Vehicle::new(PlantParams::Integrator, Ned::new(1.0, 2.0, 3.0));
        v.step(&Ned::new(0.5, -0.25, 0.0), 0.1);
        assert!((v.position_m - Ned::new(1.05, 1.975, 3.0)).norm() < 1e-12);
    }

    #[test]
    fn multicopter_reaches_63_percent_of_a_step_command_after_one_time_constant() {
        let mut v = multicopter_at_rest(0.3, 100.0, 12.0);
        let command = Ned::new(1.0, 0.0, 0.0);
        let dt = 0.001;
        for _ in 0..300 {
            v.step(&command, dt);
        }
        let fraction = v.velocity_m_s.x;
        assert!(
            (fraction - (1.0 - (-1.0f64).exp())).abs() < 0.01,
            "{fraction}"
        );
    }

    #[test]
    fn multicopter_respects_acceleration_and_speed_limits() {
        let mut v = multicopter_at_rest(0.1, 2.0, 5.0);
        let command = Ned::new(100.0, 0.0, 0.0);
        let mut previous = v.velocity_m_s;
        for _ in 0..1000 {
            v.step(&command, 0.01);
            let accel = (v.velocity_m_s - previous).norm() / 0.01;
            assert!(accel <= 2.0 + 1e-9, "{accel}");
            assert!(v.velocity_m_s.norm() <= 5.0 + 1e-9);
            previous = v.velocity_m_s;
        }
        assert!((v.velocity_m_s.norm() - 5.0).abs() < 1e-9);
    }

    #[test]
    fn multicopter_with_a_long_step_does_not_overshoot_the_command() {
        let params = PlantParams::default_multicopter();
        let mut v = Vehicle::new(params, Ned::zeros());
        v.velocity_m_s = Ned::new(0.9, 0.0, 0.0);
        v.step(&Ned::new(1.0, 0.0, 0.0), 1.0);
        assert!(v.velocity_m_s.x <= 1.0 + 1e-12);
    }

    #[test]
    fn px4_multicopter_crosses_like_the_multicopter_and_sinks_at_its_own_limit() {
        let px4 = PlantParams::Px4Multicopter {
            velocity_lag_s: 0.3,
            max_accel_m_s2: 3.0,
            max_speed_m_s: 12.0,
            vertical: VerticalParams::PX4_DEFAULT,
        };
        let mut v = Vehicle::new(px4, Ned::zeros());
        let mut across = Vehicle::new(PlantParams::default_multicopter(), Ned::zeros());
        for _ in 0..500 {
            v.step(&Ned::new(1.0, 0.5, 4.0), 0.02);
            across.step(&Ned::new(1.0, 0.5, 0.0), 0.02);
        }
        assert_eq!(v.position_m.x, across.position_m.x);
        assert_eq!(v.position_m.y, across.position_m.y);
        assert!(
            (v.velocity_m_s.z - 1.5).abs() < 1e-2,
            "{:?}",
            v.velocity_m_s
        );
    }
}
