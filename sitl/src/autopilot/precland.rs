//! Precision landing on MAVLink LANDING_TARGET with a valid position, as each stack does it.
//!
//! **ArduCopter** (AC_PrecLand, AC_PrecLand_MAVLink; ardupilot.org "Precision Landing" dev
//! page): only with `PLND_ENABLED` = 1 and `PLND_TYPE` = 1 (MAVLink). Frames MAV_FRAME_BODY_FRD
//! and MAV_FRAME_LOCAL_FRD only ("Plnd: Frame not supported" otherwise); with
//! `position_valid` = 1 the direction (x, y, z) / distance is used with `distance` as the range,
//! a message without a positive distance is dropped, and the vector must point down. The target
//! counts as acquired after 2 s of updates at most 0.5 s apart (`EKF_INIT_TIME_MS`,
//! `EKF_INIT_SENSOR_MIN_UPDATE_MS`; "PrecLand: Target Found", "PrecLand: Init Complete") and is
//! lost 2 s after its last update (`LANDING_TARGET_TIMEOUT_MS`, "PrecLand: Target Lost"). LAND
//! then aims at the target's position (`land_run_horizontal_control`), and does not descend
//! while it is more than `PLND_XY_DIST_MAX` (2.5 m) away horizontally
//! (`land_run_vertical_control`). Without an acquired target LAND descends where the vehicle
//! is. Not modelled: the estimator's filtering (`PLND_EST_TYPE`), the retries and failsafe
//! hover of `PLND_STRICT` (here a lost target always means the vertical descent of
//! `PLND_STRICT` = 0), the rangefinder range check (`PLND_ALT_MIN/MAX`: the simulated
//! vehicle's height is always known).
//!
//! **PX4** (mavlink_receiver.cpp `handle_message_landing_target`, navigator precland.cpp,
//! docs.px4.io "Precision Landing"): a valid position is taken only in MAV_FRAME_LOCAL_NED
//! ("landing target: coordinate frame N unsupported" otherwise), as an absolute local
//! position. Precision Land (AUTO.PRECLAND, "Required") flies to the target at its altitude
//! (horizontal approach), descends once within `PLD_HACC_RAD` (0.2 m) for 2 s, keeps landing
//! on a lost target below `PLD_FAPPR_ALT` (final approach), and a target older than
//! `PLD_BTOUT` (5 s) counts as lost: higher up the vehicle stops and starts over, at most
//! `PLD_MAX_SRCH` (3) times, then falls back to a normal landing where it is. Not modelled:
//! the search climb to `PLD_SRCH_ALT` (a precision landing with no target here falls back at
//! once), and the ArduPilot and PX4 console messages that never reach MAVLink.

use mavlink::dialects::common::{LANDING_TARGET_DATA, MavFrame, MavSeverity};
use rangedock::geometry::Ned;

use super::Outbox;
use crate::world::{Guidance, SimVehicle};

/// ArduCopter: updates this close count towards acquiring the target (s) …
const APM_INIT_GAP_S: f64 = 0.5;
/// … for this long (s).
const APM_INIT_S: f64 = 2.0;
/// … and it is lost this long after the last (s).
const APM_TARGET_TIMEOUT_S: f64 = 2.0;
/// PX4: the horizontal approach ends after this long within `PLD_HACC_RAD` (s).
const PX4_HACC_DWELL_S: f64 = 2.0;

/// What ArduCopter's precision landing knows of the target.
#[derive(Debug, Clone, Default)]
pub struct ArduPrecLand {
    /// The target's estimated position (m, local north/east) and when it was last updated.
    target: Option<([f64; 2], f64)>,
    /// Start of the current run of close updates.
    run_start_s: Option<f64>,
    acquired: bool,
    frame_reported: bool,
}

/// ArduCopter's `PLND_*` parameters the model reads.
#[derive(Debug, Clone, Copy)]
pub struct ArduPrecLandParams {
    pub enabled: bool,
    pub xy_dist_max_m: f64,
}

