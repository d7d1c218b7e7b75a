//! What the controller knows about the vehicle, and whom it listens to: it takes vehicle state
//! and acks only from its own autopilot (system and component), pins that autopilot, keeps the
//! local frame continuous across estimator resets, and drops late positions.

use super::*;

/// A landed state older than this counts as missing (s).
pub(super) const LANDED_STATE_STALE_S: f64 = 3.0;

/// A LOCAL_POSITION_NED whose boot time is behind the last by less than this is late (or
/// replayed); by more, the autopilot has rebooted and its clock restarted.
pub(super) const REBOOT_TIME_STEP_MS: u32 = 10_000;

/// A position this far (m) from where the last one and the velocities put it is an estimator
/// reset: at 0.75 m/s and 3 m/s² a real vehicle strays a few cm between 30 Hz samples.
pub(super) const FRAME_RESET_M: f64 = 0.25;

/// Across a longer gap between positions (s) no jump is judged.
pub(super) const FRAME_RESET_MAX_GAP_S: f64 = 1.0;

/// How many foreign senders are named in the log; more are ignored silently.
pub(super) const FOREIGN_SOURCES_LOGGED: usize = 8;

/// MAV_CMD_SET_MESSAGE_INTERVAL, as its COMMAND_ACK names it.
pub(super) const SET_MESSAGE_INTERVAL_CMD: u16 = 511;

/// What the controller knows about the vehicle.
#[derive(Debug, Clone, Default)]
pub(super) struct Vehicle {
    pub(super) system_id: Option<u8>,
    pub(super) kind: Option<AutopilotKind>,
    pub(super) armed: bool,
    pub(super) mode: Option<FlightMode>,
    pub(super) custom_mode: u32,
    pub(super) heartbeat_at_s: Option<f64>,
    pub(super) position_m: Option<Ned>,
    pub(super) position_at_s: Option<f64>,
    pub(super) time_boot_ms: u32,
    pub(super) yaw_rad: Option<f64>,
    pub(super) home_amsl_m: Option<f64>,
    /// Down velocity (m/s) from LOCAL_POSITION_NED.
    pub(super) down_speed_m_s: f64,
    pub(super) landed: Option<LandedState>,
    pub(super) landed_at_s: Option<f64>,
}

impl Vehicle {
    pub(super) fn is_engaged(&self) -> bool {
        self.armed && self.mode == Some(FlightMode::External)
    }

    pub(super) fn altitude_m(&self) -> f64 {
        self.position_m.map_or(0.0, |p| -p.z)
    }

    /// The autopilot's landing detector, when it reports one recently.
    pub(super) fn landed_state(&self, now: f64) -> Option<LandedState> {
        self.landed
            .filter(|_| {
                self.landed_at_s
                    .is_some_and(|t| now - t < LANDED_STATE_STALE_S)
            })
            .filter(|s| *s != LandedState::Undefined)
    }

    pub(super) fn mode_name(&self) -> String {
        match self.kind {
            Some(kind) => mode_name(kind, self.custom_mode),
            None => "unknown".to_owned(),
        }
    }
}

impl MissionControl {
    /// Whether a sender may be our autopilot: its component is the configured one, its system
    /// the configured one (when the mission names it, or in a formation, where every vehicle's
    /// autopilot is heard and ours has our id) or else the one pinned at the first heartbeat.
    pub(super) fn may_be_our_autopilot(&self, system_id: u8, component_id: u8) -> bool {
        if component_id != self.settings.vehicle_component_id.get() {
            return false;
        }
        let named = match (&self.law, self.settings.vehicle_system_id) {
            (Law::Formation(_), _) => Some(self.settings.system_id.get()),
            (Law::Docking(_), named) => named.map(SystemId::get),
        };
        match (named, self.vehicle.system_id) {
            (Some(named), _) => system_id == named,
            (None, Some(pinned)) => system_id == pinned,
            (None, None) => true,
        }
    }

