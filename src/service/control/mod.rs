//! The mission controller: every decision `rangedock run` makes, pure and step-driven.
//!
//! [`MissionControl::tick`] takes what happened since the last control period (the time, the
//! latest range, the vehicle's messages in arrival order, operator signals, the shell's
//! counters) and returns what to do: MAVLink setpoints and commands, log lines, the step record
//! and whether the mission ended. No clock, no I/O, no runtime: the async shell
//! ([`super::shell`]) moves bytes, this decides. The same controller runs in the service and in
//! `rangedock replay`, which feeds it the recorded inputs and checks every output bit for bit.
//!
//! Phases: wait for vehicle → wait for ranges → ready → [engage = "auto": engaging] → docking
//! ⇄ paused → docked → [`on_docked = "land"`: landing] → finishing → exit. The safety gate ([`crate::safety`]) runs every period
//! while docking.
//!
//! Two laws fly inside the same phases, failsafes and engage sequences: the docking law
//! ([`crate::docking`], [`MissionControl::new`]) and one formation agent
//! ([`super::formation_law`], [`MissionControl::formation`]). A formation agent also
//! broadcasts its state every step it flies, takes the in-neighbours' states from the vehicle
//! events, and does not end the mission when it is in formation: it keeps station (the
//! other agents need its broadcasts) until it is stopped; "docked" then means "in formation".

mod commands;
mod engage;
mod finish;
mod flight;
mod formation;
mod gcs;
mod landing;
mod setpoint;
mod state;
mod vehicle;

pub use gcs::{CMD_ABORT, CMD_PAUSE, CMD_START, phase_number};
pub use setpoint::{clamp_speed, horizontal_range};

use super::formation_law::{FormationLaw, wire_state};
use super::streams::StreamPlan;
use crate::docking::{Docking, StepInput, StepOutput};
use crate::formation::HoldReason;
use crate::formation::mission::FormationMission;
use crate::geometry::{Dimension, Ned};
use crate::mission::{AutopilotChoice, EndAction, Engage, Mission, ServiceSettings, SystemId};
use crate::safety::{self, Failsafe, GateInputs, GateLimits, Verdict};
pub use crate::vocabulary::period::{
    AbortReason, Counters, ExitReason, LogLine, PeerRange, Phase, RangeReading, StepRecord,
    TickInput, TimedEvent,
};
pub use crate::vocabulary::vehicle::{
    AckResult, AutopilotKind, FlightMode, LandedState, Outgoing, Severity, VehicleCommand,
    VehicleEvent, mode_name,
};
use commands::CommandTracker;
use engage::AirbornePending;
use flight::StuckRange;
use state::{DockedHold, Engaging, Finishing, Flight, Ready, State};
use vehicle::Vehicle;

/// How old this period's inputs are (s; `None`: never received).
#[derive(Debug, Clone, Copy)]
struct Ages {
    range_s: Option<f64>,
    position_s: Option<f64>,
    heartbeat_s: Option<f64>,
}

/// Counters are logged this often when they changed (s), and at exit.
const COUNTERS_LOG_EVERY_S: f64 = 30.0;

/// One period's decisions.
#[derive(Debug, Clone, PartialEq)]
pub struct TickOutput {
    pub sends: Vec<Outgoing>,
    pub logs: Vec<LogLine>,
    pub record: StepRecord,
    pub exit: Option<ExitReason>,
    /// NAMED_VALUE_FLOAT telemetry due this period (name, value); not part of the step
    /// record: replay checks what flew the vehicle, not what was plotted.
    pub telemetry: Vec<(&'static str, f32)>,
    /// The parameter overlay's new text, when a parameter was set this period (the shell
    /// writes it atomically).
    pub overlay: Option<String>,
}

fn ned(a: [f64; 3]) -> Ned {
    Ned::new(a[0], a[1], a[2])
}

fn array(v: &Ned) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// The per-period output being assembled.
struct Out {
    sends: Vec<Outgoing>,
    logs: Vec<LogLine>,
    record: StepRecord,
    exit: Option<ExitReason>,
    telemetry: Vec<(&'static str, f32)>,
    overlay: Option<String>,
}

impl Out {
    fn log(&mut self, level: Severity, text: impl Into<String>) {
        self.logs.push(LogLine {
            level,
            text: text.into(),
        });
    }

