//! `rangedock run`: the companion-computer service. Wires the UWB reader, the MAVLink link and
//! the control loop; this is the only place with `select!`.
//!
//! Phases (logged and sent as STATUSTEXT): wait for vehicle → wait for ranges → ready (stream
//! zero setpoints so PX4 accepts OFFBOARD) → [engage = "auto": set mode, arm, take off] →
//! dock → docked (ξ below a threshold for a hold time) → finish (`on_docked`). The safety gate
//! ([`crate::safety`]) runs every period while docking.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use mavlink::dialects::common::{MavMessage, MavSeverity};
use tokio::sync::watch;
use tracing::{info, warn};

use crate::autopilot::link::{self, LinkConfig, LinkEvent};
use crate::autopilot::translate::{self, AutopilotKind, FlightMode, VehicleEvent};
use crate::docking::{Docking, StepInput, StepOutput};
use crate::flightlog::{StepLog, StepLogHeader, StepRecord, TelemetryLog, array};
use crate::geometry::{Dimension, Ned};
use crate::mission::{AutopilotChoice, EndAction, Engage, Mission};
use crate::safety::{self, Failsafe, GateInputs, GateLimits, Verdict};
use crate::uwb::reader::{ReaderEvent, UwbPortConfig, spawn_reader};
use crate::uwb::{PeerId, RangeSample};

/// How the service ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ExitReason {
    /// SIGTERM/SIGINT.
    Shutdown,
    /// Docked and finished with `on_docked`.
    Finished,
    /// Aborted with `on_abort`.
    Aborted(String),
}

/// Errors that stop the service before or outside the mission.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error("the mission has no [uwb] section: rangedock run needs uwb.port")]
    NoUwb,
    #[error("UWB reader: {0}")]
    Uwb(#[from] crate::uwb::UwbError),
    #[error("flight log: {0}")]
    Log(#[from] crate::flightlog::FlightLogError),
    #[error("the MAVLink link task ended unexpectedly")]
    LinkEnded,
}

/// The mission phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    WaitVehicle,
    WaitRanges,
    Ready,
    Engaging,
    Docking,
    Paused,
    Docked,
    Finishing,
}

impl Phase {
    pub fn name(self) -> &'static str {
        match self {
            Phase::WaitVehicle => "wait_vehicle",
            Phase::WaitRanges => "wait_ranges",
            Phase::Ready => "ready",
            Phase::Engaging => "engaging",
            Phase::Docking => "docking",
            Phase::Paused => "paused",
            Phase::Docked => "docked",
            Phase::Finishing => "finishing",
        }
    }
}

/// What the service knows about the vehicle.
#[derive(Debug, Clone, Default)]
struct Vehicle {
    system_id: Option<u8>,
    kind: Option<AutopilotKind>,
    armed: bool,
    mode: Option<FlightMode>,
    heartbeat_at: Option<Instant>,
    position_m: Option<Ned>,
    position_at: Option<Instant>,
    time_boot_ms: u32,
    yaw_rad: Option<f64>,
}

impl Vehicle {
    fn is_engaged(&self) -> bool {
        self.armed && self.mode == Some(FlightMode::External)
    }
}

/// sd_notify without a C library: one datagram to $NOTIFY_SOCKET.
fn notify_systemd(state: &str) {
    let Ok(path) = std::env::var("NOTIFY_SOCKET") else {
        return;
    };
    if path.starts_with('@') {
        // Abstract sockets need a Linux-specific address type; systemd uses a path by default.
        return;
    }
    if let Ok(socket) = std::os::unix::net::UnixDatagram::unbound() {
        let _ = socket.send_to(state.as_bytes(), &path);
    }
}

/// The autopilot mode an end action hands the vehicle to.
fn end_mode(action: EndAction) -> FlightMode {
    match action {
        EndAction::Hold => FlightMode::Hold,
        EndAction::Land => FlightMode::Land,
        EndAction::ReturnToLaunch => FlightMode::ReturnToLaunch,
    }
}

fn age_s(now: Instant, at: Option<Instant>) -> Option<f64> {
    at.map(|t| now.saturating_duration_since(t).as_secs_f64())
}

