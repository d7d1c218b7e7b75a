//! MAVLink transports of the simulated autopilots, one link per vehicle:
//! - UDP like PX4 SITL's onboard link: bind a local port, send everything to a fixed remote
//!   (14540 + i), and latch onto the first other peer that talks to us (PX4's behaviour,
//!   `mavlink.md` §1.6), so `udpout:` clients work too.
//! - TCP server like ArduPilot SITL's MAVLink ports (5760 + 10·i): every connected client gets
//!   the full stream, as a ground station and a companion on a flight controller's separate
//!   MAVLink ports (SERIAL0–2 on 5760/5762/5763) both do; one listener stands for those ports.
//!
//! Reader threads parse frames (MAVLink 1 or 2; unknown ids, bad CRCs and undecodable payloads
//! are skipped, never fatal) and hand them to the simulation loop over a channel; sending
//! happens on the simulation thread. Outgoing frames are MAVLink 2.
//!
//! With a signing key (`--signing-key-file`) the links enforce MAVLink 2 signing like an
//! autopilot with signing on (<https://mavlink.io/en/guide/message_signing.html>): every frame
//! out is signed, and a reader thread drops every frame in that is unsigned, badly signed or
//! replayed, except what the personality accepts unsigned ([`Signing::accepts_unsigned`]),
//! and says so once in the log.
//!
//! Optionally the reader threads stamp every setpoint they parse into a [`SetpointLog`], so a
//! benchmark sees the rate and jitter of setpoints as they arrive.

use std::io::Write;
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::path::{Path, PathBuf};
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, SystemTime};

use mavlink::dialects::common::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::{MAVLinkMessageRaw, MavHeader, MavlinkReader, MavlinkVersion};
use rangedock::autopilot::link::signing_now;
use rangedock::autopilot::signing::{self, Signer, SigningKey};

/// Signing shared by every link and reader thread of the simulator.
#[derive(Debug)]
pub struct Signing {
    signer: Mutex<Signer>,
    /// ArduPilot: RADIO_STATUS is accepted unsigned (the accept list of ArduPilot's
    /// `GCS_Signing.cpp`: telemetry radios inject it and cannot sign). PX4 documents
    /// "exceptions for safety-critical messages" (docs.px4.io, mavlink/message_signing)
    /// without a list we model: none.
    accept_radio_status: bool,
    rejected: std::sync::atomic::AtomicU64,
}

/// MAVLink message id of RADIO_STATUS.
const RADIO_STATUS_ID: u32 = 109;

impl Signing {
    /// `ardupilot`: accept RADIO_STATUS unsigned, as ArduPilot does.
    pub fn new(key: SigningKey, ardupilot: bool) -> Arc<Self> {
        let now = signing_now();
        Arc::new(Self {
            // Link id 0: the one link of each vehicle (a simulator needs no persisted
            // timestamp: it starts from the wall clock).
            signer: Mutex::new(Signer::new(key, 0, now)),
            accept_radio_status: ardupilot,
            rejected: std::sync::atomic::AtomicU64::new(0),
        })
    }

    /// Whether this message may come in unsigned.
    pub fn accepts_unsigned(&self, message_id: u32) -> bool {
        self.accept_radio_status && message_id == RADIO_STATUS_ID
    }

