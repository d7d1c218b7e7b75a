//! The simulation loop: advances the world with a fixed step on a simulation clock that runs
//! at `speedup` × real time, feeds received MAVLink to the personalities, sends what they
//! produce, relays the companions' formation broadcasts between the vehicles' links
//! ([`crate::mesh`]), streams the UWB tags, and applies the fault schedule.

use std::io::Write;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc::{self, RecvTimeoutError};
use std::time::{Duration, Instant};

use mavlink::MavHeader;
use mavlink::dialects::common::MavMessage;
use rangedock::sim::rng::SimRng;

use crate::autopilot::messages::{time_boot_ms, to_geodetic};
use crate::autopilot::{AUTOPILOT_COMPONENT_ID, Autopilot, AutopilotParams, Outbox};
use crate::garbage;
use crate::link::{Inbound, Link, LinkError, Reader, SetpointLog, Signing};
use crate::settings::{Endpoint, Settings, Window};
use crate::uwb::{TagModel, TagPort, TagPortError};
use crate::world::{FlightParams, VehicleEvent, VehicleSpec, World, WorldSpec};

mod truth;
use truth::TruthCsv;

/// Errors that stop the simulator.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("MAVLink link of vehicle {vehicle}: {source}")]
    Link { vehicle: usize, source: LinkError },
    #[error("UWB tag of vehicle {vehicle}: {source}")]
    Tag {
        vehicle: usize,
        source: TagPortError,
    },
    #[error("all reader threads stopped")]
    ReadersGone,
    #[error("--param {name}: vehicle {vehicle}'s autopilot has no such parameter")]
    UnknownParam { vehicle: usize, name: String },
}

/// RNG stream of the MAVLink packet-loss draws.
const RNG_STREAM_LOSS: u64 = 0x300;
/// RNG stream of the `--mavlink-garbage-hz` datagrams.
const RNG_STREAM_GARBAGE: u64 = 0x301;
/// The radio's jitter draws (apart from the loss draws: no jitter, the same losses).
const RNG_STREAM_RADIO: u64 = 0x302;

/// A relayed broadcast on its way, due at simulation time `due_s`.
struct OnTheAir {
    due_s: f64,
    to: usize,
    header: MavHeader,
    message: MavMessage,
}

/// Steps run back to back at most before the loop looks at the network again.
const MAX_CATCH_UP_STEPS: usize = 200;

/// One vehicle's UWB tag: its model, its port (`None` while unplugged) and where its symlink
/// goes.
struct Tag {
    model: TagModel,
    port: Option<TagPort>,
    link: Option<PathBuf>,
}

struct Slot {
    autopilot: Autopilot,
    params: AutopilotParams,
    link: Link,
    /// PX4's ground-station link, when open: the autopilot's messages go on both, and what is
    /// not for the autopilot is forwarded between them (`mavlink start … -f`).
    gcs_link: Option<Link>,
    sequence: u8,
    /// While `Some(t)`, the autopilot is rebooting and silent until simulation time t.
    silent_until_s: Option<f64>,
    tag: Option<Tag>,
    /// When the autopilot last booted (simulation s).
    booted_s: f64,
}

impl Slot {
    fn send_all(&mut self, out: &mut Outbox, loss: f64, rng: &mut SimRng) {
        let system_id = u32::from(self.autopilot.system_id());
        for message in out.take() {
            if self.silent_until_s.is_some() || (loss > 0.0 && rng.bernoulli(loss)) {
                continue;
            }
            let header = MavHeader {
                system_id,
                component_id: AUTOPILOT_COMPONENT_ID,
                sequence: self.sequence,
            };
            self.sequence = self.sequence.wrapping_add(1);
            self.link.send(header, &message);
            if let Some(gcs) = &mut self.gcs_link {
                gcs.send(header, &message);
            }
        }
    }
}

/// Prints one of the lines tests and launchers parse (`MAVLINK …`, `UWB …`) on stdout, and
/// logs it.
fn announce(system_id: u8, line: &str) {
    tracing::info!(vehicle = system_id, "{line}");
    if let Err(e) = writeln!(std::io::stdout().lock(), "{line}") {
        tracing::warn!(error = %e, "cannot print {line:?} on stdout");
    }
}

