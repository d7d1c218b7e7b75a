//! `on_docked = "land"` with `service.landing = "precision"`: the landing aims at the docking
//! point as the law keeps estimating it during the descent.
//!
//! Where the autopilot has precision landing on LANDING_TARGET (ArduCopter with `PLND_ENABLED`
//! = 1 and `PLND_TYPE` = 1; a PX4 with the navigator's precision landing, whose `PLD_*`
//! parameters it has), rangedock streams the estimated docking point as LANDING_TARGET every
//! period and hands the descent to the autopilot: ArduCopter LAND, PX4 Precision Land
//! (AUTO.PRECLAND). The autopilot is asked at start, so the operator knows before the flight
//! which of the two will happen. Where it has none, rangedock descends itself with velocity
//! setpoints on its estimate down to `landing_handover_alt_m`, then commands LAND.

use super::setpoint::POSITION_HOLD_GAIN;
use super::*;
use crate::mission::Landing as LandingChoice;
use crate::vocabulary::vehicle::{LandingTarget, LandingTargetFrame};

/// A parameter request unanswered for this long is sent again (s) …
const PARAM_REQUEST_EVERY_S: f64 = 2.0;

/// … this many times in all; then the autopilot is taken to have no such parameter.
const PARAM_REQUESTS_MAX: u32 = 3;

/// ArduCopter counts a MAVLink landing target as acquired only after 2 s of updates at most
/// 0.5 s apart (AC_PrecLand.cpp: `EKF_INIT_TIME_MS`, `EKF_INIT_SENSOR_MIN_UPDATE_MS`), and LAND
/// descends vertically until then. rangedock streams the target this long, holding the vehicle
/// on it, before it hands the descent over (s).
pub(super) const PRECLAND_LEAD_S: f64 = 2.5;

/// A landing that has not touched down this long after it began ends with a plain LAND (s).
pub(super) const LANDING_TIMEOUT_S: f64 = 120.0;

/// What the autopilot offers for a precision landing, learnt from its parameters at start.
#[derive(Debug, Clone, PartialEq, Default)]
pub(super) enum AutopilotPrecland {
    /// Not asked yet (no vehicle, or the mission does not land precisely).
    #[default]
    NotAsked,
    Asking {
        last_request_s: f64,
        requests: u32,
        answers: Vec<(String, f32)>,
    },
    Available(String),
    Unavailable(String),
}

/// The autopilot parameters that tell whether it lands on LANDING_TARGET.
fn precland_params(kind: AutopilotKind) -> &'static [&'static str] {
    match kind {
        AutopilotKind::ArduPilot => &["PLND_ENABLED", "PLND_TYPE"],
        // The navigator's precision landing parameters (precland_params.c); a PX4 built
        // without it has none of them.
        AutopilotKind::Px4 => &["PLD_BTOUT"],
    }
}

/// The verdict once every parameter answered (`Some` value) or was given up on (`None`).
fn verdict(kind: AutopilotKind, value: impl Fn(&str) -> Option<f32>) -> AutopilotPrecland {
    match kind {
        AutopilotKind::ArduPilot => {
            let (enabled, kind) = (value("PLND_ENABLED"), value("PLND_TYPE"));
            let show = |v: Option<f32>| v.map_or("unknown".to_owned(), |v| format!("{v}"));
            let text = format!(
                "PLND_ENABLED = {}, PLND_TYPE = {}",
                show(enabled),
                show(kind)
            );
            if enabled == Some(1.0) && kind == Some(1.0) {
                AutopilotPrecland::Available(format!("ArduPilot, {text}"))
            } else {
                AutopilotPrecland::Unavailable(format!(
                    "{text}; landing on LANDING_TARGET needs 1 and 1 (MAVLink)"
                ))
            }
        }
        AutopilotKind::Px4 => match value("PLD_BTOUT") {
            Some(_) => AutopilotPrecland::Available("PX4 Precision Land".to_owned()),
            None => AutopilotPrecland::Unavailable(
                "PX4 without precision landing (no PLD_BTOUT parameter)".to_owned(),
            ),
        },
    }
}

/// The value the autopilot gave for parameter `name`, if it answered.
fn answer(answers: &[(String, f32)], name: &str) -> Option<f32> {
    answers.iter().find(|(a, _)| a == name).map(|(_, v)| *v)
}