/// Saturate to the speed bound U (11), so no setpoint ever exceeds it.
fn clamp_speed(v: Ned, max_speed_m_s: f64) -> Ned {
    let norm = v.norm();
    if norm > max_speed_m_s {
        v * (max_speed_m_s / norm)
    } else {
        v
    }
}

/// The 2-D law needs the horizontal range: remove the vertical separation to the anchor. When
/// the vehicle is about as high above the anchor as the range itself, the horizontal part is
/// ill-determined (an altitude error of δ shifts it by δ·Δz/d_h); it is clamped at 0.
pub fn horizontal_range(range_m: f64, vertical_separation_m: f64) -> f64 {
    (range_m * range_m - vertical_separation_m * vertical_separation_m)
        .max(0.0)
        .sqrt()
}

struct Service {
    mission: Mission,
    law: Docking,
    phase: Phase,
    vehicle: Vehicle,
    outgoing: tokio::sync::mpsc::Sender<MavMessage>,
    range: watch::Receiver<Option<RangeSample>>,
    epoch: Instant,
    step_log: Option<StepLog>,
    last_range_rx: Option<Duration>,
    last_step_position: Option<Ned>,
    engage_point: Option<Ned>,
    engaged_at: Option<Instant>,
    hold_yaw_rad: f64,
    docked_since: Option<Instant>,
    last_command_at: Option<Instant>,
    last_interval_request: Option<Instant>,
    finishing_since: Option<Instant>,
    end_reason: Option<ExitReason>,
    last_watchdog: Option<Instant>,
    last_failsafe: Option<Failsafe>,
}

impl Service {
    fn send(&self, message: MavMessage) {
        // Never block the loop on a full queue: a dropped setpoint is replaced next period.
        if self.outgoing.try_send(message).is_err() {
            warn!("MAVLink send queue full; message dropped");
        }
    }

    fn announce(&self, severity: MavSeverity, text: &str) {
        info!("{text}");
        self.send(translate::status_text(
            severity,
            &format!("rangedock: {text}"),
        ));
    }

    fn set_phase(&mut self, phase: Phase) {
        if phase != self.phase {
            self.announce(
                MavSeverity::MAV_SEVERITY_INFO,
                &format!("{} -> {}", self.phase.name(), phase.name()),
            );
            self.phase = phase;
        }
    }

    fn on_vehicle_event(&mut self, event: VehicleEvent, now: Instant) {
        match event {
            VehicleEvent::Heartbeat {
                system_id,
                kind,
                armed,
                mode,
            } => {
                if self.vehicle.system_id.is_some_and(|s| s != system_id) {
                    return;
                }
                let forced = match self.mission.service.autopilot {
                    AutopilotChoice::Detect => kind,
                    AutopilotChoice::Px4 => AutopilotKind::Px4,
                    AutopilotChoice::ArduPilot => AutopilotKind::ArduPilot,
                };
                if self.vehicle.kind.is_none() {
                    info!("vehicle {system_id} found: {forced:?}");
                }
                if self.vehicle.mode != Some(mode) || self.vehicle.armed != armed {
                    info!("vehicle mode {mode:?}, armed {armed}");
                }
                self.vehicle.system_id = Some(system_id);
                self.vehicle.kind = Some(forced);
                self.vehicle.armed = armed;
                self.vehicle.mode = Some(mode);
                self.vehicle.heartbeat_at = Some(now);
            }
            VehicleEvent::Position {
                system_id,
                time_boot_ms,
                position_m,
                ..
            } if Some(system_id) == self.vehicle.system_id => {
                self.vehicle.position_m = Some(position_m);
                self.vehicle.position_at = Some(now);
                self.vehicle.time_boot_ms = time_boot_ms;
            }
            VehicleEvent::Yaw { system_id, yaw_rad }
                if Some(system_id) == self.vehicle.system_id =>
            {
                self.vehicle.yaw_rad = Some(yaw_rad);
            }
            VehicleEvent::CommandAck {
                command,
                accepted,
                result,
                ..
            } => {
                if accepted {
                    info!("{command:?} accepted");
                } else {
                    warn!("{command:?} refused: {result}");
                }
            }
            VehicleEvent::StatusText { text, .. } => info!("vehicle says: {text}"),
            _ => {}
        }
    }

