//! Flying an uploaded mission (PX4 AUTO.MISSION, ArduCopter AUTO): item by item, reporting
//! MISSION_CURRENT when the current item changes (and once a second) and MISSION_ITEM_REACHED
//! for every item reached, as the MAVLink mission protocol specifies
//! (mavlink.io/en/services/mission.html, "Mission Execution"). PX4 reports DO_ items reached
//! too (its mission result's `seq_reached` moves over every item; MAVSDK's mission progress
//! counts on it: a mission is finished when the item before the final RTL was reached);
//! ArduCopter only the navigation items it verifies.
//!
//! Items flown: NAV_WAYPOINT (param1 hold time, param2 acceptance radius), NAV_LOITER_TIME,
//! NAV_LOITER_UNLIM, NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH and DO_CHANGE_SPEED (param2 the
//! speed); other DO_ items are passed over at once. A position item is reached inside its
//! acceptance radius (PX4 `NAV_ACC_RAD`, 10 m, when param2 is 0; ArduCopter `WPNAV_RADIUS`)
//! and within the altitude acceptance (PX4 `NAV_MC_ALT_RAD`, 0.8 m) — PX4-Autopilot
//! src/modules/navigator/mission_block.cpp `MissionBlock::is_mission_item_reached`.
//! Latitude and longitude 0 (MAVSDK's "unset") keep the current position.

use mavlink::dialects::common::{
    MISSION_CURRENT_DATA, MISSION_ITEM_INT_DATA, MISSION_ITEM_REACHED_DATA, MavCmd, MavMessage,
    MissionState,
};
use rangedock::geometry::Ned;

use super::AutopilotParams;
use super::geo;
use super::motion::{approach, horizontal_distance_m};
use crate::world::{Guidance, YawTarget};

/// How a stack flies its missions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionRules {
    /// Horizontal acceptance radius when an item gives none (m).
    pub acceptance_m: f64,
    /// Altitude acceptance (m).
    pub altitude_acceptance_m: f64,
    /// Cruise speed until a DO_CHANGE_SPEED (m/s).
    pub cruise_m_s: f64,
    /// Landed at the start without a take-off item: climb vertically to the first position
    /// item's altitude (PX4), or stay on the ground (ArduCopter needs a take-off item).
    pub vertical_takeoff: bool,
    /// Index of the first item flown (ArduPilot: 1, item 0 is home).
    pub first_seq: u16,
    /// Whether DO_ items are reported reached (PX4) or only navigation items (ArduPilot).
    pub reach_do_items: bool,
}

/// What the mission asks of the vehicle now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MissionStep {
    Fly(Guidance),
    /// An NAV_RETURN_TO_LAUNCH item: switch to the return.
    ReturnToLaunch,
    /// An NAV_LAND item over the point reached: land there.
    Land,
    /// Past the last item: hold where the mission ended.
    Finished,
}

/// A mission being flown.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionRun {
    items: Vec<MISSION_ITEM_INT_DATA>,
    rules: MissionRules,
    current: usize,
    speed_m_s: f64,
    /// When the current item's position was reached (its hold time runs from there).
    reached_at_s: Option<f64>,
    /// Climbing vertically before the first item (PX4 without a take-off item).
    climbing_first: bool,
    sent_current: Option<(u16, f64)>,
    finished: bool,
}

/// Whether latitude/longitude of an item are unset (MAVSDK sends 0 for "here").
fn has_position(item: &MISSION_ITEM_INT_DATA) -> bool {
    item.x != 0 || item.y != 0
}

impl MissionRun {
    /// Starts `items` at the first item the rules fly; the vehicle is `on_ground` or not.
    pub fn start(items: &[MISSION_ITEM_INT_DATA], rules: MissionRules, on_ground: bool) -> Self {
        let first = usize::from(rules.first_seq).min(items.len());
        let first_is_takeoff = items
            .get(first)
            .is_some_and(|i| i.command == MavCmd::MAV_CMD_NAV_TAKEOFF);
        Self {
            items: items.to_vec(),
            rules,
            current: first,
            speed_m_s: rules.cruise_m_s,
            reached_at_s: None,
            climbing_first: on_ground && rules.vertical_takeoff && !first_is_takeoff,
            sent_current: None,
            finished: false,
        }
    }

    /// Whether a mission with `items` has anything to fly under `rules`.
    pub fn is_flyable(items: &[MISSION_ITEM_INT_DATA], rules: &MissionRules) -> bool {
        items.len() > usize::from(rules.first_seq)
    }

    /// The command of the current item, `None` past the end.
    pub fn current_command(&self) -> Option<MavCmd> {
        self.items.get(self.current).map(|i| i.command)
    }

    pub fn current_seq(&self) -> u16 {
        u16::try_from(self.current).unwrap_or(u16::MAX)
    }

