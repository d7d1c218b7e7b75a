//! One formation step: the agent's law per edge, its broadcast, the hold while an in-neighbour is
//! silent, and "in formation" (station kept, not an end).

use super::*;

impl MissionControl {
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
        let landmark_range = |d: f64| match dimension {
            Dimension::Two => horizontal_range(d, position.z - anchor_down_m),
            Dimension::Three => d,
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
        let separation = output.separation.map(|s| (s.peer, s.backing_off));
        if separation != agent.last_separation {
            match output.separation {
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
        out.sends
            .push(Outgoing::FormationState(wire_state(&output.broadcast)));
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