/// Landing on the estimate: who flies the descent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum LandingBy {
    /// The autopilot's precision landing, fed LANDING_TARGET.
    Autopilot,
    /// rangedock's velocity setpoints, down to the hand-over height.
    Rangedock,
}

/// The landing phase's data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Landing {
    pub(super) since_s: f64,
    /// The docking point as the law last estimated it (m, local NED).
    pub(super) target_m: Ned,
    pub(super) by: LandingBy,
}

impl MissionControl {
    fn lands_precisely(&self) -> bool {
        self.settings.on_docked == EndAction::Land
            && self.settings.landing.landing == LandingChoice::Precision
            && matches!(self.law, Law::Docking(_))
    }

    /// At start: asks the autopilot for its precision-landing parameters, and says what the
    /// landing will be once it knows.
    pub(super) fn probe_precland(&mut self, now: f64, out: &mut Out) {
        let (Some(kind), Some(target_system)) = (self.vehicle.kind, self.vehicle.system_id) else {
            return;
        };
        if !self.lands_precisely() {
            return;
        }
        let names = precland_params(kind);
        let (requests, answers) = match &self.precland {
            AutopilotPrecland::NotAsked => (0, Vec::new()),
            AutopilotPrecland::Asking {
                last_request_s,
                requests,
                answers,
            } => {
                if now - last_request_s < PARAM_REQUEST_EVERY_S {
                    return;
                }
                (*requests, answers.clone())
            }
            AutopilotPrecland::Available(_) | AutopilotPrecland::Unavailable(_) => return,
        };
        if requests == PARAM_REQUESTS_MAX {
            self.conclude_precland(verdict(kind, |n| answer(&answers, n)), out);
            return;
        }
        for name in names {
            if !answers.iter().any(|(a, _)| a == name) {
                out.sends.push(Outgoing::AutopilotParamRead {
                    target_system,
                    name: (*name).to_owned(),
                });
            }
        }
        self.precland = AutopilotPrecland::Asking {
            last_request_s: now,
            requests: requests + 1,
            answers,
        };
    }

    /// A PARAM_VALUE from the autopilot, taken while asking.
    pub(super) fn on_autopilot_param(&mut self, name: &str, value: f32, out: &mut Out) {
        let Some(kind) = self.vehicle.kind else {
            return;
        };
        let AutopilotPrecland::Asking { answers, .. } = &mut self.precland else {
            return;
        };
        let names = precland_params(kind);
        if !names.contains(&name) || answers.iter().any(|(a, _)| a == name) {
            return;
        }
        answers.push((name.to_owned(), value));
        if names.iter().all(|n| answers.iter().any(|(a, _)| a == n)) {
            let answers = answers.clone();
            self.conclude_precland(verdict(kind, |n| answer(&answers, n)), out);
        }
    }

    fn conclude_precland(&mut self, verdict: AutopilotPrecland, out: &mut Out) {
        match &verdict {
            AutopilotPrecland::Available(what) => out.announce(
                Severity::Info,
                format!(
                    "precision landing: the autopilot's ({what}), fed LANDING_TARGET on the estimate"
                ),
            ),
            AutopilotPrecland::Unavailable(why) => out.announce(
                Severity::Notice,
                format!(
                    "precision landing: the autopilot has none ({why}); rangedock descends on its estimate to {} m, then LAND",
                    self.settings.landing.handover_alt_m
                ),
            ),
            _ => {}
        }
        self.precland = verdict;
    }

    /// Docked with `on_docked = "land"`: a precise landing begins, or the plain LAND.
    pub(super) fn begin_landing(
        &mut self,
        now: f64,
        target_m: Ned,
        range: Option<RangeReading>,
        ages: Ages,
        out: &mut Out,
    ) {
        if !self.lands_precisely() {
            self.zero_setpoint(out);
            self.finish(now, ExitReason::Finished, out);
            return;
        }
        let by = match self.precland {
            AutopilotPrecland::Available(_) => LandingBy::Autopilot,
            _ => LandingBy::Rangedock,
        };
        out.announce(
            Severity::Notice,
            match by {
                LandingBy::Autopilot => {
                    "landing: streaming LANDING_TARGET, the autopilot lands on it".to_owned()
                }
                LandingBy::Rangedock => format!(
                    "landing: descending on the estimate to {} m",
                    self.settings.landing.handover_alt_m
                ),
            },
        );
        let landing = Landing {
            since_s: now,
            target_m,
            by,
        };
        self.enter(State::Landing(landing), out);
        self.land_on_estimate(now, landing, range, ages, out);
    }