    /// The item's target in the local frame (current position for unset coordinates).
    fn target(
        &self,
        item: &MISSION_ITEM_INT_DATA,
        params: &AutopilotParams,
        home: &Ned,
        here: Ned,
    ) -> Ned {
        let down =
            geo::to_local_down(params, home, item.frame, f64::from(item.z)).unwrap_or(here.z);
        if has_position(item) {
            geo::to_local(params, home, item.frame, item.x, item.y, f64::from(item.z))
                .map_or(Ned::new(here.x, here.y, down), |p| p)
        } else {
            Ned::new(here.x, here.y, down)
        }
    }

    /// Moves on from the current item; reports it reached if it is a navigation item.
    fn advance(&mut self, reached: bool, out: &mut Vec<MavMessage>) {
        if reached {
            out.push(MavMessage::MISSION_ITEM_REACHED(
                MISSION_ITEM_REACHED_DATA {
                    seq: self.current_seq(),
                },
            ));
        }
        self.current += 1;
        self.reached_at_s = None;
    }

    /// The mission was handed over to RTL or LAND by its items: it is complete.
    pub fn complete(&mut self) {
        self.finished = true;
    }

    /// MISSION_CURRENT on a change of the current item and once a second; its mission_state
    /// is COMPLETE once the mission ended (MAVSDK takes a mission as finished from it).
    pub fn report_current(&mut self, now_s: f64, out: &mut Vec<MavMessage>) {
        let seq = self.current_seq();
        let due = self
            .sent_current
            .is_none_or(|(s, t)| s != seq || now_s - t >= 1.0);
        if due {
            self.sent_current = Some((seq, now_s));
            let total = u16::try_from(self.items.len()).unwrap_or(u16::MAX);
            out.push(MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
                seq,
                total,
                mission_state: if self.finished {
                    MissionState::MISSION_STATE_COMPLETE
                } else {
                    MissionState::MISSION_STATE_ACTIVE
                },
                mission_mode: 1,
                ..Default::default()
            }));
        }
    }

    /// One tick of the mission with the vehicle at `here` (local NED).
    pub fn step(
        &mut self,
        params: &AutopilotParams,
        home: &Ned,
        here: Ned,
        now_s: f64,
        out: &mut Vec<MavMessage>,
    ) -> MissionStep {
        let step = self.next_step(params, home, here, now_s, out);
        if step == MissionStep::Finished {
            self.finished = true;
        }
        self.report_current(now_s, out);
        step
    }

    fn next_step(
        &mut self,
        params: &AutopilotParams,
        home: &Ned,
        here: Ned,
        now_s: f64,
        out: &mut Vec<MavMessage>,
    ) -> MissionStep {
        // Non-navigation items take no time: at most one pass over the list per tick.
        for _ in 0..=self.items.len() {
            let Some(item) = self.items.get(self.current).cloned() else {
                return MissionStep::Finished;
            };
            match item.command {
                MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => return MissionStep::ReturnToLaunch,
                MavCmd::MAV_CMD_DO_CHANGE_SPEED => {
                    if item.param2 > 0.0 && item.param2.is_finite() {
                        self.speed_m_s = f64::from(item.param2);
                    }
                    self.advance(self.rules.reach_do_items, out);
                }
                MavCmd::MAV_CMD_NAV_WAYPOINT
                | MavCmd::MAV_CMD_NAV_LOITER_TIME
                | MavCmd::MAV_CMD_NAV_LOITER_UNLIM
                | MavCmd::MAV_CMD_NAV_TAKEOFF
                | MavCmd::MAV_CMD_NAV_LAND => {
                    return self.fly_item(&item, params, home, here, now_s, out);
                }
                _ => self.advance(self.rules.reach_do_items, out),
            }
        }
        MissionStep::Finished
    }

    fn fly_item(
        &mut self,
        item: &MISSION_ITEM_INT_DATA,
        params: &AutopilotParams,
        home: &Ned,
        here: Ned,
        now_s: f64,
        out: &mut Vec<MavMessage>,
    ) -> MissionStep {
        let mut target = self.target(item, params, home, here);
        let takeoff = item.command == MavCmd::MAV_CMD_NAV_TAKEOFF;
        if takeoff || self.climbing_first {
            // Straight up first, then on.
            let climb_to = Ned::new(here.x, here.y, target.z);
            if (here.z - target.z).abs() > self.rules.altitude_acceptance_m {
                return MissionStep::Fly(approach(here, climb_to, 0.0, YawTarget::Hold));
            }
            self.climbing_first = false;
            if takeoff {
                self.advance(true, out);
                return MissionStep::Fly(Guidance::HoldAt(climb_to));
            }
        }
        if item.command == MavCmd::MAV_CMD_NAV_LAND {
            target.z = here.z;
        }
        let acceptance = match f64::from(item.param2) {
            r if r > 0.0 && item.command == MavCmd::MAV_CMD_NAV_WAYPOINT => r,
            _ => self.rules.acceptance_m,
        };
        let there = horizontal_distance_m(here, target) <= acceptance
            && (here.z - target.z).abs() <= self.rules.altitude_acceptance_m;
        if there && self.reached_at_s.is_none() {
            self.reached_at_s = Some(now_s);
        }
        let hold_s = match item.command {
            MavCmd::MAV_CMD_NAV_WAYPOINT | MavCmd::MAV_CMD_NAV_LOITER_TIME => {
                f64::from(item.param1).max(0.0)
            }
            MavCmd::MAV_CMD_NAV_LOITER_UNLIM => f64::INFINITY,
            _ => 0.0,
        };
        if let Some(t) = self.reached_at_s {
            if item.command == MavCmd::MAV_CMD_NAV_LAND {
                self.advance(true, out);
                return MissionStep::Land;
            }
            if now_s - t >= hold_s {
                self.advance(true, out);
                return MissionStep::Fly(approach(here, target, self.speed_m_s, YawTarget::Hold));
            }
        }
        MissionStep::Fly(approach(here, target, self.speed_m_s, YawTarget::Hold))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::autopilot::common::test_support::params;
    use mavlink::dialects::common::MavFrame;

    const RULES: MissionRules = MissionRules {
        acceptance_m: 2.0,
        altitude_acceptance_m: 0.8,
        cruise_m_s: 5.0,
        vertical_takeoff: true,
        first_seq: 0,
        reach_do_items: true,
    };

    fn waypoint(seq: u16, north_m: f64, alt_m: f32) -> MISSION_ITEM_INT_DATA {
        let p = params();
        let lat = p.origin_lat_deg + (north_m / 6_371_000.0).to_degrees();
        MISSION_ITEM_INT_DATA {
            x: (lat * 1e7).round() as i32,
            y: (p.origin_lon_deg * 1e7).round() as i32,
            z: alt_m,
            seq,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            ..Default::default()
        }
    }

    #[test]
    fn a_landed_start_climbs_first_then_reports_each_item_reached() {
        let items = [
            MISSION_ITEM_INT_DATA {
                command: MavCmd::MAV_CMD_DO_CHANGE_SPEED,
                param2: 3.0,
                ..Default::default()
            },
            waypoint(1, 20.0, 10.0),
            waypoint(2, 40.0, 10.0),
        ];
        let mut run = MissionRun::start(&items, RULES, true);
        let (p, home) = (params(), Ned::zeros());
        let mut out = Vec::new();
        // On the ground: straight up, no horizontal speed.
        let step = run.step(&p, &home, Ned::zeros(), 0.0, &mut out);
        let MissionStep::Fly(Guidance::Track { axes, .. }) = step else {
            panic!("{step:?}")
        };
        assert_eq!(axes[0].velocity_m_s, Some(0.0));
        assert_eq!(axes[2].position_m, Some(-10.0));
        assert_eq!(run.current_seq(), 1, "DO_CHANGE_SPEED passed at once");
        // At altitude: north at the changed speed.
        let step = run.step(&p, &home, Ned::new(0.0, 0.0, -10.0), 1.0, &mut out);
        let MissionStep::Fly(Guidance::Track { axes, .. }) = step else {
            panic!("{step:?}")
        };
        assert!((axes[0].velocity_m_s.unwrap() - 3.0).abs() < 1e-9);
        run.step(&p, &home, Ned::new(19.0, 0.0, -10.0), 2.0, &mut out);
        run.step(&p, &home, Ned::new(39.5, 0.0, -10.2), 3.0, &mut out);
        let step = run.step(&p, &home, Ned::new(40.0, 0.0, -10.0), 4.0, &mut out);
        assert_eq!(step, MissionStep::Finished);
        let reached: Vec<u16> = out
            .iter()
            .filter_map(|m| match m {
                MavMessage::MISSION_ITEM_REACHED(r) => Some(r.seq),
                _ => None,
            })
            .collect();
        assert_eq!(reached, vec![0, 1, 2], "the DO_CHANGE_SPEED too");
        assert!(
            out.iter()
                .any(|m| matches!(m, MavMessage::MISSION_CURRENT(c) if c.seq == 2))
        );
    }

    #[test]
    fn rtl_and_land_items_hand_over_to_the_modes() {
        let rtl = MISSION_ITEM_INT_DATA {
            command: MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
            ..Default::default()
        };
        let mut run = MissionRun::start(&[rtl], RULES, false);
        let mut out = Vec::new();
        let step = run.step(
            &params(),
            &Ned::zeros(),
            Ned::new(5.0, 0.0, -5.0),
            0.0,
            &mut out,
        );
        assert_eq!(step, MissionStep::ReturnToLaunch);
        let mut land = waypoint(0, 0.0, 0.0);
        land.command = MavCmd::MAV_CMD_NAV_LAND;
        let mut run = MissionRun::start(&[land], RULES, false);
        let step = run.step(
            &params(),
            &Ned::zeros(),
            Ned::new(0.5, 0.0, -5.0),
            0.0,
            &mut out,
        );
        assert_eq!(step, MissionStep::Land);
    }
}
