//! The async shell of `rangedock run`: wires the injected endpoints (the MAVLink link, the UWB
//! port) to the [`MissionControl`], ticks it every period, and carries out what it decides.
//! This is the only place with `select!`; it makes no decision of its own.
//!
//! Shutdown has one path: the caller's [`CancellationToken`] makes the next tick a shutdown tick
//! (zero setpoint, hand the vehicle to its hold); then the link sends what is queued and ends,
//! the UWB reader thread and the records writer are joined, all under one deadline.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use tokio::sync::watch;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use tracing::{error, info, warn};

use super::control::{
    Counters, ExitReason, LogLine, MissionControl, RangeReading, Severity, TickInput, TickOutput,
    TimedEvent,
};
use super::formation_law::PeerRange;
use crate::autopilot::link::{self, LinkConfig, LinkEvent, Receive};
use crate::autopilot::translate;
use crate::autopilot::udp_peer::Identity;
use crate::flightlog::StepLogHeader;
use crate::flightlog::recorder::{self as records, Record, RecordWriter, Recorder};
use crate::formation::mission::FormationMission;
use crate::mission::params::ParamSource;
use crate::mission::{Mission, ServiceSettings};
use crate::uwb::reader::{ReaderEvent, ReaderHandle, ReaderStats, UwbPortConfig, spawn_reader};
use crate::uwb::{PeerId, RangeSample};

/// Every task and thread must be joined within this long of the end of the mission.
const SHUTDOWN_DEADLINE: Duration = Duration::from_secs(3);
/// systemd's watchdog is pinged at most this often (from the tick, so a stuck loop stops it).
const WATCHDOG_EVERY: Duration = Duration::from_secs(1);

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
    #[error("the formation mission has no agent {0}")]
    NoAgent(u32),
    #[error("MAVLink link: {0}")]
    LinkSetup(#[from] crate::autopilot::link::LinkSetupError),
}

/// Where the ranges come from.
pub enum UwbEndpoint {
    /// A serial device or pty, read by the UWB reader thread.
    Serial(UwbPortConfig),
    /// Samples handed in by the caller; the latest wins. Their `rx_time` counts from `epoch`,
    /// which then becomes the service's own epoch.
    Samples {
        samples: watch::Receiver<Option<RangeSample>>,
        epoch: Instant,
    },
}

/// The service's endpoints, injected so tests can hand it loopback sockets, ptys or in-memory
/// samples.
pub struct Endpoints {
    pub mavlink: LinkConfig,
    pub uwb: UwbEndpoint,
    /// Where the step log and tlog go; `None` records nothing.
    pub log_dir: Option<PathBuf>,
    /// systemd's notification socket (`$NOTIFY_SOCKET`, read at the command line); `None`:
    /// not run by systemd, nothing is notified.
    pub notify_socket: Option<PathBuf>,
    /// The parameter overlay: where parameters set from the ground station persist, and what
    /// it held at start; `None`: they apply to this run only.
    pub params_file: Option<ParamsFile>,
}

/// The parameter overlay file (`rangedock run --params-file`).
#[derive(Debug, Clone, PartialEq)]
pub struct ParamsFile {
    pub path: PathBuf,
    /// Its `key=value` lines as read at start (already among the mission's overrides).
    pub lines: Vec<String>,
}

/// Writes the overlay atomically: a temporary file beside it, renamed over it.
fn write_overlay(path: &Path, text: &str) -> std::io::Result<()> {
    let mut temporary = path.as_os_str().to_owned();
    temporary.push(".new");
    let temporary = PathBuf::from(temporary);
    {
        use std::io::Write;
        let mut file = std::fs::File::create(&temporary)?;
        file.write_all(text.as_bytes())?;
        file.sync_all()?;
    }
    std::fs::rename(&temporary, path)
}

impl Endpoints {
    /// The endpoints a mission file names, the autopilot link reading as `receive` says (the
    /// command line chooses).
    pub fn from_mission(mission: &Mission, receive: Receive) -> Result<Self, ServiceError> {
        let pinned = mission.service.vehicle_system_id.map(|id| id.get());
        Self::from_settings(&mission.service, pinned, Vec::new(), receive)
    }

