//! PX4 personality (`mavlink.md` §1, §6.3): MAV_AUTOPILOT_PX4 heartbeat with main/sub custom
//! modes, the commands MAVSDK and pymavlink scripts use, OFFBOARD entry that needs a live
//! setpoint stream, offboard loss → Hold after `COM_OF_LOSS_T`, auto-disarm when not taking off
//! within `COM_DISARM_PRFLT`, and the onboard link's default streams.
//!
//! On the ground it behaves as PX4 does there:
//! - MAV_CMD_NAV_TAKEOFF param7 is an altitude AMSL, taken as is; NaN means the current altitude
//!   plus `MIS_TAKEOFF_ALT`. A target below the current AMSL altitude is raised to it with the
//!   critical log "Already higher than takeoff altitude": the command is ACCEPTED, the take-off
//!   is complete at once, the mode goes to Hold and a landed vehicle stays on the ground
//!   (PX4-Autopilot src/modules/navigator/takeoff.cpp `Takeoff::set_takeoff_position`,
//!   `Takeoff::on_active` @0020112).
//! - An armed vehicle that has not taken off since arming disarms `COM_DISARM_PRFLT` (10 s)
//!   after arming ("Disarmed by auto preflight disarming"); after a flight, `COM_DISARM_LAND`
//!   (2 s) after touchdown ("Disarmed by landing")
//!   (PX4-Autopilot src/modules/commander/commander_params.yaml @02a7934, `mavlink.md`
//!   §1.1; the texts are Commander's "Disarmed by %s" with its disarm-reason names).
//! - EXTENDED_SYS_STATE streams at 5 Hz from boot (onboard link default, `mavlink.md` §1.5) with
//!   landed_state ON_GROUND / TAKEOFF / IN_AIR / LANDING; SET_MESSAGE_INTERVAL and
//!   REQUEST_MESSAGE work on it like on every stream.

use mavlink::MavHeader;
use mavlink::dialects::common::{
    HEARTBEAT_DATA, MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavSeverity, MavType,
};

use super::common::{
    self, Core, FlightMode, Identity, Now, Personality, Rearm, Recipient, Refusal, core_accessors,
};
use super::messages::id;
use super::params::{Encoding, Kind, ParamTable, spec};
use super::precland::{Px4PrecLand, Px4PrecLandParams};
use super::setpoint::{clamp_horizontal_speed, px4_guidance};
use super::{AUTOPILOT_COMPONENT_ID, AutopilotParams, Command, Outbox, finite};
use crate::world::{Guidance, SimVehicle, VehicleEvent};

/// `COM_OF_LOSS_T` default (s).
pub const OFFBOARD_LOSS_TIMEOUT_S: f64 = 1.0;
/// A setpoint stream counts as present while setpoints arrive faster than 2 Hz (s).
pub const OFFBOARD_SIGNAL_MAX_GAP_S: f64 = 0.5;
/// `COM_DISARM_PRFLT` default (s): disarm if no take-off within this long of arming
/// (PX4-Autopilot `src/modules/commander/commander_params.yaml @02a7934`).
pub const PREFLIGHT_DISARM_S: f64 = 10.0;
/// `COM_DISARM_LAND` default (s): disarm this long after landing (same file).
pub const LAND_DISARM_S: f64 = 2.0;
/// What PX4's navigator logs when a take-off target is below the current altitude
/// (PX4-Autopilot `src/modules/navigator/takeoff.cpp @0020112`).
pub const ALREADY_HIGHER_TEXT: &str = "Already higher than takeoff altitude";
/// PX4 `configure_streams_to_default`, MAVLINK_MODE_ONBOARD (the subset we can produce): the
/// streams at boot, and what SET_MESSAGE_INTERVAL with interval 0 restores (Hz).
const ONBOARD_DEFAULT_RATES_HZ: [(u32, f64); 8] = [
    (id::LOCAL_POSITION_NED, 30.0),
    (id::ATTITUDE, 100.0),
    (id::GLOBAL_POSITION_INT, 50.0),
    (id::EXTENDED_SYS_STATE, 5.0),
    (id::SYS_STATUS, 5.0),
    (id::HOME_POSITION, 0.5),
    // GPS_RAW_INT goes out with every GPS update ("unlimited"): 10 Hz here.
    (id::GPS_RAW_INT, 10.0),
    (id::HIGHRES_IMU, 50.0),
];

