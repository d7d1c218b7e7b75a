//! The simulated world, pure and step-driven: N multicopters in one true NED frame, each with
//! the flight behaviours an autopilot runs (idle on the ground, climb to a takeoff altitude,
//! hold a point, track position/velocity targets, descend and land) and the autopilot's local
//! position estimate; one fixed UWB anchor; range truth between every pair of nodes.
//!
//! No sockets, no clock: [`World::step`] advances the simulation by an explicit `dt_s`. The
//! motion, estimate and range models are the ones `rangedock simulate` uses
//! ([`rangedock::plant`]), so offline results carry over to SITL runs.
//!
//! Frames: the *true* frame is the world NED frame in which `--landmark-m` and `--start-m` are
//! given. Each autopilot reports positions in its own *local* frame, whose origin is where its
//! estimator started (the vehicle's start position), as a real EKF's local origin would be. The
//! vehicles never learn the anchor position.

use rangedock::geometry::{Dimension, Ned};
use rangedock::plant::{
    HeightErrorParams, PlantParams, PositionErrorParams, PositionEstimate, Vehicle,
};
use rangedock::sim::rng::SimRng;

/// Climb speed command above which a vehicle on the ground lifts off (m/s).
pub const LIFT_OFF_CLIMB_M_S: f64 = 0.15;

/// Standard gravity (m/s²).
pub const GRAVITY_M_S2: f64 = 9.80665;

/// Behaviour parameters shared by all vehicles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightParams {
    /// Vertical speed of an automatic takeoff climb (m/s); PX4 `MPC_TKO_SPEED` default 1.5.
    pub climb_speed_m_s: f64,
    /// Vertical speed of an automatic landing (m/s); PX4 `MPC_LAND_SPEED` default 0.7.
    pub land_speed_m_s: f64,
    /// Proportional gain of the position loop (1/s).
    pub position_gain_per_s: f64,
    /// Horizontal speed limit of the position loop (m/s).
    pub max_position_speed_m_s: f64,
    /// Maximum yaw rate (rad/s).
    pub max_yaw_rate_rad_s: f64,
}

impl Default for FlightParams {
    fn default() -> Self {
        Self {
            climb_speed_m_s: 1.5,
            land_speed_m_s: 0.7,
            position_gain_per_s: 1.0,
            max_position_speed_m_s: 5.0,
            max_yaw_rate_rad_s: 1.0,
        }
    }
}

/// One axis of a tracked target, in the autopilot's local frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisTarget {
    /// Position target on this axis (m, local NED), if controlled.
    pub position_m: Option<f64>,
    /// Velocity target or feed-forward on this axis (m/s, NED), if controlled.
    pub velocity_m_s: Option<f64>,
}

/// What the vehicle does about its heading.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum YawTarget {
    /// Keep the current heading.
    #[default]
    Hold,
    /// Turn to this heading (rad, from north, clockwise positive).
    Angle(f64),
    /// Turn at this rate (rad/s).
    Rate(f64),
}

/// The guidance the autopilot is running for one vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Guidance {
    /// Nothing commanded: on the ground it stays; in the air it stops (zero velocity).
    Idle,
    /// Climb vertically to `altitude_m` above the ground, holding the horizontal position where
    /// the climb started.
    Climb {
        /// Target height above the start ground (m, positive up).
        altitude_m: f64,
        /// Horizontal position to hold (m, local north, east).
        hold_ne_m: [f64; 2],
    },
    /// Hold a point of the local frame (m, local NED).
    HoldAt(Ned),
    /// Track position/velocity targets per axis (offboard / guided).
    Track {
        /// North, east, down targets.
        axes: [AxisTarget; 3],
        /// Heading behaviour.
        yaw: YawTarget,
    },
    /// Descend at the landing speed over a fixed horizontal point (m, local north, east).
    Land {
        /// Horizontal position to hold (m, local north, east).
        hold_ne_m: [f64; 2],
    },
}

/// Whether a vehicle is on the ground, taking off, flying or landing (MAV_LANDED_STATE).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LandedState {
    OnGround,
    Takeoff,
    InAir,
    Landing,
}