    /// Frames dropped so far.
    pub fn rejected(&self) -> u64 {
        self.rejected.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Whether `frame` may be handled; a drop is counted, the first one logged.
    fn admit(&self, frame: &MAVLinkMessageRaw) -> bool {
        let verdict = match self.signer.lock() {
            Ok(mut signer) => signer.verify(frame, signing_now()),
            Err(_) => return false,
        };
        match verdict {
            Ok(()) => true,
            Err(signing::Rejection::Unsigned) if self.accepts_unsigned(frame.message_id()) => true,
            Err(why) => {
                let before = self
                    .rejected
                    .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if before == 0 {
                    tracing::warn!(
                        "MAVLink signing: ignoring a {} message (id {}) from system {} component {}; unsigned and badly signed input is ignored",
                        why.describe(),
                        frame.message_id(),
                        frame.system_id(),
                        frame.component_id()
                    );
                }
                false
            }
        }
    }

    fn encode(&self, header: MavHeader, message: &MavMessage) -> Option<Vec<u8>> {
        // A poisoned signer (a reader thread panicked in it) cannot sign: nothing goes out, as
        // on a dead link; the panic itself is what the log shows.
        let mut signer = self.signer.lock().ok()?;
        let frame = signer.encode(header, message, signing_now());
        Some(frame.raw_bytes().to_vec())
    }
}

/// Decodes one raw frame the signing policy admits (`None`: dropped or undecodable).
fn admit_and_decode(
    frame: &MAVLinkMessageRaw,
    signing: Option<&Signing>,
) -> Option<(MavHeader, MavMessage)> {
    if let Some(signing) = signing
        && !signing.admit(frame)
    {
        return None;
    }
    match signing::decode(frame) {
        Ok(decoded) => Some(decoded),
        Err(e) => {
            tracing::debug!("skipping undecodable MAVLink payload: {e:?}");
            None
        }
    }
}

/// Something a reader thread observed.
#[derive(Debug)]
pub enum Inbound {
    /// A decoded message for vehicle `vehicle`.
    Message {
        vehicle: usize,
        /// It came on the vehicle's ground-station link.
        gcs: bool,
        header: MavHeader,
        message: Box<MavMessage>,
        from: SocketAddr,
    },
    /// A TCP client connected to vehicle `vehicle`'s server.
    TcpConnected {
        vehicle: usize,
        stream: TcpStream,
        peer: SocketAddr,
    },
    /// The TCP client from `peer` went away.
    TcpClosed { vehicle: usize, peer: SocketAddr },
}

/// Errors setting up a link.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("cannot bind {addr}: {source}")]
    Bind {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("socket setup failed: {0}")]
    Socket(#[from] std::io::Error),
}

/// How a vehicle's link is carried.
#[derive(Debug)]
enum Transport {
    Udp {
        socket: UdpSocket,
        remote: SocketAddr,
        latched: bool,
    },
    /// Every connected client gets every frame, as a flight controller's several MAVLink
    /// ports (ArduPilot SITL: SERIAL0–2 on TCP 5760/5762/5763) each carry the full stream to a
    /// ground station and a companion at once.
    Tcp {
        clients: Vec<(SocketAddr, TcpStream)>,
    },
}

/// One vehicle's MAVLink link (sending side; receiving is done by its reader thread).
#[derive(Debug)]
pub struct Link {
    vehicle: usize,
    transport: Transport,
    local: SocketAddr,
    signing: Option<Arc<Signing>>,
}

/// Arrival times of setpoints: one line `unix_time_s,vehicle` each, flushed per line (the
/// simulator may be killed at any moment). Shared by every reader thread.
#[derive(Debug, Clone)]
pub struct SetpointLog {
    out: Arc<Mutex<SetpointFile>>,
}

/// The setpoint log's file, and whether a write to it failed already (said once in the log).
#[derive(Debug)]
struct SetpointFile {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
    failed: bool,
}

impl SetpointLog {
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let file = std::fs::File::create(path)?;
        Ok(Self {
            out: Arc::new(Mutex::new(SetpointFile {
                path: path.to_path_buf(),
                out: std::io::BufWriter::new(file),
                failed: false,
            })),
        })
    }

    /// Notes `message` if it is a setpoint (position/velocity or attitude target).
    fn note(&self, vehicle: usize, message: &MavMessage) {
        if !matches!(
            message,
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)
                | MavMessage::SET_POSITION_TARGET_GLOBAL_INT(_)
                | MavMessage::SET_ATTITUDE_TARGET(_)
        ) {
            return;
        }
        let at = SystemTime::now()
            .duration_since(SystemTime::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        if let Ok(mut log) = self.out.lock() {
            let written = writeln!(log.out, "{at:.6},{}", vehicle + 1);
            let flushed = log.out.flush();
            if let Err(e) = written.and(flushed)
                && !std::mem::replace(&mut log.failed, true)
            {
                tracing::warn!(
                    path = %log.path.display(),
                    error = %e,
                    "cannot write the setpoint log; lines are missing"
                );
            }
        }
    }
}

