//! When the controller takes the vehicle: only armed, in OFFBOARD/GUIDED, airborne by the
//! autopilot's own landing detector and settled; with `engage = "auto"` it also sets the mode,
//! arms and takes off in each stack's documented sequence, never re-sending a take-off the
//! vehicle is already flying.

use super::setpoint::{ALTITUDE_HOLD_GAIN, ALTITUDE_HOLD_SHARE_OF_U};
use super::*;

pub(super) const HOME_POSITION_ID: u32 = 242;

/// Climbing or sinking faster than this (m/s) is not yet "airborne and settled": a velocity
/// target sent to ArduCopter during its take-off climb replaces the take-off.
pub(super) const SETTLED_VERTICAL_SPEED_M_S: f64 = 0.3;

/// engage = "auto": the vehicle may answer NAV_TAKEOFF this many times (accepted without
/// climbing, or refused) before the engage aborts. A re-send after an ACK that never came is
/// not an attempt: on a lossy link the command or its ACK was lost, and the vehicle did
/// nothing; the engage timeout bounds how long that goes on.
pub(super) const TAKEOFF_ATTEMPTS_MAX: u32 = 3;

/// ArduPilot accepts NAV_TAKEOFF only from the ground: below this altitude (m) it is "on the
/// ground" for the engage sequence.
pub(super) const ON_GROUND_ALTITUDE_M: f64 = 0.3;

/// Airborne for engaging when above this fraction of the take-off altitude.
pub(super) const AIRBORNE_FRACTION: f64 = 0.8;

/// The condition of "airborne and settled" a pilot engage still waits on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub(super) enum AirbornePending {
    /// On the ground by the landing detector (or below the engage altitude without one).
    TakeOff,
    /// Airborne, still climbing or sinking.
    Settle,
    /// Airborne and settled, for less than `airborne_hold_s`.
    Hold,
}

impl MissionControl {
    /// Before docking PX4 needs a setpoint stream (OFFBOARD is refused without one): zero, or,
    /// once under OFFBOARD in the air below the take-off altitude, a climb to it with the
    /// altitude hold's gain and bound (a take-off PX4 cut short is finished here).
    pub(super) fn px4_engage_setpoint(&self, out: &mut Out) {
        let v = &self.vehicle;
        let climbing_under_offboard = v.is_engaged()
            && v.altitude_m() >= ON_GROUND_ALTITUDE_M
            && self.settings.engage == Engage::Auto;
        if !climbing_under_offboard {
            self.zero_setpoint(out);
            return;
        }
        let limit = ALTITUDE_HOLD_SHARE_OF_U * self.max_speed_m_s;
        let down = (ALTITUDE_HOLD_GAIN * (v.altitude_m() - self.settings.takeoff_alt_m))
            .clamp(-limit, limit);
        let yaw = v.yaw_rad.unwrap_or(self.hold_yaw_rad);
        self.setpoint(Ned::new(0.0, 0.0, down), yaw, out);
    }

    /// Airborne and settled: the autopilot's landing detector says IN_AIR (or, where it sends
    /// none, the altitude is above `min_engage_altitude_m`), and the vehicle has stopped
    /// climbing, for `airborne_hold_s`. Until then nothing is sent that could change a guided
    /// sub-mode (ArduCopter replaces its take-off with the first velocity target).
    pub(super) fn update_airborne(&mut self, now: f64) {
        let v = &self.vehicle;
        let up = match v.landed_state(now) {
            Some(state) => state == LandedState::InAir,
            None => v.altitude_m() >= self.settings.min_engage_altitude_m,
        };
        let settled = v.down_speed_m_s.abs() < SETTLED_VERTICAL_SPEED_M_S;
        if up && settled && v.armed {
            self.airborne_since_s.get_or_insert(now);
        } else {
            self.airborne_since_s = None;
        }
    }

    pub(super) fn is_airborne(&self, now: f64) -> bool {
        self.airborne_since_s
            .is_some_and(|t| now - t >= self.settings.airborne_hold_s)
    }

    /// Which condition of [`Self::is_airborne`] is still pending, in the operator's words.
    pub(super) fn airborne_pending(&self, now: f64) -> Option<(AirbornePending, String)> {
        let v = &self.vehicle;
        let mode = v.mode_name();
        let on_ground = match v.landed_state(now) {
            Some(LandedState::InAir) => None,
            Some(state) => Some(format!("landed state {state:?}")),
            None if v.altitude_m() < self.settings.min_engage_altitude_m => Some(format!(
                "altitude {:.2} m, below min_engage_altitude_m {:.2} m (no landed state)",
                v.altitude_m(),
                self.settings.min_engage_altitude_m
            )),
            None => None,
        };
        if let Some(why) = on_ground {
            return Some((
                AirbornePending::TakeOff,
                format!("armed in {mode} but not airborne yet ({why}): waiting for take-off"),
            ));
        }
        let vz = v.down_speed_m_s;
        if vz.abs() >= SETTLED_VERTICAL_SPEED_M_S {
            let moving = if vz < 0.0 { "climbing" } else { "sinking" };
            return Some((
                AirbornePending::Settle,
                format!(
                    "armed in {mode} and airborne, waiting for the climb to settle: {moving} at \
                     {:.1} m/s (vz {vz:+.1} m/s down, settled below {SETTLED_VERTICAL_SPEED_M_S})",
                    vz.abs()
                ),
            ));
        }
        let held_s = self.airborne_since_s.map_or(0.0, |t| now - t);
        (held_s < self.settings.airborne_hold_s).then(|| {
            (
                AirbornePending::Hold,
                format!(
                    "armed in {mode}, airborne and settled: docking after {:.1} s more",
                    self.settings.airborne_hold_s - held_s
                ),
            )
        })
    }

