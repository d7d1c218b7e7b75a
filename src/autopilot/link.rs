//! The MAVLink link to the autopilot: one tokio task that owns the connection, receives and
//! translates messages, sends what the service queues, emits the companion's 1 Hz HEARTBEAT
//! (component 191) and reconnects with backoff when the transport fails. Every frame in and out
//! goes to the flight recorder (which never blocks), and every received frame, parse error and
//! dropped send is counted.
//!
//! With [`LinkConfig::signing`] set, MAVLink 2 signing is enforced ([`super::signing`]): every
//! frame out is signed, every frame in that is unsigned or badly signed (or a replay) is
//! dropped before translation and counted in [`LinkCounters::signature_rejected`]; the first
//! drop is logged at once, later ones at most every [`REJECT_LOG_EVERY`] as a summary. The
//! signing timestamp is written to its file every [`signing::PERSIST_EVERY`] and when the link
//! ends.
//!
//! With [`Receive::PerTick`] a UDP link reads only when the service asks ([`LinkHandle::drain`],
//! just before each step): its socket is kept out of the runtime's poller, so the process wakes
//! once per period however many messages arrive, instead of once per message. Other transports
//! (TCP, serial) and [`Receive::PerMessage`] read each frame as it arrives.
//!
//! The link lives as long as the service's sender: when the service drops
//! [`LinkHandle::outgoing`], the task sends what is still queued (the final zero setpoint) and
//! ends.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, SystemTime};

use mavlink::dialects::common::MavMessage;
use mavlink::{AsyncMavConnection, MAVLinkMessageRaw, MavHeader, MavlinkVersion};
use tokio::sync::mpsc;

use super::signing::{self, Rejection, Signer, SigningKey, TimestampFile};
use super::translate::{self, Translation, VehicleEvent};
use super::udp_peer;
use crate::flightlog::recorder::{Record, Recorder};

/// MAV_COMP_ID_ONBOARD_COMPUTER.
pub const COMPANION_COMPONENT_ID: u8 = crate::vocabulary::vehicle::RANGEDOCK_COMPONENT_ID;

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
    /// MAVLink 2 signing, enforced both ways; `None`: no signing.
    pub signing: Option<LinkSigning>,
    /// When received frames are read.
    pub receive: Receive,
}

/// When the link reads what has arrived.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Receive {
    /// As each frame arrives: events carry their arrival time, at one wake-up per message.
    #[default]
    PerMessage,
    /// UDP only: when the service asks, once per period. An event then carries the time it was
    /// drained, at most one period after it arrived; the newest position and range at each step
    /// are as fresh as with [`Receive::PerMessage`].
    PerTick,
}

/// Signing settings of the link (`[autopilot] signing_key_file`, `signing_timestamp_file`).
#[derive(Debug, Clone, PartialEq)]
pub struct LinkSigning {
    pub key: SigningKey,
    /// Where the signing timestamp is persisted.
    pub timestamp_file: std::path::PathBuf,
}

/// Our link id in the signature (the spec: the sender's channel; we have one link).
pub const SIGNING_LINK_ID: u8 = 0;

/// Rejected frames are summarised in the log at most this often (the first is logged at once).
pub const REJECT_LOG_EVERY: Duration = Duration::from_secs(10);

/// The link task has ended.
#[derive(Debug, thiserror::Error)]
#[error("the MAVLink link has ended")]
pub struct LinkEnded;

/// Setting up the link failed before any traffic.
#[derive(Debug, thiserror::Error)]
pub enum LinkSetupError {
    #[error("signing timestamp file {path}: {source}")]
    Timestamp {
        path: String,
        source: std::io::Error,
    },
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
    /// Everything received before the last [`LinkHandle::drain`] request has been delivered.
    Drained,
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
    /// Frames dropped by signing: unsigned, badly signed, replayed (only with signing on).
    pub signature_rejected: AtomicU64,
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
    drain_requests: Arc<tokio::sync::Notify>,
    per_tick: bool,
}

impl LinkHandle {
    /// Whether the link reads only when drained ([`Receive::PerTick`] on a UDP link).
    pub fn reads_per_tick(&self) -> bool {
        self.per_tick
    }

    /// Has the link read everything that has arrived, and hands every event queued until then
    /// to `each`, in order. `Err` when the link task has ended.
    pub async fn drain(&mut self, mut each: impl FnMut(LinkEvent)) -> Result<(), LinkEnded> {
        self.drain_requests.notify_one();
        loop {
            match self.events.recv().await {
                Some(LinkEvent::Drained) => return Ok(()),
                Some(event) => each(event),
                None => return Err(LinkEnded),
            }
        }
    }

