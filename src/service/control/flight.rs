//! Flying the docking law: the safety gate every period (stale, stuck or non-finite inputs,
//! pilot override, geofence, timeouts), one step of the law on each period's range and
//! position, "docked" when ξ stays below its threshold, and the hold on the estimated docking
//! point afterwards.

use super::setpoint::POSITION_HOLD_GAIN;
use super::*;
use crate::geometry::horizontal_range_with_sensitivity;

/// Fresh samples in a row with one value, and how far (m) the vehicle moved meanwhile, that
/// make a range stuck: at 25 Hz, 0.4 s; a moving vehicle's true range changes by centimetres,
/// more than a tag's millimetre resolution, so a real measurement never repeats that often.
pub(super) const STUCK_SAMPLES: u32 = 10;

pub(super) const STUCK_MOVED_M: f64 = 0.2;

/// Watches fresh range samples for a tag that repeats its last value.
#[derive(Debug, Clone, Default)]
pub(super) struct StuckRange {
    pub(super) rx_s: Option<f64>,
    pub(super) value_m: Option<f64>,
    pub(super) repeats: u32,
    pub(super) since_position: Option<Ned>,
    pub(super) moved_m: f64,
}

impl StuckRange {
    pub(super) fn on_reading(&mut self, reading: RangeReading, position: Option<Ned>) {
        if self.rx_s == Some(reading.rx_s) {
            return;
        }
        self.rx_s = Some(reading.rx_s);
        let range_m = reading.range_m;
        if self.value_m == Some(range_m) {
            self.repeats += 1;
            if let (Some(since), Some(now)) = (self.since_position, position) {
                self.moved_m = self.moved_m.max((now - since).norm());
            }
        } else {
            *self = Self {
                rx_s: Some(reading.rx_s),
                value_m: Some(range_m),
                repeats: 0,
                since_position: position,
                moved_m: 0.0,
            };
        }
    }

    pub(super) fn is_stuck(&self) -> bool {
        self.repeats >= STUCK_SAMPLES && self.moved_m > STUCK_MOVED_M
    }
}

impl MissionControl {
    /// One period of flight (docking, paused, or keeping station in formation): the gate
    /// decides, then the law flies or the vehicle is stopped or released.
    pub(super) fn dock(
        &mut self,
        now: f64,
        mut flight: Flight,
        paused: bool,
        range: Option<RangeReading>,
        ages: Ages,
        out: &mut Out,
    ) {
        if self.end_after_neighbour(now, out) {
            return;
        }
        if let Some((reason, text)) = self.ended_by_the_vehicle(now)
            && ages
                .heartbeat_s
                .is_some_and(|a| a <= self.settings.link_timeout_s)
        {
            out.announce(Severity::Warning, format!("{text}: ending it"));
            self.finish(now, ExitReason::Aborted(reason), out);
            return;
        }
        let position = self.vehicle.position_m.unwrap_or(Ned::repeat(f64::NAN));
        let verdict = self.gate(now, &flight, position, range, ages);
        match verdict {
            Verdict::Stop(_) => {
                flight.stopped_since_s.get_or_insert(now);
            }
            _ => flight.stopped_since_s = None,
        }
        let failsafe = match verdict {
            Verdict::Fly => None,
            Verdict::Stop(f) | Verdict::Release(f) | Verdict::Abort(f) => Some(f),
        };
        if failsafe != flight.last_failsafe {
            match failsafe {
                Some(f) => out.announce(Severity::Warning, format!("failsafe {}", f.name())),
                None => out.announce(Severity::Info, "failsafe cleared".to_owned()),
            }
            flight.last_failsafe = failsafe;
        }
        out.record.failsafe = failsafe;
        match verdict {
            Verdict::Release(_) => {
                // Never fight the pilot: no docking setpoints. PX4 needs a live stream to accept
                // OFFBOARD again, and zero velocity is inert outside OFFBOARD, so keep that.
                if self.vehicle.kind == Some(AutopilotKind::Px4) {
                    self.zero_setpoint(out);
                }
                self.enter(State::Paused(flight), out);
            }
            Verdict::Stop(_) => {
                self.zero_setpoint(out);
                if paused && self.vehicle.is_engaged() {
                    self.enter(State::Docking(flight), out);
                }
            }
            Verdict::Abort(f) => {
                self.zero_setpoint(out);
                self.finish(now, ExitReason::Aborted(AbortReason::Failsafe(f)), out);
                return;
            }
            Verdict::Fly => {
                if paused {
                    out.announce(Severity::Info, "re-engaged".to_owned());
                    flight.engage_point = flight.engage_point.or(Some(position));
                    self.enter(State::Docking(flight), out);
                }
                if flight.operator_paused {
                    self.zero_setpoint(out);
                } else if let Some(range) = range {
                    self.fly(now, &mut flight, range, position, out);
                }
            }
        }
        self.keep_flight(flight);
    }

