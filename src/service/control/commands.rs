//! What the controller asks of the autopilot: one command at a time, each waiting for its
//! COMMAND_ACK with retry and back-off and re-sent when an accepted command's effect does not
//! show in the telemetry; and the telemetry streams it needs, requested until they arrive.

use super::*;

/// A COMMAND_ACK is expected within this long of the first send (s); doubled per retry up to
/// [`ACK_TIMEOUT_MAX_S`]. Autopilots ack in milliseconds; a lossy radio may drop either way.
pub(super) const ACK_TIMEOUT_S: f64 = 1.0;

pub(super) const ACK_TIMEOUT_MAX_S: f64 = 4.0;

/// After an ACCEPTED ack, the vehicle's telemetry must show the change within this long (s),
/// or the command is sent again.
pub(super) const CONFIRM_TIMEOUT_S: f64 = 3.0;

/// … except NAV_TAKEOFF, whose effect shows only once the autopilot's own take-off detection
/// has run: ArduCopter stays landed while its motors spool up (`MOT_SPOOL_TIME`, 0.5 s) and
/// its throttle slews up (`TKOFF_SLEW_TIME`, 2 s; ArduCopter/takeoff.cpp `_AutoTakeoff::run`),
/// and reported landed_state TAKEOFF exactly 3.0 s after its ACK in six of six field take-offs;
/// PX4 spools up for `COM_SPOOLUP_TIME` (1 s) and ramps the take-off over `MPC_TKO_RAMP_T`
/// (3 s; mc_pos_control Takeoff.cpp). 10 s is 2.5x the longer of the two; while the vehicle
/// shows progress (the take-off landed state, a climb) nothing is re-sent at all.
pub(super) const TAKEOFF_CONFIRM_TIMEOUT_S: f64 = 10.0;

/// IN_PROGRESS: wait this long for the final ack before sending again (s).
pub(super) const IN_PROGRESS_TIMEOUT_S: f64 = 10.0;

/// A refused command is retried after this back-off (s), doubled per attempt up to the max.
pub(super) const REFUSED_BACKOFF_S: f64 = 1.0;

pub(super) const REFUSED_BACKOFF_MAX_S: f64 = 8.0;

/// MAVLink message ids the controller asks for.
pub(super) const LOCAL_POSITION_NED_ID: u32 = 32;

pub(super) const ATTITUDE_ID: u32 = 30;

pub(super) const EXTENDED_SYS_STATE_ID: u32 = 245;

/// EXTENDED_SYS_STATE (the landing detector) is asked for at this rate when it is missing …
pub(super) const LANDED_STATE_RATE_HZ: f64 = 2.0;

/// … at most this many times; an autopilot that never sends it is judged by altitude alone.
pub(super) const LANDED_STATE_REQUESTS_MAX: u32 = 5;

/// Stream requests are repeated this often while the position is not arriving (s).
pub(super) const STREAM_REQUEST_EVERY_S: f64 = 2.0;

/// A command in flight: sent, waiting for its COMMAND_ACK, then for telemetry to show it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Pending {
    pub(super) command: VehicleCommand,
    pub(super) sent_at_s: f64,
    pub(super) attempts: u32,
    pub(super) ack: Option<(AckResult, f64)>,
}

/// Sends one command at a time, waits on its ACK with retry and back-off, and re-sends an
/// accepted command whose effect the telemetry does not show.
#[derive(Debug, Clone, Default)]
pub(super) struct CommandTracker {
    pub(super) pending: Option<Pending>,
}

pub(super) fn doubled(base: f64, attempts: u32, max: f64) -> f64 {
    (base * f64::from(1u32 << attempts.saturating_sub(1).min(8))).min(max)
}

impl CommandTracker {
    /// Wants `command` to take effect (the caller checks the telemetry and stops calling once it
    /// shows). Returns the command when it is to be sent now, with a log line when it is a
    /// retry.
    pub(super) fn drive(
        &mut self,
        now_s: f64,
        command: VehicleCommand,
    ) -> Option<(VehicleCommand, Option<LogLine>)> {
        let Some(p) = self.pending.filter(|p| p.command == command) else {
            self.pending = Some(Pending {
                command,
                sent_at_s: now_s,
                attempts: 1,
                ack: None,
            });
            return Some((command, None));
        };
        let retry_why = match p.ack {
            None => (now_s - p.sent_at_s >= doubled(ACK_TIMEOUT_S, p.attempts, ACK_TIMEOUT_MAX_S))
                .then(|| format!("no COMMAND_ACK after {:.1} s", now_s - p.sent_at_s)),
            Some((AckResult::Accepted, at)) => {
                let confirm_s = match command {
                    VehicleCommand::Takeoff { .. } => TAKEOFF_CONFIRM_TIMEOUT_S,
                    _ => CONFIRM_TIMEOUT_S,
                };
                (now_s - at >= confirm_s).then(|| {
                    format!(
                        "accepted, but the vehicle's telemetry does not show it after {confirm_s} s"
                    )
                })
            }
            Some((AckResult::InProgress, at)) => (now_s - at >= IN_PROGRESS_TIMEOUT_S)
                .then(|| format!("still in progress after {IN_PROGRESS_TIMEOUT_S} s")),
            Some((refused, at)) => (now_s - at
                >= doubled(REFUSED_BACKOFF_S, p.attempts, REFUSED_BACKOFF_MAX_S))
            .then(|| format!("refused ({})", refused.name())),
        }?;
        let attempts = p.attempts.saturating_add(1);
        self.pending = Some(Pending {
            command,
            sent_at_s: now_s,
            attempts,
            ack: None,
        });
        Some((
            command,
            Some(LogLine {
                level: Severity::Warning,
                text: format!(
                    "{}: {retry_why}; sending again (attempt {attempts})",
                    command.name()
                ),
            }),
        ))
    }