/// Prints `READY`: every link and tag is open.
fn announce_ready() {
    let mut lock = std::io::stdout().lock();
    let written = writeln!(lock, "READY");
    let flushed = lock.flush();
    if let Err(e) = written.and(flushed) {
        tracing::warn!(error = %e, "cannot print READY on stdout");
    }
}

/// The world the settings describe: one vehicle per start position.
fn build_world(settings: &Settings) -> World {
    let vehicles: Vec<VehicleSpec> = settings
        .starts_m
        .iter()
        .map(|s| VehicleSpec {
            start_m: *s,
            yaw_rad: 0.0,
        })
        .collect();
    World::new(&WorldSpec {
        vehicles,
        anchor_m: settings.landmark_m,
        plant: settings.plant,
        estimate_error: settings.estimate_error,
        height_error: settings.height_error,
        flight: FlightParams::default(),
        seed: settings.seed,
    })
}

/// What every vehicle's link, tag and autopilot are built from.
struct Wiring<'a> {
    settings: &'a Settings,
    world_origin: AutopilotParams,
    tx: mpsc::Sender<Inbound>,
    setpoints: Option<SetpointLog>,
    signing: Option<Arc<Signing>>,
}

impl<'a> Wiring<'a> {
    fn new(settings: &'a Settings, tx: mpsc::Sender<Inbound>) -> Self {
        let world_origin = AutopilotParams {
            takeoff_altitude_m: settings.takeoff_alt_m,
            origin_lat_deg: settings.origin[0],
            origin_lon_deg: settings.origin[1],
            origin_alt_amsl_m: settings.origin[2],
            stream_group_rate_hz: settings.ardupilot_sr_hz,
        };
        let setpoints = match &settings.setpoint_log {
            None => None,
            Some(path) => match SetpointLog::create(path) {
                Ok(log) => Some(log),
                Err(e) => {
                    tracing::warn!(path = %path.display(), error = %e, "cannot write the setpoint log");
                    None
                }
            },
        };
        let signing = settings.signing_key.clone().map(|key| {
            Signing::new(
                key,
                settings.autopilot == crate::autopilot::AutopilotKind::Ardupilot,
            )
        });
        Self {
            settings,
            world_origin,
            tx,
            setpoints,
            signing,
        }
    }

    /// Vehicle `i`'s link on `endpoint` (its ground-station link with `gcs`), announced on
    /// stdout.
    fn open_link(&self, i: usize, endpoint: &Endpoint, gcs: bool) -> Result<Link, RunError> {
        let system_id = (i + 1) as u8;
        let mut reader = Reader::new(
            i,
            self.tx.clone(),
            self.setpoints.clone(),
            self.signing.clone(),
        );
        if gcs {
            reader = reader.for_gcs();
        }
        let link = match endpoint {
            Endpoint::Udp { bind, remote } => Link::udp(*bind, *remote, reader),
            Endpoint::Tcp { listen } => Link::tcp_server(*listen, reader),
        }
        .map_err(|source| RunError::Link {
            vehicle: i + 1,
            source,
        })?;
        let line = match endpoint {
            Endpoint::Udp { remote, .. } if gcs => {
                format!("GCS {system_id} udp {} {remote}", link.local_addr())
            }
            Endpoint::Udp { remote, .. } => {
                format!("MAVLINK {system_id} udp {} {remote}", link.local_addr())
            }
            Endpoint::Tcp { .. } => format!("MAVLINK {system_id} tcp {}", link.local_addr()),
        };
        announce(system_id, &line);
        Ok(link)
    }

    /// Vehicle `i`'s UWB tag, announced on stdout (`None` with the emulator disabled).
    fn open_tag(&self, i: usize) -> Result<Option<Tag>, RunError> {
        let settings = self.settings;
        let Some(uwb) = &settings.uwb else {
            return Ok(None);
        };
        let system_id = (i + 1) as u8;
        let mut model = TagModel::new(
            i,
            settings.endpoints.len(),
            uwb.protocol,
            uwb.rate_hz,
            uwb.range,
            settings.seed,
        );
        for peer in uwb.hidden_peers(i) {
            model.hide_peer(peer);
        }
        let port = TagPort::open(uwb.links.get(i).map(|p| p.as_path())).map_err(|source| {
            RunError::Tag {
                vehicle: i + 1,
                source,
            }
        })?;
        let link_text = uwb
            .links
            .get(i)
            .map(|p| format!(" {}", p.display()))
            .unwrap_or_default();
        announce(
            system_id,
            &format!("UWB {system_id} {}{link_text}", port.device_path()),
        );
        Ok(Some(Tag {
            model,
            port: Some(port),
            link: uwb.links.get(i).cloned(),
        }))
    }