    fn request_streams(&mut self, now: Instant) {
        let (Some(sys), Some(_)) = (self.vehicle.system_id, self.vehicle.kind) else {
            return;
        };
        let due = self
            .last_interval_request
            .is_none_or(|t| now.duration_since(t) > Duration::from_secs(2));
        let position_fresh = age_s(now, self.vehicle.position_at).is_some_and(|a| a < 1.0);
        if due && !position_fresh {
            // LOCAL_POSITION_NED (32) at 30 Hz, ATTITUDE (30) at 10 Hz.
            self.send(translate::message_interval(sys, 32, 30.0));
            self.send(translate::message_interval(sys, 30, 10.0));
            self.last_interval_request = Some(now);
        }
    }

    fn command_due(&mut self, now: Instant) -> bool {
        let due = self
            .last_command_at
            .is_none_or(|t| now.duration_since(t) > Duration::from_millis(1000));
        if due {
            self.last_command_at = Some(now);
        }
        due
    }

    fn zero_setpoint(&self) {
        if let Some(sys) = self.vehicle.system_id {
            let yaw = self.vehicle.yaw_rad.unwrap_or(self.hold_yaw_rad);
            self.send(translate::velocity_setpoint(
                sys,
                self.vehicle.time_boot_ms,
                &Ned::zeros(),
                yaw,
            ));
        }
    }

    fn end_action(&mut self, action: EndAction, now: Instant) {
        let (Some(sys), Some(kind)) = (self.vehicle.system_id, self.vehicle.kind) else {
            return;
        };
        if !self.command_due(now) {
            return;
        }
        if action == EndAction::Land {
            self.send(translate::land(kind, sys));
        }
        if let Some(m) = translate::set_mode(kind, sys, end_mode(action), self.vehicle.armed) {
            self.send(m);
        }
    }

    fn end_action_done(&self, action: EndAction) -> bool {
        // A landed vehicle disarms: that also completes a landing.
        self.vehicle.mode == Some(end_mode(action))
            || (action == EndAction::Land && !self.vehicle.armed)
    }

    /// engage = "auto": mode, arm, take off, then OFFBOARD/GUIDED. One command per second,
    /// repeated until the vehicle's state shows it took.
    fn auto_engage(&mut self, now: Instant) {
        let (Some(sys), Some(kind)) = (self.vehicle.system_id, self.vehicle.kind) else {
            return;
        };
        let altitude = self.vehicle.position_m.map_or(0.0, |p| -p.z);
        let target = self.mission.service.takeoff_alt_m;
        let airborne = altitude > 0.8 * target;
        if !self.command_due(now) {
            return;
        }
        match kind {
            AutopilotKind::ArduPilot => {
                if self.vehicle.mode != Some(FlightMode::External) {
                    if let Some(m) =
                        translate::set_mode(kind, sys, FlightMode::External, self.vehicle.armed)
                    {
                        self.send(m);
                    }
                } else if !self.vehicle.armed {
                    self.send(translate::arm(sys, true));
                } else if altitude < 0.3 {
                    // Only from the ground: a second take-off while climbing is refused.
                    self.send(translate::takeoff(kind, sys, target));
                }
            }
            AutopilotKind::Px4 => {
                if !self.vehicle.armed {
                    self.send(translate::arm(sys, true));
                } else if !airborne {
                    if self.vehicle.mode != Some(FlightMode::Takeoff) {
                        self.send(translate::takeoff(kind, sys, target));
                    }
                } else if self.vehicle.mode != Some(FlightMode::External)
                    && let Some(m) = translate::set_mode(kind, sys, FlightMode::External, true)
                {
                    self.send(m);
                }
            }
        }
    }

