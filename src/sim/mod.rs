//! The offline closed loop: the docking core flying the paper's plant (1), p_{k+1} = p_k + Tū_k,
//! with optional additive Gaussian noise on range and odometry as in Sec. V. Deterministic for a
//! given seed; no I/O (reports are written by [`crate::report`]).

pub mod rng;

use crate::docking::{DockingLaw, StepError, StepInput, StepOutput};
use crate::geometry::Ned;
use crate::mission::{Mission, SimWorld};
use rng::SimRng;

/// Independent random streams, so that enabling one noise source leaves the others' draws
/// unchanged.
const RANGE_STREAM: u64 = 1;
const ODOMETRY_STREAM: u64 = 2;

/// One simulated sampling instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryPoint {
    /// t = kT (s).
    pub t_s: f64,
    /// True position p_k (m, NED).
    pub position_m: Ned,
    /// Measured range d_k fed to the core (m).
    pub measured_range_m: f64,
    /// ‖p_k − (p* + x*)‖ (m).
    pub docking_error_m: f64,
    /// What the core said.
    pub output: StepOutput,
}

/// Outcome of one closed-loop run.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOutcome {
    pub world: SimWorld,
    /// p* + x* (m, NED).
    pub target_m: Ned,
    pub period_s: f64,
    pub max_speed_m_s: f64,
    pub trajectory: Vec<TrajectoryPoint>,
}

/// Errors of the simulation itself.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("the mission has no [sim] section: simulation needs sim.landmark_m")]
    NoWorld,
    #[error("the core rejected step {step}: {source}")]
    Core {
        step: u64,
        #[source]
        source: StepError,
    },
}

/// Runs the closed loop for `world.duration_s` (⌈duration/T⌉ steps).
pub fn run(mission: &Mission, world: &SimWorld) -> Result<SimOutcome, SimError> {
    let params = &mission.docking;
    let dimension = params.dimension;
    let period_s = params.gains.period_s;
    let steps = (world.duration_s / period_s).round().max(1.0) as u64;
    let target_m = world.landmark_m + dimension.project(params.offset_m);

    let mut range_rng = SimRng::derive(world.seed, RANGE_STREAM);
    let mut odometry_rng = SimRng::derive(world.seed, ODOMETRY_STREAM);
    let mut law = DockingLaw::new(*params);
    let mut trajectory = Vec::with_capacity(steps as usize);
    let mut position = dimension.project(world.start_m);
    let mut displacement = Ned::zeros();

    for k in 0..steps {
        let measured_range_m = ((position - world.landmark_m).norm()
            + range_rng.normal(world.range_noise_std_m))
        .abs();
        let measured_displacement = if k == 0 {
            Ned::zeros()
        } else {
            let noise = Ned::from_fn(|_, _| odometry_rng.normal(world.odometry_noise_std_m));
            displacement + dimension.project(noise)
        };
        let output = law
            .step(StepInput {
                range_m: measured_range_m,
                displacement_m: measured_displacement,
            })
            .map_err(|source| SimError::Core { step: k, source })?;
        trajectory.push(TrajectoryPoint {
            t_s: k as f64 * period_s,
            position_m: position,
            measured_range_m,
            docking_error_m: (position - target_m).norm(),
            output,
        });
        // Plant (1): exact single integrator.
        displacement = output.velocity_m_s * period_s;
        position += displacement;
    }

    Ok(SimOutcome {
        world: *world,
        target_m,
        period_s,
        max_speed_m_s: params.gains.max_speed_m_s,
        trajectory,
    })
}

impl SimOutcome {
    /// ‖p_K − (p* + x*)‖ at the last step (m).
    pub fn final_error_m(&self) -> f64 {
        self.trajectory
            .last()
            .map_or(f64::NAN, |p| p.docking_error_m)
    }

    /// The time after which the docking error stays below `threshold_m` to the end of the run;
    /// `None` if it is not below at the end.
    pub fn settle_time_s(&self, threshold_m: f64) -> Option<f64> {
        let last_above = self
            .trajectory
            .iter()
            .rposition(|p| p.docking_error_m >= threshold_m);
        match last_above {
            None => Some(0.0),
            Some(i) if i + 1 == self.trajectory.len() => None,
            Some(i) => Some(self.trajectory[i + 1].t_s),
        }
    }

    /// ‖p₀ − (p* + x*)‖ / U: how long a vehicle that knew the target would need (s).
    pub fn lower_bound_s(&self) -> f64 {
        self.trajectory
            .first()
            .map_or(f64::NAN, |p| p.docking_error_m / self.max_speed_m_s)
    }

    /// Simulated duration (s).
    pub fn duration_s(&self) -> f64 {
        self.trajectory.len() as f64 * self.period_s
    }

    /// Largest commanded speed over the run (m/s).
    pub fn max_commanded_speed_m_s(&self) -> f64 {
        self.trajectory
            .iter()
            .map(|p| p.output.velocity_m_s.norm())
            .fold(0.0, f64::max)
    }
}