fn note_setpoint(log: Option<&SetpointLog>, vehicle: usize, message: &MavMessage) {
    if let Some(log) = log {
        log.note(vehicle, message);
    }
}

fn parse_datagram(
    datagram: &[u8],
    signing: Option<&Signing>,
    mut deliver: impl FnMut(MavHeader, MavMessage),
) {
    let mut reader = MavlinkReader::new(datagram);
    loop {
        match reader.read_any_raw_message::<MavMessage>() {
            Ok(frame) => {
                if let Some((header, message)) = admit_and_decode(&frame, signing) {
                    deliver(header, message);
                }
            }
            Err(MessageReadError::Parse(e)) => {
                tracing::debug!("skipping undecodable MAVLink payload: {e:?}");
            }
            Err(_) => break,
        }
    }
}

/// What the reader threads of vehicle `vehicle`'s link hand their frames to (the simulation
/// loop, the setpoint log) and check them against (the signing policy).
#[derive(Debug, Clone)]
pub struct Reader {
    vehicle: usize,
    /// Whether it reads the vehicle's ground-station link (else its onboard link).
    gcs: bool,
    inbound: Sender<Inbound>,
    setpoints: Option<SetpointLog>,
    signing: Option<Arc<Signing>>,
}

impl Reader {
    pub fn new(
        vehicle: usize,
        inbound: Sender<Inbound>,
        setpoints: Option<SetpointLog>,
        signing: Option<Arc<Signing>>,
    ) -> Self {
        Self {
            vehicle,
            gcs: false,
            inbound,
            setpoints,
            signing,
        }
    }

    /// The same reader for the vehicle's ground-station link.
    pub fn for_gcs(mut self) -> Self {
        self.gcs = true;
        self
    }

    /// Hands one decoded message from `from` to the simulation loop; `false` once the loop is
    /// gone.
    fn deliver(&self, header: MavHeader, message: MavMessage, from: SocketAddr) -> bool {
        note_setpoint(self.setpoints.as_ref(), self.vehicle, &message);
        let event = Inbound::Message {
            vehicle: self.vehicle,
            gcs: self.gcs,
            header,
            message: Box::new(message),
            from,
        };
        self.inbound.send(event).is_ok()
    }

    /// Reads datagrams from `socket` until the simulation loop is gone.
    fn read_udp(&self, socket: &UdpSocket) {
        let mut buf = vec![0u8; 65_536];
        loop {
            match socket.recv_from(&mut buf) {
                Ok((n, from)) => {
                    let mut closed = false;
                    parse_datagram(&buf[..n], self.signing.as_deref(), |header, message| {
                        closed |= !self.deliver(header, message, from);
                    });
                    if closed {
                        return;
                    }
                }
                Err(e) => {
                    // ICMP errors from a missing peer surface here; keep listening.
                    tracing::trace!("UDP receive error: {e}");
                    thread::sleep(Duration::from_millis(5));
                }
            }
        }
    }

    /// Accepts TCP clients on `listener`, each handed to the simulation loop and read by a
    /// thread of its own, until the loop is gone.
    fn accept_tcp(&self, listener: &TcpListener) {
        for stream in listener.incoming() {
            let stream = match stream {
                Ok(s) => s,
                Err(e) => {
                    tracing::warn!("TCP accept failed: {e}");
                    thread::sleep(Duration::from_millis(50));
                    continue;
                }
            };
            let Ok(peer) = stream.peer_addr() else {
                continue;
            };
            // Nagle's algorithm only delays frames: a socket that keeps it still works.
            let _ = stream.set_nodelay(true);
            let Ok(reader_stream) = stream.try_clone() else {
                continue;
            };
            let vehicle = self.vehicle;
            let connected = Inbound::TcpConnected {
                vehicle,
                stream,
                peer,
            };
            if self.inbound.send(connected).is_err() {
                return;
            }
            let reader = self.clone();
            let spawned = thread::Builder::new()
                .name(format!("mavlink-tcp-{vehicle}"))
                .spawn(move || reader.read_tcp(reader_stream, peer));
            if let Err(e) = spawned {
                tracing::warn!("cannot start a TCP reader: {e}");
            }
        }
    }

