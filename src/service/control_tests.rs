//! The mission controller on a fake clock: every phase transition, failsafe, engage sequence
//! and command retry, through its public `tick` only.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use super::control::*;
use crate::autopilot::translate::{
    AckResult, AutopilotKind, FlightMode, LandedState, VehicleEvent,
};
use crate::mission::Mission;

pub(super) const PERIOD_S: f64 = 0.1;
/// PX4 custom modes (main << 16 | sub << 24).
pub(super) const PX4_OFFBOARD: u32 = 6 << 16;
pub(super) const PX4_POSCTL: u32 = 3 << 16;
pub(super) const PX4_TAKEOFF: u32 = (4 << 16) | (2 << 24);
pub(super) const PX4_LOITER: u32 = (4 << 16) | (3 << 24);
/// ArduCopter modes.
pub(super) const APM_STABILIZE: u32 = 0;
pub(super) const APM_GUIDED: u32 = 4;
pub(super) const APM_LOITER: u32 = 5;
pub(super) const APM_RTL: u32 = 6;

pub(super) fn mission(dimension: u8, service: &str) -> Mission {
    Mission::from_toml_str(&mission_toml(dimension, service)).unwrap()
}

/// The text of [`mission`].
pub(super) fn mission_toml(dimension: u8, service: &str) -> String {
    let offset = if dimension == 2 {
        "[6.0, -3.0]"
    } else {
        "[6.0, -3.0, -1.0]"
    };
    format!(
        "[mission]\ndimension = {dimension}\noffset_m = {offset}\nperiod_s = {PERIOD_S}\n\
         max_speed_m_s = 0.75\n[estimator]\nkind = \"robust\"\nrange_std_m = 0.05\n\
         [gains]\ngamma = 10.0\nbeta = 2.0\nc = 1.0\n[excitation]\nperiod_steps = 36\n\
         [autopilot]\nurl = \"udpin:127.0.0.1:14540\"\n[uwb]\nport = \"/dev/null\"\n\
         [service]\n{service}\n"
    )
}

/// The controller and a scripted world on a fake clock.
pub(super) struct Bench {
    pub(super) control: MissionControl,
    pub(super) kind: AutopilotKind,
    pub(super) t: f64,
    pub(super) events: Vec<TimedEvent>,
    pub(super) range: Option<RangeReading>,
    pub(super) position: [f64; 3],
    pub(super) down_speed: f64,
    pub(super) landed: Option<LandedState>,
    pub(super) last_reported: Option<([f64; 3], f64)>,
}

impl Bench {
    pub(super) fn new(kind: AutopilotKind, mission: &Mission) -> Self {
        Self {
            control: MissionControl::new(mission),
            kind,
            t: 0.0,
            events: Vec::new(),
            range: None,
            position: [0.0, 0.0, -2.5],
            down_speed: 0.0,
            last_reported: None,
            landed: None,
        }
    }

    pub(super) fn event(&mut self, event: VehicleEvent) {
        self.events.push(TimedEvent {
            at_s: self.t,
            component_id: 1,
            event,
        });
    }

    pub(super) fn heartbeat(&mut self, custom_mode: u32, armed: bool) {
        let mode = FlightMode::decode(self.kind, custom_mode);
        self.event(VehicleEvent::Heartbeat {
            system_id: 1,
            kind: self.kind,
            armed,
            custom_mode,
            mode,
        });
    }

    /// Reports `position` with the velocity that took the vehicle there since the last report
    /// (a scripted move is a flight, not an estimator reset) plus `down_speed`.
    pub(super) fn position_at(&mut self, position: [f64; 3]) {
        self.position = position;
        let mut velocity = [0.0, 0.0, self.down_speed];
        if let Some((last, at)) = self.last_reported
            && self.t > at
        {
            for i in 0..3 {
                velocity[i] += (position[i] - last[i]) / (self.t - at);
            }
        }
        self.last_reported = Some((position, self.t));
        self.event(VehicleEvent::Position {
            system_id: 1,
            time_boot_ms: (self.t * 1000.0) as u32,
            position_m: position,
            velocity_m_s: velocity,
        });
        if let Some(state) = self.landed {
            self.event(VehicleEvent::Landed {
                system_id: 1,
                state,
            });
        }
    }

    pub(super) fn fresh_range(&mut self, range_m: f64) {
        self.range = Some(RangeReading {
            range_m,
            rx_s: self.t,
        });
    }

    pub(super) fn ack(&mut self, command: u16, result: AckResult) {
        self.event(VehicleEvent::CommandAck {
            system_id: 1,
            command,
            result,
        });
    }

    pub(super) fn tick_with(&mut self, shutdown: bool) -> TickOutput {
        let out = self.control.tick(TickInput {
            t_s: self.t,
            range: self.range,
            events: std::mem::take(&mut self.events),
            shutdown,
            counters: Counters::default(),
            peer_ranges: Vec::new(),
        });
        self.t += PERIOD_S;
        out
    }

    pub(super) fn tick(&mut self) -> TickOutput {
        self.tick_with(false)
    }

    /// One period of a healthy vehicle in `custom_mode`: heartbeat, position, fresh range.
    pub(super) fn healthy(&mut self, custom_mode: u32, armed: bool) -> TickOutput {
        self.heartbeat(custom_mode, armed);
        let p = self.position;
        self.position_at(p);
        // A real tag's range is never the same twice in a row (that is a stuck tag).
        self.fresh_range(7.0 + 0.001 * (self.t * 10.0).sin());
        self.tick()
    }

    /// Healthy periods until `phase`, at most `limit` of them.
    pub(super) fn healthy_until(
        &mut self,
        custom_mode: u32,
        armed: bool,
        phase: Phase,
        limit: usize,
    ) {
        for _ in 0..limit {
            self.healthy(custom_mode, armed);
            if self.control.phase() == phase {
                return;
            }
        }
        panic!(
            "not in {phase:?} after {limit} periods (in {:?})",
            self.control.phase()
        );
    }
}

/// The failsafe of the period's record, by its recorded name.
pub(super) fn failsafe_name(out: &TickOutput) -> Option<&'static str> {
    out.record.failsafe.map(crate::safety::Failsafe::name)
}

pub(super) fn setpoints(out: &TickOutput) -> Vec<[f64; 3]> {
    out.sends
        .iter()
        .filter_map(|s| match s {
            Outgoing::Setpoint { velocity_m_s, .. } => Some(*velocity_m_s),
            _ => None,
        })
        .collect()
}

pub(super) fn commands(out: &TickOutput) -> Vec<VehicleCommand> {
    out.sends
        .iter()
        .filter_map(|s| match s {
            Outgoing::Command { command, .. } => match command {
                VehicleCommand::MessageInterval { .. } => None,
                other => Some(*other),
            },
            _ => None,
        })
        .collect()
}

/// The first commands the controller sends within `limit` healthy, armed periods in
/// `custom_mode` (none: empty).
pub(super) fn first_commands(b: &mut Bench, custom_mode: u32, limit: usize) -> Vec<VehicleCommand> {
    for _ in 0..limit {
        let sent = commands(&b.healthy(custom_mode, true));
        if !sent.is_empty() {
            return sent;
        }
    }
    Vec::new()
}

pub(super) fn offboard_request() -> Vec<VehicleCommand> {
    vec![VehicleCommand::SetMode {
        mode: FlightMode::External,
        armed: true,
    }]
}

pub(super) fn logged(out: &TickOutput, needle: &str) -> bool {
    out.logs.iter().any(|l| l.text.contains(needle))
}

pub(super) fn pilot_px4() -> Bench {
    Bench::new(AutopilotKind::Px4, &mission(2, "engage = \"pilot\""))
}

#[test]
fn waits_for_the_vehicle_then_for_fresh_ranges_and_position() {
    let mut b = pilot_px4();
    b.tick();
    assert_eq!(b.control.phase(), Phase::WaitVehicle);
    b.heartbeat(PX4_POSCTL, false);
    b.tick();
    assert_eq!(b.control.phase(), Phase::WaitRanges);
    // A position alone is not enough; a range that is already too old is not either.
    b.position_at([0.0, 0.0, -2.5]);
    b.range = Some(RangeReading {
        range_m: 7.0,
        rx_s: b.t - 0.6,
    });
    b.tick();
    assert_eq!(b.control.phase(), Phase::WaitRanges);
    b.position_at([0.0, 0.0, -2.5]);
    b.fresh_range(7.0);
    b.tick();
    assert_eq!(b.control.phase(), Phase::Ready);
}

#[test]
fn pilot_engage_starts_docking_with_saturated_setpoints_and_altitude_hold() {
    let mut b = pilot_px4();
    b.healthy_until(PX4_POSCTL, true, Phase::Ready, 5);
    // PX4 in Ready: zero setpoints stream so that OFFBOARD can be accepted.
    let out = b.healthy(PX4_POSCTL, true);
    assert_eq!(setpoints(&out), vec![[0.0; 3]]);
    assert!(commands(&out).is_empty(), "pilot engage never commands");
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docking, 20);
    // 1.5 m below the 2.5 m flight altitude: the hold climbs at its share of U.
    b.position = [0.0, 0.0, -1.0];
    let mut seen = 0;
    for _ in 0..50 {
        let out = b.healthy(PX4_OFFBOARD, true);
        for v in setpoints(&out) {
            let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            assert!(norm <= 0.75 + 1e-12, "|v| = {norm} exceeds U");
            // Climbing, at most at its share of U (0.375 m/s) before the joint clamp to U.
            assert!(
                v[2] < -0.2 && v[2] >= -0.375 - 1e-12,
                "altitude hold vz = {}",
                v[2]
            );
            seen += 1;
        }
        assert_eq!(out.record.sent_m_s, setpoints(&out).last().copied());
    }
    assert_eq!(seen, 50, "one setpoint per period");
    // At the flight altitude the hold commands no vertical speed at all.
    b.position = [b.position[0], b.position[1], -2.5];
    let out = b.healthy(PX4_OFFBOARD, true);
    assert_eq!(setpoints(&out).first().map(|v| v[2]), Some(0.0));
}