    /// Vehicle `i`: its link, its estimate's outage, its tag and its freshly booted autopilot.
    fn open_slot(
        &self,
        i: usize,
        endpoint: &Endpoint,
        world: &mut World,
    ) -> Result<Slot, RunError> {
        let system_id = (i + 1) as u8;
        let (lat, lon, alt) = to_geodetic(&self.world_origin, &self.settings.starts_m[i]);
        let params = AutopilotParams {
            origin_lat_deg: lat,
            origin_lon_deg: lon,
            origin_alt_amsl_m: alt,
            ..self.world_origin
        };
        let link = self.open_link(i, endpoint, false)?;
        let gcs_link = match self.settings.gcs_endpoints.get(i) {
            Some(gcs) => Some(self.open_link(i, gcs, true)?),
            None => None,
        };
        if let Some(v) = world.vehicle_mut(i) {
            v.invalidate_estimate_until(self.settings.faults.no_position_until_s);
        }
        let tag = self.open_tag(i)?;
        let mut autopilot = Autopilot::boot(self.settings.autopilots[i], system_id, params, 0.0);
        let presets = autopilot.preset_params(&self.settings.param_presets);
        presets.map_err(|name| RunError::UnknownParam {
            vehicle: i + 1,
            name,
        })?;
        Ok(Slot {
            autopilot,
            params,
            link,
            gcs_link,
            sequence: 0,
            silent_until_s: None,
            tag,
            booted_s: 0.0,
        })
    }
}

/// Where the fault schedule stands: which one-shot faults fired, which windows are open.
#[derive(Debug, Default)]
struct FaultProgress {
    jump_done: bool,
    reboot_done: bool,
    stuck: bool,
    unplugged: bool,
    next_garbage_s: f64,
    garbage_sent: u64,
}

/// What the one-shot fault `(at, what)` does, once it is due at `now` and has not `fired`
/// yet; marks it fired.
fn fire_once<T: Copy>(fired: &mut bool, fault: Option<(f64, T)>, now: f64) -> Option<T> {
    match fault {
        Some((at, what)) if !*fired && now >= at => {
            *fired = true;
            Some(what)
        }
        _ => None,
    }
}

/// Whether the fault `window` is now open, when that changed since `open` (which follows).
fn window_edge(open: &mut bool, window: Option<Window>, now: f64) -> Option<bool> {
    let open_now = window.is_some_and(|w| w.contains(now));
    (open_now != std::mem::replace(open, open_now)).then_some(open_now)
}

/// The running simulation: the world, one slot per vehicle, and the loop's own state.
struct Sim<'a> {
    settings: &'a Settings,
    world: World,
    slots: Vec<Slot>,
    out: Outbox,
    loss_rng: SimRng,
    garbage_rng: SimRng,
    faults: FaultProgress,
    truth: Option<TruthCsv>,
    radio_rng: SimRng,
    /// Relayed broadcasts still on their way (with a radio latency set).
    on_the_air: Vec<OnTheAir>,
    relayed: crate::mesh::RelayCount,
    /// `--radio-burst-ms`: the relay's losses in bursts.
    bursts: Option<crate::mesh::BurstChannel>,
}