    /// The endpoints of agent `agent_id` of a formation mission: its own autopilot link and
    /// tag, the tag listening to the in-neighbours' tags as well as the anchor.
    pub fn for_agent(mission: &FormationMission, agent: &Agent) -> Result<Self, ServiceError> {
        let peers = agent.control.formation_peer_tags().unwrap_or_default();
        let vehicle = mission
            .vehicles
            .get(agent.index)
            .ok_or(ServiceError::NoAgent(agent.id))?;
        // Every vehicle's autopilot is on a formation's network: ours has our system id.
        let ours = Some(vehicle.service.system_id.get());
        // Per message: a neighbour's state is stamped when it arrives, for its clock offset.
        Self::from_settings(
            &vehicle.service,
            ours,
            peers.into_iter().map(PeerId).collect(),
            Receive::PerMessage,
        )
    }

    fn from_settings(
        service: &ServiceSettings,
        autopilot_system_id: Option<u8>,
        neighbours: Vec<PeerId>,
        receive: Receive,
    ) -> Result<Self, ServiceError> {
        let uwb = service.uwb.as_ref().ok_or(ServiceError::NoUwb)?;
        let mut port = UwbPortConfig::new(uwb.port.clone(), uwb.protocol, uwb.anchor_id);
        port.neighbour_ids = neighbours;
        port.range_bias_m = uwb.range_bias_m;
        if let Some(baud) = uwb.baud {
            port.baud = baud;
        }
        Ok(Self {
            mavlink: LinkConfig {
                url: service.url.clone(),
                system_id: service.system_id.get(),
                autopilot: Identity {
                    system_id: autopilot_system_id,
                    component_id: service.vehicle_component_id.get(),
                },
                signing: service.signing.as_ref().map(|s| link::LinkSigning {
                    key: s.key.clone(),
                    timestamp_file: s.timestamp_file.clone(),
                }),
                receive,
            },
            uwb: UwbEndpoint::Serial(port),
            log_dir: service.log_dir.clone(),
            notify_socket: None,
            params_file: None,
        })
    }
}

/// sd_notify without a C library: one datagram to the notification socket.
fn notify_systemd(socket_path: Option<&Path>, state: &str) {
    let Some(path) = socket_path else {
        return;
    };
    if path.as_os_str().as_encoded_bytes().starts_with(b"@") {
        // Abstract sockets need a Linux-specific address type; systemd uses a path by default.
        return;
    }
    // Not checked: a notification that does not arrive is what systemd's watchdog acts on
    // (it restarts the service), and a warning every second would only fill the journal.
    let _ = std::os::unix::net::UnixDatagram::unbound()
        .and_then(|socket| socket.send_to(state.as_bytes(), path));
}

fn emit(line: &LogLine) {
    match line.level {
        Severity::Info | Severity::Notice => info!("{}", line.text),
        Severity::Warning => warn!("{}", line.text),
        Severity::Error => error!("{}", line.text),
    }
}

fn on_reader_event(event: ReaderEvent) {
    match event {
        ReaderEvent::Connected { port } => info!("UWB tag connected on {port}"),
        ReaderEvent::Disconnected { port, reason } => warn!("UWB tag on {port} lost: {reason:?}"),
        ReaderEvent::OpenFailed {
            port,
            error,
            retry_in,
        } => warn!("UWB tag {port}: {error}; retrying in {retry_in:?}"),
        other => info!("UWB: {other:?}"),
    }
}

/// The latest range: one (docking: the anchor) or one per peer (formation).
enum Latest {
    One(watch::Receiver<Option<RangeSample>>),
    PerPeer(watch::Receiver<BTreeMap<PeerId, RangeSample>>),
}

/// The UWB side while running.
struct Ranges {
    latest: Latest,
    reader: Option<(ReaderHandle, Arc<AtomicBool>)>,
}

impl Ranges {
    fn reading(&self) -> (Option<RangeReading>, Vec<PeerRange>) {
        match &self.latest {
            Latest::One(rx) => (
                rx.borrow().as_ref().map(|s| RangeReading {
                    range_m: s.range_m,
                    rx_s: s.rx_time.as_secs_f64(),
                }),
                Vec::new(),
            ),
            Latest::PerPeer(rx) => (
                None,
                rx.borrow()
                    .values()
                    .map(|s| PeerRange {
                        peer: s.peer.0,
                        range_m: s.range_m,
                        rx_s: s.rx_time.as_secs_f64(),
                    })
                    .collect(),
            ),
        }
    }