    /// One period of the landing.
    pub(super) fn land_on_estimate(
        &mut self,
        now: f64,
        mut landing: Landing,
        range: Option<RangeReading>,
        ages: Ages,
        out: &mut Out,
    ) {
        if !self.vehicle.armed || self.vehicle.landed_state(now) == Some(LandedState::OnGround) {
            out.announce(Severity::Notice, "landed".to_owned());
            self.end(ExitReason::Finished, out);
            return;
        }
        let ours = matches!(
            self.vehicle.mode,
            Some(FlightMode::External | FlightMode::Land | FlightMode::PrecisionLand)
        );
        if !ours {
            out.announce(
                Severity::Notice,
                format!(
                    "the vehicle left rangedock's landing (mode {}): it is the pilot's",
                    self.vehicle.mode_name()
                ),
            );
            self.end(ExitReason::Finished, out);
            return;
        }
        let position = self.fresh_position(ages);
        let stale_too_long = now - landing.since_s > LANDING_TIMEOUT_S
            || (position.is_none()
                && ages
                    .position_s
                    .is_none_or(|a| a > self.settings.hold_limit_s));
        if stale_too_long {
            out.announce(
                Severity::Warning,
                "landing on the estimate given up: LAND where the vehicle is".to_owned(),
            );
            self.finish(now, ExitReason::Finished, out);
            return;
        }
        let Some(position) = position else {
            if landing.by == LandingBy::Rangedock || self.vehicle.is_engaged() {
                self.zero_setpoint(out);
            }
            return;
        };
        if let Some(range) = self.fresh_range(range, ages)
            && let Some(output) = self.step_docking_law(range, position, out)
        {
            landing.target_m = position - output.q_hat_m;
        }
        if landing.by == LandingBy::Autopilot && self.autopilot_refused_landing() {
            out.announce(
                Severity::Warning,
                "the autopilot refused its precision landing: rangedock descends on its estimate"
                    .to_owned(),
            );
            self.commands.clear();
            landing.by = LandingBy::Rangedock;
        }
        self.state = State::Landing(landing);
        match landing.by {
            LandingBy::Autopilot => self.hand_over_landing(now, &landing, position, out),
            LandingBy::Rangedock => self.descend(now, &landing, position, out),
        }
    }

    /// The autopilot flies the descent: the target every period; for the lead time the
    /// vehicle is held on it, then the autopilot's landing mode is asked for.
    fn hand_over_landing(&mut self, now: f64, landing: &Landing, position: Ned, out: &mut Out) {
        if let (Some(kind), Some(target_system)) = (self.vehicle.kind, self.vehicle.system_id) {
            let (frame, position_m) = match kind {
                // In the autopilot's own frame: rangedock's positions have its estimator's
                // resets taken out (`frame_shift_m`), the autopilot's have not. The pad is taken
                // to be at the EKF origin's height.
                AutopilotKind::Px4 => {
                    let shift = self.frame_shift_m;
                    (
                        LandingTargetFrame::LocalNed,
                        [
                            landing.target_m.x + shift.x,
                            landing.target_m.y + shift.y,
                            shift.z,
                        ],
                    )
                }
                AutopilotKind::ArduPilot => (
                    LandingTargetFrame::LocalFrd,
                    local_frd(
                        landing.target_m - position,
                        self.vehicle.yaw_rad.unwrap_or(self.hold_yaw_rad),
                        position.z,
                    ),
                ),
            };
            let distance_m = ned(position_m).norm();
            out.sends.push(Outgoing::LandingTarget(LandingTarget {
                target_system,
                time_usec: u64::from(self.vehicle.time_boot_ms) * 1000,
                frame,
                position_m,
                distance_m,
            }));
        }
        let landing_mode = matches!(
            self.vehicle.mode,
            Some(FlightMode::Land | FlightMode::PrecisionLand)
        );
        if landing_mode {
            return;
        }
        if now - landing.since_s < PRECLAND_LEAD_S {
            self.hold_on(landing.target_m, position, out);
            return;
        }
        let command = self.precland_command();
        self.drive_command(now, command, out);
        self.hold_on(landing.target_m, position, out);
    }