#[test]
fn pilot_override_pauses_without_docking_setpoints_and_reengage_resumes() {
    let mut b = Bench::new(AutopilotKind::ArduPilot, &mission(2, "engage = \"pilot\""));
    b.healthy_until(APM_GUIDED, true, Phase::Docking, 20);
    let out = b.healthy(APM_GUIDED, true);
    assert_eq!(setpoints(&out).len(), 1);
    // The pilot switches to LOITER: ArduPilot gets nothing at all.
    let out = b.healthy(APM_LOITER, true);
    assert_eq!(b.control.phase(), Phase::Paused);
    assert_eq!(failsafe_name(&out), Some("pilot_override"));
    assert!(setpoints(&out).is_empty());
    assert!(commands(&out).is_empty(), "never fight the pilot");
    for _ in 0..20 {
        assert!(setpoints(&b.healthy(APM_LOITER, true)).is_empty());
    }
    let out = b.healthy(APM_GUIDED, true);
    assert_eq!(b.control.phase(), Phase::Docking);
    assert!(logged(&out, "re-engaged"));
    assert_eq!(setpoints(&out).len(), 1);
}

#[test]
fn px4_pilot_override_keeps_a_zero_stream_so_offboard_can_resume() {
    let mut b = pilot_px4();
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docking, 20);
    let out = b.healthy(PX4_POSCTL, true);
    assert_eq!(b.control.phase(), Phase::Paused);
    assert_eq!(setpoints(&out), vec![[0.0; 3]]);
    assert_eq!(out.record.sent_m_s, Some([0.0; 3]));
}

#[test]
fn stale_range_stale_position_lost_link_and_non_finite_range_stop_with_zero_velocity() {
    let mut b = pilot_px4();
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docking, 20);
    // Range stale: heartbeat and position keep coming, the range does not.
    for _ in 0..6 {
        b.heartbeat(PX4_OFFBOARD, true);
        let p = b.position;
        b.position_at(p);
        b.tick();
    }
    let out = b.tick();
    assert_eq!(failsafe_name(&out), Some("range_stale"));
    assert_eq!(setpoints(&out), vec![[0.0; 3]]);
    assert_eq!(out.record.k, None, "the core is not stepped");
    // Position stale.
    for _ in 0..6 {
        b.heartbeat(PX4_OFFBOARD, true);
        b.fresh_range(7.0);
        b.tick();
    }
    let out = b.tick();
    assert_eq!(failsafe_name(&out), Some("position_stale"));
    assert_eq!(setpoints(&out), vec![[0.0; 3]]);
    // Healthy again: it flies.
    let out = b.healthy(PX4_OFFBOARD, true);
    assert_eq!(out.record.failsafe, None);
    assert!(out.record.k.is_some());
    // A NaN range.
    b.heartbeat(PX4_OFFBOARD, true);
    let p = b.position;
    b.position_at(p);
    b.fresh_range(f64::NAN);
    let out = b.tick();
    assert_eq!(failsafe_name(&out), Some("non_finite"));
    assert_eq!(setpoints(&out), vec![[0.0; 3]]);
    // Link lost: no heartbeat for longer than link_timeout_s (3 s).
    for _ in 0..32 {
        let p = b.position;
        b.position_at(p);
        b.fresh_range(7.0);
        b.tick();
    }
    let out = b.tick();
    assert_eq!(failsafe_name(&out), Some("link_lost"));
    assert_eq!(setpoints(&out), vec![[0.0; 3]]);
    assert_eq!(
        b.control.phase(),
        Phase::Docking,
        "link loss holds, it does not abort"
    );
}

#[test]
fn geofence_aborts_with_on_abort_and_ends_when_the_vehicle_shows_the_mode() {
    let mut b = Bench::new(
        AutopilotKind::ArduPilot,
        &mission(
            2,
            "engage = \"pilot\"\nmax_distance_m = 5.0\non_abort = \"rtl\"",
        ),
    );
    b.healthy_until(APM_GUIDED, true, Phase::Docking, 20);
    b.position = [5.5, 0.0, -2.5];
    let out = b.healthy(APM_GUIDED, true);
    assert_eq!(failsafe_name(&out), Some("geofence"));
    assert_eq!(b.control.phase(), Phase::Finishing);
    let out = b.healthy(APM_GUIDED, true);
    assert_eq!(
        commands(&out),
        vec![VehicleCommand::SetMode {
            mode: FlightMode::ReturnToLaunch,
            armed: true
        }]
    );
    assert_eq!(out.exit, None);
    let out = b.healthy(APM_RTL, true);
    assert_eq!(out.exit, Some(ExitReason::Aborted(abort("geofence"))));
}

#[test]
fn mission_timeout_aborts() {
    let mut b = pilot_px4_with("engage = \"pilot\"\nmission_timeout_s = 2.0");
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docking, 20);
    let engaged_at = b.t - PERIOD_S;
    let mut aborted = None;
    for _ in 0..40 {
        let t = b.t;
        let out = b.healthy(PX4_OFFBOARD, true);
        if b.control.phase() == Phase::Finishing {
            aborted = Some((t, out));
            break;
        }
    }
    let (t, out) = aborted.expect("no mission timeout");
    assert_eq!(failsafe_name(&out), Some("mission_timeout"));
    assert!((t - engaged_at - 2.0).abs() <= PERIOD_S + 1e-9, "at {t}");
    hands_over_to_hold_and_ends(&mut b, ExitReason::Aborted(abort("mission_timeout")));
}

/// Finishing on PX4: the next period asks for Hold; once the vehicle shows it, the mission
/// ends with `reason`.
fn hands_over_to_hold_and_ends(b: &mut Bench, reason: ExitReason) {
    let out = b.healthy(PX4_OFFBOARD, true);
    assert_eq!(
        commands(&out),
        vec![VehicleCommand::SetMode {
            mode: FlightMode::Hold,
            armed: true
        }]
    );
    let out = b.healthy(PX4_LOITER, true);
    assert_eq!(out.exit, Some(reason));
}

fn pilot_px4_with(service: &str) -> Bench {
    Bench::new(AutopilotKind::Px4, &mission(2, service))
}

#[test]
fn docked_lands_and_finishes_when_the_vehicle_disarms() {
    // A threshold no estimate misses and no hold: docked at the first step.
    let mut b = pilot_px4_with(
        "engage = \"pilot\"\ndocked_threshold_m = 1000.0\ndocked_hold_s = 0.05\non_docked = \"land\"\nlanding = \"plain\"",
    );
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docking, 20);
    b.healthy(PX4_OFFBOARD, true);
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docked, 3);
    let out = b.healthy(PX4_OFFBOARD, true);
    assert_eq!(b.control.phase(), Phase::Finishing);
    assert_eq!(setpoints(&out), vec![[0.0; 3]]);
    let out = b.healthy(PX4_OFFBOARD, true);
    assert_eq!(commands(&out), vec![VehicleCommand::Land]);
    let out = b.healthy(PX4_OFFBOARD, false);
    assert_eq!(out.exit, Some(ExitReason::Finished));
}

/// Defect: NAV_TAKEOFF param7 carried the altitude above home, which PX4 reads as AMSL.
#[test]
fn px4_auto_engage_takes_off_to_home_amsl_plus_the_mission_altitude() {
    let mut b = Bench::new(
        AutopilotKind::Px4,
        &mission(2, "engage = \"auto\"\ntakeoff_alt_m = 5.0"),
    );
    b.position = [0.0, 0.0, 0.0];
    b.healthy_until(PX4_POSCTL, false, Phase::Ready, 5);
    let out = b.healthy(PX4_POSCTL, false);
    assert_eq!(b.control.phase(), Phase::Engaging);
    assert_eq!(commands(&out), vec![VehicleCommand::Arm]);
    b.ack(400, AckResult::Accepted);
    // Armed, home not yet known: ask for it rather than guess.
    let out = b.healthy(PX4_POSCTL, true);
    assert_eq!(
        commands(&out),
        vec![VehicleCommand::RequestMessage { message_id: 242 }]
    );
    b.event(VehicleEvent::Home {
        system_id: 1,
        altitude_amsl_m: 488.0,
    });
    let out = b.healthy(PX4_POSCTL, true);
    assert_eq!(
        commands(&out),
        vec![VehicleCommand::Takeoff { param7_m: 493.0 }]
    );
    b.ack(22, AckResult::Accepted);
    // Climbing in AUTO.TAKEOFF: nothing more is sent.
    b.position = [0.0, 0.0, -2.0];
    for _ in 0..40 {
        assert!(commands(&b.healthy(PX4_TAKEOFF, true)).is_empty());
    }
    // Above 80 % of 5 m and settled for the hold time: OFFBOARD.
    b.position = [0.0, 0.0, -4.2];
    assert_eq!(first_commands(&mut b, PX4_LOITER, 15), offboard_request());
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docking, 20);
}

#[test]
fn px4_holding_after_a_short_climb_is_waited_for_not_sent_another_takeoff() {
    // The default 2.5 m climb ends in under 3 s; PX4 then switches to Hold, and the vehicle
    // needs the settle time before it counts as airborne. That wait is not a failed take-off.
    let mut b = px4_auto_on_the_ground_with_home();
    let out = b.healthy(PX4_POSCTL, true);
    assert!(matches!(
        commands(&out)[..],
        [VehicleCommand::Takeoff { .. }]
    ));
    b.ack(22, AckResult::Accepted);
    b.position = [0.0, 0.0, -2.0];
    b.landed = Some(LandedState::InAir);
    for _ in 0..25 {
        assert!(commands(&b.healthy(PX4_TAKEOFF, true)).is_empty());
    }
    b.position = [0.0, 0.0, -2.5];
    assert_eq!(first_commands(&mut b, PX4_LOITER, 30), offboard_request());
}

