//! The offline closed loop: a docking law flying a simulated vehicle. With the defaults this is
//! the paper's plant (1), p_{k+1} = p_k + Tū_k, with optional Gaussian noise on range and
//! odometry as in Sec. V; `[sim]` can add the realistic models of [`crate::plant`] (multicopter
//! lag, range bias, NLOS outliers, a slower tag, a drifting position estimate). Deterministic for a given
//! seed; no I/O (reports are written by [`crate::report`]).

pub mod monte_carlo;
pub mod replay;
/// The seeded generator, re-exported where its callers have always found it.
pub use crate::rng;

use crate::docking::{Docking, StepError, StepInput, StepOutput};
use crate::geometry::{Dimension, Ned, horizontal_range_with_sensitivity};
use crate::mission::{Mission, SimWorld};
use crate::plant::vertical::HeightError;
use crate::plant::{Odometry, PositionEstimate, RangeModel, Vehicle, substeps};
use crate::rng::SimRng;

/// Independent random streams, so that enabling one noise source leaves the others' draws
/// unchanged.
const RANGE_STREAM: u64 = 1;
const ODOMETRY_STREAM: u64 = 2;
const POSITION_STREAM: u64 = 3;
const HEIGHT_STREAM: u64 = 4;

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
    /// What the core said; `None` while no range has ever arrived (the vehicle holds).
    pub output: Option<StepOutput>,
}

impl TrajectoryPoint {
    /// The commanded velocity (m/s): the core's ū, or zero while holding.
    pub fn command_m_s(&self) -> Ned {
        self.output.map_or(Ned::zeros(), |o| o.velocity_m_s)
    }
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

/// Runs the closed loop for `world.duration_s` (round(duration/T) steps).
pub fn run(mission: &Mission, world: &SimWorld) -> Result<SimOutcome, SimError> {
    let params = &mission.docking;
    let dimension = params.dimension;
    let period_s = params.gains.period_s;
    let steps = (world.duration_s / period_s).round().max(1.0) as u64;
    let target_m = world.landmark_m + dimension.project(params.offset_m);
    let substeps = substeps(period_s);
    let dt = period_s / f64::from(substeps);
    let mut plant = Plant::new(world, dimension);
    let mut law = Docking::new(*params, mission.estimator);
    let mut trajectory = Vec::with_capacity(steps as usize);

    for k in 0..steps {
        let t_s = k as f64 * period_s;
        let truth = plant.vehicle.position_m;
        let docking_error_m = (truth - target_m).norm();
        let Some(input) = plant.sense(t_s, world, mission.range_bias_m) else {
            // No range has ever arrived: nothing to step the law with; hold.
            trajectory.push(TrajectoryPoint {
                t_s,
                position_m: truth,
                measured_range_m: f64::NAN,
                docking_error_m,
                output: None,
            });
            plant.advance(&Ned::zeros(), substeps, dt);
            continue;
        };
        let output = law
            .step(input)
            .map_err(|source| SimError::Core { step: k, source })?;
        trajectory.push(TrajectoryPoint {
            t_s,
            position_m: truth,
            measured_range_m: input.range_m,
            docking_error_m,
            output: Some(output),
        });
        plant.advance(&output.velocity_m_s, substeps, dt);
    }

    Ok(SimOutcome {
        world: *world,
        target_m,
        period_s,
        max_speed_m_s: params.gains.max_speed_m_s,
        trajectory,
    })
}

/// The simulated vehicle with its sensors: range, odometry and position estimate, each drawing
/// from its own seeded stream.
struct Plant {
    range_model: RangeModel,
    odometry: Odometry,
    estimate: PositionEstimate,
    vehicle: Vehicle,
    last_range_time: Option<f64>,
    /// 2-D with `sim.altitude_m` > 0: the height above the landmark (m) and the height
    /// estimate's error the service's projection onto the horizontal carries into the range.
    slant: Option<(f64, HeightError)>,
}

impl Plant {
    fn new(world: &SimWorld, dimension: Dimension) -> Self {
        Self {
            range_model: RangeModel::new(
                world.range_model_params(),
                SimRng::derive(world.seed, RANGE_STREAM),
            ),
            odometry: Odometry::new(
                world.odometry_noise_std_m,
                dimension,
                SimRng::derive(world.seed, ODOMETRY_STREAM),
            ),
            estimate: PositionEstimate::new(
                world.position_error,
                dimension,
                SimRng::derive(world.seed, POSITION_STREAM),
            )
            .with_height_error(
                world.height_error,
                SimRng::derive(world.seed, HEIGHT_STREAM),
            ),
            vehicle: Vehicle::new(world.plant, dimension.project(world.start_m)),
            last_range_time: None,
            slant: (dimension == Dimension::Two && world.altitude_m > 0.0).then(|| {
                (
                    world.altitude_m,
                    // The 3-D height error's stream: in 2-D the estimate has none of its own.
                    HeightError::new(
                        world.height_error,
                        SimRng::derive(world.seed, HEIGHT_STREAM),
                    ),
                )
            }),
        }
    }