    fn stats(&self) -> ReaderStats {
        self.reader
            .as_ref()
            .map(|(handle, _)| handle.stats())
            .unwrap_or_default()
    }
}

fn counters(link: &link::LinkHandle, uwb: &ReaderStats, recorder: &Recorder) -> Counters {
    let c = &link.counters;
    let d = &uwb.decoder;
    Counters {
        link_rx: c.received.load(Ordering::Relaxed),
        link_parse_errors: c.parse_errors.load(Ordering::Relaxed),
        link_tx_dropped: c.send_dropped.load(Ordering::Relaxed),
        link_refused: c.refused.load(Ordering::Relaxed)
            + c.before_autopilot.load(Ordering::Relaxed),
        link_signature_rejected: c.signature_rejected.load(Ordering::Relaxed),
        uwb_frames: d.frames_ok,
        uwb_errors: d.checksum_errors
            + d.length_errors
            + d.syntax_errors
            + d.overflow_errors
            + d.corrupted_entries
            + d.device_errors
            + d.limits.rejected(),
        uwb_dropped: uwb.samples_dropped,
        uwb_disconnects: uwb.disconnects,
        records_dropped: recorder.dropped(),
    }
}

/// Runs the service until the mission ends or `cancel` is cancelled.
pub async fn run(
    mission: Mission,
    header: StepLogHeader,
    endpoints: Endpoints,
    cancel: CancellationToken,
) -> Result<ExitReason, ServiceError> {
    info!(
        "rangedock run: MAVLink {}, T = {} s, engage = {:?}",
        endpoints.mavlink.url, mission.docking.gains.period_s, mission.service.engage
    );
    match mission.service.vehicle_system_id {
        Some(id) => info!("flying the autopilot of system {}", id.get()),
        None => warn!(
            "[autopilot] system_id = \"first-heard\": the first autopilot heartbeat on the link \
             decides which vehicle is flown; name the vehicle's id where anyone else can reach \
             the port"
        ),
    }
    let source = ParamSource {
        mission_toml: header.mission_toml.clone(),
        overrides: header.overrides.clone(),
        overlay: endpoints
            .params_file
            .as_ref()
            .map(|p| p.lines.clone())
            .unwrap_or_default(),
    };
    let control = MissionControl::new(&mission).with_parameters(source, &mission);
    run_control(
        control,
        mission.docking.gains.period_s,
        header,
        endpoints,
        cancel,
    )
    .await
}

/// One vehicle of a formation mission, its controller built once: its endpoints are derived
/// from it ([`Endpoints::for_agent`]) and [`run_agent`] flies it.
pub struct Agent {
    pub id: u32,
    /// The agent's place in the mission's order.
    index: usize,
    control: MissionControl,
}

impl Agent {
    pub fn new(mission: &FormationMission, id: u32) -> Result<Self, ServiceError> {
        let index = mission
            .agents
            .iter()
            .position(|a| a.id.0 == id)
            .ok_or(ServiceError::NoAgent(id))?;
        let control = MissionControl::formation(mission, index).ok_or(ServiceError::NoAgent(id))?;
        Ok(Self { id, index, control })
    }
}

/// Runs `agent` of a formation mission (`rangedock run --agent ID`) until it is stopped or
/// aborts.
pub async fn run_agent(
    mission: &FormationMission,
    agent: Agent,
    header: StepLogHeader,
    endpoints: Endpoints,
    cancel: CancellationToken,
) -> Result<ExitReason, ServiceError> {
    let period_s = mission.gains().period_s;
    info!(
        "rangedock run --agent {}: MAVLink {} (system {}), T = {period_s} s, in-neighbour tags {:?}",
        agent.id,
        endpoints.mavlink.url,
        endpoints.mavlink.system_id,
        agent.control.formation_peer_tags().unwrap_or_default()
    );
    run_control(agent.control, period_s, header, endpoints, cancel).await
}