/// PX4 flight modes this stub implements, with their (main, sub) custom mode numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Px4Mode {
    /// POSCTL (3, 0); without RC it behaves like Hold here.
    Position,
    /// AUTO.LOITER (4, 3), "Hold".
    Hold,
    /// AUTO.TAKEOFF (4, 2).
    Takeoff,
    /// AUTO.LAND (4, 6).
    Land,
    /// AUTO.RTL (4, 5).
    ReturnToLaunch,
    /// OFFBOARD (6, 0).
    Offboard,
    /// AUTO.PRECLAND (4, 9), "Precision Land": navigator's precland in its Required mode.
    PrecLand,
    /// AUTO.MISSION (4, 4).
    Mission,
    /// AUTO.FOLLOW_TARGET (4, 8).
    FollowTarget,
    /// POSCTL/ORBIT (3, 1), entered by MAV_CMD_DO_ORBIT.
    Orbit,
}

/// Each mode's (main, sub) custom mode numbers and the name PX4 prints. A sub mode of `None`
/// marks a main mode without sub modes: any sub mode selects it, and it reports 0.
const PX4_MODES: [(Px4Mode, u8, Option<u8>, &str); 10] = [
    (Px4Mode::Orbit, 3, Some(1), "Orbit"),
    (Px4Mode::Position, 3, None, "Position"),
    (Px4Mode::Hold, 4, Some(3), "Hold"),
    (Px4Mode::Takeoff, 4, Some(2), "Takeoff"),
    (Px4Mode::Land, 4, Some(6), "Land"),
    (Px4Mode::ReturnToLaunch, 4, Some(5), "Return"),
    (Px4Mode::Offboard, 6, None, "Offboard"),
    (Px4Mode::PrecLand, 4, Some(9), "Precision Land"),
    (Px4Mode::Mission, 4, Some(4), "Mission"),
    (Px4Mode::FollowTarget, 4, Some(8), "Follow Target"),
];

/// MAV_AUTOPILOT_PX4, flight_sw_version 1.15.0 release.
const IDENTITY: Identity = Identity {
    autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
    flight_sw_version: common::official_release(1, 15, 0),
    param_encoding: Encoding::Bytewise,
    mission_has_home: false,
};

/// `MPC_XY_VEL_MAX` default (m/s): the horizontal speed limit of every controlled mode.
pub const MAX_HORIZONTAL_SPEED_M_S: f64 = 12.0;
/// `COM_DL_LOSS_T` default (s): GCS heartbeat silence that counts as data-link loss.
pub const DATALINK_LOSS_TIMEOUT_S: f64 = 10.0;

/// PX4's parameters for what this stub models, and the ones clients such as MAVSDK and QGC
/// read or set on connecting; names, types and defaults as in PX4 v1.15's parameter reference
/// (PX4-Autopilot src/modules/commander/commander_params.yaml, src/modules/navigator/
/// navigator_params.c, mission_params.c, src/modules/mc_pos_control/multicopter_*_params.c).
/// PX4 has only INT32 and REAL32 parameters.
fn param_table(system_id: u8, params: &AutopilotParams) -> ParamTable {
    ParamTable::new(
        Encoding::Bytewise,
        [
            // Modelled: read by the behaviour they name.
            spec("MIS_TAKEOFF_ALT", Kind::Real32, params.takeoff_altitude_m),
            spec("COM_OF_LOSS_T", Kind::Real32, OFFBOARD_LOSS_TIMEOUT_S),
            spec("COM_OBL_RC_ACT", Kind::Int32, 0.0),
            spec("MPC_XY_VEL_MAX", Kind::Real32, MAX_HORIZONTAL_SPEED_M_S),
            spec("NAV_DLL_ACT", Kind::Int32, 0.0),
            spec("COM_DL_LOSS_T", Kind::Int32, DATALINK_LOSS_TIMEOUT_S),
            spec("COM_DISARM_PRFLT", Kind::Real32, PREFLIGHT_DISARM_S),
            spec("COM_DISARM_LAND", Kind::Real32, LAND_DISARM_S),
            // Listed for clients; their behaviour is not modelled.
            spec("MPC_XY_CRUISE", Kind::Real32, 5.0),
            // Precision landing (src/modules/navigator/precland_params.c).
            spec("PLD_BTOUT", Kind::Real32, 5.0),
            spec("PLD_HACC_RAD", Kind::Real32, 0.2),
            spec("PLD_FAPPR_ALT", Kind::Real32, 0.1),
            spec("PLD_SRCH_ALT", Kind::Real32, 10.0),
            spec("PLD_SRCH_TOUT", Kind::Real32, 10.0),
            spec("PLD_MAX_SRCH", Kind::Int32, 3.0),
            spec("MPC_Z_VEL_MAX_UP", Kind::Real32, 3.0),
            spec("MPC_Z_VEL_MAX_DN", Kind::Real32, 1.5),
            spec("RTL_RETURN_ALT", Kind::Real32, 60.0),
            spec("COM_RC_IN_MODE", Kind::Int32, 3.0),
            spec("NAV_RCL_ACT", Kind::Int32, 2.0),
            spec("MAV_SYS_ID", Kind::Int32, f64::from(system_id)),
            spec(
                "MAV_COMP_ID",
                Kind::Int32,
                f64::from(AUTOPILOT_COMPONENT_ID),
            ),
            spec("SYS_AUTOSTART", Kind::Int32, 4001.0),
        ]
        .into_iter()
        .chain(guided::PARAMS),
    )
}

