//! Vehicle motion: the paper's exact integrator (1), or a multicopter point mass that tracks the
//! commanded velocity with a first-order lag, an acceleration limit and a speed limit (what a
//! PX4/ArduPilot velocity controller looks like from the outside).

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
}

impl Vehicle {
    pub fn new(params: PlantParams, position_m: Ned) -> Self {
        Self {
            params,
            position_m,
            velocity_m_s: Ned::zeros(),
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
                let mut accel = (command_m_s - self.velocity_m_s) / velocity_lag_s.max(1e-6);
                let a = accel.norm();
                if a > max_accel_m_s2 {
                    accel *= max_accel_m_s2 / a;
                }
                // Exact for constant acceleration over dt; an unlimited lag would overshoot the
                // command when dt > τ, so do not pass the command.
                let previous = self.velocity_m_s;
                let mut next = previous + accel * dt_s;
                let towards = command_m_s - previous;
                if (command_m_s - next).dot(&towards) < 0.0 {
                    next = *command_m_s;
                }
                let speed = next.norm();
                if speed > max_speed_m_s {
                    next *= max_speed_m_s / speed;
                }
                self.position_m += (previous + next) * (0.5 * dt_s);
                self.velocity_m_s = next;
            }
        }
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
}