    pub(super) fn is_airborne_enough(&self, now: f64) -> bool {
        self.is_airborne(now)
            && match self.settings.engage {
                Engage::Pilot | Engage::Gcs => true,
                Engage::Auto => {
                    self.vehicle.altitude_m() > AIRBORNE_FRACTION * self.settings.takeoff_alt_m
                }
            }
    }

    pub(super) fn engage(&mut self, now: f64, out: &mut Out) {
        // PX4 accepts OFFBOARD only after setpoints have streamed; stream zero velocity.
        // Not to ArduPilot: a velocity target in GUIDED would cut its take-off short.
        if self.vehicle.kind == Some(AutopilotKind::Px4) {
            self.px4_engage_setpoint(out);
        }
        let may_take = self.settings.engage != Engage::Gcs || self.gcs_start_requested;
        if may_take && self.vehicle.is_engaged() && self.is_airborne_enough(now) {
            self.commands.clear();
            self.hold_yaw_rad = self.vehicle.yaw_rad.unwrap_or(0.0);
            let flight = Flight::engaged(self.vehicle.position_m, now);
            self.enter(State::Docking(flight), out);
            return;
        }
        let engaging = match self.state {
            State::Engaging(engaging) => engaging,
            State::Ready(_) if self.settings.engage == Engage::Gcs => {
                self.engage_on_start(now, out);
                return;
            }
            State::Ready(mut ready) if self.settings.engage != Engage::Auto => {
                if self.vehicle.is_engaged()
                    && let Some((pending, text)) = self.airborne_pending(now)
                    && ready.first_time(pending)
                {
                    out.announce(Severity::Info, text);
                }
                self.state = State::Ready(ready);
                return;
            }
            _ => Engaging {
                started_s: now,
                seen_armed: false,
                takeoff_attempts: 0,
            },
        };
        self.enter(State::Engaging(engaging), out);
        self.engage_auto(now, engaging, out);
    }

    /// `engage = "gcs"`, ready: until the ground station's start, say once that rangedock
    /// waits for it; after it, switch to OFFBOARD/GUIDED (the vehicle is armed and airborne:
    /// the start was refused otherwise), unless the vehicle landed or disarmed meanwhile.
    fn engage_on_start(&mut self, now: f64, out: &mut Out) {
        if !self.gcs_start_requested {
            if !self.gcs_ready_told {
                self.gcs_ready_told = true;
                out.announce(
                    Severity::Info,
                    "ready: waiting for the ground station's start (MAV_CMD_USER_1)".to_owned(),
                );
            }
            return;
        }
        if !self.vehicle.armed || !self.is_airborne(now) {
            self.gcs_start_requested = false;
            self.commands.clear();
            out.announce(
                Severity::Warning,
                "start cancelled: the vehicle is no longer armed and airborne".to_owned(),
            );
            return;
        }
        if !self.vehicle.is_engaged() {
            let command = VehicleCommand::SetMode {
                mode: FlightMode::External,
                armed: true,
            };
            self.drive_command(now, command, out);
        }
    }