    /// Queues `message` without waiting; a full queue drops it (counted): a dropped setpoint is
    /// replaced next period.
    pub fn send(&self, message: MavMessage) {
        if self.outgoing.try_send(message).is_err() {
            LinkCounters::bump(&self.counters.send_dropped);
        }
    }
}

/// Now as a MAVLink 2 signing timestamp, from the system clock (0 if it reads before 2015).
pub fn signing_now() -> u64 {
    signing::timestamp_from_unix(
        SystemTime::now()
            .duration_since(SystemTime::UNIX_EPOCH)
            .unwrap_or_default(),
    )
}

/// Signing while the link runs: the pure [`Signer`], where its timestamp is persisted, and the
/// rate limit of the rejection log.
struct SigningState {
    signer: Signer,
    file: TimestampFile,
    rejected: BTreeMap<Rejection, u64>,
    first_logged: bool,
    last_summary: Option<tokio::time::Instant>,
}

impl SigningState {
    /// Reads the persisted timestamp, starts past it, and writes the start value at once, so
    /// an unwritable file stops the service before it sends anything.
    fn start(config: &LinkSigning) -> Result<Self, LinkSetupError> {
        let file = TimestampFile::new(config.timestamp_file.clone());
        let fail = |source| LinkSetupError::Timestamp {
            path: config.timestamp_file.display().to_string(),
            source,
        };
        let persisted = file.load().map_err(fail)?;
        let initial = signing::initial_timestamp(signing_now(), persisted);
        file.store(initial).map_err(fail)?;
        tracing::info!(
            "MAVLink signing on (link id {SIGNING_LINK_ID}): unsigned and badly signed messages are dropped; timestamp {initial} (persisted {}), stored in {}",
            persisted.map_or_else(|| "none".to_owned(), |p| p.to_string()),
            file.path().display()
        );
        Ok(Self {
            signer: Signer::new(config.key.clone(), SIGNING_LINK_ID, initial),
            file,
            rejected: BTreeMap::new(),
            first_logged: false,
            last_summary: None,
        })
    }

    fn persist(&self) {
        if let Err(e) = self.file.store(self.signer.timestamp()) {
            tracing::warn!(
                "MAVLink signing: cannot store the timestamp in {}: {e}",
                self.file.path().display()
            );
        }
    }

    fn note_rejection(&mut self, why: Rejection, frame: &MAVLinkMessageRaw) {
        *self.rejected.entry(why).or_default() += 1;
        if !self.first_logged {
            self.first_logged = true;
            self.last_summary = Some(tokio::time::Instant::now());
            tracing::warn!(
                "MAVLink signing: dropped a {} message (id {}) from system {} component {}; every unsigned or badly signed message is dropped and counted (is the autopilot signing with the same key?)",
                why.describe(),
                frame.message_id(),
                frame.system_id(),
                frame.component_id()
            );
            self.rejected.clear();
        }
    }

    fn summarise(&mut self) {
        if self.rejected.is_empty()
            || self
                .last_summary
                .is_some_and(|t| t.elapsed() < REJECT_LOG_EVERY)
        {
            return;
        }
        let parts: Vec<String> = self
            .rejected
            .iter()
            .map(|(why, n)| format!("{n} {}", why.describe()))
            .collect();
        tracing::warn!(
            "MAVLink signing: dropped {} more messages: {}",
            self.rejected.values().sum::<u64>(),
            parts.join(", ")
        );
        self.rejected.clear();
        self.last_summary = Some(tokio::time::Instant::now());
    }
}