/// Runs the simulator until `duration_s` (if set) elapses in simulation time.
pub fn run(settings: &Settings) -> Result<(), RunError> {
    let mut world = build_world(settings);
    let (tx, rx) = mpsc::channel::<Inbound>();
    let wiring = Wiring::new(settings, tx);
    let mut slots = Vec::new();
    for (i, endpoint) in settings.endpoints.iter().enumerate() {
        slots.push(wiring.open_slot(i, endpoint, &mut world)?);
    }
    // The readers hold the only senders left: the channel disconnects when they all stop.
    drop(wiring);
    announce_ready();
    tracing::info!(
        autopilot = ?settings.autopilot,
        vehicles = slots.len(),
        speedup = settings.speedup,
        seed = settings.seed,
        "simulation running"
    );
    let started = Instant::now();
    let truth = settings.truth_out.as_deref().and_then(TruthCsv::create);
    let mut sim = Sim {
        settings,
        world,
        slots,
        out: Outbox::default(),
        loss_rng: SimRng::derive(settings.seed, RNG_STREAM_LOSS),
        garbage_rng: SimRng::derive(settings.seed, RNG_STREAM_GARBAGE),
        faults: FaultProgress::default(),
        truth,
        radio_rng: SimRng::derive(settings.seed, RNG_STREAM_RADIO),
        on_the_air: Vec::new(),
        relayed: crate::mesh::RelayCount::default(),
        // (A radio that loses everything has no bursts to model: every copy is lost.)
        bursts: (settings.faults.radio_burst_s > 0.0
            && settings.faults.radio_loss > 0.0
            && settings.faults.radio_loss < 1.0)
            .then(|| {
                crate::mesh::BurstChannel::new(
                    settings.faults.radio_loss,
                    settings.faults.radio_burst_s,
                    settings.endpoints.len(),
                )
            }),
    };
    loop {
        let target_s = started.elapsed().as_secs_f64() * settings.speedup;
        if sim.catch_up(target_s) {
            return Ok(());
        }
        sim.wait_for_traffic(&rx, started)?;
    }
}