impl Px4Mode {
    fn entry(self) -> (u8, Option<u8>, &'static str) {
        PX4_MODES
            .iter()
            .find(|(mode, ..)| *mode == self)
            .map_or((0, None, ""), |(_, main, sub, name)| (*main, *sub, *name))
    }

    /// (main_mode, sub_mode).
    pub fn main_sub(self) -> (u8, u8) {
        let (main, sub, _) = self.entry();
        (main, sub.unwrap_or(0))
    }

    pub fn from_main_sub(main: u8, sub: u8) -> Option<Self> {
        PX4_MODES
            .iter()
            .find(|(_, m, s, _)| *m == main && s.is_none_or(|s| s == sub))
            .map(|(mode, ..)| *mode)
    }

    /// HEARTBEAT.custom_mode of a (main, sub) pair: main mode in bits 16..23, sub mode in
    /// bits 24..31.
    fn pack(main: u8, sub: u8) -> u32 {
        (u32::from(main) << 16) | (u32::from(sub) << 24)
    }

    pub fn from_custom_mode(custom_mode: u32) -> Option<Self> {
        Self::from_main_sub(
            ((custom_mode >> 16) & 0xFF) as u8,
            (custom_mode >> 24) as u8,
        )
    }
}

impl FlightMode for Px4Mode {
    const LAND: Self = Px4Mode::Land;
    const RETURN: Self = Px4Mode::ReturnToLaunch;

    fn name(self) -> &'static str {
        self.entry().2
    }

    fn custom_mode(self) -> u32 {
        let (main, sub) = self.main_sub();
        Self::pack(main, sub)
    }

    fn base_mode_flags(self) -> MavModeFlag {
        let flags = MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
        match self {
            Px4Mode::Position => flags | MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
            _ => flags | MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED,
        }
    }
}

/// Arrival times of offboard setpoints (simulation s).
#[derive(Debug, Clone, Copy, Default)]
struct SetpointStream {
    last_s: Option<f64>,
}

impl SetpointStream {
    fn is_present(&self, now_s: f64) -> bool {
        self.last_s
            .is_some_and(|t| now_s - t <= OFFBOARD_SIGNAL_MAX_GAP_S + 1e-9)
    }

    fn silent_for_s(&self, now_s: f64) -> f64 {
        self.last_s.map_or(f64::INFINITY, |t| now_s - t)
    }
}

/// State of one simulated PX4.
#[derive(Debug)]
pub struct Px4 {
    core: Core<Px4Mode>,
    armed_at_s: f64,
    took_off_since_arming: bool,
    setpoints: SetpointStream,
    last_setpoint: Option<Guidance>,
    unsupported_frame_reported: bool,
    /// Height above the local origin that the next AUTO.TAKEOFF climbs to (m), as set by
    /// MAV_CMD_NAV_TAKEOFF; `None`: `MIS_TAKEOFF_ALT` above the current altitude.
    takeoff_height_m: Option<f64>,
    precland: Px4PrecLand,
    /// Reposition, orbit, follow-me, missions, sticks, attitude targets (`guided.rs`).
    guided: Box<guided::Guided>,
}