/// Starts the link task on `tracker`. Fails only when signing is on and its timestamp file
/// cannot be read or written.
pub fn spawn(
    config: LinkConfig,
    recorder: Recorder,
    tracker: &tokio_util::task::TaskTracker,
) -> Result<LinkHandle, LinkSetupError> {
    let signing = config
        .signing
        .as_ref()
        .map(SigningState::start)
        .transpose()?;
    let (event_tx, events) = mpsc::channel(1024);
    let (outgoing, out_rx) = mpsc::channel(256);
    let counters = Arc::new(LinkCounters::default());
    let drain_requests = Arc::new(tokio::sync::Notify::new());
    let per_tick = config.receive == Receive::PerTick && is_udp(&config.url);
    tracker.spawn(run(
        config,
        signing,
        recorder,
        Arc::clone(&counters),
        Channels {
            events: event_tx,
            outgoing: out_rx,
            drain_requests: Arc::clone(&drain_requests),
        },
    ));
    Ok(LinkHandle {
        events,
        outgoing,
        counters,
        drain_requests,
        per_tick,
    })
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

/// A received frame's message, or `None` when signing refuses it (counted, logged) or it does
/// not decode (counted).
fn accept(
    frame: &MAVLinkMessageRaw,
    signing: &mut Option<SigningState>,
    counters: &LinkCounters,
) -> Option<(MavHeader, MavMessage)> {
    if let Some(state) = signing.as_mut()
        && let Err(why) = state.signer.verify(frame, signing_now())
    {
        LinkCounters::bump(&counters.signature_rejected);
        state.note_rejection(why, frame);
        return None;
    }
    match signing::decode(frame) {
        Ok(message) => Some(message),
        Err(_) => {
            // Malformed content is skipped and counted, never fatal.
            LinkCounters::bump(&counters.parse_errors);
            None
        }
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

fn is_udp(url: &str) -> bool {
    url.starts_with("udpin:") || url.starts_with("udpout:")
}

/// The service's side of the task's channels.
struct Channels {
    events: mpsc::Sender<LinkEvent>,
    outgoing: mpsc::Receiver<MavMessage>,
    drain_requests: Arc<tokio::sync::Notify>,
}

impl Channels {
    /// Answers a drain request; false when the service is gone.
    async fn drained(&self) -> bool {
        self.events.send(LinkEvent::Drained).await.is_ok()
    }
}

/// An open connection.
enum Transport {
    /// rust-mavlink's: frames are read as they arrive (boxed: one per connection).
    Async(Box<mavlink::AsyncConnection<MavMessage>>),
    /// A connected, non-blocking UDP socket outside the runtime's poller: read on drain
    /// requests only ([`Receive::PerTick`]).
    PerTick(std::net::UdpSocket),
}

/// The next frame of an [`Transport::Async`] connection; never, for one read per tick.
async fn next_frame(
    transport: &Transport,
) -> Result<MAVLinkMessageRaw, mavlink::error::MessageReadError> {
    match transport {
        Transport::Async(connection) => connection.recv_raw().await,
        Transport::PerTick(_) => std::future::pending().await,
    }
}

/// Every datagram queued on a [`Transport::PerTick`] socket, delivered in order. `Err` with the
/// reason when the socket fails, `Ok(false)` when the service is gone.
async fn read_queued(
    socket: &std::net::UdpSocket,
    buffer: &mut [u8],
    signing: &mut Option<SigningState>,
    recorder: &Recorder,
    counters: &LinkCounters,
    events: &mpsc::Sender<LinkEvent>,
) -> Result<bool, String> {
    let mut heard = false;
    loop {
        let length = match socket.recv(buffer) {
            Ok(length) => length,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(heard),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(format!("receive: {e}")),
        };
        for frame in udp_peer::frames_in(&buffer[..length]) {
            let Some((h, message)) = accept(&frame, signing, counters) else {
                continue;
            };
            heard = true;
            if !deliver(recorder, counters, events, h, &message).await {
                return Ok(false);
            }
        }
    }
}

/// A connection to `config.url`; a `udpout` socket is connected to its destination, a `udpin`
/// one to the autopilot's address at its first (with signing: signed) heartbeat (see
/// [`udp_peer`]), and the messages that came with it are returned, to be delivered.
async fn open(
    config: &LinkConfig,
    signing: &mut Option<SigningState>,
    counters: &LinkCounters,
) -> std::io::Result<(Transport, Vec<(MavHeader, MavMessage)>)> {
    let per_tick = config.receive == Receive::PerTick;
    let connected = |socket: std::net::UdpSocket| async move {
        if per_tick {
            socket.set_nonblocking(true)?;
            return Ok(Transport::PerTick(socket));
        }
        let udp = mavlink::UdpConfig::from_socket(socket, mavlink::UdpMode::Udpout)?;
        let connection = mavlink::AsyncConnectable::connect_async::<MavMessage>(&udp).await?;
        std::io::Result::Ok(Transport::Async(Box::new(connection)))
    };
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
        return Ok((connected(socket).await?, Vec::new()));
    }
    let Some(bind) = config.url.strip_prefix("udpin:") else {
        return Ok((
            Transport::Async(Box::new(
                mavlink::connect_async::<MavMessage>(&config.url).await?,
            )),
            Vec::new(),
        ));
    };
    let contact = udp_peer::wait_for_autopilot(
        bind,
        config.autopilot,
        |frame| accept(frame, signing, counters),
        || LinkCounters::bump(&counters.before_autopilot),
    )
    .await?;
    tracing::info!(
        "autopilot heard from {}; the link answers that address only",
        contact.from
    );
    Ok((connected(contact.socket).await?, contact.messages))
}

/// Waits `delay` (answering drain requests: there is nothing to read), or returns false when
/// the service has dropped its sender (then the link ends; anything queued meanwhile has
/// nowhere to go).
async fn pause(delay: Duration, channels: &mut Channels) -> bool {
    let sleep = tokio::time::sleep(delay);
    tokio::pin!(sleep);
    loop {
        tokio::select! {
            _ = &mut sleep => return true,
            queued = channels.outgoing.recv() => if queued.is_none() { return false },
            () = channels.drain_requests.notified() => if !channels.drained().await { return false },
        }
    }
}

/// Sends one message: signed (with our own sequence numbers) when signing is on.
async fn send_one(
    transport: &Transport,
    signing: &mut Option<SigningState>,
    header: &mut MavHeader,
    message: &MavMessage,
) -> Result<(), String> {
    let socket = match (transport, signing.as_mut()) {
        // rust-mavlink numbers and frames unsigned messages itself.
        (Transport::Async(connection), None) => {
            return connection
                .send(header, message)
                .await
                .map(drop)
                .map_err(|e| format!("send: {e}"));
        }
        (Transport::Async(connection), Some(state)) => {
            let frame = state.signer.encode(*header, message, signing_now());
            header.sequence = header.sequence.wrapping_add(1);
            return connection
                .send_raw(&MAVLinkMessageRaw::V2(frame))
                .await
                .map(drop)
                .map_err(|e| format!("send: {e}"));
        }
        (Transport::PerTick(socket), _) => socket,
    };
    let (signed, mut unsigned);
    let bytes: &[u8] = match signing.as_mut() {
        Some(state) => {
            signed = state.signer.encode(*header, message, signing_now());
            signed.raw_bytes()
        }
        None => {
            unsigned = Vec::with_capacity(280);
            mavlink::write_versioned_msg(&mut unsigned, MavlinkVersion::V2, *header, message)
                .map_err(|e| format!("encode: {e}"))?;
            &unsigned
        }
    };
    header.sequence = header.sequence.wrapping_add(1);
    // A full socket buffer drops the datagram (a setpoint is replaced next period); other
    // errors end the connection.
    match socket.send(bytes) {
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(()),
        Err(e) => Err(format!("send: {e}")),
    }
}

async fn run(
    config: LinkConfig,
    mut signing: Option<SigningState>,
    recorder: Recorder,
    counters: Arc<LinkCounters>,
    channels: Channels,
) {
    run_connected(&config, &mut signing, &recorder, &counters, channels).await;
    // Ended (the service is done): the last timestamp goes to its file.
    if let Some(state) = &signing {
        state.persist();
    }
}

async fn run_connected(
    config: &LinkConfig,
    signing: &mut Option<SigningState>,
    recorder: &Recorder,
    counters: &LinkCounters,
    mut channels: Channels,
) {
    let mut wire = Wire {
        header: MavHeader {
            system_id: u32::from(config.system_id),
            component_id: COMPANION_COMPONENT_ID,
            sequence: 0,
        },
        // MAVLink frames are at most 280 bytes; a datagram may carry several.
        buffer: vec![0u8; 65_536],
    };
    let mut backoff = Duration::from_millis(200);
    loop {
        let link = Link {
            config,
            recorder,
            counters,
        };
        let Some(transport) = connect(&link, signing, &mut channels, &mut backoff).await else {
            return;
        };
        let Some(reason) = serve(&link, &transport, signing, &mut channels, &mut wire).await else {
            return;
        };
        let _ = channels
            .events
            .send(LinkEvent::Disconnected { reason })
            .await;
        if !pause(backoff, &mut channels).await {
            return;
        }
    }
}

/// What a connection of the link reads and writes with: the link's settings, where it records
/// and what it counts.
#[derive(Clone, Copy)]
struct Link<'a> {
    config: &'a LinkConfig,
    recorder: &'a Recorder,
    counters: &'a LinkCounters,
}

/// Outgoing frames' header (its sequence runs across reconnections) and the datagram buffer.
struct Wire {
    header: MavHeader,
    buffer: Vec<u8>,
}

/// Opens the link, retrying with a doubling backoff (at most 5 s) after each failure that is
/// reported as a disconnection; delivers what arrived while opening and reports `Connected`.
/// `None` when the service finished meanwhile.
async fn connect(
    link: &Link<'_>,
    signing: &mut Option<SigningState>,
    channels: &mut Channels,
    backoff: &mut Duration,
) -> Option<Transport> {
    let (config, recorder, counters) = (link.config, link.recorder, link.counters);
    loop {
        let connection = {
            let connect = open(config, signing, counters);
            tokio::pin!(connect);
            loop {
                tokio::select! {
                    c = &mut connect => break c,
                    // Nothing to send it on yet: a setpoint is stale by the time we connect.
                    queued = channels.outgoing.recv() => { queued?; }
                    () = channels.drain_requests.notified() => if !channels.drained().await { return None },
                }
            }
        };
        let events = &channels.events;
        let mut transport = match connection {
            Ok((transport, first_messages)) => {
                for (h, message) in first_messages {
                    if !deliver(recorder, counters, events, h, &message).await {
                        return None;
                    }
                }
                transport
            }
            Err(e) => {
                let _ = events
                    .send(LinkEvent::Disconnected {
                        reason: format!("connect {}: {e}", config.url),
                    })
                    .await;
                if !pause(*backoff, channels).await {
                    return None;
                }
                *backoff = (*backoff * 2).min(Duration::from_secs(5));
                continue;
            }
        };
        if let Transport::Async(connection) = &mut transport {
            // pymavlink and older autopilots talk MAVLink 1 until they hear MAVLink 2 (a
            // per-tick socket takes both and sends MAVLink 2).
            connection.set_allow_recv_any_version(true);
            connection.set_protocol_version(MavlinkVersion::V2);
        }
        *backoff = Duration::from_millis(200);
        let _ = events.send(LinkEvent::Connected).await;
        return Some(transport);
    }
}

/// Runs one connection until it fails (`Some(reason)`) or the service is done (`None`):
/// received frames delivered, queued messages sent, the 1 Hz heartbeat, signing's timestamp
/// persisted.
async fn serve(
    link: &Link<'_>,
    transport: &Transport,
    signing: &mut Option<SigningState>,
    channels: &mut Channels,
    wire: &mut Wire,
) -> Option<String> {
    let (config, recorder, counters) = (link.config, link.recorder, link.counters);
    let Wire { header, buffer } = wire;
    let events = &channels.events;
    // A pinned `udpin` link listens afresh when its autopilot falls silent: after a reboot
    // it may come back from another port.
    let pinned_udp = config.url.starts_with("udpin:");
    let mut last_heard = tokio::time::Instant::now();
    let mut heartbeat = tokio::time::interval(Duration::from_secs(1));
    heartbeat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut persist = tokio::time::interval(signing::PERSIST_EVERY);
    persist.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let reason = loop {
        tokio::select! {
            // Cancel-safe: the async reader keeps partial frames buffered.
            received = next_frame(transport) => match received {
                Ok(frame) => {
                    let Some((h, message)) = accept(&frame, signing, counters) else {
                        continue;
                    };
                    last_heard = tokio::time::Instant::now();
                    if !deliver(recorder, counters, events, h, &message).await {
                        return None;
                    }
                }
                Err(mavlink::error::MessageReadError::Io(e)) => match e.kind() {
                    std::io::ErrorKind::WouldBlock
                    | std::io::ErrorKind::TimedOut
                    | std::io::ErrorKind::Interrupted => {}
                    _ => break format!("receive: {e}"),
                },
                Err(_) => LinkCounters::bump(&counters.parse_errors),
            },
            () = channels.drain_requests.notified() => {
                if let Transport::PerTick(socket) = transport {
                    match read_queued(socket, buffer, signing, recorder, counters, events).await {
                        Ok(true) => last_heard = tokio::time::Instant::now(),
                        Ok(false) => {}
                        Err(reason) => break reason,
                    }
                }
                if !channels.drained().await {
                    return None;
                }
            },
            queued = channels.outgoing.recv() => match queued {
                Some(message) => {
                    record(recorder, *header, &message);
                    if let Err(e) = send_one(transport, signing, header, &message).await {
                        break e;
                    }
                }
                // The service is done and everything it queued has been sent.
                None => return None,
            },
            // Silence is checked at our 1 Hz heartbeat, not with a timer of its own: a timer
            // armed afresh on every pass of this loop costs the runtime a wake-up each time.
            _ = heartbeat.tick() => {
                if pinned_udp && last_heard.elapsed() >= UDP_SILENCE_BEFORE_LISTENING {
                    break format!(
                        "autopilot silent for {} s: listening for it again",
                        UDP_SILENCE_BEFORE_LISTENING.as_secs()
                    );
                }
                let message = translate::companion_heartbeat();
                record(recorder, *header, &message);
                if let Err(e) = send_one(transport, signing, header, &message).await {
                    break e;
                }
            }
            _ = persist.tick(), if signing.is_some() => {
                if let Some(state) = signing.as_mut() {
                    state.persist();
                    state.summarise();
                }
            }
        }
    };
    Some(reason)
}