async fn run_control(
    mut control: MissionControl,
    period_s: f64,
    header: StepLogHeader,
    endpoints: Endpoints,
    cancel: CancellationToken,
) -> Result<ExitReason, ServiceError> {
    let per_peer = control.formation_peer_tags().is_some();
    let (epoch, ranges_from) = match endpoints.uwb {
        UwbEndpoint::Samples { samples, epoch } => (epoch, Err(samples)),
        UwbEndpoint::Serial(config) => (Instant::now(), Ok(config)),
    };
    let (recorder, writer): (Recorder, Option<RecordWriter>) = match &endpoints.log_dir {
        None => (Recorder::disabled(), None),
        Some(dir) => {
            let (recorder, writer) = records::start(dir, &header)?;
            info!("recording to {}.*", writer.prefix.display());
            (recorder, Some(writer))
        }
    };
    let ranges = match ranges_from {
        Err(samples) => Ranges {
            latest: Latest::One(samples),
            reader: None,
        },
        Ok(config) => {
            let stop = Arc::new(AtomicBool::new(false));
            info!("UWB {} ({})", config.port, config.protocol);
            let (latest, handle) = if per_peer {
                let (tx, latest) = watch::channel(BTreeMap::new());
                let handle = spawn_reader(config, tx, on_reader_event, Arc::clone(&stop), epoch)?;
                (Latest::PerPeer(latest), handle)
            } else {
                let (tx, latest) = watch::channel(None);
                let handle = spawn_reader(config, tx, on_reader_event, Arc::clone(&stop), epoch)?;
                (Latest::One(latest), handle)
            };
            Ranges {
                latest,
                reader: Some((handle, stop)),
            }
        }
    };
    let tracker = TaskTracker::new();
    let notify_socket = endpoints.notify_socket;
    let params_file = endpoints.params_file;
    let notify = |state: &str| notify_systemd(notify_socket.as_deref(), state);
    let mut link = link::spawn(endpoints.mavlink, recorder.clone(), &tracker)?;
    let per_tick = link.reads_per_tick();
    let period = Duration::from_secs_f64(period_s);
    notify("READY=1");
    let mut ticker = Metronome::new(period);
    let mut events: Vec<TimedEvent> = Vec::new();
    let mut shutdown = false;
    let mut last_watchdog: Option<Instant> = None;
    let outcome = loop {
        let tick_now = tokio::select! {
            // A shutdown is handled at once, in a tick of its own.
            () = cancel.cancelled(), if !shutdown => {
                notify("STOPPING=1");
                shutdown = true;
                true
            }
            event = link.events.recv(), if !per_tick => match event {
                Some(event) => { take_event(&mut events, epoch, event); false }
                None => break Err(ServiceError::LinkEnded),
            },
            () = ticker.tick() => true,
        };
        if !tick_now {
            continue;
        }
        // Per tick: what arrived since the last one, read now, just before the step.
        if per_tick
            && link
                .drain(|event| take_event(&mut events, epoch, event))
                .await
                .is_err()
        {
            break Err(ServiceError::LinkEnded);
        }
        let (range, peer_ranges) = ranges.reading();
        let input = TickInput {
            t_s: epoch.elapsed().as_secs_f64(),
            range,
            events: std::mem::take(&mut events),
            shutdown,
            counters: counters(&link, &ranges.stats(), &recorder),
            peer_ranges,
        };
        let output = control.tick(input);
        carry_out(&output, &link, epoch, params_file.as_ref());
        output.logs.iter().for_each(emit);
        recorder.record(Record::Step(Box::new(output.record)));
        if last_watchdog.is_none_or(|t| t.elapsed() >= WATCHDOG_EVERY) {
            notify("WATCHDOG=1");
            last_watchdog = Some(Instant::now());
        }
        if let Some(reason) = output.exit {
            break Ok(reason);
        }
    };
    join_all(link, tracker, ranges, recorder, writer).await;
    outcome
}