    /// A vehicle that disarmed or landed is not "overridden by the pilot": the mission is over
    /// (no end action is needed for a disarmed vehicle).
    fn ended_by_the_vehicle(&self, now: f64) -> Option<(AbortReason, &'static str)> {
        if !self.vehicle.armed {
            Some((
                AbortReason::VehicleDisarmed,
                "the vehicle disarmed during the mission",
            ))
        } else if self.vehicle.landed_state(now) == Some(LandedState::OnGround) {
            Some((
                AbortReason::VehicleLanded,
                "the vehicle landed during the mission",
            ))
        } else {
            None
        }
    }

    /// The safety gate's verdict on this period; a stop that outlasts `hold_limit_s` ends the
    /// mission (holding forever on a dead sensor is not docking).
    fn gate(
        &self,
        now: f64,
        flight: &Flight,
        position: Ned,
        range: Option<RangeReading>,
        ages: Ages,
    ) -> Verdict {
        let distance = flight
            .engage_point
            .map_or(0.0, |p| self.dimension.project(position - p).norm());
        let range_m = range.map_or(f64::NAN, |r| r.range_m);
        let inputs = GateInputs {
            heartbeat_age_s: ages.heartbeat_s,
            position_age_s: ages.position_s,
            range_age_s: ages.range_s,
            is_engaged: self.vehicle.is_engaged(),
            distance_from_engage_m: distance,
            seconds_since_engage: flight.engaged_at_s.map_or(0.0, |t| now - t),
            inputs_are_finite: position.iter().all(|v| v.is_finite()) && range_m.is_finite(),
            range_is_stuck: self.stuck_range.is_stuck(),
        };
        let limits = GateLimits {
            link_timeout_s: self.settings.link_timeout_s,
            position_timeout_s: self.settings.position_timeout_s,
            uwb_timeout_s: self.settings.uwb_timeout_s,
            max_distance_m: self.settings.max_distance_m,
            mission_timeout_s: self.settings.mission_timeout_s,
        };
        match safety::assess(&inputs, &limits) {
            Verdict::Stop(f)
                if flight
                    .stopped_since_s
                    .is_some_and(|since| now - since > self.settings.hold_limit_s) =>
            {
                Verdict::Abort(f)
            }
            verdict => verdict,
        }
    }

    pub(super) fn fly(
        &mut self,
        now: f64,
        flight: &mut Flight,
        range: RangeReading,
        position: Ned,
        out: &mut Out,
    ) {
        if matches!(self.law, Law::Formation(_)) {
            return self.fly_formation(now, flight, position, out);
        }
        let Some(output) = self.step_docking_law(range, position, out) else {
            return;
        };
        let command = self.shape_setpoint(output.velocity_m_s, position);
        self.setpoint(command, self.hold_yaw_rad, out);
        if output.xi_m < self.settings.docked_threshold_m {
            let since = *flight.docked_since_s.get_or_insert(now);
            if now - since >= self.settings.docked_hold_s {
                out.announce(Severity::Notice, format!("docked: xi {:.3} m", output.xi_m));
                let hold = DockedHold {
                    at_s: now,
                    target_m: docking_point(position, &output),
                };
                self.enter(State::Docked(hold), out);
            }
        } else {
            flight.docked_since_s = None;
        }
    }

