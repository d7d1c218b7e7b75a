//! Formation end to end: three `rangedock run --agent ID` processes, one per vehicle, against a
//! 3-vehicle `rangedock-sitl` swarm (PX4 personality, MAVLink over loopback UDP per vehicle,
//! each vehicle's UWB tag on its own pty, formation states relayed between the vehicles' links
//! as a mesh radio would). The mission is `config/realistic-formation-2d.toml` (Sec. V's graph:
//! agents 1 and 2 range to the landmark, agent 3 to agents 1 and 2 only — the SITL puts
//! vehicle 3 out of the landmark's UWB range), flown with the mission's realistic sensor models
//! in the SITL (UWB noise and NLOS outliers, drifting position estimates); each vehicle's link
//! and tag are given to its service with `--set`.
//!
//! Ports are picked free at run time; every wait is on an observable condition with a deadline.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use mavlink::dialects::common::{MavCmd, MavMessage};
use mavlink::{MavHeader, MavlinkVersion};

const LANDMARK: [f64; 2] = [5.0, 5.0];
/// x_i* of agents 1, 2, 3 (config/realistic-formation-2d.toml).
const OFFSETS: [[f64; 2]; 3] = [[0.0, 10.0], [-10.0, 0.0], [10.0, 0.0]];
/// The worst true error allowed once every agent is in formation (m).
const TOLERANCE_M: f64 = 0.3;

fn sitl_binary() -> PathBuf {
    let ours = PathBuf::from(env!("CARGO_BIN_EXE_rangedock"));
    let sitl = ours.with_file_name("rangedock-sitl");
    assert!(
        sitl.exists(),
        "{} not built: run the tests with `cargo test --workspace`",
        sitl.display()
    );
    sitl
}