/// Defect (fault matrix, 20 % MAVLink loss on PX4): the NAV_TAKEOFF's ACK was lost, the engage
/// sent it again while the vehicle climbed, PX4 answered the airborne take-off by holding at
/// 1 m, and after two more the mission aborted `takeoff_failed`.
#[test]
fn a_takeoff_whose_ack_is_lost_is_not_sent_again_and_a_climb_held_short_is_finished() {
    let mut b = px4_auto_on_the_ground_with_home();
    let is_takeoff = |c: &VehicleCommand| matches!(c, VehicleCommand::Takeoff { .. });
    let out = b.healthy(PX4_POSCTL, true);
    assert!(commands(&out).iter().any(is_takeoff));
    // No ACK, and the heartbeats that would show AUTO.TAKEOFF are lost too (the last one said
    // POSCTL); the landing detector says TAKEOFF, then IN_AIR while still climbing.
    b.down_speed = -0.5;
    for i in 0..30 {
        b.landed = Some(if i < 15 {
            LandedState::Takeoff
        } else {
            LandedState::InAir
        });
        b.position = [0.0, 0.0, -0.05 * f64::from(i)];
        let out = b.healthy(PX4_POSCTL, true);
        // Nothing at all: a second NAV_TAKEOFF would make PX4 hold, OFFBOARD would cut the
        // climb short.
        assert_eq!(commands(&out), vec![], "period {i} of the climb");
    }
    // PX4 held where it was, at 1.5 m of 2.5 m: OFFBOARD, never another take-off.
    b.down_speed = 0.0;
    assert_eq!(first_commands(&mut b, PX4_LOITER, 10), offboard_request());
    b.ack(176, AckResult::Accepted);
    // Under OFFBOARD the engage setpoints climb the rest; flown as commanded, the vehicle
    // reaches the altitude, settles and docks.
    let mut climbed = false;
    for _ in 0..200 {
        let out = b.healthy(PX4_OFFBOARD, true);
        if b.control.phase() == Phase::Docking {
            break;
        }
        let [sp] = setpoints(&out)[..] else {
            panic!(
                "one setpoint per period while engaging, got {:?}",
                setpoints(&out)
            );
        };
        climbed |= sp[2] < -0.1;
        b.position[2] += sp[2] * PERIOD_S;
    }
    assert!(climbed, "no climb was commanded");
    assert_eq!(b.control.phase(), Phase::Docking);
    assert!(b.position[2] < -0.8 * 2.5, "docking from {:?}", b.position);
}

#[test]
fn ardupilot_auto_engage_is_guided_arm_takeoff_relative_to_home() {
    let mut b = Bench::new(
        AutopilotKind::ArduPilot,
        &mission(2, "engage = \"auto\"\ntakeoff_alt_m = 5.0"),
    );
    b.position = [0.0, 0.0, 0.0];
    b.healthy_until(APM_STABILIZE, false, Phase::Ready, 5);
    let out = b.healthy(APM_STABILIZE, false);
    assert!(
        setpoints(&out).is_empty(),
        "no velocity target to ArduPilot"
    );
    assert_eq!(
        commands(&out),
        vec![VehicleCommand::SetMode {
            mode: FlightMode::External,
            armed: false
        }]
    );
    let out = b.healthy(APM_GUIDED, false);
    assert_eq!(commands(&out), vec![VehicleCommand::Arm]);
    let out = b.healthy(APM_GUIDED, true);
    assert_eq!(
        commands(&out),
        vec![VehicleCommand::Takeoff { param7_m: 5.0 }]
    );
    b.ack(22, AckResult::Accepted);
    // Climbing: never a second take-off (ArduCopter refuses it in the air).
    b.position = [0.0, 0.0, -1.0];
    for _ in 0..50 {
        let out = b.healthy(APM_GUIDED, true);
        assert!(commands(&out).is_empty());
        assert!(setpoints(&out).is_empty());
    }
    b.position = [0.0, 0.0, -4.5];
    b.healthy_until(APM_GUIDED, true, Phase::Docking, 20);
}

/// Defect: the Engaging phase had no timeout; a take-off that never completes looped forever.
#[test]
fn engaging_times_out_with_a_clear_abort() {
    let mut b = Bench::new(
        AutopilotKind::Px4,
        &mission(2, "engage = \"auto\"\nengage_timeout_s = 5.0"),
    );
    b.position = [0.0, 0.0, 0.0];
    b.healthy_until(PX4_POSCTL, false, Phase::Ready, 5);
    // The vehicle refuses to arm, for ever.
    let mut started = None;
    let mut aborted = None;
    for _ in 0..80 {
        b.ack(400, AckResult::Denied);
        let t = b.t;
        let out = b.healthy(PX4_POSCTL, false);
        match b.control.phase() {
            Phase::Engaging => {
                started.get_or_insert(t);
            }
            Phase::Finishing => {
                aborted = Some((t, out));
                break;
            }
            _ => {}
        }
    }
    let started = started.expect("never engaging");
    let (t, out) = aborted.expect("engaging never timed out");
    let after = t - started;
    assert!(
        after > 5.0 && after <= 5.0 + PERIOD_S + 1e-9,
        "aborted {after} s after engaging"
    );
    assert!(logged(&out, "engage timed out after 5 s"), "{:?}", out.logs);
    // A disarmed vehicle needs no hand-over: the mission ends at once.
    let out = b.healthy(PX4_POSCTL, false);
    assert_eq!(out.exit, Some(ExitReason::Aborted(abort("engage_timeout"))));
}

/// Defect: commands were re-sent every second whatever the vehicle answered.
#[test]
fn commands_wait_on_the_ack_retry_with_backoff_and_report_refusals() {
    let mut b = Bench::new(
        AutopilotKind::ArduPilot,
        &mission(2, "engage = \"auto\"\nengage_timeout_s = 100.0"),
    );
    b.position = [0.0, 0.0, 0.0];
    b.healthy_until(APM_STABILIZE, false, Phase::Ready, 5);
    let mut sent_at = Vec::new();
    // No ACK at all: sent at once, then after 1 s, 2 s, 4 s, 4 s.
    for _ in 0..130 {
        let t = b.t;
        let out = b.healthy(APM_STABILIZE, false);
        if !commands(&out).is_empty() {
            sent_at.push(t);
        }
    }
    let gaps: Vec<f64> = sent_at.windows(2).map(|w| w[1] - w[0]).collect();
    assert!(gaps.len() >= 4, "sent at {sent_at:?}");
    for (gap, want) in gaps.iter().zip([1.0, 2.0, 4.0, 4.0]) {
        assert!((gap - want).abs() < PERIOD_S + 1e-9, "gaps {gaps:?}");
    }
    // A refusal is reported with its MAV_RESULT and retried only after a back-off.
    let mut b = Bench::new(
        AutopilotKind::ArduPilot,
        &mission(2, "engage = \"auto\"\nengage_timeout_s = 100.0"),
    );
    b.position = [0.0, 0.0, 0.0];
    b.healthy_until(APM_STABILIZE, false, Phase::Ready, 5);
    let out = b.healthy(APM_STABILIZE, false);
    assert_eq!(commands(&out).len(), 1);
    b.ack(176, AckResult::Denied);
    let out = b.healthy(APM_STABILIZE, false);
    assert!(
        out.logs
            .iter()
            .any(|l| l.level == Severity::Warning && l.text.contains("MAV_RESULT_DENIED")),
        "{:?}",
        out.logs
    );
    assert!(commands(&out).is_empty());
    let mut retried = None;
    for i in 0..30 {
        if !commands(&b.healthy(APM_STABILIZE, false)).is_empty() {
            retried = Some(i);
            break;
        }
    }
    assert!(
        retried.is_some_and(|i| i >= 8),
        "retried after {retried:?} periods"
    );
    // Accepted, but the heartbeat never shows GUIDED: sent again after the confirm timeout.
    b.ack(176, AckResult::Accepted);
    let mut periods = 0;
    while commands(&b.healthy(APM_STABILIZE, false)).is_empty() {
        periods += 1;
        assert!(periods < 60, "never re-sent an unconfirmed command");
    }
    assert!(periods >= 28, "re-sent after {periods} periods");
}

#[test]
fn shutdown_sends_zero_then_hands_the_vehicle_to_its_hold() {
    let mut b = pilot_px4();
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docking, 20);
    b.healthy(PX4_OFFBOARD, true);
    let out = b.tick_with(true);
    assert_eq!(setpoints(&out), vec![[0.0; 3]]);
    assert_eq!(
        commands(&out),
        vec![VehicleCommand::SetMode {
            mode: FlightMode::Hold,
            armed: true
        }]
    );
    let zero_first = matches!(out.sends.first(), Some(Outgoing::Setpoint { .. }));
    assert!(zero_first, "the zero setpoint goes first");
    assert_eq!(out.exit, Some(ExitReason::Shutdown));
}

#[test]
fn logs_modes_by_their_documented_names() {
    let mut b = Bench::new(AutopilotKind::ArduPilot, &mission(2, "engage = \"pilot\""));
    b.heartbeat(APM_GUIDED, false);
    let out = b.tick();
    assert!(
        logged(&out, "vehicle mode GUIDED, disarmed"),
        "{:?}",
        out.logs
    );
    b.heartbeat(APM_STABILIZE, true);
    let out = b.tick();
    assert!(
        logged(&out, "vehicle mode STABILIZE, armed"),
        "{:?}",
        out.logs
    );
}

