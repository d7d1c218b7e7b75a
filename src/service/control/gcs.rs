//! The ground station's part: commands to component 191 (start, abort, pause/continue), the
//! parameter protocol on rangedock's parameters ([`crate::mission::params`]), and the live
//! telemetry a ground station plots. Only requests addressed to rangedock (its system id and
//! component 191; parameter requests also to every component, 0, as ground stations send the
//! list request) from a permitted sender are obeyed; every command is answered with a
//! COMMAND_ACK, a refusal also with a STATUSTEXT saying why.

use super::*;
use crate::mission::params::{self, ParamSource};
use crate::vocabulary::vehicle::{GcsRequest, RANGEDOCK_COMPONENT_ID};

/// MAV_CMD_USER_1: start docking (`engage = "gcs"`).
pub const CMD_START: u16 = 31010;
/// MAV_CMD_USER_2: abort (→ `on_abort`), in every engage mode.
pub const CMD_ABORT: u16 = 31011;
/// MAV_CMD_USER_3: param1 0 pauses, 1 continues (MAV_CMD_DO_PAUSE_CONTINUE's convention).
pub const CMD_PAUSE: u16 = 31012;

/// The phase numbers the telemetry sends as `RD_PHASE` (README "Ground station").
pub fn phase_number(phase: Phase) -> f32 {
    match phase {
        Phase::WaitVehicle => 0.0,
        Phase::WaitRanges => 1.0,
        Phase::Ready => 2.0,
        Phase::Engaging => 3.0,
        Phase::Docking => 4.0,
        Phase::Paused => 5.0,
        Phase::Docked => 6.0,
        Phase::Finishing => 7.0,
        Phase::Landing => 8.0,
    }
}

/// The parameters, validated against the mission as the loader reads it.
pub(super) struct Params {
    pub(super) source: ParamSource,
    /// The mission with every accepted value: what the parameters read.
    pub(super) mission: Mission,
    /// Values set this run, as override lines (newest per key).
    pub(super) changes: Vec<String>,
}

/// What the telemetry shows between the steps that produce it.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Telemetry {
    /// When the next telemetry is due (s).
    pub(super) next_due_s: Option<f64>,
    pub(super) distance_m: Option<f64>,
    pub(super) xi_m: Option<f64>,
    pub(super) std_m: Option<f64>,
}

/// A request addressed to rangedock, and by whom.
struct Request<'a> {
    from: (u8, u8),
    request: &'a GcsRequest,
}

impl MissionControl {
    /// Ground-station traffic: obeyed when addressed to rangedock by a permitted sender.
    pub(super) fn on_gcs(&mut self, timed: &TimedEvent, out: &mut Out) {
        let VehicleEvent::Gcs {
            system_id,
            target_system,
            target_component,
            request,
        } = &timed.event
        else {
            return;
        };
        let is_command = matches!(request, GcsRequest::Command { .. });
        let ours = *target_system == self.settings.system_id.get() || *target_system == 0;
        let component =
            *target_component == RANGEDOCK_COMPONENT_ID || (!is_command && *target_component == 0);
        if !ours || !component {
            return;
        }
        if let Some(allowed) = &self.settings.gcs_system_ids
            && !allowed.contains(system_id)
        {
            self.note_unpermitted(*system_id, out);
            return;
        }
        let request = Request {
            from: (*system_id, timed.component_id),
            request,
        };
        match request.request {
            GcsRequest::Command { command, param1 } => {
                self.on_gcs_command(timed.at_s, request.from, *command, *param1, out);
            }
            GcsRequest::ParamList => self.send_param_list(out),
            GcsRequest::ParamRead { name, index } => self.send_param_read(name, *index, out),
            GcsRequest::ParamSet { name, value } => self.set_param(name, *value, out),
        }
    }

    fn note_unpermitted(&mut self, system_id: u8, out: &mut Out) {
        if self.unpermitted_logged.contains(&system_id)
            || self.unpermitted_logged.len() >= vehicle::FOREIGN_SOURCES_LOGGED
        {
            return;
        }
        self.unpermitted_logged.push(system_id);
        out.log(
            Severity::Warning,
            format!(
                "ignoring a ground-station request from system {system_id}: not in \
                 service.gcs_system_ids"
            ),
        );
    }

    fn on_gcs_command(&mut self, now: f64, to: (u8, u8), command: u16, param1: f32, out: &mut Out) {
        let (result, level, text) = match command {
            CMD_START => self.gcs_start(now),
            CMD_ABORT => self.gcs_abort(),
            CMD_PAUSE => self.gcs_pause(param1),
            _ => (
                AckResult::Unsupported,
                Severity::Warning,
                format!("command {command} is not one rangedock takes (31010-31012)"),
            ),
        };
        out.sends.push(Outgoing::CommandAck {
            target_system: to.0,
            target_component: to.1,
            command,
            result,
        });
        out.announce(level, text);
        if command == CMD_ABORT && result == AckResult::Accepted {
            self.abort_now(now, out);
        }
    }

