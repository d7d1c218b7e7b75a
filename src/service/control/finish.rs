//! How a mission ends: the end action (`on_docked` / `on_abort`) handed to the autopilot and
//! confirmed by its telemetry, or a shutdown that hands a flown vehicle to its own hold.

use super::*;

/// The end action must be confirmed by telemetry within this long (s).
pub(super) const FINISH_TIMEOUT_S: f64 = 10.0;

/// The autopilot mode an end action hands the vehicle to.
pub(super) fn end_mode(action: EndAction) -> FlightMode {
    match action {
        EndAction::Hold => FlightMode::Hold,
        EndAction::Land => FlightMode::Land,
        EndAction::ReturnToLaunch => FlightMode::ReturnToLaunch,
    }
}

impl MissionControl {
    pub(super) fn shut_down(&mut self, out: &mut Out) {
        out.log(Severity::Info, "shutdown requested");
        // A zero setpoint, then hand the vehicle to its own hold if we were flying it.
        self.zero_setpoint(out);
        if self.vehicle.is_engaged() {
            self.send_command(
                VehicleCommand::SetMode {
                    mode: FlightMode::Hold,
                    armed: true,
                },
                out,
            );
        }
        out.exit = Some(ExitReason::Shutdown);
    }

    pub(super) fn finish(&mut self, now: f64, reason: ExitReason, out: &mut Out) {
        self.commands.clear();
        let finishing = Finishing {
            since_s: now,
            reason,
        };
        self.enter(State::Finishing(finishing), out);
    }

    /// `on_docked` for a mission that docked, `on_abort` for one that did not.
    fn end_action(&self, reason: ExitReason) -> EndAction {
        if reason == ExitReason::Finished {
            self.settings.on_docked
        } else {
            self.settings.on_abort
        }
    }

    pub(super) fn finishing(&mut self, now: f64, finishing: Finishing, out: &mut Out) {
        self.announce_end(now, out);
        let action = self.end_action(finishing.reason);
        // Done when the vehicle shows the mode; a disarmed vehicle needs no hand-over (a landed
        // vehicle disarms, which also completes a landing).
        let done = self.vehicle.mode == Some(end_mode(action)) || !self.vehicle.armed;
        let waited = now - finishing.since_s > FINISH_TIMEOUT_S;
        if done || waited {
            if waited && !done {
                out.log(
                    Severity::Warning,
                    format!(
                        "the end action was not confirmed by the vehicle within {FINISH_TIMEOUT_S} s (mode {})",
                        self.vehicle.mode_name()
                    ),
                );
            }
            self.end(finishing.reason, out);
            return;
        }
        let command = match action {
            EndAction::Land => VehicleCommand::Land,
            _ => VehicleCommand::SetMode {
                mode: end_mode(action),
                armed: self.vehicle.armed,
            },
        };
        self.drive_command(now, command, out);
    }

    /// The mission ends this period.
    pub(super) fn end(&mut self, reason: ExitReason, out: &mut Out) {
        out.log(Severity::Info, format!("mission ended: {reason}"));
        out.exit = Some(reason);
    }
}