    /// The law's input at `t_s`, or `None` while no range has ever arrived (then the odometry
    /// is not read either).
    fn sense(&mut self, t_s: f64, world: &SimWorld, range_bias_m: f64) -> Option<StepInput> {
        let truth = self.vehicle.position_m;
        let position_estimate = self.estimate.read(&truth);
        let distance_m = (truth - world.landmark_m).norm();
        let measured_distance_m = match &self.slant {
            Some((altitude_m, _)) => distance_m.hypot(*altitude_m),
            None => distance_m,
        };
        let reading = self.range_model.latest_at(measured_distance_m, t_s)?;
        // The known bias (uwb.range_bias_m) comes off before the law sees the range, as in
        // the service's reader.
        let range_m = (reading.range_m - range_bias_m).max(0.0);
        // The service's 2-D projection, with the height it believes the vehicle is at (the
        // error is along down, as in 3-D).
        let (range_m, height_sensitivity) = match &mut self.slant {
            Some((altitude_m, height)) => {
                horizontal_range_with_sensitivity(range_m, *altitude_m - height.read_m())
            }
            None => (range_m, 0.0),
        };
        let range_is_new = self.last_range_time != Some(reading.measured_at_s);
        self.last_range_time = Some(reading.measured_at_s);
        Some(StepInput {
            range_m,
            displacement_m: self.odometry.displacement(position_estimate),
            range_is_new,
            height_sensitivity,
        })
    }

    /// Flies `command` for one control period in `substeps` steps of `dt`.
    fn advance(&mut self, command: &Ned, substeps: u32, dt: f64) {
        for _ in 0..substeps {
            self.vehicle.step(command, dt);
            self.estimate.advance(dt);
            if let Some((_, height)) = &mut self.slant {
                height.advance(dt);
            }
        }
    }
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

    /// The first time the law reported an estimate of its own (a landmark std); `None` for a
    /// law that never does (the paper's) or a run that never got one.
    pub fn first_estimate_s(&self) -> Option<f64> {
        self.trajectory
            .iter()
            .find(|p| p.output.is_some_and(|o| o.landmark_std_m.is_some()))
            .map(|p| p.t_s)
    }

    /// When the service would declare docked: the first time ξ has stayed below
    /// `threshold_m` for `hold_s` (`service.docked_threshold_m`, `docked_hold_s`).
    pub fn docked_s(&self, threshold_m: f64, hold_s: f64) -> Option<f64> {
        let mut since = None;
        for p in &self.trajectory {
            match p.output {
                Some(o) if o.xi_m < threshold_m => {
                    let start = *since.get_or_insert(p.t_s);
                    if p.t_s - start >= hold_s - 1e-9 {
                        return Some(p.t_s);
                    }
                }
                _ => since = None,
            }
        }
        None
    }

    /// RMS docking error over the last `window_s` seconds (m).
    pub fn rms_error_last_s(&self, window_s: f64) -> f64 {
        let start = self.duration_s() - window_s;
        let tail: Vec<f64> = self
            .trajectory
            .iter()
            .filter(|p| p.t_s >= start - 1e-9)
            .map(|p| p.docking_error_m * p.docking_error_m)
            .collect();
        (tail.iter().sum::<f64>() / tail.len().max(1) as f64).sqrt()
    }

    /// ‖p₀ − (p* + x*)‖ / U: how long a vehicle that knew the target would need (s).
    pub fn lower_bound_s(&self) -> f64 {
        self.trajectory
            .first()
            .map_or(f64::NAN, |p| p.docking_error_m / self.max_speed_m_s)
    }

    /// The robust estimator's last range-bias estimate and its std (m), when it estimates one.
    pub fn final_range_bias(&self) -> Option<(f64, f64)> {
        let output = self.trajectory.iter().rev().find_map(|p| p.output)?;
        output.range_bias_m.zip(output.range_bias_std_m)
    }

    /// Simulated duration (s).
    pub fn duration_s(&self) -> f64 {
        self.trajectory.len() as f64 * self.period_s
    }

    /// Largest commanded speed over the run (m/s).
    pub fn max_commanded_speed_m_s(&self) -> f64 {
        self.trajectory
            .iter()
            .map(|p| p.command_m_s().norm())
            .fold(0.0, f64::max)
    }
}