    /// Takes a COMMAND_ACK; returns a log line for the operator.
    pub(super) fn on_ack(
        &mut self,
        at_s: f64,
        command_id: u16,
        result: AckResult,
    ) -> Option<LogLine> {
        match &mut self.pending {
            Some(p) if p.command.mav_cmd() == command_id => {
                p.ack = Some((result, at_s));
                Some(match result {
                    AckResult::Accepted => LogLine {
                        level: Severity::Info,
                        text: format!("{} accepted", p.command.name()),
                    },
                    AckResult::InProgress => LogLine {
                        level: Severity::Info,
                        text: format!("{} in progress", p.command.name()),
                    },
                    refused => LogLine {
                        level: Severity::Warning,
                        text: format!(
                            "{} refused by the vehicle: {} (attempt {})",
                            p.command.name(),
                            refused.name(),
                            p.attempts
                        ),
                    },
                })
            }
            _ if result != AckResult::Accepted => Some(LogLine {
                level: Severity::Warning,
                text: format!(
                    "command {command_id} refused by the vehicle: {}",
                    result.name()
                ),
            }),
            _ => None,
        }
    }

    /// Whether [`Self::drive`] would send `command` now (without changing anything).
    pub(super) fn would_send(&self, now_s: f64, command: VehicleCommand) -> bool {
        self.clone().drive(now_s, command).is_some()
    }

    pub(super) fn clear(&mut self) {
        self.pending = None;
    }
}

impl MissionControl {
    pub(super) fn send_command(&mut self, command: VehicleCommand, out: &mut Out) {
        let (Some(target_system), Some(kind)) = (self.vehicle.system_id, self.vehicle.kind) else {
            return;
        };
        out.sends.push(Outgoing::Command {
            target_system,
            kind,
            command,
        });
    }

    /// Sends `command` through the tracker (first time, or a due retry).
    pub(super) fn drive_command(&mut self, now: f64, command: VehicleCommand, out: &mut Out) {
        if let Some((command, retry)) = self.commands.drive(now, command) {
            if let Some(line) = retry {
                out.logs.push(line);
            }
            self.send_command(command, out);
        }
    }

    pub(super) fn request_streams(&mut self, now: f64, out: &mut Out) {
        if self.vehicle.kind.is_none() {
            return;
        }
        let (planned, line) = self.stream_plan.poll(now);
        out.logs.extend(line);
        if let Some(command) = planned {
            self.send_command(command, out);
        }
        let due = self
            .last_stream_request_s
            .is_none_or(|t| now - t > STREAM_REQUEST_EVERY_S);
        if !due {
            return;
        }
        let position_fresh = self.vehicle.position_at_s.is_some_and(|t| now - t < 1.0);
        let landed_missing = self.vehicle.landed_state(now).is_none()
            && self.landed_state_requests < LANDED_STATE_REQUESTS_MAX;
        let mut wanted = Vec::new();
        if !position_fresh {
            // LOCAL_POSITION_NED at 30 Hz, ATTITUDE at 10 Hz; fire and forget, repeated.
            wanted.extend([(LOCAL_POSITION_NED_ID, 30.0), (ATTITUDE_ID, 10.0)]);
        }
        if landed_missing {
            self.landed_state_requests += 1;
            if self.landed_state_requests == LANDED_STATE_REQUESTS_MAX {
                out.log(
                    Severity::Info,
                    "the vehicle sends no EXTENDED_SYS_STATE: airborne is judged by altitude alone",
                );
            }
            wanted.push((EXTENDED_SYS_STATE_ID, LANDED_STATE_RATE_HZ));
        }
        if wanted.is_empty() {
            return;
        }
        for (message_id, rate_hz) in wanted {
            self.send_command(
                VehicleCommand::MessageInterval {
                    message_id,
                    rate_hz,
                },
                out,
            );
        }
        self.last_stream_request_s = Some(now);
    }
}