impl Sim<'_> {
    /// Steps until simulation time reaches `target_s` (at most [`MAX_CATCH_UP_STEPS`]);
    /// returns whether `duration_s` was reached.
    fn catch_up(&mut self, target_s: f64) -> bool {
        let step = self.settings.step_s;
        let mut steps = 0;
        while self.world.time_s() + step <= target_s + 1e-12 && steps < MAX_CATCH_UP_STEPS {
            steps += 1;
            if self.step() {
                return true;
            }
        }
        false
    }

    /// One simulation step: the world, the faults due, the autopilots, the tags and the
    /// ground truth; returns whether `duration_s` was reached.
    fn step(&mut self) -> bool {
        let events = self.world.step(self.settings.step_s);
        let now = self.world.time_s();
        self.estimate_jump(now);
        self.reboot(now);
        self.uwb_stuck(now);
        self.uwb_unplug(now);
        self.garbage(now);
        self.run_autopilots(&events, now);
        self.land_broadcasts(now);
        self.stream_tags(now);
        if let Some(truth) = &mut self.truth {
            truth.record(now, &self.world);
        }
        self.relayed.report_if_due(now);
        if self.settings.duration_s.is_some_and(|d| now >= d) {
            self.relayed.report(now);
            tracing::info!(time_s = now, "duration reached, stopping");
            return true;
        }
        false
    }

    /// Fault: every vehicle's position estimate jumps once (EKF reset).
    fn estimate_jump(&mut self, now: f64) {
        let fault = self.settings.faults.estimate_jump;
        if let Some(offset) = fire_once(&mut self.faults.jump_done, fault, now) {
            for i in 0..self.world.vehicle_count() {
                if let Some(v) = self.world.vehicle_mut(i) {
                    v.jump_estimate(&offset);
                }
            }
            tracing::warn!(?offset, "fault: position estimate jump");
        }
    }

    /// Fault: every autopilot reboots once: silent, motors off.
    fn reboot(&mut self, now: f64) {
        let fault = self.settings.faults.reboot;
        if let Some(silence) = fire_once(&mut self.faults.reboot_done, fault, now) {
            for slot in &mut self.slots {
                slot.silent_until_s = Some(now + silence);
            }
            for i in 0..self.world.vehicle_count() {
                if let Some(v) = self.world.vehicle_mut(i) {
                    v.set_motors(false);
                }
            }
            tracing::warn!(silence_s = silence, "fault: autopilot reboot");
        }
    }

    /// Fault: the UWB ranges freeze while the `--uwb-stuck` window is open.
    fn uwb_stuck(&mut self, now: f64) {
        let window = self.settings.faults.uwb_stuck;
        if let Some(stuck_now) = window_edge(&mut self.faults.stuck, window, now) {
            for slot in &mut self.slots {
                if let Some(tag) = &mut slot.tag {
                    tag.model.set_stuck(&self.world, stuck_now);
                }
            }
            tracing::warn!(stuck = stuck_now, "fault: UWB ranges stuck");
        }
    }

    /// Fault: the tags are unplugged while the `--uwb-unplug` window is open.
    fn uwb_unplug(&mut self, now: f64) {
        let window = self.settings.faults.uwb_unplug;
        let Some(unplugged_now) = window_edge(&mut self.faults.unplugged, window, now) else {
            return;
        };
        for (i, slot) in self.slots.iter_mut().enumerate() {
            let Some(tag) = &mut slot.tag else {
                continue;
            };
            if unplugged_now {
                // Dropping the port closes the pty and removes the symlink.
                tag.port = None;
                tracing::warn!(vehicle = i + 1, "fault: UWB tag unplugged");
            } else {
                match TagPort::open(tag.link.as_deref()) {
                    Ok(new) => {
                        tracing::warn!(
                            vehicle = i + 1,
                            device = new.device_path(),
                            "fault: UWB tag plugged back in"
                        );
                        tag.port = Some(new);
                    }
                    Err(e) => tracing::error!("cannot re-create the tag's pty: {e}"),
                }
            }
        }
    }

    /// Fault: `--mavlink-garbage-hz` bad datagrams from every autopilot that is not silent.
    fn garbage(&mut self, now: f64) {
        let hz = self.settings.faults.mavlink_garbage_hz;
        if hz > 0.0 && now >= self.faults.next_garbage_s {
            self.faults.next_garbage_s = now + 1.0 / hz;
            for slot in self.slots.iter_mut().filter(|s| s.silent_until_s.is_none()) {
                let time_boot_ms = time_boot_ms(now, slot.booted_s);
                let bytes = garbage::datagram(
                    self.faults.garbage_sent,
                    &mut self.garbage_rng,
                    slot.autopilot.system_id(),
                    time_boot_ms,
                );
                slot.link.send_bytes(&bytes);
            }
            self.faults.garbage_sent += 1;
        }
    }

    /// Boots the autopilots whose reboot silence is over, hands each its vehicle's events,
    /// ticks it and sends what it produced.
    fn run_autopilots(&mut self, events: &[(usize, VehicleEvent)], now: f64) {
        let loss = self.settings.faults.mavlink_loss;
        for (i, slot) in self.slots.iter_mut().enumerate() {
            let Some(vehicle) = self.world.vehicle_mut(i) else {
                continue;
            };
            if let Some(until) = slot.silent_until_s {
                if now >= until {
                    slot.silent_until_s = None;
                    slot.autopilot = Autopilot::boot(
                        self.settings.autopilots[i],
                        slot.autopilot.system_id(),
                        slot.params,
                        now,
                    );
                    // Checked at the first boot; parameters survive a reboot.
                    let _ = slot.autopilot.preset_params(&self.settings.param_presets);
                    vehicle.set_motors(false);
                    slot.booted_s = now;
                    tracing::info!(vehicle = i + 1, "autopilot booted");
                } else {
                    continue;
                }
            }
            for (k, event) in events {
                if *k == i {
                    slot.autopilot.on_event(*event, vehicle, now, &mut self.out);
                }
            }
            slot.autopilot.tick(vehicle, now, &mut self.out);
            if slot.autopilot.take_reboot_request() {
                slot.send_all(&mut self.out, loss, &mut self.loss_rng);
                slot.silent_until_s = Some(now + 1.0);
                tracing::info!(vehicle = i + 1, "reboot commanded");
            }
            slot.send_all(&mut self.out, loss, &mut self.loss_rng);
        }
    }

    /// Writes the UWB frames due to the plugged-in tags (none inside a dropout window).
    fn stream_tags(&mut self, now: f64) {
        let uwb_silent = self
            .settings
            .faults
            .uwb_dropouts
            .iter()
            .any(|w| w.contains(now));
        for slot in &mut self.slots {
            if let Some(tag) = &mut slot.tag
                && let Some(bytes) = tag.model.poll(&self.world, now, uwb_silent)
                && let Some(port) = &mut tag.port
            {
                port.write_frame(&bytes);
            }
        }
    }

    /// Waits for traffic or for the next step, whichever comes first, then handles everything
    /// the readers have delivered.
    fn wait_for_traffic(
        &mut self,
        rx: &mpsc::Receiver<Inbound>,
        started: Instant,
    ) -> Result<(), RunError> {
        let next_wall_s = (self.world.time_s() + self.settings.step_s) / self.settings.speedup;
        let wait = (next_wall_s - started.elapsed().as_secs_f64()).max(0.0);
        let mut first = match rx.recv_timeout(Duration::from_secs_f64(wait)) {
            Ok(event) => Some(event),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => return Err(RunError::ReadersGone),
        };
        // Empty and Disconnected both end the drain; the next recv_timeout reports a
        // disconnect.
        while let Some(event) = first.take().or_else(|| rx.try_recv().ok()) {
            self.dispatch(event);
        }
        Ok(())
    }

    /// Handles one thing a reader observed.
    fn dispatch(&mut self, event: Inbound) {
        match event {
            Inbound::Message {
                vehicle,
                gcs: false,
                header,
                message,
                from,
            } if crate::mesh::is_relayed(&message) => self.relay(vehicle, header, &message, from),
            Inbound::Message {
                vehicle,
                gcs,
                header,
                message,
                from,
            } => self.deliver(vehicle, header, &message, (from, gcs)),
            Inbound::TcpConnected {
                vehicle,
                stream,
                peer,
            } => {
                if let Some(slot) = self.slots.get_mut(vehicle) {
                    slot.link.adopt_tcp_client(stream, peer);
                }
            }
            Inbound::TcpClosed { vehicle, peer } => {
                if let Some(slot) = self.slots.get_mut(vehicle) {
                    slot.link.drop_tcp_client(peer);
                }
            }
        }
    }

    /// A companion's formation broadcast: relayed to every other vehicle's link.
    fn relay(&mut self, vehicle: usize, header: MavHeader, message: &MavMessage, from: SocketAddr) {
        let loss = self.settings.faults.radio_loss;
        if let Some(slot) = self.slots.get_mut(vehicle) {
            slot.link.observe_sender(from);
        }
        let faults = &self.settings.faults;
        let now = self.world.time_s();
        self.relayed.broadcasts += 1;
        for (k, other) in self.slots.iter_mut().enumerate() {
            if k == vehicle {
                continue;
            }
            let lost = match &mut self.bursts {
                Some(bursts) => bursts.lost(vehicle, k, now, self.radio_rng.uniform()),
                None => loss > 0.0 && self.loss_rng.bernoulli(loss),
            };
            if lost {
                continue;
            }
            self.relayed.copies += 1;
            if faults.radio_delay_s == 0.0 && faults.radio_jitter_s == 0.0 {
                other.link.send(header, message);
                continue;
            }
            let jitter = if faults.radio_jitter_s > 0.0 {
                self.radio_rng.uniform_in(0.0, faults.radio_jitter_s)
            } else {
                0.0
            };
            self.on_the_air.push(OnTheAir {
                due_s: now + faults.radio_delay_s + jitter,
                to: k,
                header,
                message: message.clone(),
            });
        }
    }

    /// Delivers the relayed broadcasts whose latency is over.
    fn land_broadcasts(&mut self, now: f64) {
        let slots = &mut self.slots;
        self.on_the_air.retain(|m| {
            if m.due_s > now + 1e-9 {
                return true;
            }
            if let Some(slot) = slots.get_mut(m.to) {
                slot.link.send(m.header, &m.message);
            }
            false
        });
    }

    /// A message for vehicle `vehicle`'s autopilot (lost like the link would, ignored while
    /// it reboots).
    fn deliver(
        &mut self,
        vehicle: usize,
        header: MavHeader,
        message: &MavMessage,
        (from, on_gcs_link): (SocketAddr, bool),
    ) {
        let now = self.world.time_s();
        let loss = self.settings.faults.mavlink_loss;
        let (Some(slot), Some(v)) = (self.slots.get_mut(vehicle), self.world.vehicle_mut(vehicle))
        else {
            return;
        };
        if slot.silent_until_s.is_some() || (loss > 0.0 && self.loss_rng.bernoulli(loss)) {
            return;
        }
        let (arrived_on, other) = match (&mut slot.gcs_link, on_gcs_link) {
            (Some(gcs), true) => (gcs, Some(&mut slot.link)),
            (gcs, _) => (&mut slot.link, gcs.as_mut()),
        };
        arrived_on.observe_sender(from);
        tracing::trace!(vehicle, ?message, "received");
        let route = crate::routing::route(message, slot.autopilot.system_id());
        if route.to_others {
            arrived_on.forward(header, message, from);
            if let Some(other) = other {
                other.send(header, message);
            }
        }
        if !route.to_autopilot {
            return;
        }
        slot.autopilot
            .handle(&header, message, v, now, &mut self.out);
        slot.send_all(&mut self.out, loss, &mut self.loss_rng);
    }
}