#[test]
fn a_second_vehicle_is_ignored_once_the_first_is_pinned() {
    let mut b = pilot_px4();
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docking, 20);
    // System 2 claims POSCTL and a far-away position: neither changes anything.
    b.event(VehicleEvent::Heartbeat {
        system_id: 2,
        kind: AutopilotKind::Px4,
        armed: false,
        custom_mode: PX4_POSCTL,
        mode: FlightMode::Other(PX4_POSCTL),
    });
    b.event(VehicleEvent::Position {
        system_id: 2,
        time_boot_ms: 0,
        position_m: [100.0, 100.0, 0.0],
        velocity_m_s: [0.0; 3],
    });
    let out = b.tick();
    assert_eq!(b.control.phase(), Phase::Docking);
    assert_eq!(out.record.p_m, Some(b.position));
}

#[test]
fn records_carry_the_inputs_and_exactly_what_was_sent() {
    let mut b = pilot_px4();
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docking, 20);
    b.heartbeat(PX4_OFFBOARD, true);
    b.fresh_range(6.5);
    let input_events = b.events.clone();
    let out = b.tick();
    let input = out.record.input.as_ref().expect("input recorded");
    assert_eq!(input.events, input_events);
    assert_eq!(input.range.map(|r| r.range_m), Some(6.5));
    assert_eq!(out.record.sent, out.sends);
    // Two controllers fed the same inputs decide the same, bit for bit (what replay relies on).
    let m = mission(2, "engage = \"pilot\"");
    let mut a = Bench::new(AutopilotKind::Px4, &m);
    let mut c = Bench::new(AutopilotKind::Px4, &m);
    for i in 0..60 {
        let mode = if i < 3 { PX4_POSCTL } else { PX4_OFFBOARD };
        let oa = a.healthy(mode, true);
        let oc = c.healthy(mode, true);
        assert_eq!(
            serde_json::to_string(&oa.sends).unwrap(),
            serde_json::to_string(&oc.sends).unwrap()
        );
    }
}

#[test]
fn counters_are_logged_at_exit() {
    let mut b = pilot_px4();
    b.healthy(PX4_POSCTL, false);
    let out = b.control.tick(TickInput {
        t_s: b.t,
        range: None,
        events: Vec::new(),
        shutdown: true,
        counters: Counters {
            link_parse_errors: 3,
            ..Counters::default()
        },
        peer_ranges: Vec::new(),
    });
    let line = out
        .logs
        .iter()
        .find(|l| l.text.starts_with("counters:"))
        .expect("no counters line at exit");
    assert!(line.text.contains("parse_errors 3"), "{}", line.text);
    assert_eq!(line.level, Severity::Warning);
}

#[test]
fn horizontal_range_removes_the_vertical_separation() {
    assert!((horizontal_range(5.0, 3.0) - 4.0).abs() < 1e-12);
    assert_eq!(horizontal_range(2.0, 3.0), 0.0);
    assert_eq!(horizontal_range(7.0, 0.0), 7.0);
}

#[test]
fn clamp_speed_never_exceeds_the_bound() {
    let v = clamp_speed(crate::geometry::Ned::new(3.0, 4.0, 0.0), 0.75);
    assert!((v.norm() - 0.75).abs() < 1e-12);
    let small = crate::geometry::Ned::new(0.1, 0.0, 0.0);
    assert_eq!(clamp_speed(small, 0.75), small);
}

/// Issue: on ArduCopter a velocity target during the pilot's take-off replaces it, and the
/// landed vehicle disarms itself. Nothing is sent until the vehicle is airborne and settled.
#[test]
fn pilot_engage_waits_for_an_airborne_settled_vehicle() {
    let mut b = Bench::new(AutopilotKind::ArduPilot, &mission(2, "engage = \"pilot\""));
    b.position = [0.0, 0.0, 0.0];
    b.landed = Some(LandedState::OnGround);
    b.healthy_until(APM_GUIDED, false, Phase::Ready, 5);
    // GUIDED and armed, on the ground: wait, say why once, send nothing.
    let mut waiting_lines = 0;
    for _ in 0..30 {
        let out = b.healthy(APM_GUIDED, true);
        assert!(
            out.sends
                .iter()
                .all(|s| !matches!(s, Outgoing::Setpoint { .. }))
        );
        assert!(commands(&out).is_empty());
        waiting_lines += out
            .logs
            .iter()
            .filter(|l| l.text.contains("waiting for take-off"))
            .count();
    }
    assert_eq!(waiting_lines, 1);
    assert_eq!(b.control.phase(), Phase::Ready);
    // The pilot's take-off climbs through 2 m, in the air: still nothing.
    b.landed = Some(LandedState::InAir);
    b.position = [0.0, 0.0, -2.0];
    b.down_speed = -1.0;
    for _ in 0..30 {
        assert!(setpoints(&b.healthy(APM_GUIDED, true)).is_empty());
    }
    // Settled at the pilot's 3 m: docking starts after the hold time (1 s).
    b.position = [0.0, 0.0, -3.0];
    b.down_speed = 0.0;
    let mut periods = 0;
    while b.control.phase() != Phase::Docking {
        b.healthy(APM_GUIDED, true);
        periods += 1;
        assert!(periods < 30, "never started docking");
    }
    assert!(periods >= 10, "started after {periods} periods");
}

/// A PX4 on the ground, landing detector saying so, home known, engage = "auto", Ready.
fn px4_auto_on_the_ground_with_home() -> Bench {
    let mut b = Bench::new(
        AutopilotKind::Px4,
        &mission(2, "engage = \"auto\"\nengage_timeout_s = 100.0"),
    );
    b.position = [0.0, 0.0, 0.0];
    b.landed = Some(LandedState::OnGround);
    b.healthy_until(PX4_POSCTL, false, Phase::Ready, 5);
    b.event(VehicleEvent::Home {
        system_id: 1,
        altitude_amsl_m: 100.0,
    });
    b
}

/// Issue: PX4's altitude estimate climbs while the motors spin on the ground; the landing
/// detector, not the estimate, decides.
#[test]
fn a_drifting_altitude_estimate_on_the_ground_is_not_airborne() {
    let mut b = px4_auto_on_the_ground_with_home();
    b.position = [0.0, 0.0, -2.2];
    for _ in 0..100 {
        let out = b.healthy(PX4_LOITER, true);
        assert!(
            !commands(&out).iter().any(|c| matches!(
                c,
                VehicleCommand::SetMode {
                    mode: FlightMode::External,
                    ..
                }
            )),
            "OFFBOARD requested for a vehicle on the ground"
        );
        assert_ne!(b.control.phase(), Phase::Docking);
    }
}

#[test]
fn take_off_attempts_are_bounded() {
    let mut b = px4_auto_on_the_ground_with_home();
    // Armed; every NAV_TAKEOFF is accepted and nothing happens (PX4: "Already higher than
    // takeoff altitude"). Each is re-sent after the take-off confirmation timeout (10 s).
    let mut takeoffs = 0;
    for _ in 0..500 {
        let out = b.healthy(PX4_LOITER, true);
        let sent = commands(&out)
            .iter()
            .filter(|c| matches!(c, VehicleCommand::Takeoff { .. }))
            .count();
        if sent > 0 {
            b.ack(22, AckResult::Accepted);
        }
        takeoffs += sent;
        if out.exit.is_some() || b.control.phase() == Phase::Finishing {
            break;
        }
    }
    assert_eq!(takeoffs, 3);
    assert_eq!(b.control.phase(), Phase::Finishing);
    // Hand-over to Hold, then the mission ends with its own reason.
    b.healthy(PX4_LOITER, true);
    let out = b.healthy(PX4_LOITER, true);
    assert_eq!(out.exit, Some(ExitReason::Aborted(abort("takeoff_failed"))));
}

/// Defect (fault matrix, 20 % MAVLink loss on PX4, 2 of 7 runs): three NAV_TAKEOFFs lost on
/// the way to the vehicle, each re-sent after its ACK timeout, and the engage aborted
/// `takeoff_failed` with the vehicle armed on the ground, having done nothing. A re-send after
/// an ACK that never came is not a take-off attempt; the engage timeout bounds them.
#[test]
fn take_off_sends_without_an_ack_are_not_attempts_and_the_engage_timeout_bounds_them() {
    let mut b = px4_auto_on_the_ground_with_home();
    let takeoffs_in = |out: &TickOutput| {
        commands(out)
            .iter()
            .filter(|c| matches!(c, VehicleCommand::Takeoff { .. }))
            .count()
    };
    // Six sends lost on the way (no ACK, nothing climbs), then the vehicle answers every one
    // by accepting it and not climbing: three answered attempts, then takeoff_failed.
    let (mut unanswered, mut answered) = (0, 0);
    let mut exit = None;
    for _ in 0..2000 {
        let out = b.healthy(PX4_LOITER, true);
        for _ in 0..takeoffs_in(&out) {
            if unanswered < 6 {
                unanswered += 1;
            } else {
                answered += 1;
                b.ack(22, AckResult::Accepted);
            }
        }
        assert!(
            !logged(&out, "take-off failed") || answered == 3,
            "aborted after {unanswered} unanswered and {answered} answered sends"
        );
        if out.exit.is_some() || b.control.phase() == Phase::Finishing {
            exit = Some(b.control.phase());
            break;
        }
    }
    assert_eq!((unanswered, answered), (6, 3));
    assert_eq!(exit, Some(Phase::Finishing));

    // Nothing ever answered: the sends go on, backed off, until the engage timeout (100 s),
    // whose message says what went unanswered.
    let mut b = px4_auto_on_the_ground_with_home();
    let mut sends = 0;
    for _ in 0..3000 {
        let out = b.healthy(PX4_LOITER, true);
        sends += takeoffs_in(&out);
        if logged(&out, "engage timed out") {
            assert!(
                logged(
                    &out,
                    &format!("NAV_TAKEOFF sent {sends} time(s) without a COMMAND_ACK")
                ),
                "{:?}",
                out.logs
            );
            assert!(!logged(&out, "take-off failed"));
            assert!(sends > 20, "{sends} sends in 100 s");
            b.healthy(PX4_LOITER, true);
            let out = b.healthy(PX4_LOITER, true);
            assert_eq!(out.exit, Some(ExitReason::Aborted(abort("engage_timeout"))));
            return;
        }
        assert!(
            !logged(&out, "take-off failed"),
            "after {sends} unanswered sends"
        );
    }
    panic!("no engage timeout after {sends} unanswered take-off sends");
}