/// Something that happened to a vehicle during a step, for the autopilot to react to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VehicleEvent {
    /// The vehicle left the ground.
    LiftOff,
    /// A climb reached its target altitude.
    ClimbComplete,
    /// The vehicle touched down.
    TouchDown,
}

/// Static description of one vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleSpec {
    /// Start position (m, true NED); also the origin of this vehicle's local frame, and the
    /// ground is at its down coordinate.
    pub start_m: Ned,
    /// Initial heading (rad).
    pub yaw_rad: f64,
}

/// One simulated multicopter with its autopilot-side estimate.
#[derive(Debug, Clone)]
pub struct SimVehicle {
    spec: VehicleSpec,
    body: Vehicle,
    estimate: PositionEstimate,
    /// Latest sample of the estimate (m, local NED).
    estimate_local_m: Ned,
    /// Simulation time from which the estimate is valid (s).
    estimate_valid_from_s: f64,
    guidance: Guidance,
    motors_on: bool,
    on_ground: bool,
    yaw_rad: f64,
    yaw_rate_rad_s: f64,
    /// Last acceleration (m/s², true NED), for the attitude.
    accel_m_s2: Ned,
    /// Whether the GPS receiver delivers fixes (off: an injected failure).
    gps_on: bool,
}

impl SimVehicle {
    /// True position (m, true NED).
    pub fn true_position_m(&self) -> Ned {
        self.body.position_m
    }

    /// True velocity (m/s, NED).
    pub fn velocity_m_s(&self) -> Ned {
        self.body.velocity_m_s
    }

    /// Start position (m, true NED) = origin of the local frame.
    pub fn start_m(&self) -> Ned {
        self.spec.start_m
    }

    /// The autopilot's local position estimate (m, local NED), `None` while it is invalid.
    pub fn estimated_position_m(&self, now_s: f64) -> Option<Ned> {
        self.has_position_estimate(now_s)
            .then_some(self.estimate_local_m)
    }

    /// Whether the autopilot has a usable local position estimate now.
    pub fn has_position_estimate(&self, now_s: f64) -> bool {
        now_s >= self.estimate_valid_from_s
    }

    /// Makes the estimate invalid until `until_s` (EKF not yet converged), for fault injection.
    pub fn invalidate_estimate_until(&mut self, until_s: f64) {
        self.estimate_valid_from_s = until_s;
    }

    /// Whether the GPS receiver delivers fixes.
    pub fn gps_on(&self) -> bool {
        self.gps_on
    }

    /// Switches the GPS receiver on or off (failure injection).
    pub fn set_gps_on(&mut self, on: bool) {
        self.gps_on = on;
    }

    /// Last acceleration (m/s², true NED).
    pub fn acceleration_m_s2(&self) -> Ned {
        self.accel_m_s2
    }

    /// Adds a jump (EKF reset) to the position estimate (m).
    pub fn jump_estimate(&mut self, offset_m: &Ned) {
        self.estimate.jump(offset_m);
        self.estimate_local_m += offset_m;
    }

    /// Heading (rad, (−π, π]).
    pub fn yaw_rad(&self) -> f64 {
        self.yaw_rad
    }

    /// Yaw rate (rad/s).
    pub fn yaw_rate_rad_s(&self) -> f64 {
        self.yaw_rate_rad_s
    }

    /// Roll and pitch (rad) that a multicopter needs for the current acceleration.
    pub fn roll_pitch_rad(&self) -> (f64, f64) {
        let (s, c) = self.yaw_rad.sin_cos();
        let a = self.accel_m_s2;
        let forward = c * a.x + s * a.y;
        let right = -s * a.x + c * a.y;
        let roll = (right / GRAVITY_M_S2).atan();
        let pitch = -(forward / GRAVITY_M_S2).atan();
        (roll, pitch)
    }

    /// Height above the start ground (m, positive up).
    pub fn height_m(&self) -> f64 {
        self.spec.start_m.z - self.body.position_m.z
    }

    pub fn is_on_ground(&self) -> bool {
        self.on_ground
    }

    pub fn guidance(&self) -> Guidance {
        self.guidance
    }