    /// A log line that also goes to the ground station as STATUSTEXT.
    fn announce(&mut self, level: Severity, text: String) {
        self.sends.push(Outgoing::StatusText {
            severity: level,
            text: format!("rangedock: {text}"),
        });
        self.log(level, text);
    }
}

/// Which law the controller flies.
// One per controller, built once and never moved in the loop: the size difference costs nothing.
#[allow(clippy::large_enum_variant)]
enum Law {
    Docking(Docking),
    Formation(Agent),
}

/// A formation agent and what the controller keeps for it.
struct Agent {
    law: FormationLaw,
    peer_ranges: Vec<PeerRange>,
    last_hold: Option<HoldReason>,
    /// The separation guard's state last announced: the neighbour and whether it backs off.
    last_separation: Option<(crate::formation::NodeId, bool)>,
    /// The last state broadcast, for the announcement that this agent's mission ended.
    last_broadcast: Option<crate::vocabulary::vehicle::FormationState>,
    /// An in-neighbour that announced the end of its mission.
    ended_neighbour: Option<u32>,
    refused_states: u64,
    /// States from senders that are not in-neighbours, as the core counted them.
    ignored_states: u64,
}

/// The service's decisions: phases, failsafes, engage sequences, setpoint shaping.
pub struct MissionControl {
    settings: ServiceSettings,
    dimension: Dimension,
    max_speed_m_s: f64,
    law: Law,
    /// The phase, with its data.
    state: State,
    vehicle: Vehicle,
    /// The law's last inputs: the range sample it stepped on and where the vehicle was.
    last_range_rx_s: Option<f64>,
    last_step_position: Option<Ned>,
    /// The heading held while flying the law (and by every zero setpoint without a yaw).
    hold_yaw_rad: f64,
    last_stream_request_s: Option<f64>,
    stream_plan: StreamPlan,
    commands: CommandTracker,
    last_counters: Counters,
    last_counters_log_s: f64,
    /// Since when the vehicle has been airborne and settled (see [`Self::update_airborne`]).
    airborne_since_s: Option<f64>,
    landed_state_requests: u32,
    /// Senders that are not our autopilot, each logged once (bounded).
    foreign_sources: Vec<(u8, u8)>,
    stuck_range: StuckRange,
    /// The sum of the local frame's resets (m), taken out of every position.
    frame_shift_m: Ned,
    frame_resets: u32,
    late_positions: u64,
    /// The ground station's parameters (docking missions run by the service).
    params: Option<gcs::Params>,
    /// engage = "gcs": the ground station's start was accepted.
    gcs_start_requested: bool,
    gcs_ready_told: bool,
    telemetry_state: gcs::Telemetry,
    /// Ground-station senders refused by `service.gcs_system_ids`, each logged once.
    unpermitted_logged: Vec<u8>,
    /// What the autopilot offers for landing on the estimate (asked at start).
    precland: landing::AutopilotPrecland,
}

impl MissionControl {
    pub fn new(mission: &Mission) -> Self {
        Self::with_law(
            mission.service.clone(),
            mission.docking.dimension,
            mission.docking.gains.max_speed_m_s,
            Law::Docking(Docking::new(mission.docking, mission.estimator)),
        )
    }

    /// Agent `index` (mission order) of a formation mission; `None` if there is no such agent.
    pub fn formation(mission: &FormationMission, index: usize) -> Option<Self> {
        let law = FormationLaw::new(mission, index)?;
        let vehicle = mission.vehicles.get(index)?;
        Some(Self::with_law(
            vehicle.service.clone(),
            mission.dimension,
            mission.gains().max_speed_m_s,
            Law::Formation(Agent {
                law,
                peer_ranges: Vec::new(),
                last_hold: None,
                last_separation: None,
                last_broadcast: None,
                ended_neighbour: None,
                refused_states: 0,
                ignored_states: 0,
            }),
        ))
    }

    fn with_law(
        settings: ServiceSettings,
        dimension: Dimension,
        max_speed_m_s: f64,
        law: Law,
    ) -> Self {
        Self {
            settings,
            dimension,
            max_speed_m_s,
            law,
            state: State::WaitVehicle,
            vehicle: Vehicle::default(),
            last_range_rx_s: None,
            last_step_position: None,
            hold_yaw_rad: 0.0,
            last_stream_request_s: None,
            stream_plan: StreamPlan::default(),
            commands: CommandTracker::default(),
            last_counters: Counters::default(),
            last_counters_log_s: 0.0,
            airborne_since_s: None,
            landed_state_requests: 0,
            foreign_sources: Vec::new(),
            stuck_range: StuckRange::default(),
            frame_shift_m: Ned::zeros(),
            frame_resets: 0,
            late_positions: 0,
            params: None,
            gcs_start_requested: false,
            gcs_ready_told: false,
            telemetry_state: gcs::Telemetry::default(),
            unpermitted_logged: Vec::new(),
            precland: landing::AutopilotPrecland::default(),
        }
    }

    pub fn phase(&self) -> Phase {
        self.state.phase()
    }

    /// Formation agents: the tag ids of the in-neighbours (the anchor's for the landmark);
    /// `None` for docking.
    pub fn formation_peer_tags(&self) -> Option<Vec<u32>> {
        match &self.law {
            Law::Docking(_) => None,
            Law::Formation(agent) => Some(agent.law.peers().iter().map(|(t, _)| *t).collect()),
        }
    }