#[test]
fn a_vehicle_that_disarms_itself_while_engaging_is_not_re_armed() {
    let mut b = Bench::new(AutopilotKind::ArduPilot, &mission(2, "engage = \"auto\""));
    b.position = [0.0, 0.0, 0.0];
    b.healthy_until(APM_GUIDED, false, Phase::Ready, 5);
    b.healthy(APM_GUIDED, false);
    b.healthy(APM_GUIDED, true);
    // DISARM_DELAY: the vehicle disarms itself on the ground.
    let out = b.healthy(APM_GUIDED, false);
    assert!(
        logged(&out, "disarmed itself while engaging"),
        "{:?}",
        out.logs
    );
    assert!(!commands(&out).contains(&VehicleCommand::Arm));
    let out = b.healthy(APM_GUIDED, false);
    assert!(!commands(&out).contains(&VehicleCommand::Arm));
    assert_eq!(
        out.exit,
        Some(ExitReason::Aborted(abort("disarmed_while_engaging")))
    );
}

/// Issue: a disarm mid-mission was a "pilot override" that stayed paused until the mission
/// timeout.
#[test]
fn disarm_or_landing_during_the_mission_ends_it_with_its_own_reason() {
    let mut b = pilot_px4();
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docking, 20);
    let out = b.healthy(PX4_OFFBOARD, false);
    assert!(logged(&out, "the vehicle disarmed during the mission"));
    assert_ne!(
        out.record.failsafe.map(crate::safety::Failsafe::name),
        Some("pilot_override")
    );
    let out = b.healthy(PX4_OFFBOARD, false);
    assert_eq!(
        out.exit,
        Some(ExitReason::Aborted(abort("vehicle_disarmed")))
    );

    let mut b = pilot_px4();
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docking, 20);
    b.landed = Some(LandedState::OnGround);
    let out = b.healthy(PX4_OFFBOARD, true);
    assert!(logged(&out, "the vehicle landed during the mission"));
    assert_eq!(b.control.phase(), Phase::Finishing);
}

// ---- Formation agents: the same controller flying one agent of a formation mission. ----

use super::formation_law::PeerRange;
use crate::autopilot::formation_wire::FormationState;
use crate::formation::mission::FormationMission;

/// Agent 1 ranges to the landmark (anchor 0); agent 2 to agent 1 only, whose tag is 7.
const FORMATION: &str = r#"
[mission]
mode = "formation"
dimension = 2
period_s = 0.1
max_speed_m_s = 0.75
neighbor_timeout_s = 1.0
[estimator]
kind = "paper"
[gains]
gamma = 10.0
beta = 2.0
c = 1.0
[triggers]
count = 2
[[agents]]
id = 1
tag_id = 7
offset_m = [0.0, 10.0]
excitation_period_steps = 24
neighbors = [{ id = 0, weight = 0.25 }]
[[agents]]
id = 2
offset_m = [-10.0, 0.0]
excitation_period_steps = 36
neighbors = [{ id = 1, weight = 0.25 }]
[autopilot]
url = "udpin:127.0.0.1:14540"
[uwb]
port = "/dev/null"
[service]
engage = "pilot"
"#;

/// One formation agent and its scripted vehicle, tag and network on a fake clock.
struct AgentBench {
    control: MissionControl,
    system_id: u8,
    /// Our vehicle's reported position (NED, m).
    position: [f64; 3],
    t: f64,
    events: Vec<TimedEvent>,
    peer_ranges: Vec<PeerRange>,
}

impl AgentBench {
    fn new(index: usize) -> Self {
        Self::of(FORMATION, index)
    }

    fn of(text: &str, index: usize) -> Self {
        let mission = FormationMission::from_toml_str(text).unwrap();
        Self {
            control: MissionControl::formation(&mission, index).unwrap(),
            system_id: mission.vehicles[index].service.system_id.get(),
            position: [0.0, 0.0, -2.5],
            t: 0.0,
            events: Vec::new(),
            peer_ranges: Vec::new(),
        }
    }

    fn event(&mut self, event: VehicleEvent) {
        self.events.push(TimedEvent {
            at_s: self.t,
            component_id: 1,
            event,
        });
    }

    fn heartbeat_from(&mut self, system_id: u8, custom_mode: u32, armed: bool) {
        self.event(VehicleEvent::Heartbeat {
            system_id,
            kind: AutopilotKind::Px4,
            armed,
            custom_mode,
            mode: FlightMode::decode(AutopilotKind::Px4, custom_mode),
        });
    }

    fn range(&mut self, peer: u32, range_m: f64) {
        self.peer_ranges.retain(|r| r.peer != peer);
        self.peer_ranges.push(PeerRange {
            peer,
            range_m,
            rx_s: self.t,
        });
    }

    /// Agent 1's broadcast, stamped on a clock 100 s behind ours, heard now.
    fn neighbour_state(&mut self) {
        let state = FormationState {
            agent_id: 1,
            time_s: self.t - 100.0,
            position_m: [0.0; 3],
            velocity_m_s: [0.0; 3],
            q_hat_m: Some([3.0, -4.0, 0.0]),
            q_std_m: None,
            ended: false,
        };
        self.event(VehicleEvent::FormationState {
            system_id: 1,
            state,
        });
    }

    /// `periods` periods under OFFBOARD of a follower hearing agent 1 (range 4 m, fresh states).
    fn follow_in_offboard(&mut self, periods: usize) {
        for _ in 0..periods {
            self.range(7, 4.0);
            self.neighbour_state();
            self.tick(PX4_OFFBOARD, true);
        }
    }

    /// One period of our own healthy vehicle (heartbeat, position) with the tag's ranges.
    fn tick(&mut self, custom_mode: u32, armed: bool) -> TickOutput {
        self.heartbeat_from(self.system_id, custom_mode, armed);
        self.event(VehicleEvent::Position {
            system_id: self.system_id,
            time_boot_ms: (self.t * 1000.0) as u32,
            position_m: self.position,
            velocity_m_s: [0.0; 3],
        });
        let out = self.control.tick(TickInput {
            t_s: self.t,
            range: None,
            events: std::mem::take(&mut self.events),
            shutdown: false,
            counters: Counters::default(),
            peer_ranges: self.peer_ranges.clone(),
        });
        self.t += PERIOD_S;
        out
    }
}

fn broadcasts(out: &TickOutput) -> Vec<FormationState> {
    out.sends
        .iter()
        .filter_map(|s| match s {
            Outgoing::FormationState(state) => Some(*state),
            _ => None,
        })
        .collect()
}

fn horizontal(v: [f64; 3]) -> f64 {
    v[0].hypot(v[1])
}

#[test]
fn a_formation_agent_broadcasts_its_state_every_step_it_flies_and_only_then() {
    let mut b = AgentBench::new(0);
    for _ in 0..5 {
        b.range(0, 12.0);
        let out = b.tick(PX4_POSCTL, true);
        assert!(
            broadcasts(&out).is_empty(),
            "not flying yet: nothing to tell"
        );
    }
    assert_eq!(b.control.phase(), Phase::Ready);
    // Engaged; airborne and settled for airborne_hold_s = 1 s before docking starts.
    for _ in 0..20 {
        b.range(0, 12.0);
        let out = b.tick(PX4_OFFBOARD, true);
        if b.control.phase() == Phase::Docking {
            break;
        }
        assert!(
            broadcasts(&out).is_empty(),
            "not flying yet: nothing to tell"
        );
    }
    assert_eq!(b.control.phase(), Phase::Docking);
    for _ in 0..30 {
        b.range(0, 12.0);
        let t = b.t;
        let out = b.tick(PX4_OFFBOARD, true);
        assert_eq!(b.control.phase(), Phase::Docking);
        let sent = broadcasts(&out);
        assert_eq!(sent.len(), 1, "one broadcast per step");
        assert_eq!(sent[0].agent_id, 1);
        assert_eq!(sent[0].time_s, t, "stamped with the step's time");
        assert_eq!(setpoints(&out).len(), 1);
    }
}

/// Told of a height error, a 2-D flight over a ground landmark tracks and ends less sure of its
/// estimate than the same flight untold (`stds`: the estimate's std per period, `None` before
/// it, as recorded or broadcast).
fn assert_told_flight_is_less_sure(told: &[Option<f64>], untold: &[Option<f64>]) {
    let tracked = |s: &[Option<f64>]| s.iter().filter(|v| v.is_some()).count();
    assert!(tracked(untold) > 100, "the untold flight never tracked");
    assert!(tracked(told) > 100, "the told flight never tracked");
    // The docked hold records no estimate: the last period that had one.
    let last = |s: &[Option<f64>]| s.iter().rev().find_map(|v| *v).unwrap();
    assert!(
        last(told) > 1.2 * last(untold),
        "told {} m, untold {} m",
        last(told),
        last(untold)
    );
}

