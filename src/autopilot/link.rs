//! The MAVLink link to the autopilot: one tokio task that owns the connection, receives and
//! translates messages, sends what the service queues, emits the companion's 1 Hz HEARTBEAT
//! (component 191) and reconnects with backoff when the transport fails. Every frame in and out
//! goes to the flight recorder (which never blocks), and every received frame, parse error and
//! dropped send is counted.
//!
//! The link lives as long as the service's sender: when the service drops
//! [`LinkHandle::outgoing`], the task sends what is still queued (the final zero setpoint) and
//! ends.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, SystemTime};

use mavlink::dialects::common::MavMessage;
use mavlink::{AsyncMavConnection, MavHeader, MavlinkVersion};
use tokio::sync::mpsc;

use super::translate::{self, VehicleEvent};
use crate::service::records::{Record, Recorder};

/// MAV_COMP_ID_ONBOARD_COMPUTER.
pub const COMPANION_COMPONENT_ID: u8 = 191;

/// How to reach the autopilot.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkConfig {
    /// rust-mavlink / MAVSDK style: `udpin:0.0.0.0:14540`, `tcpout:127.0.0.1:5760`,
    /// `serial:/dev/ttyAMA0:921600` (checked at load by `mission::check_link_url`).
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

/// Counters of the link, read by the service every period.
#[derive(Debug, Default)]
pub struct LinkCounters {
    pub received: AtomicU64,
    pub parse_errors: AtomicU64,
    pub send_dropped: AtomicU64,
}

impl LinkCounters {
    fn bump(counter: &AtomicU64) {
        counter.fetch_add(1, Ordering::Relaxed);
    }
}

/// The service's side of the link.
pub struct LinkHandle {
    pub events: mpsc::Receiver<LinkEvent>,
    pub outgoing: mpsc::Sender<MavMessage>,
    pub counters: Arc<LinkCounters>,
}

impl LinkHandle {
    /// Queues `message` without waiting; a full queue drops it (counted): a dropped setpoint is
    /// replaced next period.
    pub fn send(&self, message: MavMessage) {
        if self.outgoing.try_send(message).is_err() {
            LinkCounters::bump(&self.counters.send_dropped);
        }
    }
}

/// Starts the link task on `tracker`.
pub fn spawn(
    config: LinkConfig,
    recorder: Recorder,
    tracker: &tokio_util::task::TaskTracker,
) -> LinkHandle {
    let (event_tx, events) = mpsc::channel(1024);
    let (outgoing, out_rx) = mpsc::channel(256);
    let counters = Arc::new(LinkCounters::default());
    tracker.spawn(run(
        config,
        recorder,
        Arc::clone(&counters),
        event_tx,
        out_rx,
    ));
    LinkHandle {
        events,
        outgoing,
        counters,
    }
}

fn record(recorder: &Recorder, header: MavHeader, message: &MavMessage) {
    if recorder.is_enabled() {
        recorder.record(Record::Frame {
            at: SystemTime::now(),
            header,
            message: Box::new(message.clone()),
        });
    }
}

/// Waits `delay`, or returns false when the service has dropped its sender (then the link ends;
/// anything queued meanwhile has nowhere to go).
async fn pause(delay: Duration, outgoing: &mut mpsc::Receiver<MavMessage>) -> bool {
    let sleep = tokio::time::sleep(delay);
    tokio::pin!(sleep);
    loop {
        tokio::select! {
            _ = &mut sleep => return true,
            queued = outgoing.recv() => if queued.is_none() { return false },
        }
    }
}

async fn run(
    config: LinkConfig,
    recorder: Recorder,
    counters: Arc<LinkCounters>,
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
        let connect = mavlink::connect_async::<MavMessage>(&config.url);
        tokio::pin!(connect);
        let connection = loop {
            tokio::select! {
                c = &mut connect => break c,
                // Nothing to send it on yet: a setpoint is stale by the time we connect.
                queued = outgoing.recv() => if queued.is_none() { return },
            }
        };
        let mut connection = match connection {
            Ok(c) => c,
            Err(e) => {
                let _ = events
                    .send(LinkEvent::Disconnected {
                        reason: format!("connect {}: {e}", config.url),
                    })
                    .await;
                if !pause(backoff, &mut outgoing).await {
                    return;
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
                        LinkCounters::bump(&counters.received);
                        record(&recorder, h, &message);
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
                    // Malformed content is skipped and counted, never fatal.
                    Err(_) => LinkCounters::bump(&counters.parse_errors),
                },
                queued = outgoing.recv() => match queued {
                    Some(message) => {
                        record(&recorder, header, &message);
                        if let Err(e) = connection.send(&header, &message).await {
                            break format!("send: {e}");
                        }
                    }
                    // The service is done and everything it queued has been sent.
                    None => return,
                },
                _ = heartbeat.tick() => {
                    let message = translate::companion_heartbeat();
                    record(&recorder, header, &message);
                    if let Err(e) = connection.send(&header, &message).await {
                        break format!("send: {e}");
                    }
                }
            }
        };
        let _ = events.send(LinkEvent::Disconnected { reason }).await;
        if !pause(backoff, &mut outgoing).await {
            return;
        }
    }
}
