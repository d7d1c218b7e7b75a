//! Fleet benchmark: N `rangedock run --agent ID` services flying formation against one
//! `rangedock-sitl --vehicles N` swarm in real time, for N = 3, 5 and 10. Prints a markdown
//! table; asserts nothing.
//!
//! ```text
//! cargo build --release --workspace        # rangedock and rangedock-sitl
//! cargo bench --bench fleet
//! cargo bench --bench fleet -- --sizes 10 --hold-s 20   # one size, a longer window
//! ```
//!
//! The missions: N = 3 is the shipped `config/realistic-formation-2d.toml` (two layers: agent 3
//! ranges to agents 1 and 2 only); N = 10 is `config/formation-10.toml` (four layers) and N = 5
//! its agents 1–5 (two layers). The SITL is set up as `tests/formation_sitl.rs` sets it up (PX4
//! personality over loopback UDP, UWB σ = 0.1 m with 2 % NLOS outliers, the missions' drifting
//! position estimates, every agent without a landmark edge blocked from the landmark), with the
//! mission's `[sim]` starts.
//!
//! Per size: the time from the services' start until every one has logged "in formation"; then,
//! over `--hold-s` seconds of station keeping (default 10):
//! - the true error of every vehicle from landmark + x_i*, from the SITL's `--truth-out` CSV:
//!   worst (any vehicle, any sample), median (all samples), and the worst per layer;
//! - CPU (% of one core, utime + stime from `/proc/PID/stat` over the window) and RSS
//!   (`/proc/PID/status` VmRSS every 250 ms, its median) per service: median over the
//!   services and the largest; the SITL's CPU;
//! - the shared radio's load: the companions' `V2_EXTENSION` broadcasts per second and the
//!   copies the SITL relayed to the other links, from the totals it logs every 2 s;
//! - simulated over wall time across the window (1.00 = the SITL kept real time).
//!
//! Every child is killed when the bench ends, also on a panic, and bounded on its own: the SITL
//! by `--duration-s`, each service by `timeout -s KILL`.

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

type Result<T> = std::result::Result<T, String>;

/// What to run.
struct Options {
    sizes: Vec<usize>,
    hold_s: f64,
    /// Longest wait for every agent to be in formation (s).
    form_timeout_s: f64,
}

fn options() -> Result<Options> {
    let mut o = Options {
        sizes: vec![3, 5, 10],
        hold_s: 10.0,
        form_timeout_s: 240.0,
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| args.next().ok_or(format!("{name} needs a value"));
        match a.as_str() {
            // cargo bench passes this to harness = false benches.
            "--bench" => {}
            "--hold-s" => o.hold_s = value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?,
            "--timeout-s" => {
                o.form_timeout_s = value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?;
            }
            "--sizes" => {
                o.sizes = value(&a)?
                    .split(',')
                    .map(|s| s.trim().parse::<usize>().map_err(|e| format!("{a}: {e}")))
                    .collect::<Result<_>>()?;
            }
            other => {
                return Err(format!(
                    "unknown argument {other:?}; flags: --sizes 3,5,10, --hold-s S, --timeout-s S"
                ));
            }
        }
    }
    if !o.sizes.iter().all(|n| [3, 5, 10].contains(n)) || o.hold_s.is_nan() || o.hold_s <= 0.0 {
        return Err("--sizes takes 3, 5 and 10; --hold-s must be > 0".to_owned());
    }
    Ok(o)
}

// ---------------------------------------------------------------------------------------------
// Processes

/// Children killed (SIGKILL) and reaped on drop, in reverse start order: also on a panic. A
/// child run under `timeout` is killed by its own pid first.
#[derive(Default)]
struct Procs {
    children: Vec<(String, Child, Option<u32>)>,
}

impl Procs {
    fn add(&mut self, name: &str, child: Child, inner: Option<u32>) {
        self.children.push((name.to_owned(), child, inner));
    }

    /// Fails if a child has exited.
    fn check_alive(&mut self) -> Result<()> {
        for (name, child, _) in &mut self.children {
            if let Ok(Some(status)) = child.try_wait() {
                return Err(format!("{name} exited early ({status})"));
            }
        }
        Ok(())
    }
}