/// Agent 1 of [`FORMATION`] flown by the robust law, 2.5 m above a landmark at (5, 5) whose
/// anchor is `anchor_altitude_m` up, told of a `height_std_m` height error: the std of q̂ it
/// broadcasts, period by period (`None` before its estimate).
fn formation_q_stds_over_2d_flight(height_std_m: f64, anchor_altitude_m: f64) -> Vec<Option<f64>> {
    let text = FORMATION
        .replace(
            "kind = \"paper\"",
            &format!("kind = \"robust\"\nrange_std_m = 0.05\nheight_std_m = {height_std_m}"),
        )
        .replace(
            "engage = \"pilot\"",
            &format!("engage = \"pilot\"\nanchor_altitude_m = {anchor_altitude_m}"),
        );
    let mut b = AgentBench::of(&text, 0);
    let slant = |p: [f64; 3]| {
        ((p[0] - 5.0).powi(2) + (p[1] - 5.0).powi(2) + (p[2] + anchor_altitude_m).powi(2)).sqrt()
    };
    let mut stds = Vec::new();
    for k in 0..400 {
        let p = b.position;
        b.range(0, slant(p) + 0.01 * (k as f64 * 0.7).sin());
        let out = b.tick(if k < 5 { PX4_POSCTL } else { PX4_OFFBOARD }, true);
        if let Some(v) = setpoints(&out).last() {
            b.position = [p[0] + v[0] * PERIOD_S, p[1] + v[1] * PERIOD_S, p[2]];
        }
        stds.push(broadcasts(&out).first().and_then(|s| s.q_std_m));
    }
    stds
}

#[test]
fn a_2d_formation_weighs_its_landmark_range_by_the_projections_height_sensitivity() {
    // WHEN the agent flies 2.5 m above a landmark on the ground, told of a 1 m height error
    let told = formation_q_stds_over_2d_flight(1.0, 0.0);
    let untold = formation_q_stds_over_2d_flight(0.0, 0.0);
    // THEN its landmark range weighs less and its q̂ is less sure of itself
    assert_told_flight_is_less_sure(&told, &untold);
    // WHEN the anchor is at the vehicle's height there is nothing to project, and the same
    // height error changes nothing
    assert_eq!(
        formation_q_stds_over_2d_flight(1.0, 2.5),
        formation_q_stds_over_2d_flight(0.0, 2.5)
    );
}

#[test]
fn a_follower_flies_on_fresh_neighbour_states_and_holds_when_they_stop() {
    let mut b = AgentBench::new(1);
    b.follow_in_offboard(60);
    assert_eq!(b.control.phase(), Phase::Docking);
    // Flying: the law's velocity, the neighbour state 100 s "old" on its sender's clock
    // notwithstanding (clocks are aligned by the smallest latency).
    let mut flying = 0.0f64;
    for _ in 0..10 {
        b.range(7, 4.0);
        b.neighbour_state();
        let out = b.tick(PX4_OFFBOARD, true);
        assert!(!logged(&out, "holding"));
        flying = flying.max(horizontal(setpoints(&out)[0]));
    }
    assert!(flying > 0.1, "the follower flies: |v| = {flying}");
    // WHEN agent 1 falls silent (its ranges still arrive)
    let mut held_after = None;
    for k in 0..30 {
        b.range(7, 4.0);
        let out = b.tick(PX4_OFFBOARD, true);
        if logged(&out, "holding: no fresh state from in-neighbour 1") {
            held_after = Some(k);
        }
        if held_after.is_some() {
            // THEN zero horizontal velocity from then on
            assert_eq!(horizontal(setpoints(&out)[0]), 0.0);
        }
    }
    // … once its newest state is older than neighbor_timeout_s = 1 s (10 periods).
    let k = held_after.expect("the follower never held");
    assert!((9..=11).contains(&k), "held after {k} silent periods");
    // Heard again: it flies on.
    b.range(7, 4.0);
    b.neighbour_state();
    let out = b.tick(PX4_OFFBOARD, true);
    assert!(logged(&out, "all in-neighbours heard: flying"));
}

#[test]
fn a_formation_agent_listens_only_to_its_own_autopilot() {
    let mut b = AgentBench::new(1);
    // Agent 2's companion has system id 2; on the shared network vehicle 1 is heard too.
    b.heartbeat_from(1, PX4_POSCTL, false);
    b.control.tick(TickInput {
        t_s: 0.0,
        range: None,
        events: std::mem::take(&mut b.events),
        shutdown: false,
        counters: Counters::default(),
        peer_ranges: Vec::new(),
    });
    assert_eq!(b.control.phase(), Phase::WaitVehicle);
    b.tick(PX4_POSCTL, false);
    assert_eq!(b.control.phase(), Phase::WaitRanges);
}

#[test]
fn only_ranges_to_in_neighbours_make_an_agent_ready() {
    let mut b = AgentBench::new(1);
    // Agent 2 ranges to agent 1 (tag 7); the anchor (0) and tag 3 are not its in-neighbours.
    for _ in 0..5 {
        b.range(0, 5.0);
        b.range(3, 5.0);
        b.tick(PX4_POSCTL, false);
    }
    assert_eq!(b.control.phase(), Phase::WaitRanges);
    b.range(7, 5.0);
    b.tick(PX4_POSCTL, false);
    assert_eq!(b.control.phase(), Phase::Ready);
}

/// Vehicle state from anyone but the pinned autopilot: another vehicle (system 7), a second
/// component of our own system claiming to be an autopilot (a spoofer, component 191), each
/// with a different mode, arming state and position.
fn spoof(b: &mut Bench) {
    for (system_id, component_id) in [(7, 1), (1, 191)] {
        let kind = b.kind;
        let events = [
            VehicleEvent::Heartbeat {
                system_id,
                kind,
                armed: false,
                custom_mode: PX4_LOITER,
                mode: FlightMode::decode(kind, PX4_LOITER),
            },
            VehicleEvent::Position {
                system_id,
                time_boot_ms: 5,
                position_m: [40.0, -30.0, -9.0],
                velocity_m_s: [3.0, 0.0, 0.0],
            },
            VehicleEvent::Landed {
                system_id,
                state: LandedState::OnGround,
            },
            VehicleEvent::CommandAck {
                system_id,
                command: 400,
                result: AckResult::Denied,
            },
        ];
        for event in events {
            b.events.push(TimedEvent {
                at_s: b.t,
                component_id,
                event,
            });
        }
    }
}

#[test]
fn vehicle_state_from_another_system_or_component_changes_nothing_and_is_logged_once() {
    let mission = mission(2, "engage = \"auto\"");
    let mut clean = Bench::new(AutopilotKind::Px4, &mission);
    let mut spoofed = Bench::new(AutopilotKind::Px4, &mission);
    let mut warnings = Vec::new();
    for period in 0..400 {
        // The same vehicle, engaged after a while; the spoofer is there from the first period
        // (before our autopilot's first heartbeat too).
        let (mode, armed) = if period < 20 {
            (PX4_POSCTL, false)
        } else {
            (PX4_OFFBOARD, true)
        };
        for b in [&mut clean, &mut spoofed] {
            b.heartbeat(mode, armed);
            let p = b.position;
            b.position_at(p);
            b.fresh_range(7.0 + (period as f64 * 0.05).sin());
        }
        spoof(&mut spoofed);
        let expected = clean.tick();
        let got = spoofed.tick();
        assert_eq!(got.sends, expected.sends, "period {period}");
        assert_eq!(spoofed.control.phase(), clean.control.phase());
        warnings.extend(
            got.logs
                .iter()
                .filter(|l| l.text.contains("ignoring vehicle state"))
                .map(|l| l.text.clone()),
        );
    }
    assert_eq!(clean.control.phase(), Phase::Docking);
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    assert!(warnings[0].contains("system 7 component 1"), "{warnings:?}");
    assert!(
        warnings[1].contains("system 1 component 191"),
        "{warnings:?}"
    );
}

#[test]
fn a_named_autopilot_is_obeyed_even_when_another_is_heard_first() {
    let mut named = mission(2, "engage = \"auto\"");
    named.service.vehicle_system_id = Some(crate::mission::SystemId::try_from(3).unwrap());
    let b = &mut Bench::new(AutopilotKind::Px4, &named);
    // System 1 speaks first: with system 3 named it is not pinned.
    b.heartbeat(PX4_POSCTL, false);
    let out = b.tick();
    assert_eq!(b.control.phase(), Phase::WaitVehicle);
    assert!(logged(&out, "system 1 component 1"));
    b.events.push(TimedEvent {
        at_s: b.t,
        component_id: 1,
        event: VehicleEvent::Heartbeat {
            system_id: 3,
            kind: AutopilotKind::Px4,
            armed: false,
            custom_mode: PX4_POSCTL,
            mode: FlightMode::decode(AutopilotKind::Px4, PX4_POSCTL),
        },
    });
    b.tick();
    assert_eq!(b.control.phase(), Phase::WaitRanges);
}

/// The vehicle flies east at 0.5 m/s in OFFBOARD; each period it reports where it is.
fn flying_east(b: &mut Bench, periods: usize, shift: [f64; 3]) -> Vec<TickOutput> {
    (0..periods)
        .map(|_| {
            let p = [b.t * 0.5 + shift[0], shift[1], -2.5 + shift[2]];
            b.heartbeat(PX4_OFFBOARD, true);
            b.position = p;
            b.events.push(TimedEvent {
                at_s: b.t,
                component_id: 1,
                event: VehicleEvent::Position {
                    system_id: 1,
                    time_boot_ms: (b.t * 1000.0) as u32,
                    position_m: p,
                    velocity_m_s: [0.5, 0.0, 0.0],
                },
            });
            b.fresh_range(7.0);
            b.tick()
        })
        .collect()
}

