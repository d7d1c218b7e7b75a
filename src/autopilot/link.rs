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

use super::translate::{self, Translation, VehicleEvent};
use super::udp_peer;
use crate::service::records::{Record, Recorder};

/// MAV_COMP_ID_ONBOARD_COMPUTER.
pub const COMPANION_COMPONENT_ID: u8 = 191;

/// How long a pinned `udpin` link waits on a silent autopilot before it listens for its
/// heartbeat from any address again (longer than the SITL's and a typical reboot's gap would
/// cut a link that is only lossy).
const UDP_SILENCE_BEFORE_LISTENING: Duration = Duration::from_secs(5);

/// How to reach the autopilot.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkConfig {
    /// rust-mavlink / MAVSDK style: `udpin:0.0.0.0:14540`, `tcpout:127.0.0.1:5760`,
    /// `serial:/dev/ttyAMA0:921600` (checked at load by `mission::check_link_url`).
    pub url: String,
    /// Our MAVLink system id (the vehicle's, by convention).
    pub system_id: u8,
    /// The autopilot a `udpin` link connects to (see [`udp_peer`]).
    pub autopilot: udp_peer::Identity,
}

/// What the link tells the service.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkEvent {
    Connected,
    Disconnected {
        reason: String,
    },
    Vehicle {
        component_id: u8,
        event: VehicleEvent,
    },
}

/// Counters of the link, read by the service every period.
#[derive(Debug, Default)]
pub struct LinkCounters {
    pub received: AtomicU64,
    pub parse_errors: AtomicU64,
    pub send_dropped: AtomicU64,
    /// Messages of a kind the service reads with content it refuses (NaN, unknown stack).
    pub refused: AtomicU64,
    /// Datagrams a `udpin` link dropped before its autopilot's first heartbeat.
    pub before_autopilot: AtomicU64,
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

/// Counts, records and translates one received message; false when the service is gone.
async fn deliver(
    recorder: &Recorder,
    counters: &LinkCounters,
    events: &mpsc::Sender<LinkEvent>,
    header: MavHeader,
    message: &MavMessage,
) -> bool {
    LinkCounters::bump(&counters.received);
    record(recorder, header, message);
    match translate::classify(header.system_id, message) {
        Translation::Event(event) => events
            .send(LinkEvent::Vehicle {
                component_id: header.component_id,
                event,
            })
            .await
            .is_ok(),
        Translation::NotForUs => true,
        Translation::Refused(reason) => {
            LinkCounters::bump(&counters.refused);
            tracing::debug!(
                "refused MAVLink {} from system {}: {reason}",
                mavlink::Message::message_name(message),
                header.system_id
            );
            true
        }
    }
}

/// A connection to `config.url`; a `udpout` socket is connected to its destination, a `udpin`
/// one is connected to the autopilot's address at its
/// first heartbeat (see [`udp_peer`]) and the datagrams that carried it are returned, to be
/// delivered like any other.
async fn open(
    config: &LinkConfig,
    counters: &LinkCounters,
) -> std::io::Result<(mavlink::AsyncConnection<MavMessage>, Vec<Vec<u8>>)> {
    if let Some(destination) = config.url.strip_prefix("udpout:") {
        // A connected socket: the kernel drops datagrams from anyone but the autopilot.
        let autopilot = tokio::net::lookup_host(destination)
            .await?
            .next()
            .ok_or_else(|| std::io::Error::other(format!("{destination}: no address")))?;
        let any = if autopilot.is_ipv4() {
            "0.0.0.0:0"
        } else {
            "[::]:0"
        };
        let socket = std::net::UdpSocket::bind(any)?;
        socket.connect(autopilot)?;
        let udp = mavlink::UdpConfig::from_socket(socket, mavlink::UdpMode::Udpout)?;
        let connection = mavlink::AsyncConnectable::connect_async::<MavMessage>(&udp).await?;
        return Ok((connection, Vec::new()));
    }
    let Some(bind) = config.url.strip_prefix("udpin:") else {
        return Ok((
            mavlink::connect_async::<MavMessage>(&config.url).await?,
            Vec::new(),
        ));
    };
    let contact = udp_peer::wait_for_autopilot(bind, config.autopilot, || {
        LinkCounters::bump(&counters.before_autopilot)
    })
    .await?;
    tracing::info!(
        "autopilot heard from {}; the link answers that address only",
        contact.from
    );
    let udp = mavlink::UdpConfig::from_socket(contact.socket, mavlink::UdpMode::Udpout)?;
    let connection = mavlink::AsyncConnectable::connect_async::<MavMessage>(&udp).await?;
    Ok((connection, contact.datagrams))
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
        let connect = open(&config, &counters);
        tokio::pin!(connect);
        let connection = loop {
            tokio::select! {
                c = &mut connect => break c,
                // Nothing to send it on yet: a setpoint is stale by the time we connect.
                queued = outgoing.recv() => if queued.is_none() { return },
            }
        };
        let mut connection = match connection {
            Ok((c, first_datagrams)) => {
                for (h, message) in first_datagrams
                    .iter()
                    .flat_map(|d| udp_peer::messages_in(d))
                {
                    if !deliver(&recorder, &counters, &events, h, &message).await {
                        return;
                    }
                }
                c
            }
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
        // A pinned `udpin` link listens afresh when its autopilot falls silent: after a reboot
        // it may come back from another port.
        let pinned_udp = config.url.starts_with("udpin:");
        let mut last_heard = tokio::time::Instant::now();
        let mut heartbeat = tokio::time::interval(Duration::from_secs(1));
        heartbeat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let reason = loop {
            tokio::select! {
                // Cancel-safe: the async reader keeps partial frames buffered.
                received = connection.recv() => match received {
                    Ok((h, message)) => {
                        last_heard = tokio::time::Instant::now();
                        if !deliver(&recorder, &counters, &events, h, &message).await {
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
                () = tokio::time::sleep_until(last_heard + UDP_SILENCE_BEFORE_LISTENING),
                    if pinned_udp =>
                {
                    break format!(
                        "autopilot silent for {} s: listening for it again",
                        UDP_SILENCE_BEFORE_LISTENING.as_secs()
                    );
                }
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
