//! The MAVLink link to the autopilot: one tokio task that owns the connection, receives and
//! translates messages, sends what the service queues, emits the companion's 1 Hz HEARTBEAT
//! (component 191) and reconnects with backoff when the transport fails. Every frame in and out
//! can be recorded to a telemetry log.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use mavlink::dialects::common::MavMessage;
use mavlink::{AsyncMavConnection, MavHeader, MavlinkVersion};
use tokio::sync::{mpsc, watch};

use super::translate::{self, VehicleEvent};
use crate::flightlog::TelemetryLog;

/// MAV_COMP_ID_ONBOARD_COMPUTER.
pub const COMPANION_COMPONENT_ID: u8 = 191;

/// How to reach the autopilot.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkConfig {
    /// rust-mavlink / MAVSDK style: `udpin:0.0.0.0:14540`, `tcpout:127.0.0.1:5760`,
    /// `serial:/dev/ttyAMA0:921600`.
    pub url: String,
    /// Our MAVLink system id (the vehicle's, by convention).
    pub system_id: u8,
}

/// What the link tells the service.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkEvent {
    Connected,
    Disconnected { reason: String },
    Vehicle(VehicleEvent),
}

/// The service's side of the link.
pub struct LinkHandle {
    pub events: mpsc::Receiver<LinkEvent>,
    pub outgoing: mpsc::Sender<MavMessage>,
    pub task: tokio::task::JoinHandle<()>,
}

/// Starts the link task. It runs until `shutdown` turns true (after sending what is queued).
pub fn spawn(
    config: LinkConfig,
    tlog: Option<Arc<Mutex<TelemetryLog>>>,
    shutdown: watch::Receiver<bool>,
) -> LinkHandle {
    let (event_tx, events) = mpsc::channel(1024);
    let (outgoing, out_rx) = mpsc::channel(256);
    let task = tokio::spawn(run(config, tlog, shutdown, event_tx, out_rx));
    LinkHandle {
        events,
        outgoing,
        task,
    }
}

fn record(tlog: &Option<Arc<Mutex<TelemetryLog>>>, header: MavHeader, message: &MavMessage) {
    if let Some(log) = tlog
        && let Ok(mut log) = log.lock()
    {
        log.record(header, message);
    }
}

async fn run(
    config: LinkConfig,
    tlog: Option<Arc<Mutex<TelemetryLog>>>,
    mut shutdown: watch::Receiver<bool>,
    events: mpsc::Sender<LinkEvent>,
    mut outgoing: mpsc::Receiver<MavMessage>,
) {
    let header = MavHeader {
        system_id: u32::from(config.system_id),
        component_id: COMPANION_COMPONENT_ID,
        sequence: 0,
    };
    let mut backoff = Duration::from_millis(200);
    loop {
        if *shutdown.borrow() {
            return;
        }
        let connection = tokio::select! {
            c = mavlink::connect_async::<MavMessage>(&config.url) => c,
            _ = shutdown.changed() => return,
        };
        let mut connection = match connection {
            Ok(c) => c,
            Err(e) => {
                let _ = events
                    .send(LinkEvent::Disconnected {
                        reason: format!("connect {}: {e}", config.url),
                    })
                    .await;
                tokio::select! {
                    _ = tokio::time::sleep(backoff) => {}
                    _ = shutdown.changed() => return,
                }
                backoff = (backoff * 2).min(Duration::from_secs(5));
                continue;
            }
        };
        // pymavlink and older autopilots talk MAVLink 1 until they hear MAVLink 2.
        connection.set_allow_recv_any_version(true);
        connection.set_protocol_version(MavlinkVersion::V2);
        backoff = Duration::from_millis(200);
        let _ = events.send(LinkEvent::Connected).await;
        let mut heartbeat = tokio::time::interval(Duration::from_secs(1));
        heartbeat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let reason = loop {
            tokio::select! {
                // Cancel-safe: the async reader keeps partial frames buffered.
                received = connection.recv() => match received {
                    Ok((h, message)) => {
                        record(&tlog, h, &message);
                        if let Some(event) = translate::translate(h.system_id, h.component_id, &message)
                            && events.send(LinkEvent::Vehicle(event)).await.is_err()
                        {
                            return;
                        }
                    }
                    Err(mavlink::error::MessageReadError::Io(e)) => match e.kind() {
                        std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::Interrupted => {}
                        _ => break format!("receive: {e}"),
                    },
                    // Malformed content is skipped, never fatal.
                    Err(_) => {}
                },
                queued = outgoing.recv() => match queued {
                    Some(message) => {
                        record(&tlog, header, &message);
                        if let Err(e) = connection.send(&header, &message).await {
                            break format!("send: {e}");
                        }
                    }
                    None => return,
                },
                _ = heartbeat.tick() => {
                    let message = translate::companion_heartbeat();
                    record(&tlog, header, &message);
                    if let Err(e) = connection.send(&header, &message).await {
                        break format!("send: {e}");
                    }
                }
                _ = shutdown.changed() => {
                    // Flush what the service queued last (its final zero setpoint).
                    while let Ok(message) = outgoing.try_recv() {
                        record(&tlog, header, &message);
                        let _ = connection.send(&header, &message).await;
                    }
                    return;
                }
            }
        };
        let _ = events.send(LinkEvent::Disconnected { reason }).await;
        tokio::select! {
            _ = tokio::time::sleep(backoff) => {}
            _ = shutdown.changed() => return,
        }
    }
}