    /// Sets what the autopilot is doing with this vehicle.
    pub fn set_guidance(&mut self, guidance: Guidance) {
        self.guidance = guidance;
    }

    /// Motors on (armed) or off (disarmed).
    pub fn set_motors(&mut self, on: bool) {
        self.motors_on = on;
    }

    pub fn motors_on(&self) -> bool {
        self.motors_on
    }

    /// The landed state as an autopilot's land detector would report it.
    pub fn landed_state(&self) -> LandedState {
        match (self.on_ground, self.guidance) {
            (true, _) => LandedState::OnGround,
            (false, Guidance::Climb { .. }) => LandedState::Takeoff,
            (false, Guidance::Land { .. }) => LandedState::Landing,
            (false, _) => LandedState::InAir,
        }
    }

    /// Local position used by the controllers: the estimate, or truth (local) if it is invalid
    /// (a real autopilot would not fly position modes then; the personalities prevent that).
    fn control_position_m(&self) -> Ned {
        self.estimate_local_m
    }

    fn velocity_command(&mut self, params: &FlightParams, dt_s: f64) -> Ned {
        let p = self.control_position_m();
        let kp = params.position_gain_per_s;
        let horizontal_hold = |ne: [f64; 2]| {
            let mut v = Ned::new(kp * (ne[0] - p.x), kp * (ne[1] - p.y), 0.0);
            let speed = v.norm();
            if speed > params.max_position_speed_m_s {
                v *= params.max_position_speed_m_s / speed;
            }
            v
        };
        self.yaw_rate_rad_s = 0.0;
        match self.guidance {
            Guidance::Idle => Ned::zeros(),
            Guidance::Climb {
                altitude_m,
                hold_ne_m,
            } => {
                let mut v = horizontal_hold(hold_ne_m);
                let remaining = altitude_m - (-p.z);
                v.z = -(kp * remaining).clamp(-params.climb_speed_m_s, params.climb_speed_m_s);
                v
            }
            Guidance::HoldAt(target) => {
                let mut v = horizontal_hold([target.x, target.y]);
                v.z = (kp * (target.z - p.z)).clamp(
                    -params.max_position_speed_m_s,
                    params.max_position_speed_m_s,
                );
                v
            }
            Guidance::Track { axes, yaw } => {
                let mut v = Ned::zeros();
                for (k, axis) in axes.iter().enumerate() {
                    let feed_forward = axis.velocity_m_s.unwrap_or(0.0);
                    let correction = axis.position_m.map_or(0.0, |target| kp * (target - p[k]));
                    v[k] = feed_forward
                        + correction.clamp(
                            -params.max_position_speed_m_s,
                            params.max_position_speed_m_s,
                        );
                }
                self.yaw_rate_rad_s = match yaw {
                    YawTarget::Hold => 0.0,
                    YawTarget::Angle(target) => (wrap_angle(target - self.yaw_rad)
                        / dt_s.max(1e-3))
                    .clamp(-params.max_yaw_rate_rad_s, params.max_yaw_rate_rad_s),
                    YawTarget::Rate(rate) => {
                        rate.clamp(-params.max_yaw_rate_rad_s, params.max_yaw_rate_rad_s)
                    }
                };
                v
            }
            Guidance::Land { hold_ne_m } => {
                let mut v = horizontal_hold(hold_ne_m);
                v.z = params.land_speed_m_s;
                v
            }
        }
    }