    /// Logs a sender that is not our autopilot, once per sender.
    pub(super) fn note_foreign(&mut self, system_id: u8, component_id: u8, out: &mut Out) {
        let source = (system_id, component_id);
        if self.foreign_sources.contains(&source)
            || self.foreign_sources.len() >= FOREIGN_SOURCES_LOGGED
        {
            return;
        }
        self.foreign_sources.push(source);
        let ours = match (self.settings.vehicle_system_id, self.vehicle.system_id) {
            (Some(id), _) => id.get().to_string(),
            (None, Some(id)) => id.to_string(),
            (None, None) => "not yet pinned".to_owned(),
        };
        out.log(
            Severity::Warning,
            format!(
                "ignoring vehicle state from system {system_id} component {component_id}: not \
                 the autopilot rangedock flies (system {ours} component {})",
                self.settings.vehicle_component_id.get()
            ),
        );
    }

    pub(super) fn on_event(&mut self, timed: &TimedEvent, out: &mut Out) {
        let at = timed.at_s;
        let (system_id, component_id) = (timed.event.system_id(), timed.component_id);
        if matches!(timed.event, VehicleEvent::Gcs { .. }) {
            return self.on_gcs(timed, out);
        }
        let from_others = matches!(
            timed.event,
            VehicleEvent::FormationState { .. } | VehicleEvent::FormationStateRefused { .. }
        );
        if !from_others && !self.may_be_our_autopilot(system_id, component_id) {
            // In a formation the other vehicles' autopilots are expected on the network.
            if !matches!(self.law, Law::Formation(_)) {
                self.note_foreign(system_id, component_id, out);
            }
            return;
        }
        let pinned = |sys: u8, vehicle: &Vehicle| vehicle.system_id == Some(sys);
        match &timed.event {
            VehicleEvent::Heartbeat { .. } => self.on_heartbeat(at, &timed.event, out),
            &VehicleEvent::Position {
                system_id,
                time_boot_ms,
                position_m,
                velocity_m_s,
            } if pinned(system_id, &self.vehicle) => {
                self.on_position(time_boot_ms, ned(position_m), ned(velocity_m_s), out);
                self.vehicle.down_speed_m_s = velocity_m_s[2];
                self.vehicle.position_at_s = Some(at);
            }
            &VehicleEvent::Landed { system_id, state } if pinned(system_id, &self.vehicle) => {
                if self.vehicle.landed != Some(state) {
                    out.log(Severity::Info, format!("vehicle landed state {state:?}"));
                }
                self.vehicle.landed = Some(state);
                self.vehicle.landed_at_s = Some(at);
            }
            &VehicleEvent::Yaw { system_id, yaw_rad } if pinned(system_id, &self.vehicle) => {
                self.vehicle.yaw_rad = Some(yaw_rad);
            }
            &VehicleEvent::Home {
                system_id,
                altitude_amsl_m,
            } if pinned(system_id, &self.vehicle) && altitude_amsl_m.is_finite() => {
                if self.vehicle.home_amsl_m.is_none() {
                    out.log(
                        Severity::Info,
                        format!("home altitude {altitude_amsl_m:.2} m AMSL"),
                    );
                }
                self.vehicle.home_amsl_m = Some(altitude_amsl_m);
            }
            &VehicleEvent::CommandAck {
                system_id,
                command,
                result,
            } if pinned(system_id, &self.vehicle) => self.on_ack(at, command, result, out),
            VehicleEvent::AutopilotParam {
                system_id,
                name,
                value,
            } if pinned(*system_id, &self.vehicle) => self.on_autopilot_param(name, *value, out),
            VehicleEvent::StatusText { system_id, text } if pinned(*system_id, &self.vehicle) => {
                out.log(Severity::Info, format!("vehicle says: {text}"));
            }
            VehicleEvent::FormationState { state, .. } => self.on_formation_state(at, state),
            VehicleEvent::FormationStateRefused { system_id, reason } => {
                self.on_refused_state(*system_id, reason, out);
            }
            _ => {}
        }
    }