#[test]
fn an_estimator_reset_of_the_local_frame_is_taken_out_of_the_positions() {
    let mission = mission(2, "engage = \"auto\"");
    let mut b = Bench::new(AutopilotKind::Px4, &mission);
    flying_east(&mut b, 60, [0.0; 3]);
    let before = b.tick_with(false).record.p_m.unwrap();
    // WHEN the autopilot's frame jumps 1 m north and 0.5 m up (an EKF reset)
    let outs = flying_east(&mut b, 5, [1.0, 0.0, -0.5]);
    // THEN it is logged once, and the positions the controller uses go on continuously
    let logs: Vec<_> = outs
        .iter()
        .flat_map(|o| o.logs.iter())
        .filter(|l| l.text.contains("estimator reset"))
        .collect();
    assert_eq!(logs.len(), 1, "{logs:?}");
    let after = outs.last().unwrap().record.p_m.unwrap();
    assert!(
        (after[0] - before[0] - 0.5 * 0.6).abs() < 0.06,
        "{before:?} → {after:?}"
    );
    assert!(
        after[1].abs() < 1e-9 && (after[2] + 2.5).abs() < 1e-9,
        "{after:?}"
    );
    // A slow drift of the same size is not a reset.
    let mut drifting = Bench::new(AutopilotKind::Px4, &mission);
    let resets = (0..100)
        .flat_map(|i| flying_east(&mut drifting, 1, [0.01 * f64::from(i), 0.0, 0.0]))
        .filter(|o| o.logs.iter().any(|l| l.text.contains("estimator reset")))
        .count();
    assert_eq!(resets, 0);
}

#[test]
fn a_late_position_is_dropped_and_a_reboots_clock_is_not() {
    let mission = mission(2, "engage = \"auto\"");
    let mut b = Bench::new(AutopilotKind::Px4, &mission);
    flying_east(&mut b, 150, [0.0; 3]);
    let now = b.tick_with(false).record.p_m.unwrap();
    // A position from 3 s ago, far from here, arrives late.
    b.event(VehicleEvent::Position {
        system_id: 1,
        time_boot_ms: ((b.t - 3.0) * 1000.0) as u32,
        position_m: [-20.0, 7.0, -2.5],
        velocity_m_s: [0.0; 3],
    });
    let out = b.tick();
    assert_eq!(out.record.p_m.unwrap(), now, "the late position was used");
    assert!(logged(&out, "dropped (1 so far)"));
    // After a reboot the clock restarts near 0: positions are taken again.
    b.event(VehicleEvent::Position {
        system_id: 1,
        time_boot_ms: 200,
        position_m: [-20.0, 7.0, -2.5],
        velocity_m_s: [0.0; 3],
    });
    let out = b.tick();
    assert_ne!(out.record.p_m.unwrap(), now);
}

fn intervals(out: &TickOutput) -> Vec<(u32, f64)> {
    out.sends
        .iter()
        .filter_map(|s| match s {
            Outgoing::Command {
                command:
                    VehicleCommand::MessageInterval {
                        message_id,
                        rate_hz,
                    },
                ..
            } => Some((*message_id, *rate_hz)),
            _ => None,
        })
        .collect()
}

/// Issue 13: PX4's onboard link streams ~190 messages/s, most of which the controller never
/// reads; each costs a wake-up. Once the vehicle is known its rates are set, one request per
/// ACK, and the streams the controller never reads are switched off.
#[test]
fn streams_are_set_to_what_the_controller_reads_one_request_per_ack() {
    let mut b = pilot_px4();
    // The landing detector reports, so EXTENDED_SYS_STATE is not asked for.
    b.landed = Some(LandedState::OnGround);
    assert!(
        intervals(&b.tick()).is_empty(),
        "nothing before the vehicle is known"
    );
    let mut sent = Vec::new();
    for _ in 0..20 {
        let out = b.healthy(PX4_POSCTL, false);
        let now = intervals(&out);
        assert!(now.len() <= 1, "one request at a time: {now:?}");
        if !now.is_empty() {
            b.ack(511, AckResult::Accepted);
        }
        sent.extend(now);
    }
    assert_eq!(sent, vec![(32, 30.0), (30, 10.0), (33, 0.0), (1, 0.0)]);
}

/// Field defect: ArduCopter reported landed_state TAKEOFF exactly 3.0 s after ACKing
/// NAV_TAKEOFF (spool-up, then its throttle slew); the 3.0 s confirmation timeout fired first
/// and sent the take-off again, which ArduCopter refused.
#[test]
fn an_arducopter_take_off_is_not_resent_while_it_spools_up_or_climbs() {
    let mut b = Bench::new(AutopilotKind::ArduPilot, &mission(2, "engage = \"auto\""));
    b.position = [0.0, 0.0, 0.0];
    b.landed = Some(LandedState::OnGround);
    b.healthy_until(APM_GUIDED, true, Phase::Ready, 5);
    let mut takeoffs = 0;
    let mut acked_at: Option<f64> = None;
    for _ in 0..200 {
        let t = b.t;
        if let Some(at) = acked_at {
            // Landed for 3.0 s after the ACK, then the take-off climb at 1 m/s, seen a little
            // later (EXTENDED_SYS_STATE streams at 2 Hz).
            if t - at >= 3.3 {
                b.landed = Some(LandedState::Takeoff);
                b.down_speed = -1.0;
                b.position = [0.0, 0.0, -(t - at - 3.0)];
            }
        }
        let out = b.healthy(APM_GUIDED, true);
        let sent = commands(&out)
            .iter()
            .filter(|c| matches!(c, VehicleCommand::Takeoff { .. }))
            .count();
        if sent > 0 && acked_at.is_none() {
            b.ack(22, AckResult::Accepted);
            acked_at = Some(b.t);
        }
        takeoffs += sent;
        if b.position[2] < -3.0 {
            break;
        }
    }
    assert_eq!(
        takeoffs, 1,
        "NAV_TAKEOFF re-sent during the spool-up or the climb"
    );
}

/// Field defect: the pilot-engage message said "waiting for take-off" while the landed state
/// was already IN_AIR and only the climb had not settled.
#[test]
fn a_pilot_engage_says_which_airborne_condition_is_pending() {
    let mut b = pilot_px4();
    b.landed = Some(LandedState::InAir);
    b.down_speed = -0.4;
    b.healthy_until(PX4_POSCTL, true, Phase::Ready, 5);
    let mut lines = Vec::new();
    for _ in 0..10 {
        let out = b.healthy(PX4_OFFBOARD, true);
        lines.extend(out.logs.iter().map(|l| l.text.clone()));
    }
    let pending: Vec<_> = lines.iter().filter(|l| l.contains("armed in")).collect();
    assert_eq!(pending.len(), 1, "told once: {lines:?}");
    assert!(
        pending[0].contains("airborne, waiting for the climb to settle: climbing at 0.4 m/s"),
        "{pending:?}"
    );
    assert!(!pending[0].contains("waiting for take-off"), "{pending:?}");
    // On the ground by the landing detector, it says so.
    let mut b = pilot_px4();
    b.landed = Some(LandedState::OnGround);
    b.healthy_until(PX4_POSCTL, true, Phase::Ready, 5);
    let out = b.healthy(PX4_OFFBOARD, true);
    assert!(
        logged(
            &out,
            "not airborne yet (landed state OnGround): waiting for take-off"
        ),
        "{:?}",
        out.logs
    );
}

/// Docked at the first step (a threshold no estimate misses), with `on_docked = "hold"`.
fn docked_px4(service: &str) -> Bench {
    let mut b = pilot_px4_with(&format!(
        "engage = \"pilot\"\ndocked_threshold_m = 1000.0\ndocked_hold_s = 0.05\n\
         on_docked = \"hold\"\n{service}"
    ));
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docking, 20);
    b.healthy(PX4_OFFBOARD, true);
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docked, 3);
    b
}

