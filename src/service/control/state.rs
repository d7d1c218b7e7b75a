//! The mission's state: the phase, with exactly the data valid in it. Each phase's data lives in
//! its variant and goes with it when the phase ends, so nothing of an earlier phase can be read
//! by mistake in a later one; what outlives the phases (the vehicle, the law and its last inputs,
//! the command in flight, the streams, the heading held) stays in the controller.

use super::*;

/// The phase and its data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum State {
    WaitVehicle,
    WaitRanges,
    Ready(Ready),
    /// `engage = "auto"`: setting the mode, arming, taking off.
    Engaging(Engaging),
    Docking(Flight),
    /// The gate released the vehicle (the pilot has it): nothing is commanded.
    Paused(Flight),
    /// A formation agent in formation: it keeps station, flying as while docking (the other
    /// agents need its broadcasts).
    InFormation(Flight),
    /// The docking law docked: the vehicle is held on the estimated docking point.
    Docked(DockedHold),
    /// `on_docked = "land"`, precisely: landing on the estimate as it keeps improving.
    Landing(super::landing::Landing),
    Finishing(Finishing),
}

impl State {
    /// The phase's name, as logged and recorded.
    pub(super) fn phase(&self) -> Phase {
        match self {
            State::WaitVehicle => Phase::WaitVehicle,
            State::WaitRanges => Phase::WaitRanges,
            State::Ready(_) => Phase::Ready,
            State::Engaging(_) => Phase::Engaging,
            State::Docking(f) if f.operator_paused => Phase::Paused,
            State::Docking(_) => Phase::Docking,
            State::Paused(_) => Phase::Paused,
            State::InFormation(_) | State::Docked(_) => Phase::Docked,
            State::Landing(_) => Phase::Landing,
            State::Finishing(_) => Phase::Finishing,
        }
    }
}

/// Ready: which conditions of "airborne" a pilot engage has already told the operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(super) struct Ready {
    told: u8,
}

impl Ready {
    /// Whether `pending` is told for the first time (and is now told).
    pub(super) fn first_time(&mut self, pending: AirbornePending) -> bool {
        let bit = 1u8 << (pending as u8);
        let first = self.told & bit == 0;
        self.told |= bit;
        first
    }
}

/// `engage = "auto"` in progress.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Engaging {
    /// The first engage command's period (the engage timeout counts from it).
    pub(super) started_s: f64,
    /// The vehicle was seen armed: disarming from now on is the vehicle's own doing.
    pub(super) seen_armed: bool,
    pub(super) takeoff_attempts: u32,
}

/// Docking, paused, or keeping station in formation: the law flies under the safety gate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Flight {
    /// Where the vehicle was engaged (the geofence's centre).
    pub(super) engage_point: Option<Ned>,
    /// When (the mission timeout counts from it; none while keeping station in formation).
    pub(super) engaged_at_s: Option<f64>,
    /// Since when the estimated error has stayed below the docked threshold.
    pub(super) docked_since_s: Option<f64>,
    /// Since when the gate has stopped the law without a break.
    pub(super) stopped_since_s: Option<f64>,
    /// The failsafe last announced.
    pub(super) last_failsafe: Option<Failsafe>,
    /// Paused by the ground station (MAV_CMD_USER_3): held still, the law not stepped.
    pub(super) operator_paused: bool,
}

impl Flight {
    pub(super) fn engaged(at: Option<Ned>, now: f64) -> Self {
        Self {
            engage_point: at,
            engaged_at_s: Some(now),
            docked_since_s: None,
            stopped_since_s: None,
            last_failsafe: None,
            operator_paused: false,
        }
    }
}

/// Docked with `on_docked = "hold"`: rangedock holds the vehicle on its estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct DockedHold {
    /// When the law docked.
    pub(super) at_s: f64,
    /// The docking point as the law last estimated it (m, local NED).
    pub(super) target_m: Ned,
}

/// Handing the vehicle over with the end action.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Finishing {
    pub(super) since_s: f64,
    pub(super) reason: ExitReason,
}

impl MissionControl {
    /// Enters `state`; a change of phase is announced.
    pub(super) fn enter(&mut self, state: State, out: &mut Out) {
        let (from, to) = (self.state.phase(), state.phase());
        if from != to {
            out.announce(Severity::Info, format!("{} -> {}", from.name(), to.name()));
        }
        self.state = state;
    }

    /// Keeps the flight data of a phase that is still flying (no-op once it has left).
    pub(super) fn keep_flight(&mut self, flight: Flight) {
        if let State::Docking(f) | State::Paused(f) | State::InFormation(f) = &mut self.state {
            *f = flight;
        }
    }
}