impl Drop for Procs {
    fn drop(&mut self) {
        for (_, child, inner) in self.children.iter_mut().rev() {
            if let Some(pid) = inner {
                let _ = Command::new("kill")
                    .args(["-KILL", &pid.to_string()])
                    .stderr(Stdio::null())
                    .status();
            }
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// The process `timeout` started (its only child).
fn inner_pid(wrapper: u32) -> Result<u32> {
    let path = format!("/proc/{wrapper}/task/{wrapper}/children");
    let deadline = Instant::now() + Duration::from_secs(5);
    while Instant::now() < deadline {
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        if let Some(pid) = text.split_whitespace().next().and_then(|p| p.parse().ok()) {
            return Ok(pid);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Err(format!(
        "no child under timeout ({path}): the service exited at once?"
    ))
}

struct Binaries {
    rangedock: PathBuf,
    sitl: PathBuf,
}

/// `target/release/rangedock` is built by `cargo bench` itself; the SITL, another package of
/// the workspace, is built here if it is missing.
fn binaries() -> Result<Binaries> {
    let rangedock = PathBuf::from(env!("CARGO_BIN_EXE_rangedock"));
    let sitl = rangedock.with_file_name("rangedock-sitl");
    if !sitl.exists() {
        eprintln!("{} missing: building it", sitl.display());
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
        let status = Command::new(cargo)
            .args(["build", "--release", "-p", "rangedock-sitl"])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .status()
            .map_err(|e| format!("cargo build: {e}"))?;
        if !status.success() || !sitl.exists() {
            return Err(format!(
                "cannot build {}: run `cargo build --release --workspace`",
                sitl.display()
            ));
        }
    }
    Ok(Binaries { rangedock, sitl })
}

fn scratch_dir(name: &str) -> Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!("rangedock-fleet-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    Ok(dir)
}

// ---------------------------------------------------------------------------------------------
// The mission

/// One agent of the flown mission.
struct AgentPlan {
    id: usize,
    offset_m: [f64; 2],
    start_m: [f64; 2],
    layer: usize,
    ranges_landmark: bool,
}

/// The mission flown at one size.
struct Plan {
    label: String,
    landmark_m: [f64; 2],
    agents: Vec<AgentPlan>,
    /// The mission file the services read.
    text: String,
}

fn pair(value: Option<&toml::Value>) -> Result<[f64; 2]> {
    let a = value.and_then(|v| v.as_array()).ok_or("not an array")?;
    let f = |i: usize| {
        a.get(i)
            .and_then(|x| x.as_float().or_else(|| x.as_integer().map(|n| n as f64)))
            .ok_or("not a number")
    };
    Ok([f(0)?, f(1)?])
}

/// The shipped mission for `n` vehicles (agents with id ≤ n), with the service sections every
/// vehicle shares, as the formation end-to-end test flies it.
fn plan(n: usize) -> Result<Plan> {
    let (file, label) = match n {
        3 => ("realistic-formation-2d.toml", "realistic-formation-2d"),
        5 => ("formation-10.toml", "formation-10, agents 1–5"),
        _ => ("formation-10.toml", "formation-10"),
    };
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config")
        .join(file);
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut table: toml::Table = toml::from_str(&text).map_err(|e| format!("{file}: {e}"))?;
    let agents = table
        .get_mut("agents")
        .and_then(|a| a.as_array_mut())
        .ok_or("no [[agents]]")?;
    agents.retain(|a| a.get("id").and_then(|v| v.as_integer()).unwrap_or(0) as usize <= n);
    if let Some(starts) = table
        .get_mut("sim")
        .and_then(|s| s.get_mut("start_m"))
        .and_then(|s| s.as_table_mut())
    {
        starts.retain(|id, _| id.parse::<usize>().is_ok_and(|id| id <= n));
    }
    let sim = table.get("sim").ok_or("no [sim]")?;
    let landmark_m = pair(sim.get("landmark_m"))?;
    let starts = sim.get("start_m").ok_or("no sim.start_m")?.clone();
    let mut plans: Vec<AgentPlan> = Vec::new();
    for a in table["agents"].as_array().into_iter().flatten() {
        let id = a.get("id").and_then(|v| v.as_integer()).ok_or("agent id")? as usize;
        let neighbours: Vec<usize> = a
            .get("neighbors")
            .and_then(|v| v.as_array())
            .into_iter()
            .flatten()
            .filter_map(|e| e.get("id").and_then(|v| v.as_integer()))
            .map(|v| v as usize)
            .collect();
        let layer = 1 + neighbours
            .iter()
            .map(|k| plans.iter().find(|p| p.id == *k).map_or(0, |p| p.layer))
            .max()
            .unwrap_or(0);
        plans.push(AgentPlan {
            id,
            offset_m: pair(a.get("offset_m"))?,
            start_m: pair(starts.get(id.to_string()))?,
            layer,
            ranges_landmark: neighbours.contains(&0),
        });
    }
    let mut text = toml::to_string(&table).map_err(|e| e.to_string())?;
    text.push_str(
        "\n[uwb]\nprotocol = \"nlink\"\n\n[service]\nengage = \"auto\"\ntakeoff_alt_m = 2.5\n\
         docked_threshold_m = 0.2\ndocked_hold_s = 3.0\n",
    );
    Ok(Plan {
        label: label.to_owned(),
        landmark_m,
        agents: plans,
        text,
    })
}

// ---------------------------------------------------------------------------------------------
// The swarm and the services

/// A running N-vehicle SITL.
struct Swarm {
    pid: u32,
    /// `udpout:` URL of each vehicle's MAVLink socket.
    urls: Vec<String>,
    tags: Vec<PathBuf>,
    truth: PathBuf,
    log: PathBuf,
    /// Each vehicle's first remote, held open until its service's first datagram.
    _sinks: Vec<UdpSocket>,
}

fn start_swarm(
    bin: &Binaries,
    dir: &Path,
    plan: &Plan,
    bound_s: f64,
    procs: &mut Procs,
) -> Result<Swarm> {
    let n = plan.agents.len();
    let tags: Vec<PathBuf> = (1..=n).map(|i| dir.join(format!("tag{i}"))).collect();
    let sinks = (0..n)
        .map(|_| UdpSocket::bind("127.0.0.1:0").map_err(|e| e.to_string()))
        .collect::<Result<Vec<_>>>()?;
    let log = dir.join("sitl.log");
    let [ln, le] = plan.landmark_m;
    let mut command = Command::new(&bin.sitl);
    command
        .args([
            "--autopilot",
            "px4",
            "--vehicles",
            &n.to_string(),
            "--seed",
            "7",
        ])
        .args(["--landmark-m", &format!("{ln},{le},0")])
        .args(["--uwb-noise-std-m", "0.1", "--uwb-outlier-prob", "0.02"])
        .args(["--pos-white-std-m", "0.005", "--pos-markov-std-m", "0.03"])
        .args([
            "--pos-markov-tau-s",
            "2",
            "--pos-drift-m-per-sqrt-s",
            "0.005",
        ])
        .args([
            "--udp-bind",
            "127.0.0.1:0",
            "--duration-s",
            &format!("{bound_s:.0}"),
        ])
        .arg("--truth-out")
        .arg(dir.join("truth.csv"))
        .stdout(Stdio::piped())
        .stderr(Stdio::from(
            std::fs::File::create(&log).map_err(|e| e.to_string())?,
        ));
    for (a, (tag, sink)) in plan.agents.iter().zip(tags.iter().zip(&sinks)) {
        let [sn, se] = a.start_m;
        command.args(["--start-m", &format!("{sn},{se},0")]);
        command.arg("--uwb-link").arg(tag);
        let remote = sink.local_addr().map_err(|e| e.to_string())?;
        command.args(["--udp-remote", &remote.to_string()]);
        if !a.ranges_landmark {
            command.args(["--uwb-blocked", &format!("{}-0", a.id)]);
        }
    }
    let mut child = command
        .spawn()
        .map_err(|e| format!("{}: {e}", bin.sitl.display()))?;
    let pid = child.id();
    let stdout = child.stdout.take().ok_or("no SITL stdout")?;
    procs.add("rangedock-sitl", child, None);
    let mut urls = vec![String::new(); n];
    for e in rangedock::demo::wait_for_sitl(stdout, Duration::from_secs(30))? {
        if let Some(url) = urls.get_mut(usize::from(e.vehicle).wrapping_sub(1)) {
            *url = format!("udpout:{}", e.address);
        }
    }
    if urls.iter().any(|u| u.is_empty()) {
        return Err(format!("MAVLINK lines: {urls:?}"));
    }
    Ok(Swarm {
        pid,
        urls,
        tags,
        truth: dir.join("truth.csv"),
        log,
        _sinks: sinks,
    })
}

/// Starts agent `id`'s service under `timeout`; returns its pid and its log.
fn start_agent(
    bin: &Binaries,
    dir: &Path,
    config: &Path,
    swarm: &Swarm,
    id: usize,
    (bound_s, procs): (f64, &mut Procs),
) -> Result<(u32, PathBuf)> {
    let log = dir.join(format!("agent{id}.log"));
    let stderr = std::fs::File::create(&log).map_err(|e| e.to_string())?;
    let child = Command::new("timeout")
        .args(["-s", "KILL", &format!("{bound_s:.0}")])
        .arg(&bin.rangedock)
        .args(["run", "--agent", &id.to_string(), "--config"])
        .arg(config)
        .arg("--set")
        .arg(format!("autopilot.url={}", swarm.urls[id - 1]))
        .arg("--set")
        .arg(format!("uwb.port={}", swarm.tags[id - 1].display()))
        .arg("--set")
        .arg(format!(
            "service.log_dir={}",
            dir.join(format!("logs{id}")).display()
        ))
        .stdout(Stdio::null())
        .stderr(Stdio::from(stderr))
        .spawn()
        .map_err(|e| format!("timeout {}: {e}", bin.rangedock.display()))?;
    let inner = inner_pid(child.id());
    procs.add(&format!("agent {id}"), child, inner.as_ref().ok().copied());
    let inner = inner.map_err(|e| {
        let said = std::fs::read_to_string(&log).unwrap_or_default();
        format!("agent {id}: {e} {}", said.trim())
    })?;
    Ok((inner, log))
}

/// Waits until every log says "in formation"; returns when each did (s after `started`).
fn wait_formed(
    logs: &[PathBuf],
    started: Instant,
    timeout_s: f64,
    procs: &mut Procs,
) -> Result<Vec<f64>> {
    let mut formed: Vec<Option<f64>> = vec![None; logs.len()];
    while formed.iter().any(Option::is_none) {
        let now = started.elapsed().as_secs_f64();
        if now > timeout_s {
            let missing: Vec<usize> = (0..logs.len()).filter(|i| formed[*i].is_none()).collect();
            return Err(format!(
                "agents (index) {missing:?} not in formation after {now:.0} s"
            ));
        }
        for (f, log) in formed.iter_mut().zip(logs) {
            if f.is_none() && std::fs::read_to_string(log).is_ok_and(|t| t.contains("in formation"))
            {
                *f = Some(now);
            }
        }
        procs.check_alive()?;
        std::thread::sleep(Duration::from_millis(200));
    }
    Ok(formed.into_iter().flatten().collect())
}

// ---------------------------------------------------------------------------------------------
// /proc sampling

/// utime + stime (clock ticks), from `/proc/PID/stat`.
fn cpu_ticks(pid: u32) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let close = text.rfind(')')?;
    // Fields after the name start at field 3 (state); utime and stime are fields 14 and 15.
    let fields: Vec<&str> = text[close + 2..].split_whitespace().collect();
    Some(fields.get(11)?.parse::<u64>().ok()? + fields.get(12)?.parse::<u64>().ok()?)
}

fn rss_mib(pid: u32) -> Option<f64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = text.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kib: f64 = line["VmRSS:".len()..]
        .split_whitespace()
        .next()?
        .parse()
        .ok()?;
    Some(kib / 1024.0)
}

fn clock_ticks_per_s() -> f64 {
    Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .ok()
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(100.0)
}

/// Per process over the window: CPU (% of one core) and median RSS (MiB).
struct Usage {
    cpu_pct: Vec<f64>,
    rss_mib: Vec<f64>,
    wall_s: f64,
}

/// Samples `pids` for `duration_s`.
fn measure(pids: &[u32], duration_s: f64, procs: &mut Procs) -> Result<Usage> {
    let tck = clock_ticks_per_s();
    let before: Vec<u64> = pids.iter().map(|p| cpu_ticks(*p).unwrap_or(0)).collect();
    let started = Instant::now();
    let mut rss: Vec<Vec<f64>> = vec![Vec::new(); pids.len()];
    while started.elapsed().as_secs_f64() < duration_s {
        for (samples, p) in rss.iter_mut().zip(pids) {
            samples.extend(rss_mib(*p));
        }
        procs.check_alive()?;
        std::thread::sleep(Duration::from_millis(250));
    }
    let wall_s = started.elapsed().as_secs_f64();
    let cpu_pct = pids
        .iter()
        .zip(&before)
        .map(|(p, b)| cpu_ticks(*p).unwrap_or(0).saturating_sub(*b) as f64 / tck / wall_s * 100.0)
        .collect();
    Ok(Usage {
        cpu_pct,
        rss_mib: rss.iter().map(|s| median(s)).collect(),
        wall_s,
    })
}

fn median(values: &[f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn max(values: &[f64]) -> f64 {
    values.iter().copied().fold(f64::NAN, f64::max)
}

// ---------------------------------------------------------------------------------------------
// What the SITL wrote

/// Every truth row: (t_s, vehicle, north, east).
fn truth_rows(path: &Path) -> Vec<(f64, usize, f64, f64)> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| {
            let v: Vec<f64> = l
                .split(',')
                .map(|x| x.trim().parse().ok())
                .collect::<Option<_>>()?;
            (v.len() == 5).then(|| (v[0], v[1] as usize, v[2], v[3]))
        })
        .collect()
}

fn latest_truth_s(path: &Path) -> f64 {
    truth_rows(path).last().map_or(f64::NAN, |r| r.0)
}

/// True errors over [from_s, to_s]: every sample's, and the worst per layer.
struct Errors {
    worst_m: f64,
    median_m: f64,
    worst_vehicle: usize,
    by_layer: Vec<f64>,
}

fn errors(plan: &Plan, truth: &Path, from_s: f64, to_s: f64) -> Result<Errors> {
    let layers = plan.agents.iter().map(|a| a.layer).max().unwrap_or(0);
    let mut by_layer = vec![0.0f64; layers];
    let mut all = Vec::new();
    let (mut worst_m, mut worst_vehicle) = (0.0f64, 0);
    for (t, v, n, e) in truth_rows(truth) {
        let Some(a) = plan.agents.iter().find(|a| a.id == v) else {
            continue;
        };
        if t < from_s || t > to_s {
            continue;
        }
        let target = [
            plan.landmark_m[0] + a.offset_m[0],
            plan.landmark_m[1] + a.offset_m[1],
        ];
        let error = (n - target[0]).hypot(e - target[1]);
        all.push(error);
        by_layer[a.layer - 1] = by_layer[a.layer - 1].max(error);
        if error > worst_m {
            (worst_m, worst_vehicle) = (error, v);
        }
    }
    if all.len() < 50 * plan.agents.len() {
        return Err(format!("{} truth rows in [{from_s}, {to_s}] s", all.len()));
    }
    Ok(Errors {
        worst_m,
        median_m: median(&all),
        worst_vehicle,
        by_layer,
    })
}

/// The relay's totals the SITL logged: (time_s, broadcasts, copies).
fn relay_totals(log: &Path) -> Vec<(f64, f64, f64)> {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    text.lines()
        .filter(|l| l.contains("mesh relay totals"))
        .filter_map(|l| {
            let field = |key: &str| -> Option<f64> {
                let rest = &l[l.find(&format!("{key}="))? + key.len() + 1..];
                rest.split_whitespace().next()?.parse().ok()
            };
            Some((field("time_s")?, field("broadcasts")?, field("copies")?))
        })
        .collect()
}

/// Broadcasts and relayed copies per second across [from_s, to_s] (the reports inside it).
fn radio_rates(log: &Path, from_s: f64, to_s: f64) -> Result<(f64, f64)> {
    let inside: Vec<_> = relay_totals(log)
        .into_iter()
        .filter(|r| r.0 >= from_s && r.0 <= to_s)
        .collect();
    let (Some(a), Some(b)) = (inside.first(), inside.last()) else {
        return Err("no relay totals in the window".to_owned());
    };
    if b.0 - a.0 < 1.0 {
        return Err("relay totals span < 1 s".to_owned());
    }
    let dt = b.0 - a.0;
    Ok(((b.1 - a.1) / dt, (b.2 - a.2) / dt))
}

// ---------------------------------------------------------------------------------------------
// One size

/// What one size measured.
struct Row {
    n: usize,
    label: String,
    layers: usize,
    formed_s: f64,
    /// The agent that was last in formation.
    last_agent: usize,
    errors: Errors,
    service_cpu_pct: Vec<f64>,
    service_rss_mib: Vec<f64>,
    sitl_cpu_pct: f64,
    broadcasts_per_s: f64,
    copies_per_s: f64,
    real_time: f64,
    load: String,
}

fn load_average() -> String {
    let text = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    text.split_whitespace()
        .take(3)
        .collect::<Vec<_>>()
        .join(" ")
}

fn run_size(bin: &Binaries, o: &Options, n: usize) -> Result<Row> {
    let plan = plan(n)?;
    let dir = scratch_dir(&format!("n{n}"))?;
    let config = dir.join("formation.toml");
    std::fs::write(&config, &plan.text).map_err(|e| e.to_string())?;
    let bound_s = o.form_timeout_s + o.hold_s + 60.0;
    let mut procs = Procs::default();
    let swarm = start_swarm(bin, &dir, &plan, bound_s, &mut procs)?;
    let started = Instant::now();
    let mut pids = Vec::new();
    let mut logs = Vec::new();
    for a in &plan.agents {
        let (pid, log) = start_agent(bin, &dir, &config, &swarm, a.id, (bound_s, &mut procs))?;
        pids.push(pid);
        logs.push(log);
    }
    let formed = wait_formed(&logs, started, o.form_timeout_s, &mut procs)
        .map_err(|e| format!("N = {n}: {e}; logs in {}", dir.display()))?;
    let from_s = latest_truth_s(&swarm.truth);
    pids.push(swarm.pid);
    let usage = measure(&pids, o.hold_s, &mut procs)?;
    let to_s = latest_truth_s(&swarm.truth);
    let load = load_average();
    drop(procs);
    let errors = errors(&plan, &swarm.truth, from_s, to_s)?;
    let (broadcasts_per_s, copies_per_s) = radio_rates(&swarm.log, from_s, to_s)?;
    let (last, formed_s) = formed
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or((0, f64::NAN), |(i, t)| (i, *t));
    let _ = std::fs::remove_dir_all(&dir);
    Ok(Row {
        n,
        label: plan.label.clone(),
        layers: errors.by_layer.len(),
        formed_s,
        last_agent: plan.agents[last].id,
        errors,
        service_cpu_pct: usage.cpu_pct[..n].to_vec(),
        service_rss_mib: usage.rss_mib[..n].to_vec(),
        sitl_cpu_pct: usage.cpu_pct[n],
        broadcasts_per_s,
        copies_per_s,
        real_time: (to_s - from_s) / usage.wall_s,
        load,
    })
}

// ---------------------------------------------------------------------------------------------
// Report

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_owned())
        })
        .unwrap_or_else(|| "unknown CPU".to_owned());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{cores} CPUs ({cpu})")
}