/// Field defect: after "docked" the vehicle was handed to the autopilot's hold at once, where
/// the estimate was at that instant; a later, better estimate could not move it.
#[test]
fn docked_with_hold_keeps_flying_to_the_estimate_then_hands_over_to_the_autopilot() {
    let mut b = docked_px4("docked_hold_after_s = 2.0");
    let mut held = 0;
    let mut stepped = 0;
    let hand_over = loop {
        assert!(b.t < 60.0, "never handed over");
        let out = b.healthy(PX4_OFFBOARD, true);
        if b.control.phase() == Phase::Docked {
            // Every period of the hold: one setpoint towards the estimated docking point, which
            // the law goes on estimating.
            let sent = setpoints(&out);
            assert_eq!(sent.len(), 1, "{:?}", out.sends);
            let q_hat = out
                .record
                .q_hat_m
                .expect("the law is stepped while holding");
            let p = out.record.p_m.unwrap();
            let v = sent[0];
            let towards = [-q_hat[0], -q_hat[1]];
            let dot = v[0] * towards[0] + v[1] * towards[1];
            assert!(
                dot >= 0.0,
                "setpoint {v:?} points away from −q̂ {towards:?} at {p:?}"
            );
            assert!((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() <= 0.75 + 1e-12);
            held += 1;
            stepped += usize::from(out.record.k.is_some());
            assert!(commands(&out).is_empty(), "no hand-over while holding");
        } else {
            break out;
        }
    };
    assert!(
        (19..=21).contains(&held),
        "held {held} periods, want 2 s of them"
    );
    assert_eq!(stepped, held);
    assert_eq!(b.control.phase(), Phase::Finishing);
    // The hand-over period stops the vehicle; the mode is asked for in the next one.
    assert_eq!(setpoints(&hand_over), vec![[0.0; 3]]);
    assert!(commands(&hand_over).is_empty());
    hands_over_to_hold_and_ends(&mut b, ExitReason::Finished);
}

#[test]
fn a_pilot_who_takes_the_docked_vehicle_has_it() {
    let mut b = docked_px4("");
    b.healthy(PX4_OFFBOARD, true);
    let out = b.healthy(PX4_POSCTL, true);
    assert_eq!(out.exit, Some(ExitReason::Finished));
    assert!(commands(&out).is_empty(), "never fight the pilot");
    assert!(setpoints(&out).is_empty());
    assert!(logged(&out, "it is the pilot's"), "{:?}", out.logs);
}

#[test]
fn docked_hold_after_zero_hands_over_at_once() {
    let mut b = docked_px4("docked_hold_after_s = 0.0");
    let out = b.healthy(PX4_OFFBOARD, true);
    assert_eq!(b.control.phase(), Phase::Finishing);
    assert_eq!(setpoints(&out), vec![[0.0; 3]]);
}

/// Field defect: with no `system_id` in the mission, a spoofer whose heartbeat came first was
/// pinned and "docked" while the real vehicle never moved.
#[test]
fn by_default_only_system_1_is_flown_and_first_heard_must_be_asked_for() {
    let spoofer = |b: &mut Bench| {
        b.events.push(TimedEvent {
            at_s: b.t,
            component_id: 1,
            event: VehicleEvent::Heartbeat {
                system_id: 42,
                kind: AutopilotKind::Px4,
                armed: true,
                custom_mode: PX4_OFFBOARD,
                mode: FlightMode::External,
            },
        });
    };
    let mut b = pilot_px4();
    spoofer(&mut b);
    let out = b.tick();
    assert_eq!(b.control.phase(), Phase::WaitVehicle);
    assert!(logged(&out, "system 42 component 1"), "{:?}", out.logs);
    b.heartbeat(PX4_POSCTL, false);
    let out = b.tick();
    assert!(logged(&out, "vehicle 1 found"), "{:?}", out.logs);
    // Asked for explicitly, the first heard is pinned, whoever it is.
    let mut first_heard = mission(2, "engage = \"pilot\"");
    first_heard.service.vehicle_system_id = None;
    let mut b = Bench::new(AutopilotKind::Px4, &first_heard);
    spoofer(&mut b);
    let out = b.tick();
    assert!(logged(&out, "vehicle 42 found"), "{:?}", out.logs);
}

/// The abort reason of that name, as records and logs name it.
fn abort(name: &str) -> AbortReason {
    AbortReason::try_from(name.to_owned()).unwrap()
}

#[test]
fn abort_reasons_keep_their_recorded_names() {
    use crate::safety::Failsafe;
    // The names as logs recorded before the typed reasons hold them.
    let recorded = "engage_timeout disarmed_while_engaging takeoff_failed vehicle_disarmed \
                    vehicle_landed geofence range_stuck";
    let reasons = [
        AbortReason::EngageTimeout,
        AbortReason::DisarmedWhileEngaging,
        AbortReason::TakeoffFailed,
        AbortReason::VehicleDisarmed,
        AbortReason::VehicleLanded,
        AbortReason::Failsafe(Failsafe::Geofence),
        AbortReason::Failsafe(Failsafe::RangeStuck),
    ];
    for (reason, name) in reasons.into_iter().zip(recorded.split_whitespace()) {
        assert_eq!(reason.name(), name);
        assert_eq!(abort(name), reason);
        let json = serde_json::to_string(&ExitReason::Aborted(reason)).unwrap();
        assert_eq!(json, format!("{{\"Aborted\":\"{name}\"}}"));
        assert_eq!(
            serde_json::from_str::<ExitReason>(&json).unwrap(),
            ExitReason::Aborted(reason)
        );
    }
    for failsafe in Failsafe::ALL {
        assert_eq!(abort(failsafe.name()), AbortReason::Failsafe(failsafe));
    }
    assert!(AbortReason::try_from("demo timeout".to_owned()).is_err());
}

#[test]
fn the_separation_guard_is_announced_when_it_takes_over_and_when_it_lets_go() {
    let text = FORMATION.replacen(
        "[[agents]]",
        "[formation]\nmin_separation_m = 2.0\n[[agents]]",
        1,
    );
    let mut b = AgentBench::of(&text, 1);
    let mut texts = Vec::new();
    let step = |b: &mut AgentBench, range_m: f64, texts: &mut Vec<String>| {
        b.range(7, range_m);
        b.neighbour_state();
        let out = b.tick(PX4_OFFBOARD, true);
        texts.extend(out.logs.iter().map(|l| l.text.clone()));
    };
    for _ in 0..60 {
        step(&mut b, 4.0, &mut texts);
    }
    assert_eq!(b.control.phase(), Phase::Docking);
    assert!(!texts.iter().any(|t| t.contains("separation")), "{texts:?}");
    for _ in 0..10 {
        step(&mut b, 1.0, &mut texts);
    }
    let engaged: Vec<&String> = texts
        .iter()
        .filter(|t| t.starts_with("separation guard: in-neighbour 1 at 1.00 m"))
        .collect();
    assert!(!engaged.is_empty(), "{texts:?}");
    for _ in 0..10 {
        step(&mut b, 4.0, &mut texts);
    }
    assert!(
        texts
            .iter()
            .any(|t| t == "separation restored: flying the law"),
        "{texts:?}"
    );
}

#[test]
fn an_agent_whose_mission_ends_says_so_and_its_follower_ends_with_on_abort() {
    // Agent 1 docking, then its vehicle disarms: the mission ends, and its last periods
    // broadcast that it ended.
    let mut leader = AgentBench::new(0);
    for _ in 0..40 {
        leader.range(0, 12.0);
        leader.tick(PX4_OFFBOARD, true);
    }
    assert_eq!(leader.control.phase(), Phase::Docking);
    leader.range(0, 12.0);
    let mut ended = Vec::new();
    for _ in 0..3 {
        let out = leader.tick(PX4_OFFBOARD, false);
        ended.extend(broadcasts(&out).into_iter().filter(|s| s.ended));
        if out.exit.is_some() {
            break;
        }
    }
    assert!(ended.len() >= 3, "ended broadcasts: {ended:?}");
    assert!(
        ended
            .iter()
            .all(|s| s.agent_id == 1 && s.velocity_m_s == [0.0; 3])
    );
    // Agent 2 flies on agent 1's states; the announcement ends its mission with on_abort
    // (its vehicle is armed: the hold is asked for), not a hold that waits for agent 1.
    let mut b = AgentBench::new(1);
    b.follow_in_offboard(60);
    assert_eq!(b.control.phase(), Phase::Docking);
    b.range(7, 4.0);
    b.event(VehicleEvent::FormationState {
        system_id: 1,
        state: ended[0],
    });
    let out = b.tick(PX4_OFFBOARD, true);
    assert!(
        logged(&out, "in-neighbour 1 ended its mission"),
        "{:?}",
        out.logs
    );
    assert_eq!(b.control.phase(), Phase::Finishing);
    // The next period hands the vehicle to its hold.
    b.range(7, 4.0);
    let out = b.tick(PX4_OFFBOARD, true);
    let hold = VehicleCommand::SetMode {
        mode: FlightMode::Hold,
        armed: true,
    };
    assert!(commands(&out).contains(&hold), "{:?}", commands(&out));
    // … and it tells its own out-neighbours in turn.
    assert!(broadcasts(&out).iter().any(|s| s.ended && s.agent_id == 2));
}

/// A 2-D robust docking flown by the controller over a landmark at (5, 5) on the ground, the
/// vehicle held `altitude_m` up and moved by its setpoints, its tag measuring slant ranges; the
/// estimator told `height_std_m` and the anchor `anchor_altitude_m` up. Returns the landmark
/// std of every recorded period.
fn landmark_stds_over_2d_flight(
    height_std_m: f64,
    altitude_m: f64,
    anchor_altitude_m: f64,
) -> Vec<Option<f64>> {
    let text = mission_toml(
        2,
        &format!("engage = \"pilot\"\nanchor_altitude_m = {anchor_altitude_m}"),
    )
    .replace(
        "range_std_m = 0.05\n",
        &format!("range_std_m = 0.05\nheight_std_m = {height_std_m}\n"),
    );
    let mut b = Bench::new(AutopilotKind::Px4, &Mission::from_toml_str(&text).unwrap());
    b.position = [0.0, 0.0, -altitude_m];
    let slant = |p: [f64; 3]| {
        ((p[0] - 5.0).powi(2) + (p[1] - 5.0).powi(2) + (p[2] + anchor_altitude_m).powi(2)).sqrt()
    };
    let mut stds = Vec::new();
    for k in 0..400 {
        b.heartbeat(if k < 5 { PX4_POSCTL } else { PX4_OFFBOARD }, true);
        let p = b.position;
        b.position_at(p);
        b.fresh_range(slant(p) + 0.01 * (k as f64 * 0.7).sin());
        let out = b.tick();
        if let Some(v) = setpoints(&out).last() {
            b.position = [p[0] + v[0] * PERIOD_S, p[1] + v[1] * PERIOD_S, p[2]];
        }
        stds.push(out.record.landmark_std_m);
    }
    stds
}

#[test]
fn in_2d_ranges_are_weighed_by_how_far_the_projection_moves_them_per_metre_of_height() {
    // WHEN the vehicle flies 2.5 m above a landmark on the ground, told of a 1 m height error
    let told = landmark_stds_over_2d_flight(1.0, 2.5, 0.0);
    let untold = landmark_stds_over_2d_flight(0.0, 2.5, 0.0);
    // THEN its ranges weigh less and its estimate is less sure of itself
    assert_told_flight_is_less_sure(&told, &untold);
    // WHEN the anchor is at the vehicle's height there is nothing to project, and the same
    // height error changes nothing
    assert_eq!(
        landmark_stds_over_2d_flight(1.0, 2.5, 2.5),
        landmark_stds_over_2d_flight(0.0, 2.5, 2.5)
    );
}