    /// Reads the frames of the TCP client `peer` until it goes away or the loop is gone.
    fn read_tcp(&self, stream: TcpStream, peer: SocketAddr) {
        let mut reader = MavlinkReader::new(stream);
        loop {
            match reader.read_any_raw_message::<MavMessage>() {
                Ok(frame) => {
                    let Some((header, message)) = admit_and_decode(&frame, self.signing.as_deref())
                    else {
                        continue;
                    };
                    if !self.deliver(header, message, peer) {
                        return;
                    }
                }
                Err(MessageReadError::Parse(e)) => {
                    tracing::debug!("skipping undecodable payload: {e:?}");
                }
                Err(MessageReadError::Io(e)) => {
                    tracing::info!(%peer, "TCP client gone: {e}");
                    let vehicle = self.vehicle;
                    // A loop that is gone has no client list left to update.
                    let _ = self.inbound.send(Inbound::TcpClosed { vehicle, peer });
                    return;
                }
            }
        }
    }
}

impl Link {
    /// A UDP link bound to `bind`, sending to `remote`.
    pub fn udp(bind: SocketAddr, remote: SocketAddr, reader: Reader) -> Result<Self, LinkError> {
        let socket =
            UdpSocket::bind(bind).map_err(|source| LinkError::Bind { addr: bind, source })?;
        let local = socket.local_addr()?;
        let reader_socket = socket.try_clone()?;
        let transport = Transport::Udp {
            socket,
            remote,
            latched: false,
        };
        let name = format!("mavlink-udp-{}", reader.vehicle);
        Self::start(reader, transport, local, name, move |r| {
            r.read_udp(&reader_socket);
        })
    }

    /// A TCP server link listening on `listen`.
    pub fn tcp_server(listen: SocketAddr, reader: Reader) -> Result<Self, LinkError> {
        let listener = TcpListener::bind(listen).map_err(|source| LinkError::Bind {
            addr: listen,
            source,
        })?;
        let local = listener.local_addr()?;
        let clients = Vec::new();
        let name = format!("mavlink-tcp-accept-{}", reader.vehicle);
        Self::start(reader, Transport::Tcp { clients }, local, name, move |r| {
            r.accept_tcp(&listener);
        })
    }

    /// The link of `reader`'s vehicle on `transport`, once its receiving thread `name` runs
    /// `read` with `reader`.
    fn start(
        reader: Reader,
        transport: Transport,
        local: SocketAddr,
        name: String,
        read: impl FnOnce(Reader) + Send + 'static,
    ) -> Result<Self, LinkError> {
        let link = Self {
            vehicle: reader.vehicle,
            transport,
            local,
            signing: reader.signing.clone(),
        };
        thread::Builder::new()
            .name(name)
            .spawn(move || read(reader))?;
        Ok(link)
    }

    /// The local address (bound UDP port or TCP listening port).
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// Where UDP output goes now (`None` for TCP).
    pub fn udp_remote(&self) -> Option<SocketAddr> {
        match &self.transport {
            Transport::Udp { remote, .. } => Some(*remote),
            Transport::Tcp { .. } => None,
        }
    }

    pub fn vehicle(&self) -> usize {
        self.vehicle
    }

    /// Notes who sent a datagram: the first foreign UDP peer becomes the remote (PX4 latch).
    pub fn observe_sender(&mut self, from: SocketAddr) {
        if let Transport::Udp {
            remote, latched, ..
        } = &mut self.transport
            && !*latched
        {
            *latched = true;
            if *remote != from {
                tracing::info!(vehicle = self.vehicle, %from, "UDP link latched onto new peer");
                *remote = from;
            }
        }
    }

    /// Adopts a new TCP client, beside those already connected.
    pub fn adopt_tcp_client(&mut self, stream: TcpStream, peer: SocketAddr) {
        if let Transport::Tcp { clients } = &mut self.transport {
            if let Err(e) = stream.set_write_timeout(Some(Duration::from_millis(200))) {
                tracing::warn!(
                    vehicle = self.vehicle,
                    %peer,
                    "cannot set the TCP write timeout; a stalled client may block the loop: {e}"
                );
            }
            tracing::info!(vehicle = self.vehicle, %peer, "TCP client connected");
            clients.push((peer, stream));
        }
    }