    fn step(&mut self, params: &FlightParams, now_s: f64, dt_s: f64) -> Vec<VehicleEvent> {
        let mut events = Vec::new();
        let previous_velocity = self.body.velocity_m_s;
        let ground_down_m = self.spec.start_m.z;
        if self.motors_on {
            let command = self.velocity_command(params, dt_s);
            // Lift-off needs a deliberate climb command, not estimate noise in a position hold.
            if self.on_ground && command.z < -LIFT_OFF_CLIMB_M_S {
                self.on_ground = false;
                events.push(VehicleEvent::LiftOff);
            }
            if self.on_ground {
                self.body.velocity_m_s = Ned::zeros();
            } else {
                self.body.step(&command, dt_s);
                self.yaw_rad = wrap_angle(self.yaw_rad + self.yaw_rate_rad_s * dt_s);
            }
        } else {
            self.yaw_rate_rad_s = 0.0;
            if !self.on_ground {
                // Motors off in the air: ballistic fall.
                self.body.velocity_m_s.z += GRAVITY_M_S2 * dt_s;
                self.body.position_m += self.body.velocity_m_s * dt_s;
            }
        }
        if !self.on_ground && self.body.position_m.z >= ground_down_m {
            self.body.position_m.z = ground_down_m;
            self.body.velocity_m_s = Ned::zeros();
            self.on_ground = true;
            events.push(VehicleEvent::TouchDown);
        }
        if let Guidance::Climb { altitude_m, .. } = self.guidance
            && !self.on_ground
            && self.height_m() >= altitude_m - 0.05
        {
            events.push(VehicleEvent::ClimbComplete);
        }
        self.accel_m_s2 = (self.body.velocity_m_s - previous_velocity) / dt_s.max(1e-9);
        self.estimate.advance(dt_s);
        let local_truth = self.body.position_m - self.spec.start_m;
        self.estimate_local_m = self.estimate.read(&local_truth);
        let _ = now_s;
        events
    }
}

/// Wraps an angle to (−π, π] (rad).
pub fn wrap_angle(angle_rad: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let mut a = angle_rad.rem_euclid(tau);
    if a > std::f64::consts::PI {
        a -= tau;
    }
    a
}

/// A node that carries a UWB radio.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Node {
    /// The fixed anchor (landmark).
    Anchor,
    /// The tag on vehicle `index` (0-based).
    Tag(usize),
}

/// Parameters to build a world.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldSpec {
    pub vehicles: Vec<VehicleSpec>,
    /// Anchor position (m, true NED).
    pub anchor_m: Ned,
    pub plant: PlantParams,
    pub estimate_error: PositionErrorParams,
    /// The height estimate's own barometer-like error (inactive: no draws).
    pub height_error: HeightErrorParams,
    pub flight: FlightParams,
    pub seed: u64,
}

/// The whole simulated world.
#[derive(Debug, Clone)]
pub struct World {
    vehicles: Vec<SimVehicle>,
    anchor_m: Ned,
    flight: FlightParams,
    time_s: f64,
}

/// RNG stream ids: one independent stream per consumer (see `SimRng::derive`).
pub const RNG_STREAM_ESTIMATE: u64 = 0x100;
/// The height error's streams, one per vehicle, so turning it on leaves every other draw as it was.
pub const RNG_STREAM_HEIGHT: u64 = 0x4000_0000;

