//! The simulation loop: advances the world with a fixed step on a simulation clock that runs
//! at `speedup` × real time, feeds received MAVLink to the personalities, sends what they
//! produce, relays the companions' formation broadcasts between the vehicles' links
//! ([`crate::mesh`]), streams the UWB tags, and applies the fault schedule.

use std::io::Write;
use std::path::PathBuf;
use std::sync::mpsc::{self, RecvTimeoutError};
use std::time::{Duration, Instant};

use mavlink::MavHeader;
use rangedock::sim::rng::SimRng;

use crate::autopilot::messages::{time_boot_ms, to_geodetic};
use crate::autopilot::{AUTOPILOT_COMPONENT_ID, Autopilot, AutopilotParams, Outbox};
use crate::garbage;
use crate::link::{Inbound, Link, LinkError, SetpointLog};
use crate::settings::{Endpoint, Settings};
use crate::uwb::{TagModel, TagPort, TagPortError};
use crate::world::{FlightParams, VehicleSpec, World, WorldSpec};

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
}

/// RNG stream of the MAVLink packet-loss draws.
const RNG_STREAM_LOSS: u64 = 0x300;
/// RNG stream of the `--mavlink-garbage-hz` datagrams.
const RNG_STREAM_GARBAGE: u64 = 0x301;

/// Steps run back to back at most before the loop looks at the network again.
const MAX_CATCH_UP_STEPS: usize = 200;

struct Slot {
    autopilot: Autopilot,
    params: AutopilotParams,
    link: Link,
    sequence: u8,
    /// While `Some(t)`, the autopilot is rebooting and silent until simulation time t.
    silent_until_s: Option<f64>,
    /// The tag's model, its port (`None` while unplugged) and where its symlink goes.
    tag: Option<(TagModel, Option<TagPort>, Option<PathBuf>)>,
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
        }
    }
}