    fn is_airborne_enough(&self) -> bool {
        match self.mission.service.engage {
            Engage::Pilot => true,
            Engage::Auto => {
                let altitude = self.vehicle.position_m.map_or(0.0, |p| -p.z);
                altitude > 0.8 * self.mission.service.takeoff_alt_m
            }
        }
    }

    fn range_age_s(&self, now: Instant, sample: &Option<RangeSample>) -> Option<f64> {
        sample.as_ref().map(|s| {
            now.saturating_duration_since(self.epoch + s.rx_time)
                .as_secs_f64()
        })
    }

    /// One control period.
    fn tick(&mut self, now: Instant) -> Option<ExitReason> {
        self.request_streams(now);
        let link_timeout_s = self.mission.service.link_timeout_s;
        let uwb_timeout_s = self.mission.service.uwb_timeout_s;
        let position_timeout_s = self.mission.service.position_timeout_s;
        let sample = self.range.borrow().clone();
        let range_age = self.range_age_s(now, &sample);
        let position_age = age_s(now, self.vehicle.position_at);
        let heartbeat_age = age_s(now, self.vehicle.heartbeat_at);
        let mut record = StepRecord {
            t_s: now.duration_since(self.epoch).as_secs_f64(),
            k: None,
            d_m: None,
            range_is_new: None,
            p_m: self.vehicle.position_m.as_ref().map(array),
            phi_m: None,
            q_hat_m: None,
            u_bar_m_s: None,
            sent_m_s: None,
            xi_m: None,
            phase: self.phase.name().to_owned(),
            failsafe: None,
        };
        let mut result = None;
        match self.phase {
            Phase::WaitVehicle => {
                if heartbeat_age.is_some_and(|a| a < link_timeout_s) {
                    self.set_phase(Phase::WaitRanges);
                }
            }
            Phase::WaitRanges => {
                if range_age.is_some_and(|a| a < uwb_timeout_s)
                    && position_age.is_some_and(|a| a < position_timeout_s)
                {
                    self.set_phase(Phase::Ready);
                }
            }
            Phase::Ready | Phase::Engaging => {
                // PX4 accepts OFFBOARD only after setpoints have streamed; stream zero velocity.
                // Not to ArduPilot: a velocity target in GUIDED would cut its take-off short.
                if self.vehicle.kind == Some(AutopilotKind::Px4) {
                    self.zero_setpoint();
                }
                if self.vehicle.is_engaged() && self.is_airborne_enough() {
                    self.start_docking(now);
                } else if self.mission.service.engage == Engage::Auto {
                    self.set_phase(Phase::Engaging);
                    self.auto_engage(now);
                }
            }
            Phase::Docking | Phase::Paused => {
                result = self.dock(
                    now,
                    sample,
                    range_age,
                    position_age,
                    heartbeat_age,
                    &mut record,
                );
            }
            Phase::Docked => {
                self.zero_setpoint();
                self.set_phase(Phase::Finishing);
                self.finishing_since = Some(now);
                self.end_reason = Some(ExitReason::Finished);
            }
            Phase::Finishing => {
                let action = if self.end_reason == Some(ExitReason::Finished) {
                    self.mission.service.on_docked
                } else {
                    self.mission.service.on_abort
                };
                self.end_action(action, now);
                let waited = self
                    .finishing_since
                    .is_some_and(|t| now.duration_since(t) > Duration::from_secs(10));
                if self.end_action_done(action) || waited {
                    if waited {
                        warn!("the end action was not confirmed by the vehicle within 10 s");
                    }
                    result = self.end_reason.clone();
                }
            }
        }
        record.phase = self.phase.name().to_owned();
        if let Some(log) = &mut self.step_log
            && let Err(e) = log.write(&record)
        {
            warn!("step log: {e}");
        }
        if self
            .last_watchdog
            .is_none_or(|t| now.duration_since(t) > Duration::from_secs(1))
        {
            notify_systemd("WATCHDOG=1");
            self.last_watchdog = Some(now);
        }
        result
    }

    fn start_docking(&mut self, now: Instant) {
        self.engage_point = self.vehicle.position_m;
        self.engaged_at = Some(now);
        self.hold_yaw_rad = self.vehicle.yaw_rad.unwrap_or(0.0);
        self.set_phase(Phase::Docking);
    }