    /// MAV_CMD_USER_1: with `engage = "gcs"`, in ready, armed and airborne by the landing
    /// detector, rangedock switches the vehicle to OFFBOARD/GUIDED and docks.
    fn gcs_start(&mut self, now: f64) -> (AckResult, Severity, String) {
        let refuse =
            |result, text: String| (result, Severity::Warning, format!("start refused: {text}"));
        if self.settings.engage != Engage::Gcs {
            let engage = match self.settings.engage {
                Engage::Pilot => "pilot",
                _ => "auto",
            };
            return refuse(
                AckResult::Denied,
                format!("engage is \"{engage}\", not \"gcs\""),
            );
        }
        match self.state {
            State::Ready(_) => {}
            State::WaitVehicle | State::WaitRanges => {
                return refuse(
                    AckResult::TemporarilyRejected,
                    format!("not ready ({})", self.phase().name()),
                );
            }
            _ => {
                return refuse(
                    AckResult::Denied,
                    format!("already started ({})", self.phase().name()),
                );
            }
        }
        if !self.vehicle.armed {
            return refuse(
                AckResult::TemporarilyRejected,
                "the vehicle is not armed".into(),
            );
        }
        if !self.is_airborne(now) {
            let why = self
                .airborne_pending(now)
                .map_or_else(|| "not airborne".to_owned(), |(_, text)| text);
            return refuse(AckResult::TemporarilyRejected, why);
        }
        self.gcs_start_requested = true;
        (
            AckResult::Accepted,
            Severity::Notice,
            "start from the ground station: taking the vehicle".to_owned(),
        )
    }

    /// MAV_CMD_USER_2: always accepted; what it ends is done by [`Self::abort_now`].
    fn gcs_abort(&self) -> (AckResult, Severity, String) {
        let text = if self.vehicle.is_engaged() && self.flies_the_vehicle() {
            format!(
                "abort from the ground station: on_abort = {}",
                end_action_name(self.settings.on_abort)
            )
        } else {
            "abort from the ground station: the mission ends, the vehicle is not commanded"
                .to_owned()
        };
        (AckResult::Accepted, Severity::Warning, text)
    }

    /// Whether rangedock has taken the vehicle (engaging, flying, holding it docked).
    fn flies_the_vehicle(&self) -> bool {
        matches!(
            self.state,
            State::Engaging(_)
                | State::Docking(_)
                | State::Paused(_)
                | State::InFormation(_)
                | State::Docked(_)
        ) || self.gcs_start_requested
    }

    /// Ends the mission this period: a vehicle rangedock flies gets `on_abort` (sent in this
    /// same period), any other is left alone.
    fn abort_now(&mut self, now: f64, out: &mut Out) {
        let reason = ExitReason::Aborted(AbortReason::Operator);
        match self.state {
            State::Finishing(_) => {}
            _ if self.vehicle.is_engaged() && self.flies_the_vehicle() => {
                self.zero_setpoint(out);
                self.finish(now, reason, out);
            }
            _ => self.end(reason, out),
        }
    }

    /// MAV_CMD_USER_3: param1 0 pauses docking (zero velocity, the vehicle stays in
    /// OFFBOARD/GUIDED, the law is not stepped), 1 continues.
    fn gcs_pause(&mut self, param1: f32) -> (AckResult, Severity, String) {
        let pause = param1 == 0.0;
        let State::Docking(mut flight) = self.state else {
            return (
                AckResult::TemporarilyRejected,
                Severity::Warning,
                format!(
                    "{} refused: not docking ({})",
                    if pause { "pause" } else { "continue" },
                    self.phase().name()
                ),
            );
        };
        flight.operator_paused = pause;
        self.state = State::Docking(flight);
        let text = if pause {
            "paused from the ground station: holding still"
        } else {
            "continued from the ground station"
        };
        (AckResult::Accepted, Severity::Notice, text.to_owned())
    }

    fn param_value(&self, index: usize, out: &mut Out) {
        let Some(p) = &self.params else { return };
        let list = params::applicable(&p.mission);
        let Some(param) = list.get(index) else { return };
        out.sends.push(Outgoing::ParamValue {
            name: param.name.to_owned(),
            value: param.value(&p.mission).unwrap_or(f32::NAN),
            index: u16::try_from(index).unwrap_or(u16::MAX),
            count: u16::try_from(list.len()).unwrap_or(u16::MAX),
        });
    }

    fn send_param_list(&mut self, out: &mut Out) {
        let count = self
            .params
            .as_ref()
            .map_or(0, |p| params::applicable(&p.mission).len());
        for index in 0..count {
            self.param_value(index, out);
        }
    }

    /// The index of `name` among the mission's parameters.
    fn param_index(&self, name: &str) -> Option<usize> {
        let p = self.params.as_ref()?;
        params::applicable(&p.mission)
            .iter()
            .position(|param| param.name == name)
    }

