//! One formation step: the agent's law per edge, its broadcast, the hold while an in-neighbour is
//! silent, and "in formation" (station kept, not an end).

use super::*;
use crate::geometry::horizontal_range_with_sensitivity;
use crate::vocabulary::vehicle::FormationState;

/// How many copies of the "mission ended" state go out in each period of finishing: a lossy
/// radio then loses all of them rarely (0.8 % at 20 % loss), and an out-neighbour that misses
/// them all still holds when the broadcasts stop.
const ENDED_COPIES: usize = 3;

impl MissionControl {
    /// A formation agent's in-neighbour announced that its mission ended: this one ends too,
    /// with `on_abort` (true once it is finishing).
    pub(super) fn end_after_neighbour(&mut self, now: f64, out: &mut Out) -> bool {
        let Law::Formation(agent) = &self.law else {
            return false;
        };
        let Some(id) = agent.ended_neighbour else {
            return false;
        };
        out.announce(
            Severity::Warning,
            format!("in-neighbour {id} ended its mission: ending this one (on_abort)"),
        );
        self.finish(now, ExitReason::Aborted(AbortReason::NeighbourEnded), out);
        true
    }

    /// While finishing, a formation agent tells its out-neighbours that its mission ended.
    pub(super) fn announce_end(&self, now: f64, out: &mut Out) {
        let Law::Formation(agent) = &self.law else {
            return;
        };
        let Some(last) = agent.last_broadcast else {
            return;
        };
        let ended = FormationState {
            time_s: now,
            velocity_m_s: [0.0; 3],
            ended: true,
            ..last
        };
        for _ in 0..ENDED_COPIES {
            out.sends.push(Outgoing::FormationState(ended));
        }
    }

    /// A state from the network: an in-neighbour's announced end is kept for the next period;
    /// every other state goes to the law.
    pub(super) fn on_formation_state(&mut self, at: f64, state: &FormationState) {
        let Law::Formation(agent) = &mut self.law else {
            return;
        };
        let from_in_neighbour = agent
            .law
            .peers()
            .iter()
            .any(|(_, node)| !node.is_landmark() && node.0 == state.agent_id);
        if state.ended && from_in_neighbour {
            agent.ended_neighbour.get_or_insert(state.agent_id);
        } else if !state.ended {
            agent.law.receive(at, state);
        }
    }

    /// One formation step: (22)–(24) or the robust law per edge in [`crate::formation`], fed by
    /// [`FormationLaw`]; the same altitude hold, bound U and records as docking, plus the
    /// broadcast of this agent's state.
    pub(super) fn fly_formation(
        &mut self,
        now: f64,
        flight: &mut Flight,
        position: Ned,
        out: &mut Out,
    ) {
        let Law::Formation(agent) = &mut self.law else {
            return;
        };
        let phi = match self.last_step_position {
            Some(previous) => position - previous,
            None => Ned::zeros(),
        };
        let dimension = self.dimension;
        let anchor_down_m = -self.settings.anchor_altitude_m;
        // 2-D: horizontal, weighed by how far the height estimate's error moves it (the
        // docking flight's projection).
        let landmark_range = |d: f64| match dimension {
            Dimension::Two => horizontal_range_with_sensitivity(d, position.z - anchor_down_m),
            Dimension::Three => (d, 0.0),
        };
        let ranges = std::mem::take(&mut agent.peer_ranges);
        let stepped = agent.law.step(now, phi, &ranges, landmark_range);
        agent.peer_ranges = ranges;
        let (output, landmark_m) = match stepped {
            Ok(o) => o,
            Err(e) => {
                out.log(Severity::Warning, format!("core refused the step: {e}"));
                self.zero_setpoint(out);
                return;
            }
        };
        agent.ignored_states = output.ignored_states;
        if output.hold != agent.last_hold {
            match output.hold {
                Some(HoldReason::NeighborMissing(id)) => out.announce(
                    Severity::Warning,
                    format!("holding: no fresh state from in-neighbour {id}"),
                ),
                None => out.announce(Severity::Info, "all in-neighbours heard: flying".to_owned()),
            }
            agent.last_hold = output.hold;
        }
        announce_separation(agent, output.separation, out);
        let broadcast = wire_state(&output.broadcast);
        agent.last_broadcast = Some(broadcast);
        out.sends.push(Outgoing::FormationState(broadcast));
        self.last_step_position = Some(position);
        let command = self.shape_setpoint(output.velocity_m_s, position);
        self.setpoint(command, self.hold_yaw_rad, out);
        out.record.k = Some(output.step);
        out.record.d_m = landmark_m;
        out.record.phi_m = Some(array(&phi));
        out.record.q_hat_m = output.q_hat_m.as_ref().map(array);
        out.record.u_bar_m_s = Some(array(&output.velocity_m_s));
        out.record.xi_m = output.xi_m;
        // In formation: the estimated distance to the target, ξ (paper) or ‖q̂‖ (robust: the
        // target is at −q̂), below the threshold for the hold time, and not holding.
        let error_m = output.xi_m.or(output.q_hat_m.map(|q| q.norm()));
        let formed =
            output.hold.is_none() && error_m.is_some_and(|e| e < self.settings.docked_threshold_m);
        if !formed {
            flight.docked_since_s = None;
            return;
        }
        let since = *flight.docked_since_s.get_or_insert(now);
        if now - since >= self.settings.docked_hold_s && self.phase() != Phase::Docked {
            out.announce(
                Severity::Notice,
                format!(
                    "in formation: estimated error {:.3} m",
                    error_m.unwrap_or(f64::NAN)
                ),
            );
            // Keeping station has no deadline: the mission timeout bounds reaching it.
            flight.engaged_at_s = None;
            self.enter(State::InFormation(*flight), out);
        }
    }
}

/// The separation guard, when it takes over from the law and when it lets go.
fn announce_separation(
    agent: &mut Agent,
    guard: Option<crate::formation::separation::SeparationGuardActive>,
    out: &mut Out,
) {
    let separation = guard.map(|s| (s.peer, s.backing_off));
    if separation != agent.last_separation {
        match guard {
            Some(s) => out.announce(
                Severity::Warning,
                format!(
                    "separation guard: in-neighbour {} at {:.2} m: {}",
                    s.peer,
                    s.range_m,
                    if s.backing_off {
                        "backing off"
                    } else {
                        "holding (no direction to back off in yet)"
                    }
                ),
            ),
            None => out.announce(
                Severity::Info,
                "separation restored: flying the law".to_owned(),
            ),
        }
        agent.last_separation = separation;
    }
}