impl ArduPrecLand {
    /// A LANDING_TARGET for this vehicle.
    pub fn on_target(
        &mut self,
        t: &LANDING_TARGET_DATA,
        params: ArduPrecLandParams,
        v: &SimVehicle,
        now_s: f64,
        out: &mut Outbox,
    ) {
        if !params.enabled {
            return;
        }
        if !matches!(
            t.frame,
            MavFrame::MAV_FRAME_BODY_FRD | MavFrame::MAV_FRAME_LOCAL_FRD
        ) {
            if !self.frame_reported {
                self.frame_reported = true;
                out.statustext(MavSeverity::MAV_SEVERITY_INFO, "Plnd: Frame not supported");
            }
            return;
        }
        let valid = t.position_valid.bits() == 1;
        let [x, y, z] = [t.x, t.y, t.z].map(f64::from);
        let norm = (x * x + y * y + z * z).sqrt();
        let distance = f64::from(t.distance);
        // With a valid position only the direction is read; the range is `distance`.
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !valid || !positive(distance) || !positive(norm) || z <= 0.0 {
            return;
        }
        let (forward, right) = (x / norm * distance, y / norm * distance);
        // No tilt is simulated: BODY_FRD and LOCAL_FRD both turn by the heading alone.
        let (s, c) = v.yaw_rad().sin_cos();
        let Some(here) = v.estimated_position_m(now_s) else {
            return;
        };
        let north = here.x + c * forward - s * right;
        let east = here.y + s * forward + c * right;
        let close = self
            .target
            .is_some_and(|(_, at)| now_s - at <= APM_INIT_GAP_S);
        if !close && !self.acquired {
            self.run_start_s = Some(now_s);
            out.statustext(MavSeverity::MAV_SEVERITY_INFO, "PrecLand: Target Found");
        }
        self.target = Some(([north, east], now_s));
        if !self.acquired && self.run_start_s.is_some_and(|s| now_s - s >= APM_INIT_S) {
            self.acquired = true;
            out.statustext(MavSeverity::MAV_SEVERITY_INFO, "PrecLand: Init Complete");
        }
    }

    /// Once per tick: the target is lost after its timeout.
    fn expire(&mut self, now_s: f64, out: &mut Outbox) {
        if self.acquired
            && self
                .target
                .is_none_or(|(_, at)| now_s - at > APM_TARGET_TIMEOUT_S)
        {
            self.acquired = false;
            self.run_start_s = None;
            out.statustext(MavSeverity::MAV_SEVERITY_CRITICAL, "PrecLand: Target Lost");
        }
    }

    /// In LAND: aim at an acquired target; without one, descend where the vehicle is.
    pub fn land(
        &mut self,
        params: ArduPrecLandParams,
        v: &mut SimVehicle,
        now_s: f64,
        out: &mut Outbox,
    ) {
        let was_acquired = self.acquired;
        self.expire(now_s, out);
        let Some(here) = v.estimated_position_m(now_s) else {
            return;
        };
        match self.target {
            Some((ne, _)) if self.acquired && params.enabled => {
                let off = Ned::new(ne[0] - here.x, ne[1] - here.y, 0.0).norm();
                v.set_guidance(if off > params.xy_dist_max_m {
                    Guidance::HoldAt(Ned::new(ne[0], ne[1], here.z))
                } else {
                    Guidance::Land { hold_ne_m: ne }
                });
            }
            _ if was_acquired => v.set_guidance(Guidance::Land {
                hold_ne_m: [here.x, here.y],
            }),
            _ => {}
        }
    }
}

/// The states of PX4's precision landing (precland.cpp).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Px4PrecLandState {
    Start,
    HorizontalApproach { within_since_s: Option<f64> },
    DescendAboveTarget,
    FinalApproach,
    Fallback,
}

/// `PLD_*` parameters the model reads.
#[derive(Debug, Clone, Copy)]
pub struct Px4PrecLandParams {
    pub target_timeout_s: f64,
    pub acceptance_radius_m: f64,
    pub final_approach_alt_m: f64,
    pub max_searches: u32,
}

/// What PX4 keeps of the landing target and its precision landing's state.
#[derive(Debug, Clone)]
pub struct Px4PrecLand {
    /// landing_target_pose: the absolute local position (m, NED) and when it arrived.
    target: Option<(Ned, f64)>,
    pub state: Px4PrecLandState,
    searches: u32,
    frame_reported: bool,
}