    #[allow(clippy::too_many_arguments)]
    fn dock(
        &mut self,
        now: Instant,
        sample: Option<RangeSample>,
        range_age: Option<f64>,
        position_age: Option<f64>,
        heartbeat_age: Option<f64>,
        record: &mut StepRecord,
    ) -> Option<ExitReason> {
        let settings = &self.mission.service;
        let dimension = self.mission.docking.dimension;
        let position = self.vehicle.position_m.unwrap_or(Ned::repeat(f64::NAN));
        let distance = self
            .engage_point
            .map_or(0.0, |p| dimension.project(position - p).norm());
        let range_m = sample.as_ref().map_or(f64::NAN, |s| s.range_m);
        let inputs = GateInputs {
            heartbeat_age_s: heartbeat_age,
            position_age_s: position_age,
            range_age_s: range_age,
            is_engaged: self.vehicle.is_engaged(),
            distance_from_engage_m: distance,
            seconds_since_engage: self
                .engaged_at
                .map_or(0.0, |t| now.duration_since(t).as_secs_f64()),
            inputs_are_finite: position.iter().all(|v| v.is_finite()) && range_m.is_finite(),
        };
        let limits = GateLimits {
            link_timeout_s: settings.link_timeout_s,
            position_timeout_s: settings.position_timeout_s,
            uwb_timeout_s: settings.uwb_timeout_s,
            max_distance_m: settings.max_distance_m,
            mission_timeout_s: settings.mission_timeout_s,
        };
        let verdict = safety::assess(&inputs, &limits);
        let failsafe = match verdict {
            Verdict::Fly => None,
            Verdict::Stop(f) | Verdict::Release(f) | Verdict::Abort(f) => Some(f),
        };
        if failsafe != self.last_failsafe {
            match failsafe {
                Some(f) => self.announce(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("failsafe {}", f.name()),
                ),
                None if self.last_failsafe.is_some() => {
                    self.announce(MavSeverity::MAV_SEVERITY_INFO, "failsafe cleared")
                }
                None => {}
            }
            self.last_failsafe = failsafe;
        }
        record.failsafe = failsafe.map(|f| f.name().to_owned());
        match verdict {
            Verdict::Release(_) => {
                // Never fight the pilot: no docking setpoints. PX4 needs a live stream to accept
                // OFFBOARD again, and zero velocity is inert outside OFFBOARD, so keep that.
                if self.vehicle.kind == Some(AutopilotKind::Px4) {
                    self.zero_setpoint();
                }
                self.set_phase(Phase::Paused);
                None
            }
            Verdict::Stop(_) => {
                self.zero_setpoint();
                record.sent_m_s = Some([0.0; 3]);
                if self.phase == Phase::Paused && self.vehicle.is_engaged() {
                    self.set_phase(Phase::Docking);
                }
                None
            }
            Verdict::Abort(f) => {
                self.zero_setpoint();
                self.end_reason = Some(ExitReason::Aborted(f.name().to_owned()));
                self.finishing_since = Some(now);
                self.set_phase(Phase::Finishing);
                None
            }
            Verdict::Fly => {
                if self.phase == Phase::Paused {
                    self.announce(MavSeverity::MAV_SEVERITY_INFO, "re-engaged");
                    self.engage_point = self.engage_point.or(Some(position));
                    self.set_phase(Phase::Docking);
                }
                let sample = sample?;
                self.fly(now, &sample, position, record)
            }
        }
    }