    /// PARAM_REQUEST_READ: by index unless it is -1 (the protocol's rule); an unknown one is
    /// not answered (the ground station times out) but logged.
    fn send_param_read(&mut self, name: &str, index: i16, out: &mut Out) {
        let found = match usize::try_from(index) {
            Ok(i) => Some(i),
            Err(_) => self.param_index(name),
        };
        match found {
            Some(i) => self.param_value(i, out),
            None => out.log(
                Severity::Warning,
                format!("parameter read of unknown {name:?} (index {index})"),
            ),
        }
    }

    /// PARAM_SET: validated by the mission loader with the value as an override; accepted
    /// values persist in the overlay and apply now before the vehicle is taken, else at the
    /// next start. A refused one is answered with the unchanged value and the rule.
    fn set_param(&mut self, name: &str, value: f32, out: &mut Out) {
        let Some(index) = self.param_index(name) else {
            out.announce(
                Severity::Warning,
                format!("no parameter {name} (set refused)"),
            );
            return;
        };
        let Some(p) = &self.params else { return };
        let Some(param) = params::named(name) else {
            return;
        };
        let refused = |out: &mut Out, why: String| {
            out.announce(
                Severity::Warning,
                format!("{name} = {value} refused: {why}"),
            );
        };
        let Some(line) = param.override_for(value) else {
            let rule = param
                .choices()
                .unwrap_or_else(|| "must be a whole number".to_owned());
            refused(out, rule);
            self.param_value(index, out);
            return;
        };
        match p.source.validate(&p.changes, &line) {
            Err(e) => {
                refused(out, e.to_string());
                self.param_value(index, out);
            }
            Ok(mission) => {
                self.accept_param(name, value, line, mission, out);
                self.param_value(index, out);
            }
        }
    }

    fn accept_param(
        &mut self,
        name: &str,
        value: f32,
        line: String,
        mission: Mission,
        out: &mut Out,
    ) {
        let phase = self.phase().name();
        let Some(p) = &mut self.params else { return };
        p.changes = params::replacing(&p.changes, &line);
        out.overlay = Some(p.source.overlay_text(&p.changes));
        p.mission = mission.clone();
        let before_flight = matches!(
            self.state,
            State::WaitVehicle | State::WaitRanges | State::Ready(_)
        ) && !self.gcs_start_requested;
        if before_flight && let Law::Docking(_) = self.law {
            self.settings = mission.service.clone();
            self.dimension = mission.docking.dimension;
            self.max_speed_m_s = mission.docking.gains.max_speed_m_s;
            self.law = Law::Docking(Docking::new(mission.docking, mission.estimator));
            out.announce(Severity::Info, format!("{name} = {value}: applies now"));
        } else {
            out.announce(
                Severity::Notice,
                format!("{name} = {value} saved: applies at the next start ({phase} now)"),
            );
        }
    }

    /// This period's telemetry, when it is due: the latest range, the estimated distance to
    /// the docking point (‖q̂‖), ξ, the estimator's std (−1 while it reports none) and the phase.
    pub(super) fn telemetry(&mut self, now: f64, range: Option<RangeReading>, out: &mut Out) {
        let t = &mut self.telemetry_state;
        if let Some(q) = out.record.q_hat_m {
            t.distance_m = Some(ned(q).norm());
        }
        t.xi_m = out.record.xi_m.or(t.xi_m);
        t.std_m = out.record.landmark_std_m.or(t.std_m);
        let hz = self.settings.telemetry_hz;
        // Due on a fixed schedule, not a period after the last send: a tick that comes a
        // little early would otherwise skip a whole period and the rate would sag.
        if hz <= 0.0 || t.next_due_s.is_some_and(|due| now < due - 1e-6) {
            return;
        }
        let period = 1.0 / hz;
        t.next_due_s = Some(match t.next_due_s {
            Some(due) if now - due < period => due + period,
            _ => now + period,
        });
        let or_nan = |v: Option<f64>| v.map_or(f32::NAN, |v| v as f32);
        out.telemetry = vec![
            ("RD_RANGE", or_nan(range.map(|r| r.range_m))),
            ("RD_DIST", or_nan(t.distance_m)),
            ("RD_XI", or_nan(t.xi_m)),
            ("RD_STD", t.std_m.map_or(-1.0, |v| v as f32)),
            ("RD_PHASE", phase_number(self.state.phase())),
        ];
    }

    /// Gives the controller its parameters: `mission` as loaded from `source`.
    pub fn with_parameters(mut self, source: ParamSource, mission: &Mission) -> Self {
        self.params = Some(Params {
            source,
            mission: mission.clone(),
            changes: Vec::new(),
        });
        self
    }
}

fn end_action_name(action: EndAction) -> &'static str {
    match action {
        EndAction::Hold => "hold",
        EndAction::Land => "land",
        EndAction::ReturnToLaunch => "rtl",
    }
}