impl World {
    pub fn new(spec: &WorldSpec) -> Self {
        let vehicles = spec
            .vehicles
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let rng = SimRng::derive(spec.seed, RNG_STREAM_ESTIMATE + i as u64);
                let estimate = PositionEstimate::new(spec.estimate_error, Dimension::Three, rng)
                    .with_height_error(
                        spec.height_error,
                        SimRng::derive(spec.seed, RNG_STREAM_HEIGHT + i as u64),
                    );
                SimVehicle {
                    spec: *v,
                    body: Vehicle::new(spec.plant, v.start_m),
                    estimate_local_m: estimate.bias_m(),
                    estimate,
                    estimate_valid_from_s: 0.0,
                    guidance: Guidance::Idle,
                    motors_on: false,
                    on_ground: true,
                    yaw_rad: v.yaw_rad,
                    yaw_rate_rad_s: 0.0,
                    accel_m_s2: Ned::zeros(),
                    gps_on: true,
                }
            })
            .collect();
        Self {
            vehicles,
            anchor_m: spec.anchor_m,
            flight: spec.flight,
            time_s: 0.0,
        }
    }

    /// Simulation time (s).
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    pub fn vehicle_count(&self) -> usize {
        self.vehicles.len()
    }

    pub fn vehicle(&self, index: usize) -> Option<&SimVehicle> {
        self.vehicles.get(index)
    }

    pub fn vehicle_mut(&mut self, index: usize) -> Option<&mut SimVehicle> {
        self.vehicles.get_mut(index)
    }

    pub fn anchor_m(&self) -> Ned {
        self.anchor_m
    }

    /// True position of a node (m, true NED), `None` for an unknown tag.
    pub fn node_position_m(&self, node: Node) -> Option<Ned> {
        match node {
            Node::Anchor => Some(self.anchor_m),
            Node::Tag(i) => self.vehicles.get(i).map(|v| v.true_position_m()),
        }
    }

    /// True distance between two nodes (m).
    pub fn range_truth_m(&self, a: Node, b: Node) -> Option<f64> {
        Some((self.node_position_m(a)? - self.node_position_m(b)?).norm())
    }

    /// Advances every vehicle by `dt_s`; returns the events of this step per vehicle index.
    pub fn step(&mut self, dt_s: f64) -> Vec<(usize, VehicleEvent)> {
        let now = self.time_s;
        let flight = self.flight;
        let mut events = Vec::new();
        for (i, v) in self.vehicles.iter_mut().enumerate() {
            events.extend(v.step(&flight, now, dt_s).into_iter().map(|e| (i, e)));
        }
        self.time_s += dt_s;
        events
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_vehicle_world(start: Ned) -> World {
        World::new(&one_vehicle_spec(start))
    }

    fn one_vehicle_spec(start: Ned) -> WorldSpec {
        WorldSpec {
            vehicles: vec![VehicleSpec {
                start_m: start,
                yaw_rad: 0.0,
            }],
            anchor_m: Ned::new(5.0, 5.0, 0.0),
            plant: PlantParams::default_multicopter(),
            estimate_error: PositionErrorParams::default(),
            height_error: HeightErrorParams::default(),
            flight: FlightParams::default(),
            seed: 1,
        }
    }

    fn run(world: &mut World, seconds: f64) -> Vec<(usize, VehicleEvent)> {
        let dt = 0.01;
        let mut events = Vec::new();
        for _ in 0..(seconds / dt).round() as usize {
            events.extend(world.step(dt));
        }
        events
    }

    #[test]
    fn disarmed_vehicle_stays_on_the_ground() {
        let mut w = one_vehicle_world(Ned::zeros());
        w.vehicle_mut(0)
            .unwrap()
            .set_guidance(Guidance::HoldAt(Ned::new(0.0, 0.0, -3.0)));
        run(&mut w, 2.0);
        assert_eq!(w.vehicle(0).unwrap().true_position_m(), Ned::zeros());
        assert_eq!(w.vehicle(0).unwrap().landed_state(), LandedState::OnGround);
    }

    #[test]
    fn climb_reaches_the_takeoff_altitude_and_reports_it() {
        let mut w = one_vehicle_world(Ned::new(1.0, 2.0, 0.0));
        let v = w.vehicle_mut(0).unwrap();
        v.set_motors(true);
        v.set_guidance(Guidance::Climb {
            altitude_m: 2.5,
            hold_ne_m: [0.0, 0.0],
        });
        let events = run(&mut w, 6.0);
        assert!(events.contains(&(0, VehicleEvent::LiftOff)));
        assert!(events.contains(&(0, VehicleEvent::ClimbComplete)));
        let v = w.vehicle(0).unwrap();
        assert!((v.height_m() - 2.5).abs() < 0.1, "{}", v.height_m());
        assert!((v.true_position_m().x - 1.0).abs() < 1e-6);
    }

    /// A vehicle at the origin, its motors on, after `seconds` of a climb to `altitude_m`.
    fn climbed(altitude_m: f64, seconds: f64) -> World {
        let mut w = one_vehicle_world(Ned::zeros());
        let v = w.vehicle_mut(0).unwrap();
        v.set_motors(true);
        v.set_guidance(Guidance::Climb {
            altitude_m,
            hold_ne_m: [0.0, 0.0],
        });
        run(&mut w, seconds);
        w
    }

    #[test]
    fn velocity_tracking_moves_the_vehicle_as_commanded() {
        let mut w = climbed(2.0, 4.0);
        let v = w.vehicle_mut(0).unwrap();
        v.set_guidance(Guidance::Track {
            axes: [
                AxisTarget {
                    position_m: None,
                    velocity_m_s: Some(1.0),
                },
                AxisTarget {
                    position_m: None,
                    velocity_m_s: Some(0.0),
                },
                AxisTarget {
                    position_m: None,
                    velocity_m_s: Some(0.0),
                },
            ],
            yaw: YawTarget::Hold,
        });
        run(&mut w, 5.0);
        let v = w.vehicle(0).unwrap();
        // 5 s at 1 m/s, minus about one lag time constant (0.3 s) and the acceleration ramp.
        assert!(
            (v.true_position_m().x - 4.7).abs() < 0.2,
            "{}",
            v.true_position_m().x
        );
        assert!((v.velocity_m_s().x - 1.0).abs() < 1e-3);
    }

    #[test]
    fn landing_touches_down_and_stops() {
        let mut w = climbed(1.0, 3.0);
        w.vehicle_mut(0).unwrap().set_guidance(Guidance::Land {
            hold_ne_m: [0.0, 0.0],
        });
        let events = run(&mut w, 4.0);
        assert!(events.contains(&(0, VehicleEvent::TouchDown)));
        let v = w.vehicle(0).unwrap();
        assert!(v.is_on_ground());
        assert_eq!(v.velocity_m_s(), Ned::zeros());
    }

    #[test]
    fn range_truth_is_the_euclidean_distance_between_nodes() {
        let w = one_vehicle_world(Ned::new(1.0, 1.0, 0.0));
        let r = w.range_truth_m(Node::Tag(0), Node::Anchor).unwrap();
        assert!((r - (32.0f64).sqrt()).abs() < 1e-12);
        assert_eq!(w.range_truth_m(Node::Tag(3), Node::Anchor), None);
    }

    #[test]
    fn estimate_is_reported_in_the_local_frame_and_can_jump() {
        let mut w = one_vehicle_world(Ned::new(10.0, -3.0, 0.0));
        run(&mut w, 0.1);
        let v = w.vehicle_mut(0).unwrap();
        assert_eq!(v.estimated_position_m(0.1), Some(Ned::zeros()));
        v.jump_estimate(&Ned::new(0.5, 0.0, 0.0));
        run(&mut w, 0.1);
        let v = w.vehicle(0).unwrap();
        assert!((v.estimated_position_m(0.2).unwrap().x - 0.5).abs() < 1e-12);
    }

    #[test]
    fn a_height_error_wanders_the_reported_height_alone() {
        let mut w = one_vehicle_world(Ned::zeros());
        let spec = WorldSpec {
            height_error: HeightErrorParams {
                white_std_m: 0.0,
                markov_std_m: 0.5,
                markov_tau_s: 5.0,
                filter_rad_s: 0.67,
            },
            ..one_vehicle_spec(Ned::zeros())
        };
        let mut wandering = World::new(&spec);
        let (mut worst_down, mut worst_across) = (0.0_f64, 0.0_f64);
        for k in 1..=300 {
            run(&mut w, 0.1);
            run(&mut wandering, 0.1);
            let t = f64::from(k) * 0.1;
            let plain = w.vehicle(0).unwrap().estimated_position_m(t).unwrap();
            let off = wandering
                .vehicle(0)
                .unwrap()
                .estimated_position_m(t)
                .unwrap();
            worst_down = worst_down.max((off.z - plain.z).abs());
            worst_across = worst_across.max((off.x - plain.x).hypot(off.y - plain.y));
        }
        // On the ground, not flying: the reported height moves by the error, north and east
        // not at all, and the other draws are the same as without it (their own streams).
        assert!(worst_down > 0.2, "{worst_down}");
        assert_eq!(worst_across, 0.0);
    }

    #[test]
    fn invalid_estimate_is_not_reported() {
        let mut w = one_vehicle_world(Ned::zeros());
        w.vehicle_mut(0).unwrap().invalidate_estimate_until(5.0);
        assert_eq!(w.vehicle(0).unwrap().estimated_position_m(1.0), None);
        assert!(w.vehicle(0).unwrap().estimated_position_m(5.0).is_some());
    }

    #[test]
    fn angles_wrap_into_minus_pi_to_pi() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-12);
    }
}