    fn fly(
        &mut self,
        now: Instant,
        sample: &RangeSample,
        position: Ned,
        record: &mut StepRecord,
    ) -> Option<ExitReason> {
        let settings = &self.mission.service;
        let (anchor_altitude_m, altitude_m) = (settings.anchor_altitude_m, settings.altitude_m);
        let (docked_threshold_m, docked_hold_s) =
            (settings.docked_threshold_m, settings.docked_hold_s);
        let dimension = self.mission.docking.dimension;
        let u_max = self.mission.docking.gains.max_speed_m_s;
        let range_is_new = self.last_range_rx != Some(sample.rx_time);
        self.last_range_rx = Some(sample.rx_time);
        let anchor_down_m = -anchor_altitude_m;
        let range_m = match dimension {
            Dimension::Two => horizontal_range(sample.range_m, position.z - anchor_down_m),
            Dimension::Three => sample.range_m,
        };
        let phi = match self.last_step_position {
            Some(previous) => position - previous,
            None => Ned::zeros(),
        };
        let output: StepOutput = match self.law.step(StepInput {
            range_m,
            displacement_m: phi,
            range_is_new,
        }) {
            Ok(o) => o,
            Err(e) => {
                warn!("core refused the step: {e}");
                self.zero_setpoint();
                return None;
            }
        };
        self.last_step_position = Some(position);
        let mut command = output.velocity_m_s;
        if dimension == Dimension::Two {
            // Hold the configured altitude with a P-controller (1/s), inside the same bound U.
            let target_down = -altitude_m;
            command.z = (target_down - position.z).clamp(-0.5 * u_max, 0.5 * u_max);
        }
        let command = clamp_speed(command, u_max);
        if let Some(sys) = self.vehicle.system_id {
            self.send(translate::velocity_setpoint(
                sys,
                self.vehicle.time_boot_ms,
                &command,
                self.hold_yaw_rad,
            ));
        }
        record.k = Some(output.step);
        record.d_m = Some(range_m);
        record.range_is_new = Some(range_is_new);
        record.phi_m = Some(array(&phi));
        record.q_hat_m = Some(array(&output.q_hat_m));
        record.u_bar_m_s = Some(array(&output.velocity_m_s));
        record.sent_m_s = Some(array(&command));
        record.xi_m = Some(output.xi_m);
        if output.xi_m < docked_threshold_m {
            let since = *self.docked_since.get_or_insert(now);
            if now.duration_since(since).as_secs_f64() >= docked_hold_s {
                self.announce(
                    MavSeverity::MAV_SEVERITY_NOTICE,
                    &format!("docked: xi {:.3} m", output.xi_m),
                );
                self.set_phase(Phase::Docked);
            }
        } else {
            self.docked_since = None;
        }
        None
    }
}