/// The period, from two interleaved timers of twice the period. tokio wakes its own driver
/// (an eventfd write and one more poll) whenever a timer is armed earlier than every timer
/// Sends what the controller decided (its messages, then the telemetry due) and writes a
/// changed parameter overlay.
fn carry_out(
    output: &TickOutput,
    link: &link::LinkHandle,
    epoch: Instant,
    params_file: Option<&ParamsFile>,
) {
    for message in &output.sends {
        match translate::encode(message) {
            Some(encoded) => link.send(encoded),
            None => warn!("cannot encode {message:?} for this autopilot; not sent"),
        }
    }
    let time_boot_ms = u32::try_from(epoch.elapsed().as_millis()).unwrap_or(u32::MAX);
    for (name, value) in &output.telemetry {
        link.send(translate::named_value(time_boot_ms, name, *value));
    }
    if let Some(text) = &output.overlay {
        match params_file {
            Some(file) => match write_overlay(&file.path, text) {
                Ok(()) => info!("parameters saved to {}", file.path.display()),
                Err(e) => warn!(
                    "parameters not saved to {}: {e}; they apply to this run only",
                    file.path.display()
                ),
            },
            None => warn!("no --params-file: the parameter applies to this run only"),
        }
    }
}

/// already pending, which a single interval does at every tick; with two, the other one is
/// always pending earlier when one re-arms.
struct Metronome {
    even: tokio::time::Interval,
    odd: tokio::time::Interval,
}

impl Metronome {
    fn new(period: Duration) -> Self {
        let start = tokio::time::Instant::now();
        let interval = |first| {
            let mut interval = tokio::time::interval_at(first, 2 * period);
            interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
            interval
        };
        Self {
            even: interval(start),
            odd: interval(start + period),
        }
    }

    async fn tick(&mut self) {
        tokio::select! {
            _ = self.even.tick() => {}
            _ = self.odd.tick() => {}
        }
    }
}

/// A link event: vehicle events are queued for the next step, stamped now; the rest logged.
fn take_event(events: &mut Vec<TimedEvent>, epoch: Instant, event: LinkEvent) {
    match event {
        LinkEvent::Vehicle {
            component_id,
            event,
        } => events.push(TimedEvent {
            at_s: epoch.elapsed().as_secs_f64(),
            component_id,
            event,
        }),
        LinkEvent::Connected => info!("MAVLink link up"),
        LinkEvent::Disconnected { reason } => warn!("MAVLink link down: {reason}"),
        LinkEvent::Drained => {}
    }
}

/// Ends the link (after it has sent what is queued), the UWB reader and the records writer,
/// under [`SHUTDOWN_DEADLINE`].
async fn join_all(
    link: link::LinkHandle,
    tracker: TaskTracker,
    ranges: Ranges,
    recorder: Recorder,
    writer: Option<RecordWriter>,
) {
    let link::LinkHandle {
        mut events,
        outgoing,
        ..
    } = link;
    drop(outgoing);
    tracker.close();
    let all = async {
        // Keep taking the link's events so it is never stuck on a full channel while it
        // flushes the last setpoint.
        let link_done = tracker.wait();
        tokio::pin!(link_done);
        loop {
            tokio::select! {
                () = &mut link_done => break,
                event = events.recv() => if event.is_none() {
                    (&mut link_done).await;
                    break;
                },
            }
        }
        if let Some((handle, stop)) = ranges.reader {
            stop.store(true, Ordering::Relaxed);
            match tokio::task::spawn_blocking(move || handle.join()).await {
                Ok(Ok(stats)) => info!(
                    "UWB reader stopped: {} samples, {} dropped, {} disconnects",
                    stats.samples_sent, stats.samples_dropped, stats.disconnects
                ),
                Ok(Err(e)) => warn!("UWB reader: {e}"),
                Err(e) => warn!("UWB reader join: {e}"),
            }
        }
        drop(recorder);
        if let Some(writer) = writer {
            match tokio::task::spawn_blocking(move || writer.join()).await {
                Ok(Some(stats)) => info!(
                    "records closed: {} steps ({} lost), {} frames ({} lost), {} write errors",
                    stats.steps,
                    stats.steps_lost,
                    stats.frames,
                    stats.frames_lost,
                    stats.write_errors
                ),
                _ => warn!("the records writer did not end cleanly"),
            }
        }
    };
    if tokio::time::timeout(SHUTDOWN_DEADLINE, all).await.is_err() {
        warn!(
            "shutdown: not every task ended within {} s",
            SHUTDOWN_DEADLINE.as_secs()
        );
    }
}