fn print_table(rows: &[Row], o: &Options) {
    println!();
    println!(
        "{}; {} s of station keeping after all are in formation",
        machine(),
        o.hold_s
    );
    println!();
    println!(
        "| N | mission | layers | all in formation | worst / median true error | worst per layer | \
         CPU per service, median / max | RSS per service, median / max | SITL CPU | \
         radio: broadcasts/s (relayed copies/s) | sim / wall | load average after |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let layers: Vec<String> = r
            .errors
            .by_layer
            .iter()
            .map(|e| format!("{e:.3}"))
            .collect();
        println!(
            "| {} | {} | {} | {:.1} s (agent {}) | {:.3} m (vehicle {}) / {:.3} m | {} m | \
             {:.2} / {:.2} % | {:.1} / {:.1} MiB | {:.1} % | {:.0} ({:.0}) | {:.3} | {} |",
            r.n,
            r.label,
            r.layers,
            r.formed_s,
            r.last_agent,
            r.errors.worst_m,
            r.errors.worst_vehicle,
            r.errors.median_m,
            layers.join(" / "),
            median(&r.service_cpu_pct),
            max(&r.service_cpu_pct),
            median(&r.service_rss_mib),
            max(&r.service_rss_mib),
            r.sitl_cpu_pct,
            r.broadcasts_per_s,
            r.copies_per_s,
            r.real_time,
            r.load,
        );
    }
}

fn main() {
    let o = match options() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("fleet: {e}");
            std::process::exit(2);
        }
    };
    let bin = match binaries() {
        Ok(b) => b,
        Err(e) => {
            eprintln!("fleet: {e}");
            std::process::exit(1);
        }
    };
    println!("load average before: {}", load_average());
    let bench_started = Instant::now();
    let mut rows = Vec::new();
    for &n in &o.sizes {
        match run_size(&bin, &o, n) {
            Ok(row) => {
                eprintln!(
                    "N = {n}: done after {:.0} s",
                    bench_started.elapsed().as_secs_f64()
                );
                rows.push(row);
            }
            Err(e) => eprintln!("N = {n}: {e}"),
        }
    }
    print_table(&rows, &o);
    println!();
    println!("bench took {:.0} s", bench_started.elapsed().as_secs_f64());
}