    /// One control period.
    pub fn tick(&mut self, input: TickInput) -> TickOutput {
        let now = input.t_s;
        let mut out = Out {
            sends: Vec::new(),
            logs: Vec::new(),
            record: StepRecord {
                t_s: now,
                k: None,
                d_m: None,
                range_is_new: None,
                p_m: None,
                phi_m: None,
                q_hat_m: None,
                u_bar_m_s: None,
                sent_m_s: None,
                xi_m: None,
                landmark_std_m: None,
                range_bias_m: None,
                range_bias_std_m: None,
                phase: self.phase(),
                failsafe: None,
                input: None,
                sent: Vec::new(),
            },
            exit: None,
            telemetry: Vec::new(),
            overlay: None,
        };
        for timed in &input.events {
            self.on_event(timed, &mut out);
        }
        out.record.p_m = self.vehicle.position_m.as_ref().map(array);
        let range = match &mut self.law {
            Law::Docking(_) => input.range,
            Law::Formation(agent) => {
                agent.peer_ranges.clone_from(&input.peer_ranges);
                agent
                    .law
                    .newest_range(&agent.peer_ranges)
                    .map(|r| RangeReading {
                        range_m: r.range_m,
                        rx_s: r.rx_s,
                    })
            }
        };
        if let Some(reading) = range {
            self.stuck_range
                .on_reading(reading, self.vehicle.position_m);
        }
        if input.shutdown {
            self.shut_down(&mut out);
        } else {
            self.request_streams(now, &mut out);
            self.probe_precland(now, &mut out);
            self.step_phase(now, range, &mut out);
        }
        self.report_counters(now, input.counters, out.exit.is_some(), &mut out);
        self.telemetry(now, range, &mut out);
        out.record.phase = self.phase();
        out.record.sent_m_s = out.sends.iter().rev().find_map(|s| match s {
            Outgoing::Setpoint { velocity_m_s, .. } => Some(*velocity_m_s),
            _ => None,
        });
        out.record.sent = out.sends.clone();
        out.record.input = Some(input);
        TickOutput {
            sends: out.sends,
            logs: out.logs,
            record: out.record,
            exit: out.exit,
            telemetry: out.telemetry,
            overlay: out.overlay,
        }
    }

    fn age(now: f64, at: Option<f64>) -> Option<f64> {
        at.map(|t| (now - t).max(0.0))
    }

    fn step_phase(&mut self, now: f64, range: Option<RangeReading>, out: &mut Out) {
        let range_age = range.map(|r| (now - r.rx_s).max(0.0));
        let position_age = Self::age(now, self.vehicle.position_at_s);
        let heartbeat_age = Self::age(now, self.vehicle.heartbeat_at_s);
        self.update_airborne(now);
        let ages = Ages {
            range_s: range_age,
            position_s: position_age,
            heartbeat_s: heartbeat_age,
        };
        match self.state {
            State::WaitVehicle => {
                if heartbeat_age.is_some_and(|a| a < self.settings.link_timeout_s) {
                    self.enter(State::WaitRanges, out);
                }
            }
            State::WaitRanges => {
                if range_age.is_some_and(|a| a < self.settings.uwb_timeout_s)
                    && position_age.is_some_and(|a| a < self.settings.position_timeout_s)
                {
                    self.enter(State::Ready(Ready::default()), out);
                }
            }
            State::Ready(_) | State::Engaging(_) => self.engage(now, out),
            State::Docking(flight) => self.dock(now, flight, false, range, ages, out),
            State::Paused(flight) => self.dock(now, flight, true, range, ages, out),
            // A formation agent in formation keeps station: the others need its broadcasts.
            State::InFormation(flight) => self.dock(now, flight, false, range, ages, out),
            State::Docked(hold) => self.hold_docked(now, hold, range, ages, out),
            State::Landing(landing) => self.land_on_estimate(now, landing, range, ages, out),
            State::Finishing(finishing) => self.finishing(now, finishing, out),
        }
    }

    fn report_counters(&mut self, now: f64, counters: Counters, exiting: bool, out: &mut Out) {
        let due = now - self.last_counters_log_s >= COUNTERS_LOG_EVERY_S
            && counters != self.last_counters;
        if due || exiting {
            let c = counters;
            let level = if c.link_parse_errors
                + c.uwb_errors
                + c.uwb_dropped
                + c.records_dropped
                + c.link_tx_dropped
                + c.link_signature_rejected
                > 0
            {
                Severity::Warning
            } else {
                Severity::Info
            };
            out.log(
                level,
                format!(
                    "counters: MAVLink rx {} parse_errors {} tx_dropped {}{}; uwb frames {} errors {} dropped {} disconnects {}; records dropped {}",
                    c.link_rx,
                    c.link_parse_errors,
                    c.link_tx_dropped,
                    if c.link_signature_rejected > 0 {
                        format!(" signature_rejected {}", c.link_signature_rejected)
                    } else {
                        String::new()
                    },
                    c.uwb_frames,
                    c.uwb_errors,
                    c.uwb_dropped,
                    c.uwb_disconnects,
                    c.records_dropped
                ),
            );
            if let Law::Formation(agent) = &self.law {
                out.log(
                    Severity::Info,
                    format!(
                        "formation states: {} ignored (not from in-neighbours), {} refused, {} own echoes",
                        agent.ignored_states, agent.refused_states, agent.law.echoes
                    ),
                );
            }
            self.last_counters = counters;
            self.last_counters_log_s = now;
        }
    }
}