impl Default for Px4PrecLand {
    fn default() -> Self {
        Self {
            target: None,
            state: Px4PrecLandState::Start,
            searches: 0,
            frame_reported: false,
        }
    }
}

impl Px4PrecLand {
    /// A LANDING_TARGET for this vehicle: with a valid position, LOCAL_NED only.
    pub fn on_target(&mut self, t: &LANDING_TARGET_DATA, now_s: f64, out: &mut Outbox) {
        if t.position_valid.bits() != 1 {
            return;
        }
        if t.frame != MavFrame::MAV_FRAME_LOCAL_NED {
            if !self.frame_reported {
                self.frame_reported = true;
                out.statustext(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    &format!(
                        "landing target: coordinate frame {} unsupported",
                        t.frame as u8
                    ),
                );
            }
            return;
        }
        let p = Ned::new(f64::from(t.x), f64::from(t.y), f64::from(t.z));
        if p.iter().all(|v| v.is_finite()) {
            self.target = Some((p, now_s));
        }
    }

    /// Entering Precision Land.
    pub fn begin(&mut self) {
        self.state = Px4PrecLandState::Start;
        self.searches = 0;
    }

    /// The target if it is no older than `PLD_BTOUT`.
    fn valid_target(&self, params: Px4PrecLandParams, now_s: f64) -> Option<Ned> {
        self.target
            .filter(|(_, at)| now_s - at <= params.target_timeout_s)
            .map(|(p, _)| p)
    }

    /// Once per tick in Precision Land.
    pub fn run(&mut self, params: Px4PrecLandParams, v: &mut SimVehicle, now_s: f64) {
        let Some(here) = v.estimated_position_m(now_s) else {
            return;
        };
        let target = self.valid_target(params, now_s);
        let land_at = |p: Ned| Guidance::Land {
            hold_ne_m: [p.x, p.y],
        };
        use Px4PrecLandState as S;
        self.state = match (self.state, target) {
            (S::Start, Some(_)) => S::HorizontalApproach {
                within_since_s: None,
            },
            (S::Start, None) => S::Fallback,
            (S::HorizontalApproach { within_since_s }, Some(t)) => {
                let within =
                    Ned::new(t.x - here.x, t.y - here.y, 0.0).norm() <= params.acceptance_radius_m;
                match (within, within_since_s) {
                    (true, Some(since)) if now_s - since >= PX4_HACC_DWELL_S => {
                        S::DescendAboveTarget
                    }
                    (true, since) => S::HorizontalApproach {
                        within_since_s: since.or(Some(now_s)),
                    },
                    (false, _) => S::HorizontalApproach {
                        within_since_s: None,
                    },
                }
            }
            (S::DescendAboveTarget, None) => {
                let height = self.target.map_or(f64::INFINITY, |(p, _)| p.z - here.z);
                if height < params.final_approach_alt_m {
                    S::FinalApproach
                } else {
                    self.search_again(params)
                }
            }
            (S::HorizontalApproach { .. }, None) => self.search_again(params),
            (state, _) => state,
        };
        let guidance = match (self.state, target) {
            (S::HorizontalApproach { .. }, Some(t)) => Guidance::HoldAt(Ned::new(t.x, t.y, here.z)),
            (S::DescendAboveTarget, Some(t)) => land_at(t),
            // Start again: stop where it is until the next tick decides.
            (S::Start, _) => Guidance::HoldAt(here),
            (S::FinalApproach, _) => match v.guidance() {
                g @ Guidance::Land { .. } => g,
                _ => land_at(here),
            },
            (S::Fallback, _) => match v.guidance() {
                g @ Guidance::Land { .. } => g,
                _ => land_at(here),
            },
            _ => v.guidance(),
        };
        v.set_guidance(guidance);
    }

    /// A target lost higher up: start over, or fall back once the searches are used up.
    fn search_again(&mut self, params: Px4PrecLandParams) -> Px4PrecLandState {
        self.searches += 1;
        if self.searches > params.max_searches {
            Px4PrecLandState::Fallback
        } else {
            Px4PrecLandState::Start
        }
    }
}