impl Px4 {
    /// Precision Land's state machine, every tick in the air.
    fn precision_land(&mut self, now: &mut Now<'_>) {
        if self.core.mode == Px4Mode::PrecLand && !now.v.is_on_ground() {
            let params = Px4PrecLandParams {
                target_timeout_s: self.core.param("PLD_BTOUT", 5.0),
                acceptance_radius_m: self.core.param("PLD_HACC_RAD", 0.2),
                final_approach_alt_m: self.core.param("PLD_FAPPR_ALT", 0.1),
                max_searches: self.core.param("PLD_MAX_SRCH", 3.0).max(0.0) as u32,
            };
            self.precland.run(params, now.v, now.t_s);
        }
    }

    pub fn boot(system_id: u8, params: AutopilotParams, now_s: f64) -> Self {
        let table = param_table(system_id, &params);
        let mut core = Core::boot(system_id, params, now_s, Px4Mode::Hold, &IDENTITY, table);
        for (message_id, rate_hz) in ONBOARD_DEFAULT_RATES_HZ {
            core.streams.set(message_id, Some(1.0 / rate_hz), now_s);
        }
        Self {
            core,
            armed_at_s: now_s,
            took_off_since_arming: false,
            setpoints: SetpointStream::default(),
            last_setpoint: None,
            unsupported_frame_reported: false,
            takeoff_height_m: None,
            precland: Px4PrecLand::default(),
            guided: Box::default(),
        }
    }

    /// `MIS_TAKEOFF_ALT` (m above the take-off point).
    /// `COM_DISARM_PRFLT`; a negative value disables the preflight disarm.
    fn preflight_disarm_s(&self) -> Option<f64> {
        let s = self.core.param("COM_DISARM_PRFLT", PREFLIGHT_DISARM_S);
        (s >= 0.0).then_some(s)
    }

    fn takeoff_altitude_m(&self) -> f64 {
        self.core
            .param("MIS_TAKEOFF_ALT", self.core.params.takeoff_altitude_m)
    }

    /// The mode `NAV_DLL_ACT` (data-link loss) switches to, or `None` to disarm:
    /// 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm.
    fn datalink_loss_mode(action: i64) -> Option<Px4Mode> {
        match action {
            2 => Some(Px4Mode::ReturnToLaunch),
            3 => Some(Px4Mode::Land),
            5 | 6 => None,
            _ => Some(Px4Mode::Hold),
        }
    }

    /// The mode `COM_OBL_RC_ACT` (offboard loss) switches to, or `None` to disarm: 0 Position,
    /// 1 Altitude, 2 Manual (each needs RC: without RC they fall back to Hold here), 3 Return,
    /// 4 Land, 5 Hold, 6 Terminate, 7 Disarm.
    fn offboard_loss_mode(action: i64) -> Option<Px4Mode> {
        match action {
            3 => Some(Px4Mode::ReturnToLaunch),
            4 => Some(Px4Mode::Land),
            6 | 7 => None,
            _ => Some(Px4Mode::Hold),
        }
    }

    fn take_failsafe_action(&mut self, mode: Option<Px4Mode>, why: &str, now: &mut Now<'_>) {
        match mode {
            Some(mode) => {
                now.out.statustext(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    &format!("Failsafe: {why}, {}", mode.name()),
                );
                self.enter_mode(mode, now);
            }
            None => {
                now.out.statustext(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    &format!("Failsafe: {why}, disarming"),
                );
                self.set_armed(false, now, "failsafe");
            }
        }
    }