    /// Steps the docking law on this period's range and position and records its internals.
    /// `None` (after a zero setpoint) when the core refused the inputs.
    pub(super) fn step_docking_law(
        &mut self,
        range: RangeReading,
        position: Ned,
        out: &mut Out,
    ) -> Option<StepOutput> {
        let range_is_new = self.last_range_rx_s != Some(range.rx_s);
        self.last_range_rx_s = Some(range.rx_s);
        let anchor_down_m = -self.settings.anchor_altitude_m;
        let (range_m, height_sensitivity) = match self.dimension {
            Dimension::Two => {
                horizontal_range_with_sensitivity(range.range_m, position.z - anchor_down_m)
            }
            Dimension::Three => (range.range_m, 0.0),
        };
        let phi = match self.last_step_position {
            Some(previous) => position - previous,
            None => Ned::zeros(),
        };
        let Law::Docking(law) = &mut self.law else {
            return None;
        };
        let stepped = law.step(StepInput {
            range_m,
            displacement_m: phi,
            range_is_new,
            height_sensitivity,
        });
        let output = match stepped {
            Ok(o) => o,
            Err(e) => {
                out.log(Severity::Warning, format!("core refused the step: {e}"));
                self.zero_setpoint(out);
                return None;
            }
        };
        self.last_step_position = Some(position);
        out.record.k = Some(output.step);
        out.record.d_m = Some(range_m);
        out.record.range_is_new = Some(range_is_new);
        out.record.phi_m = Some(array(&phi));
        out.record.q_hat_m = Some(array(&output.q_hat_m));
        out.record.u_bar_m_s = Some(array(&output.velocity_m_s));
        out.record.xi_m = Some(output.xi_m);
        out.record.landmark_std_m = output.landmark_std_m;
        out.record.range_bias_m = output.range_bias_m;
        out.record.range_bias_std_m = output.range_bias_std_m;
        Some(output)
    }

    /// Docked with `on_docked = "hold"`: for `docked_hold_after_s` the vehicle is held on the
    /// docking point as the law keeps estimating it (a late-converging estimate still moves it
    /// closer instead of freezing an early one), then handed to the autopilot's own hold. A
    /// pilot who takes the vehicle meanwhile has it: nothing more is sent.
    pub(super) fn hold_docked(
        &mut self,
        now: f64,
        mut hold: DockedHold,
        range: Option<RangeReading>,
        ages: Ages,
        out: &mut Out,
    ) {
        let held_s = now - hold.at_s;
        if self.settings.on_docked != EndAction::Hold {
            return self.begin_landing(now, hold.target_m, range, ages, out);
        }
        if held_s >= self.settings.docked_hold_after_s {
            self.zero_setpoint(out);
            self.finish(now, ExitReason::Finished, out);
            return;
        }
        if !self.vehicle.is_engaged() {
            out.announce(
                Severity::Notice,
                format!(
                    "the vehicle left rangedock's hold at the docking point after {held_s:.1} s \
                     (mode {}, {}): it is the pilot's",
                    self.vehicle.mode_name(),
                    if self.vehicle.armed {
                        "armed"
                    } else {
                        "disarmed"
                    }
                ),
            );
            self.end(ExitReason::Finished, out);
            return;
        }
        let position = self.fresh_position(ages);
        let Some(position) = position else {
            self.zero_setpoint(out);
            return;
        };
        if let Some(range) = self.fresh_range(range, ages) {
            let Some(output) = self.step_docking_law(range, position, out) else {
                return;
            };
            hold.target_m = docking_point(position, &output);
            self.state = State::Docked(hold);
        }
        let towards = self.dimension.project(hold.target_m - position) * POSITION_HOLD_GAIN;
        let command = self.shape_setpoint(towards, position);
        self.setpoint(command, self.hold_yaw_rad, out);
    }
}

impl MissionControl {
    /// The vehicle's position, if it is no older than `position_timeout_s`.
    pub(super) fn fresh_position(&self, ages: Ages) -> Option<Ned> {
        let fresh = ages
            .position_s
            .is_some_and(|a| a < self.settings.position_timeout_s);
        self.vehicle.position_m.filter(|_| fresh)
    }

    /// This period's range, if it is no older than `uwb_timeout_s`.
    pub(super) fn fresh_range(
        &self,
        range: Option<RangeReading>,
        ages: Ages,
    ) -> Option<RangeReading> {
        range.filter(|_| {
            ages.range_s
                .is_some_and(|a| a < self.settings.uwb_timeout_s)
        })
    }
}

/// The docking point a step estimated, in the local frame: q̂_k = p_k − (p* + x*), so it is at
/// −q̂_k from the vehicle.
fn docking_point(position: Ned, output: &StepOutput) -> Ned {
    position - output.q_hat_m
}