    /// `engage = "auto"`, not engaged yet: the deadline, a vehicle that disarmed itself, and the
    /// next command of the stack's sequence (take-offs counted).
    fn engage_auto(&mut self, now: f64, mut engaging: Engaging, out: &mut Out) {
        if now - engaging.started_s > self.settings.engage_timeout_s {
            let unanswered = match self.commands.pending {
                Some(p) if p.ack.is_none() => format!(
                    "; {} sent {} time(s) without a COMMAND_ACK",
                    p.command.name(),
                    p.attempts
                ),
                _ => String::new(),
            };
            out.announce(
                Severity::Error,
                format!(
                    "engage timed out after {:.0} s: mode {}, {}, altitude {:.2} m of {:.2} m{unanswered}",
                    self.settings.engage_timeout_s,
                    self.vehicle.mode_name(),
                    if self.vehicle.armed {
                        "armed"
                    } else {
                        "disarmed"
                    },
                    self.vehicle.altitude_m(),
                    self.settings.takeoff_alt_m
                ),
            );
            self.finish(now, ExitReason::Aborted(AbortReason::EngageTimeout), out);
            return;
        }
        if engaging.seen_armed && !self.vehicle.armed {
            // Re-arming a vehicle that disarmed itself would hide why it did (a failed
            // take-off, an auto-disarm on the ground, a pre-arm failure).
            out.announce(
                Severity::Error,
                format!(
                    "the vehicle disarmed itself while engaging (mode {}): not re-arming",
                    self.vehicle.mode_name()
                ),
            );
            self.finish(
                now,
                ExitReason::Aborted(AbortReason::DisarmedWhileEngaging),
                out,
            );
            return;
        }
        engaging.seen_armed |= self.vehicle.armed;
        self.state = State::Engaging(engaging);
        let Some(command) = self.next_engage_command(now) else {
            return;
        };
        let unanswered_resend = self
            .commands
            .pending
            .is_some_and(|p| p.command == command && p.ack.is_none());
        if matches!(command, VehicleCommand::Takeoff { .. })
            && self.commands.would_send(now, command)
            && !unanswered_resend
        {
            if engaging.takeoff_attempts >= TAKEOFF_ATTEMPTS_MAX {
                out.announce(
                    Severity::Error,
                    format!(
                        "take-off failed after {TAKEOFF_ATTEMPTS_MAX} answered attempts: altitude {:.2} m, mode {}",
                        self.vehicle.altitude_m(),
                        self.vehicle.mode_name()
                    ),
                );
                self.finish(now, ExitReason::Aborted(AbortReason::TakeoffFailed), out);
                return;
            }
            engaging.takeoff_attempts += 1;
            self.state = State::Engaging(engaging);
        }
        self.drive_command(now, command, out);
    }

    /// The autopilot shows a take-off in progress: its landing detector says TAKEOFF, or the
    /// vehicle climbs (also while the landed state lags behind).
    pub(super) fn is_taking_off(&self, now: f64) -> bool {
        self.vehicle.landed_state(now) == Some(LandedState::Takeoff)
            || -self.vehicle.down_speed_m_s > SETTLED_VERTICAL_SPEED_M_S
    }

    /// engage = "auto": the next command of each autopilot's documented sequence, or `None`
    /// while waiting (climbing).
    pub(super) fn next_engage_command(&self, now: f64) -> Option<VehicleCommand> {
        let kind = self.vehicle.kind?;
        let v = &self.vehicle;
        let on_ground = match v.landed_state(now) {
            Some(state) => state == LandedState::OnGround,
            None => v.altitude_m() < ON_GROUND_ALTITUDE_M,
        };
        let guided = VehicleCommand::SetMode {
            mode: FlightMode::External,
            armed: v.armed,
        };
        match kind {
            // ArduCopter: GUIDED, arm, NAV_TAKEOFF (param7 m above home), then fly.
            AutopilotKind::ArduPilot => {
                if v.mode != Some(FlightMode::External) {
                    Some(guided)
                } else if !v.armed {
                    Some(VehicleCommand::Arm)
                } else if on_ground && !self.is_taking_off(now) {
                    // Only from the ground: a second take-off while climbing is refused.
                    Some(VehicleCommand::Takeoff {
                        param7_m: self.settings.takeoff_alt_m,
                    })
                } else {
                    None
                }
            }
            // PX4: arm, NAV_TAKEOFF (param7 m AMSL = home + altitude), then OFFBOARD.
            AutopilotKind::Px4 => {
                let taking_off = v.mode == Some(FlightMode::Takeoff) || self.is_taking_off(now);
                let high_enough = v.altitude_m() > AIRBORNE_FRACTION * self.settings.takeoff_alt_m;
                if !v.armed {
                    Some(VehicleCommand::Arm)
                } else if self.is_airborne_enough(now) || (!on_ground && !taking_off) {
                    // Up and settled: OFFBOARD. Also when held in the air short of the
                    // altitude: PX4 answers a NAV_TAKEOFF that reaches it airborne (a re-send
                    // after a lost ACK) by switching to Hold where it is, and another would do
                    // the same; under OFFBOARD the engage setpoint climbs the rest.
                    let settling_up_there = high_enough && !self.is_airborne_enough(now);
                    (v.mode != Some(FlightMode::External) && !settling_up_there).then_some(guided)
                } else if taking_off {
                    // Climbing (AUTO.TAKEOFF, landed state TAKEOFF, or going up while the
                    // heartbeat that shows the mode is lost): never a second NAV_TAKEOFF.
                    None
                } else {
                    Some(match v.home_amsl_m {
                        Some(home) => VehicleCommand::Takeoff {
                            param7_m: home + self.settings.takeoff_alt_m,
                        },
                        None => VehicleCommand::RequestMessage {
                            message_id: HOME_POSITION_ID,
                        },
                    })
                }
            }
        }
    }
}