    fn request_mode(&mut self, mode: Px4Mode, now: &mut Now<'_>) -> MavResult {
        if !now.v.has_position_estimate(now.t_s) {
            now.out.statustext(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                "Switching mode denied: no position estimate",
            );
            return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        if let Some(refused) = self.guided_mode_request(mode, now) {
            return refused;
        }
        if mode == Px4Mode::Offboard && !self.setpoints.is_present(now.t_s) {
            now.out.statustext(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                "Switching to Offboard is currently not available",
            );
            return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        if mode == Px4Mode::Takeoff && !now.v.is_on_ground() {
            return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        if mode == Px4Mode::Takeoff {
            // Selected as a mode, not commanded: MIS_TAKEOFF_ALT.
            self.takeoff_height_m = None;
        }
        if !self.core.armed && matches!(mode, Px4Mode::Land | Px4Mode::ReturnToLaunch) {
            // PX4 accepts these while disarmed; nothing moves.
            self.core.mode = mode;
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        self.enter_mode(mode, now);
        if !self.core.armed {
            now.v.set_guidance(Guidance::Idle);
        }
        MavResult::MAV_RESULT_ACCEPTED
    }
}

impl Personality for Px4 {
    type Mode = Px4Mode;
    core_accessors!(Px4Mode);
    const IDENTITY: Identity = IDENTITY;
    const REARM: Rearm = Rearm::CheckAgain;
    const DISARM_IN_AIR_TEXT: Option<&'static str> = Some("Disarming denied: not landed");

    fn refusal(refusal: Refusal) -> MavResult {
        match refusal {
            Refusal::ArmingCheck | Refusal::DisarmInAir => {
                MavResult::MAV_RESULT_TEMPORARILY_REJECTED
            }
            Refusal::RebootWhileArmed | Refusal::MessageUnavailable => MavResult::MAV_RESULT_DENIED,
        }
    }

    /// Message requests may be broadcast; every other command must name this system and the
    /// autopilot component (or component 0), and a misaddressed one is answered FAILED.
    fn recipient(&self, cmd: &Command) -> Recipient {
        let component_ok =
            cmd.target_component == AUTOPILOT_COMPONENT_ID || cmd.target_component == 0;
        let ok = match cmd.command {
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES | MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                cmd.target_system == 0 || cmd.target_system == self.core.system_id
            }
            _ => cmd.target_system == self.core.system_id && component_ok,
        };
        if ok {
            Recipient::Me
        } else {
            Recipient::Refused
        }
    }

    fn arming_denial(&self, v: &SimVehicle, now_s: f64) -> Option<&'static str> {
        if !v.has_position_estimate(now_s) {
            return Some("Arming denied: no position estimate");
        }
        match self.core.mode {
            Px4Mode::Land | Px4Mode::ReturnToLaunch | Px4Mode::Orbit => {
                Some("Arming denied: mode not armable")
            }
            Px4Mode::Offboard if !self.setpoints.is_present(now_s) => {
                Some("Arming denied: no offboard signal")
            }
            _ => None,
        }
    }

    fn mode_guidance(&mut self, mode: Px4Mode, v: &SimVehicle, now_s: f64) -> Guidance {
        let here = common::here(v, now_s);
        self.guided.on_mode(mode);
        match mode {
            Px4Mode::Mission | Px4Mode::Orbit | Px4Mode::FollowTarget => {
                self.guided_mode_guidance(mode, v, now_s)
            }
            Px4Mode::Position | Px4Mode::Hold if v.is_on_ground() => Guidance::Idle,
            // Hold "stops and hovers, maintaining its position and altitude"; sticks would take
            // it to Position mode only when moved (`MAN_OVERRIDE_SPD`, formerly
            // `COM_RC_OVERRIDE`), and this stub has no RC (docs.px4.io flight_modes_mc/hold.html).
            Px4Mode::Position | Px4Mode::Hold => Guidance::HoldAt(here),
            Px4Mode::Takeoff => Guidance::Climb {
                altitude_m: self
                    .takeoff_height_m
                    .unwrap_or(-here.z + self.takeoff_altitude_m()),
                hold_ne_m: [here.x, here.y],
            },
            Px4Mode::Land => common::land_here(here),
            Px4Mode::PrecLand => {
                self.precland.begin();
                Guidance::HoldAt(here)
            }
            Px4Mode::ReturnToLaunch => self.core.return_guidance(here),
            Px4Mode::Offboard => self.last_setpoint.unwrap_or(Guidance::HoldAt(here)),
        }
    }

    fn mode_change_text(mode: Px4Mode) -> String {
        format!("Flight mode: {}", mode.name())
    }

    fn arming_text(armed: bool, why: &str) -> String {
        if armed {
            format!("Armed by {why}")
        } else {
            format!("Disarmed by {why}")
        }
    }

    fn on_arming(&mut self, armed: bool, now_s: f64, _out: &mut Outbox) {
        self.guided.logs.on_arming(armed, now_s, self.core.boot_s);
        if armed {
            self.armed_at_s = now_s;
            self.took_off_since_arming = false;
        }
    }

    fn request_custom_mode(&mut self, custom_mode: u32, now: &mut Now<'_>) -> MavResult {
        match Px4Mode::from_custom_mode(custom_mode) {
            Some(mode) => self.request_mode(mode, now),
            None => MavResult::MAV_RESULT_UNSUPPORTED,
        }
    }

    /// param2 main mode, param3 sub mode (NaN = 0).
    fn commanded_custom_mode(p: &[f32; 7]) -> u32 {
        Px4Mode::pack(p[1] as u8, finite(p[2]).unwrap_or(0.0) as u8)
    }

    fn takeoff(&mut self, altitude_param: f32, now: &mut Now<'_>) -> MavResult {
        if !now.v.has_position_estimate(now.t_s) {
            return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        if !now.v.is_on_ground() {
            // Already flying: PX4 accepts and holds; we do the same.
            self.enter_mode(Px4Mode::Hold, now);
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        // takeoff.cpp: param7 is an AMSL altitude taken as is; NaN: the current altitude plus
        // MIS_TAKEOFF_ALT; below the current altitude: the current altitude, and a critical log.
        let height_now_m = -common::here(now.v, now.t_s).z;
        let origin_amsl_m = self.core.params.origin_alt_amsl_m;
        let requested_m = finite(altitude_param)
            .map_or(height_now_m + self.takeoff_altitude_m(), |amsl| {
                amsl - origin_amsl_m
            });
        let already_higher = requested_m < height_now_m;
        if already_higher {
            now.out
                .statustext(MavSeverity::MAV_SEVERITY_CRITICAL, ALREADY_HIGHER_TEXT);
        }
        self.takeoff_height_m = Some(requested_m.max(height_now_m));
        self.enter_mode(Px4Mode::Takeoff, now);
        if !self.core.armed {
            now.v.set_guidance(Guidance::Idle);
        } else if already_higher {
            // The take-off item is reached at once (on_active: mode completed, idle while
            // landed); Commander then switches to Hold. Nothing climbs.
            self.enter_mode(Px4Mode::Hold, now);
        }
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// 0 restores the onboard default rate, negative stops the stream.
    fn stream_interval_s(message_id: u32, interval_us: f32) -> Option<f64> {
        if interval_us == 0.0 {
            ONBOARD_DEFAULT_RATES_HZ
                .iter()
                .find(|(m, _)| *m == message_id)
                .map(|(_, hz)| 1.0 / hz)
        } else if interval_us < 0.0 {
            None
        } else {
            Some(f64::from(interval_us) * 1e-6)
        }
    }

    /// OFFBOARD setpoints: remembered (they make the stream present) in any mode, flown only
    /// in OFFBOARD while armed.
    fn on_message(&mut self, header: &MavHeader, msg: &MavMessage, now: &mut Now<'_>) {
        if let MavMessage::LANDING_TARGET(t) = msg {
            self.precland.on_target(t, now.t_s, now.out);
            return;
        }
        if self.guided_message(header, msg, now) {
            return;
        }
        let MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) = msg else {
            return;
        };
        let system_id = self.core.system_id;
        if sp.target_system != 0 && sp.target_system != system_id {
            return;
        }
        match px4_guidance(sp, &common::pose(now.v, now.t_s)) {
            Ok(guidance) => {
                let max_speed = self.core.param("MPC_XY_VEL_MAX", MAX_HORIZONTAL_SPEED_M_S);
                let guidance = clamp_horizontal_speed(guidance, max_speed);
                self.setpoints.last_s = Some(now.t_s);
                self.last_setpoint = Some(guidance);
                if self.core.mode == Px4Mode::Offboard && self.core.armed {
                    now.v.set_guidance(guidance);
                }
            }
            Err(why) => {
                tracing::warn!(system = system_id, "setpoint dropped: {why}");
                if !self.unsupported_frame_reported {
                    self.unsupported_frame_reported = true;
                    now.out
                        .statustext(MavSeverity::MAV_SEVERITY_CRITICAL, &why.to_string());
                }
            }
        }
    }

    fn extra_command(
        &mut self,
        header: &MavHeader,
        cmd: &Command,
        now: &mut Now<'_>,
    ) -> Option<MavResult> {
        self.guided_command(header, cmd, now)
    }

    fn behave(&mut self, now: &mut Now<'_>) {
        self.guided_behave(now);
        self.precision_land(now);
    }

    /// PX4 watches the heartbeats of ground stations (MAV_TYPE_GCS) for NAV_DLL_ACT.
    fn is_gcs_heartbeat(&self, _header: &MavHeader, heartbeat: &HEARTBEAT_DATA) -> bool {
        heartbeat.mavtype == MavType::MAV_TYPE_GCS
    }

    fn on_vehicle_event(&mut self, event: VehicleEvent, now: &mut Now<'_>) {
        match event {
            VehicleEvent::LiftOff => {
                self.took_off_since_arming = true;
                now.out
                    .statustext(MavSeverity::MAV_SEVERITY_INFO, "Takeoff detected");
            }
            VehicleEvent::ClimbComplete => {
                if self.core.mode == Px4Mode::Takeoff {
                    self.enter_mode(Px4Mode::Hold, now);
                }
            }
            VehicleEvent::TouchDown => {
                now.out
                    .statustext(MavSeverity::MAV_SEVERITY_INFO, "Landing detected");
            }
        }
    }

    /// COM_OF_LOSS_T: offboard loss → the COM_OBL_RC_ACT action (the default, Position mode,
    /// falls back to Hold without RC). NAV_DLL_ACT: once a GCS heartbeat was seen, its loss for
    /// COM_DL_LOSS_T → that action (0, the default, disables it).
    fn failsafes(&mut self, now: &mut Now<'_>) {
        let loss_timeout_s = self.core.param("COM_OF_LOSS_T", OFFBOARD_LOSS_TIMEOUT_S);
        if self.core.mode == Px4Mode::Offboard
            && self.setpoints.silent_for_s(now.t_s) > loss_timeout_s
        {
            let action = self.core.param("COM_OBL_RC_ACT", 0.0) as i64;
            self.take_failsafe_action(Self::offboard_loss_mode(action), "no offboard signal", now);
        }
        let dll_action = self.core.param("NAV_DLL_ACT", 0.0) as i64;
        let dll_timeout_s = self.core.param("COM_DL_LOSS_T", DATALINK_LOSS_TIMEOUT_S);
        if dll_action != 0
            && self.core.armed
            && self.core.take_gcs_link_loss(now.t_s, dll_timeout_s)
        {
            self.take_failsafe_action(
                Self::datalink_loss_mode(dll_action),
                "no connection to ground station",
                now,
            );
        }
    }

    /// COM_DISARM_PRFLT (armed on the ground without taking off) and COM_DISARM_LAND.
    fn auto_disarm(&mut self, now: &mut Now<'_>) {
        if now.v.is_on_ground()
            && !self.took_off_since_arming
            && self
                .preflight_disarm_s()
                .is_some_and(|s| now.t_s - self.armed_at_s > s)
        {
            self.set_armed(false, now, "auto preflight disarming");
        }
        if let Some(landed) = self.core.landed_at_s
            && now.v.is_on_ground()
            && now.t_s - landed > self.core.param("COM_DISARM_LAND", LAND_DISARM_S).max(0.0)
        {
            self.set_armed(false, now, "landing");
            if matches!(
                self.core.mode,
                Px4Mode::Land | Px4Mode::ReturnToLaunch | Px4Mode::PrecLand
            ) {
                self.core.mode = Px4Mode::Hold;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_modes_match_the_documented_numbers() {
        assert_eq!(Px4Mode::Offboard.custom_mode(), 393_216);
        assert_eq!(Px4Mode::Position.custom_mode(), 196_608);
        assert_eq!(Px4Mode::Takeoff.custom_mode(), 33_816_576);
        assert_eq!(Px4Mode::Hold.custom_mode(), 50_593_792);
        assert_eq!(Px4Mode::Land.custom_mode(), 100_925_440);
        for m in [
            Px4Mode::Position,
            Px4Mode::Hold,
            Px4Mode::Takeoff,
            Px4Mode::Land,
            Px4Mode::ReturnToLaunch,
            Px4Mode::Offboard,
            Px4Mode::PrecLand,
        ] {
            assert_eq!(Px4Mode::from_custom_mode(m.custom_mode()), Some(m));
        }
        // Main modes without sub modes ignore the sub mode.
        assert_eq!(Px4Mode::from_main_sub(6, 7), Some(Px4Mode::Offboard));
        // AUTO.RTGS (4, 7) is not modelled; AUTO.PRECLAND is (4, 9).
        assert_eq!(Px4Mode::from_main_sub(4, 7), None);
        assert_eq!(Px4Mode::PrecLand.custom_mode(), 151_257_088);
        assert_eq!(Px4Mode::ReturnToLaunch.name(), "Return");
        assert_eq!(Px4Mode::Hold.name(), "Hold");
        // 1.15.0, official release.
        assert_eq!(IDENTITY.flight_sw_version, 0x010F_00FF);
    }
}

mod guided;

#[cfg(test)]
mod flight_tests;