fn temp_dir(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("rangedock-formation-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A running SITL swarm.
struct Swarm {
    child: Child,
    /// `udpout:` URL of each vehicle's MAVLink socket.
    urls: Vec<String>,
    tags: Vec<PathBuf>,
    truth: PathBuf,
    /// Each vehicle's first remote, held open until its service's first datagram makes the
    /// SITL latch onto the service (PX4's behaviour), so no stray port is ever written to.
    _sinks: Vec<UdpSocket>,
}

impl Drop for Swarm {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Three vehicles of the stacks `kinds` (PX4 on UDP, ArduPilot on TCP, as each stack's SITL
/// serves its MAVLink).
fn start_swarm(dir: &Path, kinds: [&str; 3]) -> Swarm {
    start_swarm_with(dir, kinds, &[])
}

/// The shipped mission's [sim] starts, 2 m apart; vehicle 3 cannot range to the landmark: it
/// needs its neighbours.
const THREE: [&str; 8] = [
    "--start-m",
    "0,0,0",
    "--start-m",
    "0,-2,0",
    "--start-m",
    "-2,0,0",
    "--uwb-blocked",
    "3-0",
];

/// [`start_swarm`] with more simulator options (`extra`).
fn start_swarm_with(dir: &Path, kinds: [&str; 3], extra: &[&str]) -> Swarm {
    let mut args = THREE.to_vec();
    args.extend_from_slice(extra);
    start_vehicles(dir, &kinds, &args)
}

/// One vehicle per entry of `kinds`, with the simulator options `args` (starts among them).
fn start_vehicles(dir: &Path, kinds: &[&str], args: &[&str]) -> Swarm {
    let n = kinds.len();
    let tags: Vec<PathBuf> = (1..=n).map(|i| dir.join(format!("tag{i}"))).collect();
    let truth = dir.join("truth.csv");
    let sinks: Vec<UdpSocket> = (0..n)
        .map(|_| UdpSocket::bind("127.0.0.1:0").unwrap())
        .collect();
    let mut command = Command::new(sitl_binary());
    command
        .args(["--autopilot", kinds[0], "--vehicles", &n.to_string()])
        .args(["--seed", "7", "--landmark-m", "5,5,0"])
        // Realistic UWB: σ = 0.1 m with 2 % NLOS outliers of +1…5 m on every pair.
        .args(["--uwb-noise-std-m", "0.1", "--uwb-outlier-prob", "0.02"])
        // Each flight controller's position estimate as the mission assumes: 5 mm white,
        // 3 cm Gauss–Markov (τ = 2 s), 5 mm/√s random walk.
        .args(["--pos-white-std-m", "0.005", "--pos-markov-std-m", "0.03"])
        .args([
            "--pos-markov-tau-s",
            "2",
            "--pos-drift-m-per-sqrt-s",
            "0.005",
        ])
        .args(["--udp-bind", "127.0.0.1:0", "--tcp-listen", "127.0.0.1:0"])
        .arg("--truth-out")
        .arg(&truth)
        .stdout(Stdio::piped())
        .stderr(Stdio::from(
            std::fs::File::create(dir.join("sitl.log")).unwrap(),
        ));
    for tag in &tags {
        command.arg("--uwb-link").arg(tag);
    }
    for (i, kind) in kinds.iter().enumerate().skip(1) {
        command.args(["--vehicle-autopilot", &format!("{}={kind}", i + 1)]);
    }
    command.args(args);
    for sink in &sinks {
        command
            .arg("--udp-remote")
            .arg(sink.local_addr().unwrap().to_string());
    }
    let mut child = command.spawn().unwrap();
    let stdout = child.stdout.take().unwrap();
    let endpoints = match rangedock::demo::wait_for_sitl(stdout, Duration::from_secs(30)) {
        Ok(endpoints) => endpoints,
        Err(e) => {
            let _ = child.kill();
            panic!("{e}");
        }
    };
    let mut urls = vec![String::new(); n];
    for e in endpoints {
        if let Some(url) = urls.get_mut(usize::from(e.vehicle).wrapping_sub(1)) {
            *url = match e.remote {
                Some(_) => format!("udpout:{}", e.address),
                None => format!("tcpout:{}", e.address),
            };
        }
    }
    assert!(
        urls.iter().all(|u| !u.is_empty()),
        "MAVLINK lines: {urls:?}"
    );
    Swarm {
        child,
        urls,
        tags,
        truth,
        _sinks: sinks,
    }
}

/// The shipped realistic 2-D formation with the service sections every vehicle shares.
fn mission(dir: &Path) -> PathBuf {
    let shipped = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("config/realistic-formation-2d.toml"),
    )
    .unwrap();
    let text = format!(
        "{shipped}\n[uwb]\nprotocol = \"nlink\"\n\n[service]\nengage = \"auto\"\n\
         takeoff_alt_m = 2.5\ndocked_threshold_m = 0.2\ndocked_hold_s = 3.0\n"
    );
    let path = dir.join("formation.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// The DAG one layer deeper, for the vehicle in its middle: the shipped three agents and a
/// fourth, 4 m beyond agent 3, that ranges agent 3 alone (landmark ← 1, 2 ← 3 ← 4). Agent 3
/// has in-neighbours (1, 2) and an out-neighbour (4).
fn chain_mission(dir: &Path) -> PathBuf {
    let path = mission(dir);
    let three = std::fs::read_to_string(&path).unwrap();
    let (agents, sim) = three.split_once("[sim]").unwrap();
    let text = format!(
        "{agents}[[agents]]\nid = 4\noffset_m = [14.0, 0.0]\nexcitation_period_steps = 36\n\
         neighbors = [{{ id = 3, weight = 0.25 }}]\n\n[sim]{}",
        sim.replacen(
            "3 = [-2.0, 0.0] }",
            "3 = [-2.0, 0.0], 4 = [-2.0, -2.0] }",
            1
        )
    );
    assert!(
        text.contains("4 = [-2.0, -2.0]"),
        "the [sim] starts changed"
    );
    std::fs::write(&path, text).unwrap();
    path
}

/// Four vehicles for [`chain_mission`]: vehicles 3 and 4 out of the landmark's range.
fn start_chain_swarm(dir: &Path, kind: &str) -> Swarm {
    let mut args = THREE.to_vec();
    args.extend_from_slice(&["--start-m", "-2,-2,0", "--uwb-blocked", "4-0"]);
    start_vehicles(dir, &[kind; 4], &args)
}

/// One vehicle's service.
struct Agent {
    id: u32,
    child: Child,
    log: PathBuf,
    logs_dir: PathBuf,
}

impl Agent {
    fn start(dir: &Path, config: &Path, swarm: &Swarm, id: u32) -> Self {
        let i = id as usize - 1;
        let log = dir.join(format!("agent{id}.log"));
        let logs_dir = dir.join(format!("logs{id}"));
        let child = Command::new(env!("CARGO_BIN_EXE_rangedock"))
            .args(["run", "--agent", &id.to_string(), "--config"])
            .arg(config)
            .arg("--set")
            .arg(format!("autopilot.url={}", swarm.urls[i]))
            .arg("--set")
            .arg(format!("uwb.port={}", swarm.tags[i].display()))
            .arg("--set")
            .arg(format!("service.log_dir={}", logs_dir.display()))
            .stdout(Stdio::null())
            .stderr(Stdio::from(std::fs::File::create(&log).unwrap()))
            .spawn()
            .unwrap();
        Self {
            id,
            child,
            log,
            logs_dir,
        }
    }

    fn text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    fn has(&mut self, text: &str) -> bool {
        if let Ok(Some(status)) = self.child.try_wait() {
            panic!(
                "agent {} exited ({status}) before `{text}`:\n{}",
                self.id,
                self.text()
            );
        }
        self.text().contains(text)
    }

    fn stop(&mut self) {
        let kill = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(kill.success());
        let deadline = Instant::now() + Duration::from_secs(10);
        while self.child.try_wait().unwrap().is_none() {
            assert!(Instant::now() < deadline, "agent {} did not stop", self.id);
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// The step records written so far (a half-written last line is skipped).
    fn records(&self) -> Vec<serde_json::Value> {
        let Some(path) = std::fs::read_dir(&self.logs_dir)
            .into_iter()
            .flatten()
            .map(|e| e.unwrap().path())
            .find(|p| p.to_string_lossy().ends_with(".steps.jsonl"))
        else {
            return Vec::new();
        };
        std::fs::read_to_string(path)
            .unwrap_or_default()
            .lines()
            .skip(1)
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect()
    }
}

impl Drop for Agent {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Waits until every agent's log contains `text`.
fn wait_all(agents: &mut [Agent], text: &str, timeout: Duration) {
    let deadline = Instant::now() + timeout;
    while !agents.iter_mut().all(|a| a.has(text)) {
        if Instant::now() > deadline {
            let logs: Vec<String> = agents
                .iter()
                .map(|a| format!("--- agent {}:\n{}", a.id, a.text()))
                .collect();
            panic!(
                "not every agent logged `{text}` within {timeout:?}\n{}",
                logs.join("\n")
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Every truth row: (t_s, vehicle, north, east).
fn truth_rows(path: &Path) -> Vec<(f64, usize, f64, f64)> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter(|l| !l.starts_with('t') && !l.trim().is_empty())
        .filter_map(|l| {
            let v: Vec<f64> = l
                .split(',')
                .map(|x| x.trim().parse().ok())
                .collect::<Option<_>>()?;
            (v.len() == 5).then(|| (v[0], v[1] as usize, v[2], v[3]))
        })
        .collect()
}

/// The newest true horizontal position of `vehicle` (1-based) and its time.
fn latest(path: &Path, vehicle: usize) -> (f64, [f64; 2]) {
    truth_rows(path)
        .into_iter()
        .rev()
        .find(|r| r.1 == vehicle)
        .map(|(t, _, n, e)| (t, [n, e]))
        .expect("no truth for this vehicle")
}

fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn target(vehicle: usize) -> [f64; 2] {
    let x = OFFSETS[vehicle - 1];
    [LANDMARK[0] + x[0], LANDMARK[1] + x[1]]
}

#[test]
fn three_services_form_up_within_tolerance_of_the_true_formation() {
    form_up("formup", ["px4", "px4", "px4"]);
}

/// ArduPilot's companions reach their autopilots over TCP (5760 + 10·i in ArduPilot SITL),
/// and the vehicles' broadcasts travel the same relayed network.
#[test]
fn three_ardupilot_services_over_tcp_form_up_like_px4() {
    form_up("formup-ardupilot", ["ardupilot", "ardupilot", "ardupilot"]);
}

/// PX4 and ArduPilot vehicles in one formation.
#[test]
fn a_mixed_fleet_forms_up_like_a_single_stack_one() {
    form_up("formup-mixed", ["px4", "ardupilot", "px4"]);
}

/// A radio that loses a fifth of the broadcasts and delivers the rest 200–250 ms late.
#[test]
fn a_lossy_late_radio_keeps_the_formation_within_tolerance() {
    form_up_with(
        "formup-radio",
        ["px4", "px4", "px4"],
        &[
            "--radio-loss-pct",
            "20",
            "--radio-delay-ms",
            "200",
            "--radio-jitter-ms",
            "50",
        ],
    );
}

fn form_up(name: &str, kinds: [&str; 3]) {
    form_up_with(name, kinds, &[]);
}

fn form_up_with(name: &str, kinds: [&str; 3], extra: &[&str]) {
    let dir = temp_dir(name);
    let swarm = start_swarm_with(&dir, kinds, extra);
    let config = mission(&dir);
    let started = Instant::now();
    // WHEN each vehicle's companion runs its own agent of the shared mission
    let mut agents: Vec<Agent> = (1..=3)
        .map(|id| Agent::start(&dir, &config, &swarm, id))
        .collect();
    // THEN every agent takes off, reaches its place and says so …
    wait_all(&mut agents, "in formation", Duration::from_secs(150));
    let formed_s = started.elapsed().as_secs_f64();
    // … and, over the next 10 s of station keeping, every vehicle's true position is within
    // the tolerance of landmark + x_i*.
    let from = latest(&swarm.truth, 1).0;
    std::thread::sleep(Duration::from_secs(10));
    for a in &mut agents {
        assert!(a.has("rangedock run --agent"), "agent {} still runs", a.id);
    }
    let rows: Vec<_> = truth_rows(&swarm.truth)
        .into_iter()
        .filter(|r| r.0 >= from)
        .collect();
    let mut worst = 0.0f64;
    let mut report = Vec::new();
    for v in 1..=3 {
        let errors: Vec<f64> = rows
            .iter()
            .filter(|r| r.1 == v)
            .map(|r| distance([r.2, r.3], target(v)))
            .collect();
        assert!(
            errors.len() > 50,
            "vehicle {v}: {} truth rows",
            errors.len()
        );
        let max = errors.iter().copied().fold(0.0, f64::max);
        let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
        report.push(format!("vehicle {v}: max {max:.3} m, rms {rms:.3} m"));
        worst = worst.max(max);
    }
    println!(
        "formation e2e {kinds:?} {extra:?}: all in formation {formed_s:.1} s after start; worst true error over the next 10 s {worst:.3} m ({})",
        report.join("; ")
    );
    assert!(
        worst <= TOLERANCE_M,
        "worst true error {worst:.3} m > {TOLERANCE_M} m: {}",
        report.join("; ")
    );
    // The followers heard their leaders over the relayed network: agent 3 has no landmark
    // range at all, so its estimate comes from agents 1 and 2 only.
    let steps = agents[2].records();
    assert!(
        steps
            .iter()
            .any(|r| r["d_m"].is_null() && r["q_hat_m"].is_array()),
        "agent 3 flew without a landmark range"
    );
    // AND agent 3's flight, stopped now, replays through the controller bit for bit.
    agents[2].stop();
    let log = std::fs::read_dir(&agents[2].logs_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().ends_with(".steps.jsonl"))
        .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_rangedock"))
        .arg("replay")
        .arg(&log)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "replay: {text} {out:?}");
    assert!(text.contains(" 0 differ in what was sent"), "{text}");
}

#[test]
fn stopping_a_leader_makes_its_follower_hold_not_drift() {
    let dir = temp_dir("hold");
    let swarm = start_swarm(&dir, ["px4", "px4", "px4"]);
    let config = mission(&dir);
    leader_stops_then_returns(
        &dir,
        &swarm,
        &config,
        Roles {
            leader: 1,
            follower: 3,
            comes_back: false,
        },
    );
}

/// The vehicle in the middle of a deeper DAG (agent 3 of [`chain_mission`]) lost and regained.
/// On ArduPilot's TCP port a restarted companion is heard again (PX4's onboard UDP link stays
/// latched to the first companion's address, as PX4's does: see the SITL's link module), so
/// the return of a lost vehicle is flown there.
#[test]
fn a_mid_dag_vehicle_that_comes_back_is_followed_again_without_a_restart() {
    let dir = temp_dir("return");
    let swarm = start_chain_swarm(&dir, "ardupilot");
    let config = chain_mission(&dir);
    leader_stops_then_returns(
        &dir,
        &swarm,
        &config,
        Roles {
            leader: 3,
            follower: 4,
            comes_back: true,
        },
    );
}

/// Which service stops, which one follows it, and whether the stopped one comes back.
struct Roles {
    leader: usize,
    follower: usize,
    comes_back: bool,
}

fn leader_stops_then_returns(dir: &Path, swarm: &Swarm, config: &Path, roles: Roles) {
    let Roles {
        leader,
        follower,
        comes_back,
    } = roles;
    let (l, f) = (leader - 1, follower - 1);
    let mut agents: Vec<Agent> = (1..=swarm.urls.len() as u32)
        .map(|id| Agent::start(dir, config, swarm, id))
        .collect();
    wait_all(
        &mut agents[f..=f],
        "engaging -> docking",
        Duration::from_secs(90),
    );
    // The follower on its way: moving at speed towards its place.
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut moving = false;
    while Instant::now() < deadline && !moving {
        let (t0, p0) = latest(&swarm.truth, follower);
        std::thread::sleep(Duration::from_secs(1));
        let (t1, p1) = latest(&swarm.truth, follower);
        moving = t1 > t0 && distance(p0, p1) / (t1 - t0) > 0.3;
    }
    assert!(moving, "vehicle {follower} never moved at > 0.3 m/s");
    // WHEN the leader's service stops (its vehicle goes to its own hold)
    let hold_line = format!("holding: no fresh state from in-neighbour {leader}");
    let holds_before = agents[f].text().matches(&hold_line).count();
    agents[l].stop();
    // THEN the follower, whose in-neighbour it was, holds within the neighbour timeout (1 s) …
    let deadline = Instant::now() + Duration::from_secs(5);
    while agents[f].text().matches(&hold_line).count() == holds_before {
        assert!(
            Instant::now() < deadline,
            "agent {follower} did not hold:\n{}",
            agents[f].text()
        );
        assert!(agents[f].has("rangedock run --agent"));
        std::thread::sleep(Duration::from_millis(50));
    }
    // … and stays put: after the velocity lag has died out, it does not drift.
    std::thread::sleep(Duration::from_secs(2));
    let (t0, p0) = latest(&swarm.truth, follower);
    std::thread::sleep(Duration::from_secs(4));
    let (t1, p1) = latest(&swarm.truth, follower);
    let drift = distance(p0, p1);
    println!(
        "formation e2e: vehicle {follower} moved {drift:.3} m in {:.1} s while holding",
        t1 - t0
    );
    assert!(t1 - t0 > 3.0, "the truth stopped being written");
    assert!(
        drift < 0.1,
        "vehicle {follower} drifted {drift:.3} m while holding"
    );
    // Its setpoints are zero horizontal velocity (the 2-D altitude hold may still act).
    let records = agents[f].records();
    let last: Vec<&serde_json::Value> = records.iter().rev().take(20).collect();
    assert_eq!(last.len(), 20);
    for r in last {
        let sent = r["sent_m_s"].as_array().expect("a setpoint every period");
        let horizontal = sent[0].as_f64().unwrap().hypot(sent[1].as_f64().unwrap());
        assert_eq!(
            horizontal, 0.0,
            "agent {follower} commanded {sent:?} while holding"
        );
    }
    // The agents that do not listen to the leader keep flying (agent 2 in both graphs).
    assert!(
        !agents[1].text().contains("holding:"),
        "agent 2 held:\n{}",
        agents[1].text()
    );
    if !comes_back {
        return;
    }
    // WHEN the leader's service comes back (its vehicle still in the air, in its hold)
    let resumes_before = agents[f].text().matches("all in-neighbours heard").count();
    agents[l] = Agent::start(dir, config, swarm, leader as u32);
    // THEN it takes its vehicle again, and the follower resumes the law without a restart.
    let deadline = Instant::now() + Duration::from_secs(30);
    while agents[f].text().matches("all in-neighbours heard").count() == resumes_before {
        assert!(
            Instant::now() < deadline,
            "agent {follower} did not resume:\n{}\nagent {leader}:\n{}",
            agents[f].text(),
            agents[l].text()
        );
        assert!(agents[f].has("rangedock run --agent"));
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Sends one COMMAND_LONG to vehicle `vehicle`'s autopilot as a ground station (system 255).
fn ground_station_command(swarm: &Swarm, vehicle: usize, command: MavMessage) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let header = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    let mut frame = Vec::new();
    mavlink::write_versioned_msg(&mut frame, MavlinkVersion::V2, header, &command).unwrap();
    let address = swarm.urls[vehicle - 1].trim_start_matches("udpout:");
    socket.send_to(&frame, address).unwrap();
}

/// A vehicle in the middle of the DAG (agent 3 of [`chain_mission`]) that lands ends its
/// mission and says so; its out-neighbour ends its own with `on_abort` instead of holding for a
/// vehicle that will not come back, and its in-neighbours fly on.
#[test]
fn a_mid_dag_vehicle_that_lands_ends_its_followers_missions_cleanly() {
    let dir = temp_dir("landed");
    let swarm = start_chain_swarm(&dir, "px4");
    let config = chain_mission(&dir);
    let mut agents: Vec<Agent> = (1..=4)
        .map(|id| Agent::start(&dir, &config, &swarm, id))
        .collect();
    wait_all(&mut agents, "-> docking", Duration::from_secs(90));
    std::thread::sleep(Duration::from_secs(5));
    // WHEN the pilot lands vehicle 3 (PX4 AUTO.LAND: main mode 4, sub mode 6)
    let land = rangedock::autopilot::translate::command(
        3,
        MavCmd::MAV_CMD_DO_SET_MODE,
        [129.0, 4.0, 6.0, 0.0, 0.0, 0.0, 0.0],
    );
    ground_station_command(&swarm, 3, land);
    // THEN agent 3 ends once its vehicle is down, and agent 4, its out-neighbour, ends too.
    let deadline = Instant::now() + Duration::from_secs(40);
    let ended = |a: &Agent| a.text().contains("mission ended: aborted");
    while !(ended(&agents[2]) && ended(&agents[3])) {
        assert!(
            Instant::now() < deadline,
            "agent 3:\n{}\nagent 4:\n{}",
            agents[2].text(),
            agents[3].text()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(
        agents[2]
            .text()
            .contains("mission ended: aborted: vehicle_landed")
    );
    let fourth = agents[3].text();
    assert!(
        fourth.contains("in-neighbour 3 ended its mission"),
        "{fourth}"
    );
    assert!(
        fourth.contains("mission ended: aborted: neighbour_ended"),
        "{fourth}"
    );
    // Agents 1 and 2 are agent 3's in-neighbours, not its followers: they keep flying.
    for a in &mut agents[..2] {
        assert!(a.has("rangedock run --agent"));
        assert!(!a.text().contains("ended its mission"), "{}", a.text());
    }
}

/// The guard in the SITL: two services whose targets make their vehicles' paths cross
/// (leader 1 from (−3, 8) to p* + (8, 3), follower 2, ranging the leader, from (8, −3) to
/// p* + (3, 8): the straight paths meet at (8, 8)), with a 3 m guard. (Without it the two
/// came 2.12 m close in this SITL run: their take-offs put them at the crossing at slightly
/// different times, so a 2 m guard would not be tested.)
#[test]
fn crossing_paths_in_the_sitl_keep_the_guard_distance() {
    const GUARD_M: f64 = 3.0;
    let dir = temp_dir("crossing");
    let args = ["--start-m", "-3,8,0", "--start-m", "8,-3,0"];
    let swarm = start_vehicles(&dir, &["px4", "px4"], &args);
    let shipped = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("config/realistic-formation-2d.toml"),
    )
    .unwrap();
    let (head, _) = shipped.split_once("[[agents]]").unwrap();
    let text = format!(
        "{head}[[agents]]\nid = 1\noffset_m = [8.0, 3.0]\nexcitation_period_steps = 24\n\
         neighbors = [{{ id = 0, weight = 0.25 }}]\n\n[[agents]]\nid = 2\n\
         offset_m = [3.0, 8.0]\nexcitation_period_steps = 36\n\
         neighbors = [{{ id = 0, weight = 0.25 }}, {{ id = 1, weight = 0.25 }}]\n\n\
         [formation]\nmin_separation_m = {GUARD_M}\n\n[uwb]\nprotocol = \"nlink\"\n\n\
         [service]\nengage = \"auto\"\ntakeoff_alt_m = 2.5\ndocked_threshold_m = 0.2\n\
         docked_hold_s = 3.0\n"
    );
    let config = dir.join("crossing.toml");
    std::fs::write(&config, text).unwrap();
    let mut agents: Vec<Agent> = (1..=2)
        .map(|id| Agent::start(&dir, &config, &swarm, id))
        .collect();
    wait_all(&mut agents, "in formation", Duration::from_secs(120));
    // The closest the two vehicles came, by the simulator's truth (10 Hz rows, per vehicle).
    let rows = truth_rows(&swarm.truth);
    let at = |v: usize| -> Vec<(f64, [f64; 2])> {
        rows.iter()
            .filter(|r| r.1 == v)
            .map(|r| (r.0, [r.2, r.3]))
            .collect()
    };
    let (one, two) = (at(1), at(2));
    let closest = one
        .iter()
        .filter_map(|(t, p)| {
            two.iter()
                .find(|(u, _)| (u - t).abs() < 1e-6)
                .map(|(_, q)| distance(*p, *q))
        })
        .fold(f64::INFINITY, f64::min);
    let guarded = agents[1]
        .text()
        .contains("separation guard: in-neighbour 1");
    println!("formation e2e crossing: closest {closest:.3} m, guard engaged: {guarded}");
    assert!(guarded, "the guard never engaged:\n{}", agents[1].text());
    assert!(
        closest >= GUARD_M - 0.1,
        "the vehicles came {closest:.3} m close (guard {GUARD_M} m)"
    );
}