/// Runs the service until the mission ends or `shutdown` turns true.
pub async fn run(
    mission: Mission,
    header: StepLogHeader,
    mut shutdown: watch::Receiver<bool>,
) -> Result<ExitReason, ServiceError> {
    let uwb = mission.service.uwb.clone().ok_or(ServiceError::NoUwb)?;
    let epoch = Instant::now();
    let (step_log, tlog) = match &mission.service.log_dir {
        None => (None, None),
        Some(dir) => {
            std::fs::create_dir_all(dir).map_err(|source| {
                crate::flightlog::FlightLogError::Io {
                    path: dir.display().to_string(),
                    source,
                }
            })?;
            let stamp = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs());
            let steps =
                StepLog::create(&dir.join(format!("rangedock-{stamp}.steps.jsonl")), &header)?;
            let tlog = TelemetryLog::create(&dir.join(format!("rangedock-{stamp}.tlog")))?;
            info!("recording to {}/rangedock-{stamp}.*", dir.display());
            (Some(steps), Some(Arc::new(Mutex::new(tlog))))
        }
    };

    // UWB: a std thread reads the port; a bridge thread publishes the latest sample.
    let (sample_tx, sample_rx) = std::sync::mpsc::sync_channel::<RangeSample>(256);
    let (range_tx, range_rx) = watch::channel::<Option<RangeSample>>(None);
    let stop_reader = Arc::new(AtomicBool::new(false));
    let mut port_config = UwbPortConfig::new(uwb.port.clone(), uwb.protocol, PeerId(uwb.anchor_id));
    if let Some(baud) = uwb.baud {
        port_config.baud = baud;
    }
    let reader = spawn_reader(
        port_config,
        sample_tx,
        |event| match event {
            ReaderEvent::Connected { port } => info!("UWB tag connected on {port}"),
            ReaderEvent::Disconnected { port, reason } => {
                warn!("UWB tag on {port} lost: {reason:?}")
            }
            ReaderEvent::OpenFailed {
                port,
                error,
                retry_in,
            } => {
                warn!("UWB tag {port}: {error}; retrying in {retry_in:?}")
            }
            other => info!("UWB: {other:?}"),
        },
        Arc::clone(&stop_reader),
        epoch,
    )?;
    std::thread::spawn(move || {
        while let Ok(sample) = sample_rx.recv() {
            if range_tx.send(Some(sample)).is_err() {
                break;
            }
        }
    });

    let (link_shutdown_tx, link_shutdown_rx) = watch::channel(false);
    let mut link = link::spawn(
        LinkConfig {
            url: mission.service.url.clone(),
            system_id: mission.service.system_id,
        },
        tlog,
        link_shutdown_rx,
    );
    info!(
        "rangedock run: MAVLink {}, UWB {} ({}), T = {} s, engage = {:?}",
        mission.service.url,
        uwb.port,
        uwb.protocol,
        mission.docking.gains.period_s,
        mission.service.engage
    );

    let period = Duration::from_secs_f64(mission.docking.gains.period_s);
    let law = Docking::new(mission.docking, mission.estimator);
    let mut service = Service {
        law,
        phase: Phase::WaitVehicle,
        vehicle: Vehicle::default(),
        outgoing: link.outgoing.clone(),
        range: range_rx,
        epoch,
        step_log,
        last_range_rx: None,
        last_step_position: None,
        engage_point: None,
        engaged_at: None,
        hold_yaw_rad: 0.0,
        docked_since: None,
        last_command_at: None,
        last_interval_request: None,
        finishing_since: None,
        end_reason: None,
        last_watchdog: None,
        last_failsafe: None,
        mission,
    };
    notify_systemd("READY=1");
    let mut ticker = tokio::time::interval(period);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let outcome = loop {
        tokio::select! {
            event = link.events.recv() => match event {
                Some(LinkEvent::Vehicle(e)) => service.on_vehicle_event(e, Instant::now()),
                Some(LinkEvent::Connected) => info!("MAVLink link up"),
                Some(LinkEvent::Disconnected { reason }) => warn!("MAVLink link down: {reason}"),
                None => break Err(ServiceError::LinkEnded),
            },
            _ = ticker.tick() => {
                if let Some(reason) = service.tick(Instant::now()) {
                    info!("mission ended: {reason:?}");
                    break Ok(reason);
                }
            }
            _ = shutdown.changed() => {
                if *shutdown.borrow() {
                    info!("shutdown requested");
                    notify_systemd("STOPPING=1");
                    // A zero setpoint, then hand the vehicle to its own hold if we were flying it.
                    service.zero_setpoint();
                    if service.vehicle.is_engaged()
                        && let (Some(sys), Some(kind)) = (service.vehicle.system_id, service.vehicle.kind)
                        && let Some(m) = translate::set_mode(kind, sys, FlightMode::Hold, true)
                    {
                        service.send(m);
                    }
                    break Ok(ExitReason::Shutdown);
                }
            }
        }
    };
    // Let the link flush the last messages, then stop everything.
    let _ = link_shutdown_tx.send(true);
    let _ = tokio::time::timeout(Duration::from_secs(2), &mut link.task).await;
    stop_reader.store(true, Ordering::Relaxed);
    drop(reader);
    outcome
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn horizontal_range_removes_the_vertical_separation() {
        assert!((horizontal_range(5.0, 3.0) - 4.0).abs() < 1e-12);
        assert_eq!(horizontal_range(2.0, 3.0), 0.0);
        assert_eq!(horizontal_range(7.0, 0.0), 7.0);
    }

    #[test]
    fn clamp_speed_never_exceeds_the_bound() {
        let v = clamp_speed(Ned::new(3.0, 4.0, 0.0), 0.75);
        assert!((v.norm() - 0.75).abs() < 1e-12);
        assert_eq!(
            clamp_speed(Ned::new(0.1, 0.0, 0.0), 0.75),
            Ned::new(0.1, 0.0, 0.0)
        );
    }
}