    /// A heartbeat of our autopilot: who it is, its stack, armed state and mode.
    fn on_heartbeat(&mut self, at: f64, event: &VehicleEvent, out: &mut Out) {
        let &VehicleEvent::Heartbeat {
            system_id,
            kind,
            armed,
            custom_mode,
            mode,
        } = event
        else {
            return;
        };
        let kind = match self.settings.autopilot {
            AutopilotChoice::Detect => kind,
            AutopilotChoice::Px4 => AutopilotKind::Px4,
            AutopilotChoice::ArduPilot => AutopilotKind::ArduPilot,
        };
        if self.vehicle.kind.is_none() {
            out.log(
                Severity::Info,
                format!("vehicle {system_id} found: {kind:?}"),
            );
        }
        let changed = self.vehicle.custom_mode != custom_mode
            || self.vehicle.mode.is_none()
            || self.vehicle.armed != armed;
        self.vehicle.system_id = Some(system_id);
        self.vehicle.kind = Some(kind);
        self.vehicle.armed = armed;
        self.vehicle.mode = Some(mode);
        self.vehicle.custom_mode = custom_mode;
        self.vehicle.heartbeat_at_s = Some(at);
        if changed {
            out.log(
                Severity::Info,
                format!(
                    "vehicle mode {}, {}",
                    self.vehicle.mode_name(),
                    if armed { "armed" } else { "disarmed" }
                ),
            );
        }
    }

    /// A COMMAND_ACK: for the stream plan (SET_MESSAGE_INTERVAL) and the command in flight.
    fn on_ack(&mut self, at: f64, command: u16, result: AckResult, out: &mut Out) {
        if command == SET_MESSAGE_INTERVAL_CMD
            && let Some(line) = self.stream_plan.on_ack(result)
        {
            out.logs.push(line);
        }
        if let Some(line) = self.commands.on_ack(at, command, result) {
            out.logs.push(line);
        }
    }

    /// A formation payload that did not decode: counted, logged at 1, 2, 4, 8, … of them.
    fn on_refused_state(&mut self, system_id: u8, reason: &str, out: &mut Out) {
        if let Law::Formation(agent) = &mut self.law {
            agent.refused_states += 1;
            if agent.refused_states.is_power_of_two() {
                out.log(
                    Severity::Warning,
                    format!(
                        "formation state from system {system_id} refused: {reason} ({} so far)",
                        agent.refused_states
                    ),
                );
            }
        }
    }

    /// Takes one LOCAL_POSITION_NED: a late one (its boot time a little behind the last) is
    /// dropped; a jump its velocity cannot explain (an estimator reset moves the local frame's
    /// origin, not the vehicle) is taken out, so that the law and the gates go on in one
    /// continuous frame: docking is relative, only displacements matter.
    pub(super) fn on_position(
        &mut self,
        time_boot_ms: u32,
        reported: Ned,
        velocity: Ned,
        out: &mut Out,
    ) {
        let last_ms = self.vehicle.time_boot_ms;
        if self.vehicle.position_m.is_some()
            && time_boot_ms < last_ms
            && last_ms - time_boot_ms < REBOOT_TIME_STEP_MS
        {
            self.late_positions += 1;
            if self.late_positions.is_power_of_two() {
                out.log(
                    Severity::Warning,
                    format!(
                        "local position from {time_boot_ms} ms after one from {last_ms} ms: \
                         dropped ({} so far)",
                        self.late_positions
                    ),
                );
            }
            return;
        }
        let position = reported - self.frame_shift_m;
        if let Some(previous) = self.vehicle.position_m {
            let dt_s = f64::from(time_boot_ms.wrapping_sub(last_ms)) / 1000.0;
            if time_boot_ms >= last_ms && dt_s <= FRAME_RESET_MAX_GAP_S {
                // The velocity estimate is continuous across a reset, the position is not.
                let predicted = previous + velocity * dt_s;
                let jump = position - predicted;
                if jump.norm() > FRAME_RESET_M {
                    self.frame_shift_m += jump;
                    self.frame_resets += 1;
                    out.log(
                        Severity::Warning,
                        format!(
                            "local position jumped {:.2} m in {:.0} ms (estimator reset): \
                             taken out, the mission goes on in its own frame ({} so far)",
                            jump.norm(),
                            dt_s * 1000.0,
                            self.frame_resets
                        ),
                    );
                }
            }
        }
        self.vehicle.position_m = Some(reported - self.frame_shift_m);
        self.vehicle.time_boot_ms = time_boot_ms;
    }
}