    /// Forgets the TCP client `peer`.
    pub fn drop_tcp_client(&mut self, peer: SocketAddr) {
        if let Transport::Tcp { clients } = &mut self.transport {
            clients.retain(|(p, _)| *p != peer);
        }
    }

    /// Sends one frame; I/O errors are logged (a dead TCP client is dropped), never fatal.
    pub fn send(&mut self, header: MavHeader, message: &MavMessage) {
        let frame = if let Some(signing) = &self.signing {
            match signing.encode(header, message) {
                Some(frame) => frame,
                None => return,
            }
        } else {
            let mut frame = Vec::with_capacity(280);
            if let Err(e) =
                mavlink::write_versioned_msg(&mut frame, MavlinkVersion::V2, header, message)
            {
                tracing::warn!("cannot encode {message:?}: {e}");
                return;
            }
            frame
        };
        self.send_bytes(&frame);
    }

    /// Forwards a message from the TCP client `from` to the link's other clients, with its
    /// sender's header ([`crate::routing`]); nothing on UDP, which has one peer.
    pub fn forward(&mut self, header: MavHeader, message: &MavMessage, from: SocketAddr) {
        let Transport::Tcp { clients } = &mut self.transport else {
            return;
        };
        if clients.len() < 2 {
            return;
        }
        let frame = match &self.signing {
            Some(signing) => signing.encode(header, message),
            None => {
                let mut frame = Vec::with_capacity(280);
                mavlink::write_versioned_msg(&mut frame, MavlinkVersion::V2, header, message)
                    .ok()
                    .map(|_| frame)
            }
        };
        let Some(frame) = frame else { return };
        clients.retain_mut(|(peer, stream)| {
            if *peer == from {
                return true;
            }
            let sent = stream.write_all(&frame);
            if let Err(e) = &sent {
                tracing::info!(%peer, "TCP forward failed, dropping client: {e}");
            }
            sent.is_ok()
        });
    }

    /// Sends bytes as they are (one datagram, or onto every TCP client's stream).
    pub fn send_bytes(&mut self, frame: &[u8]) {
        match &mut self.transport {
            Transport::Udp { socket, remote, .. } => {
                if let Err(e) = socket.send_to(frame, *remote) {
                    tracing::trace!("UDP send to {remote} failed: {e}");
                }
            }
            Transport::Tcp { clients } => clients.retain_mut(|(peer, stream)| {
                let sent = stream.write_all(frame);
                if let Err(e) = &sent {
                    tracing::info!(%peer, "TCP send failed, dropping client: {e}");
                }
                sent.is_ok()
            }),
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use std::io::Read;

    /// A ground station and a companion on the same vehicle both get every frame, and neither
    /// pushes the other off.
    #[test]
    fn every_tcp_client_gets_every_frame() {
        let (tx, rx) = std::sync::mpsc::channel();
        let reader = Reader::new(0, tx, None, None);
        let mut link = Link::tcp_server("127.0.0.1:0".parse().unwrap(), reader).unwrap();
        let address = link.local_addr();
        let mut clients = Vec::new();
        for _ in 0..2 {
            let client = TcpStream::connect(address).unwrap();
            client
                .set_read_timeout(Some(Duration::from_secs(5)))
                .unwrap();
            match rx.recv_timeout(Duration::from_secs(5)).unwrap() {
                Inbound::TcpConnected { stream, peer, .. } => link.adopt_tcp_client(stream, peer),
                other => panic!("{other:?}"),
            }
            clients.push(client);
        }
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        };
        let heartbeat = MavMessage::HEARTBEAT(mavlink::dialects::common::HEARTBEAT_DATA::default());
        link.send(header, &heartbeat);
        for client in &mut clients {
            let mut first = [0u8; 1];
            client.read_exact(&mut first).unwrap();
            assert_eq!(first[0], 0xFD, "a MAVLink 2 frame");
        }
    }
}