    /// ArduCopter's LAND uses the target itself; PX4 lands on it only in Precision Land.
    fn precland_command(&self) -> VehicleCommand {
        match self.vehicle.kind {
            Some(AutopilotKind::Px4) => VehicleCommand::SetMode {
                mode: FlightMode::PrecisionLand,
                armed: true,
            },
            _ => VehicleCommand::Land,
        }
    }

    fn autopilot_refused_landing(&self) -> bool {
        let command = self.precland_command();
        self.commands.pending.is_some_and(|p| {
            p.command == command
                && matches!(p.ack, Some((r, _)) if !matches!(r, AckResult::Accepted | AckResult::InProgress))
        })
    }

    /// rangedock flies the descent: towards the estimate horizontally, down at the descent
    /// speed; below the hand-over height, LAND.
    fn descend(&mut self, now: f64, landing: &Landing, position: Ned, out: &mut Out) {
        if -position.z <= self.settings.landing.handover_alt_m {
            out.log(
                Severity::Info,
                format!(
                    "landing: {:.2} m from the estimate at {:.2} m: LAND",
                    Ned::new(
                        landing.target_m.x - position.x,
                        landing.target_m.y - position.y,
                        0.0
                    )
                    .norm(),
                    -position.z
                ),
            );
            self.zero_setpoint(out);
            self.finish(now, ExitReason::Finished, out);
            return;
        }
        let mut towards = (landing.target_m - position) * POSITION_HOLD_GAIN;
        towards.z = self.settings.landing.descent_m_s;
        let command = clamp_speed(towards, self.max_speed_m_s);
        self.setpoint(command, self.hold_yaw_rad, out);
    }

    /// A setpoint towards `target` horizontally at the held altitude.
    fn hold_on(&self, target: Ned, position: Ned, out: &mut Out) {
        let mut towards = (target - position) * POSITION_HOLD_GAIN;
        towards.z = 0.0;
        let command = self.shape_setpoint(towards, position);
        self.setpoint(command, self.hold_yaw_rad, out);
    }
}

/// The target relative to the vehicle in MAV_FRAME_LOCAL_FRD: forward and right along the
/// heading `yaw_rad`, and down by the vehicle's height above the origin (`down_m` is its NED
/// z); ArduCopter needs the down part positive for its downward-looking sensor.
fn local_frd(relative: Ned, yaw_rad: f64, down_m: f64) -> [f64; 3] {
    let (s, c) = yaw_rad.sin_cos();
    let forward = c * relative.x + s * relative.y;
    let right = -s * relative.x + c * relative.y;
    [forward, right, (-down_m).max(0.05)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_frd_turns_north_east_into_the_heading() {
        // Facing east (yaw 90°), a target 2 m north is 2 m to the left.
        let [f, r, d] = local_frd(Ned::new(2.0, 0.0, 0.0), std::f64::consts::FRAC_PI_2, -3.0);
        assert!(f.abs() < 1e-12 && (r + 2.0).abs() < 1e-12 && (d - 3.0).abs() < 1e-12);
        // On the ground the down part stays positive.
        assert_eq!(local_frd(Ned::zeros(), 0.0, 0.2)[2], 0.05);
    }

    #[test]
    fn ardupilot_needs_both_parameters_at_one() {
        let answers = |e: f32, t: f32| {
            move |n: &str| match n {
                "PLND_ENABLED" => Some(e),
                "PLND_TYPE" => Some(t),
                _ => None,
            }
        };
        assert!(matches!(
            verdict(AutopilotKind::ArduPilot, answers(1.0, 1.0)),
            AutopilotPrecland::Available(_)
        ));
        for (e, t) in [(0.0, 1.0), (1.0, 2.0), (0.0, 0.0)] {
            let AutopilotPrecland::Unavailable(why) =
                verdict(AutopilotKind::ArduPilot, answers(e, t))
            else {
                panic!("{e} {t} taken as available");
            };
            assert!(why.contains(&format!("PLND_ENABLED = {e}")), "{why}");
        }
        assert!(matches!(
            verdict(AutopilotKind::Px4, |_| None),
            AutopilotPrecland::Unavailable(_)
        ));
        assert!(matches!(
            verdict(AutopilotKind::Px4, |_| Some(5.0)),
            AutopilotPrecland::Available(_)
        ));
    }
}