/// Runs the simulator until `duration_s` (if set) elapses in simulation time.
pub fn run(settings: &Settings) -> Result<(), RunError> {
    let vehicles: Vec<VehicleSpec> = settings
        .starts_m
        .iter()
        .map(|s| VehicleSpec {
            start_m: *s,
            yaw_rad: 0.0,
        })
        .collect();
    let mut world = World::new(&WorldSpec {
        vehicles,
        anchor_m: settings.landmark_m,
        plant: settings.plant,
        estimate_error: settings.estimate_error,
        flight: FlightParams::default(),
        seed: settings.seed,
    });
    let faults = &settings.faults;
    let (tx, rx) = mpsc::channel::<Inbound>();
    let world_origin = AutopilotParams {
        takeoff_altitude_m: settings.takeoff_alt_m,
        origin_lat_deg: settings.origin[0],
        origin_lon_deg: settings.origin[1],
        origin_alt_amsl_m: settings.origin[2],
        stream_group_rate_hz: settings.ardupilot_sr_hz,
    };
    let stdout = std::io::stdout();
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
        crate::link::Signing::new(
            key,
            settings.autopilot == crate::autopilot::AutopilotKind::Ardupilot,
        )
    });
    let mut slots = Vec::new();
    for (i, endpoint) in settings.endpoints.iter().enumerate() {
        let system_id = (i + 1) as u8;
        let (lat, lon, alt) = to_geodetic(&world_origin, &settings.starts_m[i]);
        let params = AutopilotParams {
            origin_lat_deg: lat,
            origin_lon_deg: lon,
            origin_alt_amsl_m: alt,
            ..world_origin
        };
        let link = match endpoint {
            Endpoint::Udp { bind, remote } => Link::udp(
                i,
                *bind,
                *remote,
                tx.clone(),
                setpoints.clone(),
                signing.clone(),
            ),
            Endpoint::Tcp { listen } => {
                Link::tcp_server(i, *listen, tx.clone(), setpoints.clone(), signing.clone())
            }
        }
        .map_err(|source| RunError::Link {
            vehicle: i + 1,
            source,
        })?;
        let line = match endpoint {
            Endpoint::Udp { remote, .. } => {
                format!("MAVLINK {system_id} udp {} {remote}", link.local_addr())
            }
            Endpoint::Tcp { .. } => format!("MAVLINK {system_id} tcp {}", link.local_addr()),
        };
        tracing::info!(vehicle = system_id, "{line}");
        let _ = writeln!(stdout.lock(), "{line}");
        if let Some(v) = world.vehicle_mut(i) {
            v.invalidate_estimate_until(faults.no_position_until_s);
        }
        let tag = match &settings.uwb {
            None => None,
            Some(uwb) => {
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
                let port =
                    TagPort::open(uwb.links.get(i).map(|p| p.as_path())).map_err(|source| {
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
                let line = format!("UWB {system_id} {}{link_text}", port.device_path());
                tracing::info!(vehicle = system_id, "{line}");
                let _ = writeln!(stdout.lock(), "{line}");
                Some((model, Some(port), uwb.links.get(i).cloned()))
            }
        };
        slots.push(Slot {
            autopilot: Autopilot::boot(settings.autopilot, system_id, params, 0.0),
            params,
            link,
            sequence: 0,
            silent_until_s: None,
            tag,
            booted_s: 0.0,
        });
    }
    drop(tx);
    {
        let mut lock = stdout.lock();
        let _ = writeln!(lock, "READY");
        let _ = lock.flush();
    }
    tracing::info!(
        autopilot = ?settings.autopilot,
        vehicles = slots.len(),
        speedup = settings.speedup,
        seed = settings.seed,
        "simulation running"
    );

    let mut loss_rng = SimRng::derive(settings.seed, RNG_STREAM_LOSS);
    let loss = faults.mavlink_loss;
    let step = settings.step_s;
    let started = Instant::now();
    let mut out = Outbox::default();
    let mut jump_done = false;
    let mut reboot_done = false;
    let mut stuck_state = false;
    let mut unplugged = false;
    let mut next_garbage_s = 0.0;
    let mut garbage_sent = 0u64;
    let mut garbage_rng = SimRng::derive(settings.seed, RNG_STREAM_GARBAGE);
    let mut truth = match &settings.truth_out {
        None => None,
        Some(path) => match std::fs::File::create(path) {
            Ok(file) => {
                let mut w = std::io::BufWriter::new(file);
                let _ = writeln!(w, "t_s,vehicle,n_m,e_m,d_m");
                let _ = w.flush();
                Some(w)
            }
            Err(e) => {
                tracing::warn!(path = %path.display(), error = %e, "cannot write the truth CSV");
                None
            }
        },
    };
    let mut next_truth_s = 0.0;
    loop {
        let target_s = started.elapsed().as_secs_f64() * settings.speedup;
        let mut steps = 0;
        while world.time_s() + step <= target_s + 1e-12 && steps < MAX_CATCH_UP_STEPS {
            steps += 1;
            let events = world.step(step);
            let now = world.time_s();
            // Faults.
            if !jump_done
                && let Some((at, offset)) = faults.estimate_jump
                && now >= at
            {
                jump_done = true;
                for i in 0..world.vehicle_count() {
                    if let Some(v) = world.vehicle_mut(i) {
                        v.jump_estimate(&offset);
                    }
                }
                tracing::warn!(?offset, "fault: position estimate jump");
            }
            if !reboot_done
                && let Some((at, silence)) = faults.reboot
                && now >= at
            {
                reboot_done = true;
                for slot in &mut slots {
                    slot.silent_until_s = Some(now + silence);
                }
                for i in 0..world.vehicle_count() {
                    if let Some(v) = world.vehicle_mut(i) {
                        v.set_motors(false);
                    }
                }
                tracing::warn!(silence_s = silence, "fault: autopilot reboot");
            }
            let stuck_now = faults.uwb_stuck.is_some_and(|w| w.contains(now));
            if stuck_now != stuck_state {
                stuck_state = stuck_now;
                for slot in &mut slots {
                    if let Some((model, _, _)) = &mut slot.tag {
                        model.set_stuck(&world, stuck_now);
                    }
                }
                tracing::warn!(stuck = stuck_now, "fault: UWB ranges stuck");
            }
            let unplugged_now = faults.uwb_unplug.is_some_and(|w| w.contains(now));
            if unplugged_now != unplugged {
                unplugged = unplugged_now;
                for (i, slot) in slots.iter_mut().enumerate() {
                    if let Some((_, port, link)) = &mut slot.tag {
                        if unplugged {
                            // Dropping the port closes the pty and removes the symlink.
                            *port = None;
                            tracing::warn!(vehicle = i + 1, "fault: UWB tag unplugged");
                        } else {
                            match TagPort::open(link.as_deref()) {
                                Ok(new) => {
                                    tracing::warn!(
                                        vehicle = i + 1,
                                        device = new.device_path(),
                                        "fault: UWB tag plugged back in"
                                    );
                                    *port = Some(new);
                                }
                                Err(e) => tracing::error!("cannot re-create the tag's pty: {e}"),
                            }
                        }
                    }
                }
            }
            if faults.mavlink_garbage_hz > 0.0 && now >= next_garbage_s {
                next_garbage_s = now + 1.0 / faults.mavlink_garbage_hz;
                for slot in slots.iter_mut().filter(|s| s.silent_until_s.is_none()) {
                    let time_boot_ms = time_boot_ms(now, slot.booted_s);
                    let bytes = garbage::datagram(
                        garbage_sent,
                        &mut garbage_rng,
                        slot.autopilot.system_id(),
                        time_boot_ms,
                    );
                    slot.link.send_bytes(&bytes);
                }
                garbage_sent += 1;
            }
            let uwb_silent = faults.uwb_dropouts.iter().any(|w| w.contains(now));
            for (i, slot) in slots.iter_mut().enumerate() {
                let Some(vehicle) = world.vehicle_mut(i) else {
                    continue;
                };
                if let Some(until) = slot.silent_until_s {
                    if now >= until {
                        slot.silent_until_s = None;
                        slot.autopilot = Autopilot::boot(
                            settings.autopilot,
                            slot.autopilot.system_id(),
                            slot.params,
                            now,
                        );
                        vehicle.set_motors(false);
                        slot.booted_s = now;
                        tracing::info!(vehicle = i + 1, "autopilot booted");
                    } else {
                        continue;
                    }
                }
                for (k, event) in &events {
                    if *k == i {
                        slot.autopilot.on_event(*event, vehicle, now, &mut out);
                    }
                }
                slot.autopilot.tick(vehicle, now, &mut out);
                if slot.autopilot.take_reboot_request() {
                    slot.send_all(&mut out, loss, &mut loss_rng);
                    slot.silent_until_s = Some(now + 1.0);
                    tracing::info!(vehicle = i + 1, "reboot commanded");
                }
                slot.send_all(&mut out, loss, &mut loss_rng);
            }
            for slot in &mut slots {
                if let Some((model, port, _)) = &mut slot.tag
                    && let Some(bytes) = model.poll(&world, now, uwb_silent)
                    && let Some(port) = port
                {
                    port.write_frame(&bytes);
                }
            }
            if let Some(w) = &mut truth
                && now >= next_truth_s
            {
                next_truth_s += 0.1;
                for i in 0..world.vehicle_count() {
                    if let Some(v) = world.vehicle(i) {
                        let p = v.true_position_m();
                        let _ = writeln!(w, "{now:.3},{},{},{},{}", i + 1, p.x, p.y, p.z);
                    }
                }
                let _ = w.flush();
            }
            if settings.duration_s.is_some_and(|d| now >= d) {
                tracing::info!(time_s = now, "duration reached, stopping");
                return Ok(());
            }
        }
        // Wait for traffic or for the next step, whichever comes first.
        let next_wall_s = (world.time_s() + step) / settings.speedup;
        let wait = (next_wall_s - started.elapsed().as_secs_f64()).max(0.0);
        let mut first = match rx.recv_timeout(Duration::from_secs_f64(wait)) {
            Ok(event) => Some(event),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => return Err(RunError::ReadersGone),
        };
        while let Some(event) = first.take().or_else(|| rx.try_recv().ok()) {
            let now = world.time_s();
            match event {
                Inbound::Message {
                    vehicle,
                    header,
                    message,
                    from,
                } if crate::mesh::is_relayed(&message) => {
                    if let Some(slot) = slots.get_mut(vehicle) {
                        slot.link.observe_sender(from);
                    }
                    for (k, other) in slots.iter_mut().enumerate() {
                        if k == vehicle || (loss > 0.0 && loss_rng.bernoulli(loss)) {
                            continue;
                        }
                        other.link.send(header, &message);
                    }
                }
                Inbound::Message {
                    vehicle,
                    header,
                    message,
                    from,
                } => {
                    let (Some(slot), Some(v)) =
                        (slots.get_mut(vehicle), world.vehicle_mut(vehicle))
                    else {
                        continue;
                    };
                    if slot.silent_until_s.is_some() || (loss > 0.0 && loss_rng.bernoulli(loss)) {
                        continue;
                    }
                    slot.link.observe_sender(from);
                    tracing::trace!(vehicle, ?message, "received");
                    slot.autopilot.handle(&header, &message, v, now, &mut out);
                    slot.send_all(&mut out, loss, &mut loss_rng);
                }
                Inbound::TcpConnected {
                    vehicle,
                    stream,
                    peer,
                } => {
                    if let Some(slot) = slots.get_mut(vehicle) {
                        slot.link.adopt_tcp_client(stream, peer);
                    }
                }
                Inbound::TcpClosed { vehicle, peer } => {
                    if let Some(slot) = slots.get_mut(vehicle) {
                        slot.link.drop_tcp_client(peer);
                    }
                }
            }
        }
    }
}
