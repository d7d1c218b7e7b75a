//! The soak: `rangedock run` at 50 Hz against the SITL for a long simulated flight, with a fault
//! every few minutes, measuring resident memory, panics, how each fault was handled and whether
//! the records are complete. Run by `cargo bench --bench soak` (an hour) and, shortened, by
//! `tests/records_integrity.rs` in CI. Needs `flight.rs` included beside it as `flight`.
//!
//! Time: the service runs on the wall clock (its period, every timeout, the robust estimator's
//! time constants), so the SITL runs at `--speedup 1` and an hour of simulated flight is an hour
//! of wall time. A faster SITL would need a service whose every clock is scaled too, which is not
//! the service that flies.
//!
//! One mission cannot outlive an autopilot reboot (the vehicle boots disarmed: the mission ends,
//! `vehicle_disarmed`), and the SITL injects one estimate jump per run; so the flight is split
//! into `segments` long-lived runs (SITL + service), each ending with a reboot. Within a
//! segment, a fault every `fault_every_s`, in turn: a UWB dropout, a MAVLink loss burst (a UDP
//! relay between the service and the SITL drops datagrams both ways), the segment's estimate
//! jump (later: a longer UWB dropout), a heavier loss burst.

#![allow(dead_code)] // the bench and the CI test each use a part

use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime};

use super::flight::{self, Binaries, Result};

#[derive(Debug, Clone)]
pub struct SoakOptions {
    /// Simulated flight in total (s).
    pub duration_s: f64,
    pub segments: usize,
    pub fault_every_s: f64,
    pub rate_hz: f64,
    /// Where the runs' files go (kept on failure).
    pub dir: std::path::PathBuf,
    pub python: String,
}

/// One injected fault and what the records say about it.
#[derive(Debug, Clone)]
pub struct FaultOutcome {
    /// SITL time (s) of the fault's start.
    pub at_s: f64,
    pub what: String,
    pub handled: bool,
    pub how: String,
}

#[derive(Debug, Clone, Default)]
pub struct SegmentReport {
    pub duration_s: f64,
    /// (seconds since the service started, RSS KiB), once a second.
    pub rss: Vec<(f64, u64)>,
    /// RSS when docking began, at the end (before the reboot), max; KiB.
    pub rss_start_kib: u64,
    pub rss_end_kib: u64,
    pub rss_max_kib: u64,
    /// Least-squares slope of RSS after docking began (KiB per hour).
    pub rss_slope_kib_per_h: f64,
    pub panics: usize,
    pub exit: String,
    pub faults: Vec<FaultOutcome>,
    /// Step records in the log (every one a whole line that parses), and the control periods
    /// the service lived (its last t_s × rate).
    pub step_records: u64,
    pub expected_periods: u64,
    pub step_log_cut_short: bool,
    pub replay_ticks: u64,
    pub replay_mismatches: u64,
    /// The writer's account: (steps, steps lost, frames, frames lost).
    pub writer: Option<(u64, u64, u64, u64)>,
    pub tlog_frames: u64,
    pub tlog_tail_bytes: usize,
    pub pymavlink_messages: u64,
    pub pymavlink_bad: u64,
    /// Largest gap between setpoints as the SITL received them while docking (s).
    pub max_setpoint_gap_s: f64,
    pub problems: Vec<String>,
}

#[derive(Debug, Clone, Default)]
pub struct SoakReport {
    pub segments: Vec<SegmentReport>,
}

impl SoakReport {
    pub fn problems(&self) -> Vec<String> {
        self.segments
            .iter()
            .enumerate()
            .flat_map(|(i, s)| {
                s.problems
                    .iter()
                    .map(move |p| format!("segment {}: {p}", i + 1))
            })
            .collect()
    }

    /// Every segment, then the summary.
    pub fn print(&self) {
        for (i, s) in self.segments.iter().enumerate() {
            print_segment(i, s);
        }
        self.print_summary();
    }

    pub fn print_summary(&self) {
        let all: Vec<&SegmentReport> = self.segments.iter().collect();
        if let (Some(first), Some(last)) = (all.first(), all.last()) {
            let max = all.iter().map(|s| s.rss_max_kib).max().unwrap_or(0);
            let panics: usize = all.iter().map(|s| s.panics).sum();
            let faults: usize = all.iter().map(|s| s.faults.len()).sum();
            let handled: usize = all
                .iter()
                .map(|s| s.faults.iter().filter(|f| f.handled).count())
                .sum();
            println!(
                "soak: {:.0} s simulated in {} segments; RSS start {:.2} MiB, end {:.2} MiB, max {:.2} MiB; {panics} panics; {handled} of {faults} faults handled; {} problems",
                all.iter().map(|s| s.duration_s).sum::<f64>(),
                all.len(),
                first.rss_start_kib as f64 / 1024.0,
                last.rss_end_kib as f64 / 1024.0,
                max as f64 / 1024.0,
                self.problems().len()
            );
        }
    }
}

/// One segment's figures.
pub fn print_segment(i: usize, s: &SegmentReport) {
    println!(
        "segment {}: {:.0} s simulated, exit {}",
        i + 1,
        s.duration_s,
        s.exit
    );
    println!(
        "  RSS start {:.2} MiB, end {:.2} MiB, max {:.2} MiB, slope {:+.1} KiB/h ({} samples)",
        s.rss_start_kib as f64 / 1024.0,
        s.rss_end_kib as f64 / 1024.0,
        s.rss_max_kib as f64 / 1024.0,
        s.rss_slope_kib_per_h,
        s.rss.len()
    );
    println!("  panics: {}", s.panics);
    for f in &s.faults {
        println!(
            "  fault at {:>6.0} s: {:<38} {} — {}",
            f.at_s,
            f.what,
            if f.handled { "handled" } else { "NOT HANDLED" },
            f.how
        );
    }
    println!(
        "  step log: {} records of {} periods ({:.2} %), every line parses{}; replay: {} periods, {} differ",
        s.step_records,
        s.expected_periods,
        100.0 * s.step_records as f64 / s.expected_periods.max(1) as f64,
        if s.step_log_cut_short {
            ", last one cut short"
        } else {
            ""
        },
        s.replay_ticks,
        s.replay_mismatches
    );
    if let Some((steps, steps_lost, frames, frames_lost)) = s.writer {
        println!(
            "  writer: {steps} steps ({steps_lost} lost), {frames} frames ({frames_lost} lost)"
        );
    }
    println!(
        "  tlog: {} whole frames, {} trailing bytes; pymavlink read {} messages, {} BAD_DATA",
        s.tlog_frames, s.tlog_tail_bytes, s.pymavlink_messages, s.pymavlink_bad
    );
    println!(
        "  largest gap between setpoints received while docking: {:.0} ms",
        s.max_setpoint_gap_s * 1e3
    );
    for p in &s.problems {
        println!("  PROBLEM: {p}");
    }
}

/// A fault of the schedule.
#[derive(Debug, Clone, Copy)]
enum Fault {
    UwbDropout { seconds: f64 },
    LossBurst { seconds: f64, pct: f64 },
    EstimateJump,
    Reboot,
}

impl Fault {
    fn describe(self) -> String {
        match self {
            Fault::UwbDropout { seconds } => format!("UWB dropout {seconds:.0} s"),
            Fault::LossBurst { seconds, pct } => {
                format!("MAVLink loss {pct:.0} % both ways, {seconds:.0} s")
            }
            Fault::EstimateJump => "position estimate jump 1 m north".to_owned(),
            Fault::Reboot => "autopilot reboot (3 s silent)".to_owned(),
        }
    }
}

/// The faults of a segment of `length_s`: one every `every_s` from `every_s` on, the reboot
/// 15 s before the end.
fn schedule(length_s: f64, every_s: f64) -> Vec<(f64, Fault)> {
    let cycle = [
        Fault::UwbDropout { seconds: 2.0 },
        Fault::LossBurst {
            seconds: 10.0,
            pct: 30.0,
        },
        Fault::EstimateJump,
        Fault::LossBurst {
            seconds: 5.0,
            pct: 60.0,
        },
    ];
    let reboot_at = length_s - 15.0;
    let mut out = Vec::new();
    let mut jumped = false;
    let mut i = 0;
    let mut t = every_s;
    while t + every_s * 0.5 < reboot_at {
        let mut fault = cycle[i % cycle.len()];
        if matches!(fault, Fault::EstimateJump) {
            if jumped {
                fault = Fault::UwbDropout { seconds: 5.0 };
            }
            jumped = true;
        }
        out.push((t, fault));
        i += 1;
        t += every_s;
    }
    out.push((reboot_at, Fault::Reboot));
    out
}

/// A UDP relay between the service and the SITL that drops datagrams, both ways, inside the
/// loss windows (Unix seconds, percent).
struct LossRelay {
    /// What the service connects to (`udpout:`).
    pub address: SocketAddr,
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl LossRelay {
    fn start(sitl: &str, windows: Vec<(f64, f64, f64)>) -> Result<Self> {
        let front = UdpSocket::bind("127.0.0.1:0").map_err(|e| e.to_string())?;
        let back = UdpSocket::bind("127.0.0.1:0").map_err(|e| e.to_string())?;
        back.connect(sitl).map_err(|e| e.to_string())?;
        for s in [&front, &back] {
            s.set_read_timeout(Some(Duration::from_millis(100)))
                .map_err(|e| e.to_string())?;
        }
        let address = front.local_addr().map_err(|e| e.to_string())?;
        let stop = Arc::new(AtomicBool::new(false));
        let client: Arc<std::sync::Mutex<Option<SocketAddr>>> = Arc::default();
        let windows = Arc::new(windows);
        let (front, back) = (Arc::new(front), Arc::new(back));
        let mut threads = Vec::new();
        for up in [true, false] {
            let (front, back) = (Arc::clone(&front), Arc::clone(&back));
            let (stop, client, windows) =
                (Arc::clone(&stop), Arc::clone(&client), Arc::clone(&windows));
            threads.push(std::thread::spawn(move || {
                let mut rng: u64 = if up {
                    0x9E37_79B9_7F4A_7C15
                } else {
                    0xD1B5_4A32_D192_ED03
                };
                let mut buf = [0u8; 2048];
                while !stop.load(Ordering::Relaxed) {
                    let received = if up {
                        front.recv_from(&mut buf).map(|(n, from)| {
                            if let Ok(mut c) = client.lock() {
                                *c = Some(from);
                            }
                            n
                        })
                    } else {
                        back.recv(&mut buf)
                    };
                    let Ok(n) = received else { continue };
                    let now = unix_now();
                    let pct = windows
                        .iter()
                        .find(|(a, b, _)| now >= *a && now < *b)
                        .map_or(0.0, |w| w.2);
                    // xorshift64
                    rng ^= rng << 13;
                    rng ^= rng >> 7;
                    rng ^= rng << 17;
                    if (rng % 10_000) as f64 / 100.0 < pct {
                        continue;
                    }
                    if up {
                        let _ = back.send(&buf[..n]);
                    } else if let Some(to) = client.lock().ok().and_then(|c| *c) {
                        let _ = front.send_to(&buf[..n], to);
                    }
                }
            }));
        }
        Ok(Self {
            address,
            stop,
            threads,
        })
    }
}

impl Drop for LossRelay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn rss_kib(pid: u32) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = text.lines().find(|l| l.starts_with("VmRSS:"))?;
    line["VmRSS:".len()..]
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

fn slope_per_hour(samples: &[(f64, u64)]) -> f64 {
    let n = samples.len() as f64;
    if n < 2.0 {
        return 0.0;
    }
    let mt = samples.iter().map(|s| s.0).sum::<f64>() / n;
    let mr = samples.iter().map(|s| s.1 as f64).sum::<f64>() / n;
    let num: f64 = samples.iter().map(|s| (s.0 - mt) * (s.1 as f64 - mr)).sum();
    let den: f64 = samples.iter().map(|s| (s.0 - mt).powi(2)).sum();
    if den == 0.0 { 0.0 } else { num / den * 3600.0 }
}

/// Runs the whole soak; `done` sees each segment as it ends.
pub fn run(
    bin: &Binaries,
    o: &SoakOptions,
    done: &mut dyn FnMut(usize, &SegmentReport),
) -> Result<SoakReport> {
    let segments = o.segments.max(1);
    let length_s = o.duration_s / segments as f64;
    if length_s < 60.0 || o.fault_every_s < 15.0 {
        return Err("a segment needs ≥ 60 s and faults ≥ 15 s apart".to_owned());
    }
    let mut report = SoakReport::default();
    for i in 0..segments {
        eprintln!(
            "soak: segment {} of {segments}, {length_s:.0} s, a fault every {:.0} s",
            i + 1,
            o.fault_every_s
        );
        let dir = o.dir.join(format!("segment-{}", i + 1));
        let _ = std::fs::create_dir_all(&dir);
        let s = segment(bin, o, &dir, length_s)?;
        done(i, &s);
        report.segments.push(s);
    }
    Ok(report)
}

fn segment(bin: &Binaries, o: &SoakOptions, dir: &Path, length_s: f64) -> Result<SegmentReport> {
    let plan = schedule(length_s, o.fault_every_s);
    let mut sitl_args: Vec<String> = vec!["--duration-s".into(), format!("{:.0}", length_s + 60.0)];
    for (at, fault) in &plan {
        match fault {
            Fault::UwbDropout { seconds } => {
                sitl_args.push("--uwb-dropout".into());
                sitl_args.push(format!("{at}:{}", at + seconds));
            }
            Fault::EstimateJump => {
                sitl_args.push("--estimate-jump-at-s".into());
                sitl_args.push(at.to_string());
            }
            Fault::Reboot => {
                sitl_args.push("--reboot-at-s".into());
                sitl_args.push(at.to_string());
            }
            Fault::LossBurst { .. } => {}
        }
    }
    // The SITL's clock starts about when it prints READY.
    let sitl = flight::start_sitl(bin, dir, &sitl_args)?;
    let sitl_epoch = unix_now();
    let windows: Vec<(f64, f64, f64)> = plan
        .iter()
        .filter_map(|(at, f)| match f {
            Fault::LossBurst { seconds, pct } => {
                Some((sitl_epoch + at, sitl_epoch + at + seconds, *pct))
            }
            _ => None,
        })
        .collect();
    let relay = LossRelay::start(&sitl.local, windows)?;
    let logs = dir.join("logs");
    let config = dir.join("mission.toml");
    std::fs::write(
        &config,
        flight::mission_text(
            &format!("udpout:{}", relay.address),
            &sitl.uwb_link,
            &logs,
            1.0 / o.rate_hz,
            &format!(
                "on_docked = \"hold\"\non_abort = \"hold\"\n# Never \"docked\": the law flies the whole segment.\ndocked_hold_s = 1000000.0\nmission_timeout_s = {:.0}",
                length_s + 600.0
            ),
        ),
    )
    .map_err(|e| e.to_string())?;
    let mut service = flight::start_service(bin, dir, &config, None)?;
    let service_epoch = unix_now();
    let pid = service.pid();
    // Sample RSS once a second until the service exits.
    let mut rss = Vec::new();
    let started = Instant::now();
    let deadline = length_s + 90.0;
    let mut docking_at: Option<f64> = None;
    let status = loop {
        if let Some(status) = service.child.try_wait().map_err(|e| e.to_string())? {
            break status;
        }
        let t = started.elapsed().as_secs_f64();
        if t > deadline {
            let _ = service.signal("TERM");
            break service.wait_exit(Duration::from_secs(10))?;
        }
        if let Some(kib) = rss_kib(pid) {
            rss.push((t, kib));
        }
        if docking_at.is_none() && service.log().contains("-> docking") {
            docking_at = Some(t);
        }
        std::thread::sleep(Duration::from_secs(1));
    };
    let status = service.wait_exit(Duration::from_secs(10)).unwrap_or(status);
    drop(relay);
    let log = service.log();
    let sitl_log = std::fs::read_to_string(&sitl.log).unwrap_or_default();
    let mut r = SegmentReport {
        duration_s: length_s,
        exit: status
            .code()
            .map_or_else(|| format!("{status}"), |c| format!("code {c}")),
        ..SegmentReport::default()
    };
    r.panics = log.matches("panicked").count() + sitl_log.matches("panicked").count();
    if r.panics > 0 {
        r.problems.push(format!("{} panics", r.panics));
    }
    let reboot_at = plan
        .iter()
        .find(|(_, f)| matches!(f, Fault::Reboot))
        .map_or(length_s, |(t, _)| *t);
    // RSS: from docking until the reboot (service seconds ≈ SITL seconds − the start offset).
    let offset = service_epoch - sitl_epoch;
    let from = docking_at.unwrap_or(0.0);
    let steady: Vec<(f64, u64)> = rss
        .iter()
        .copied()
        .filter(|(t, _)| *t >= from && *t + offset < reboot_at)
        .collect();
    r.rss_start_kib = steady.first().map_or(0, |s| s.1);
    r.rss_end_kib = steady.last().map_or(0, |s| s.1);
    r.rss_max_kib = rss.iter().map(|s| s.1).max().unwrap_or(0);
    r.rss_slope_kib_per_h = slope_per_hour(&steady);
    r.rss = rss;
    if docking_at.is_none() {
        r.problems.push("never began docking".to_owned());
    }
    // Records.
    let (steps_path, tlog_path) = flight::log_files(&logs)?;
    let steps = flight::check_step_log(&steps_path);
    let records = match steps {
        Ok(check) => {
            r.step_log_cut_short = check.cut_short;
            check.records
        }
        Err(e) => {
            r.problems.push(e);
            Vec::new()
        }
    };
    r.step_records = records.len() as u64;
    let last_t = records
        .last()
        .and_then(|v| v["t_s"].as_f64())
        .unwrap_or(0.0);
    r.expected_periods = (last_t * o.rate_hz).round() as u64;
    match flight::replay(bin, &steps_path) {
        Ok((ticks, mismatches, _)) => {
            r.replay_ticks = ticks;
            r.replay_mismatches = mismatches;
            if mismatches > 0 || ticks != r.step_records {
                r.problems.push(format!(
                    "replay: {ticks} periods of {} records, {mismatches} differ",
                    r.step_records
                ));
            }
        }
        Err(e) => r.problems.push(e),
    }
    r.writer = flight::records_closed(&log);
    match r.writer {
        Some((steps, steps_lost, frames, frames_lost)) => {
            if steps_lost + frames_lost > 0 || steps != r.step_records {
                r.problems.push(format!(
                    "writer: {steps} steps ({steps_lost} lost), {frames} frames ({frames_lost} lost); the log holds {} records",
                    r.step_records
                ));
            }
        }
        None => r
            .problems
            .push("no `records closed` line: the writer did not close the files".to_owned()),
    }
    if (r.step_records as f64) < 0.99 * r.expected_periods as f64 {
        r.problems.push(format!(
            "{} step records for {} periods",
            r.step_records, r.expected_periods
        ));
    }
    match flight::check_tlog(&tlog_path) {
        Ok(t) => {
            r.tlog_frames = t.frames;
            r.tlog_tail_bytes = t.tail_bytes;
            if t.tail_bytes > 0 {
                r.problems
                    .push(format!("tlog ends in {} stray bytes", t.tail_bytes));
            }
        }
        Err(e) => r.problems.push(format!("tlog: {e}")),
    }
    match flight::pymavlink_read(&o.python, &tlog_path) {
        Ok(p) => {
            r.pymavlink_messages = p.messages;
            r.pymavlink_bad = p.bad_data;
            if p.bad_data > 0 || p.messages != r.tlog_frames {
                r.problems.push(format!(
                    "pymavlink read {} messages and {} BAD_DATA of {} frames",
                    p.messages, p.bad_data, r.tlog_frames
                ));
            }
        }
        Err(e) => r.problems.push(e),
    }
    if r.writer.is_some_and(|w| w.2 != r.tlog_frames) {
        r.problems.push(format!(
            "the writer took {:?} frames, the tlog holds {}",
            r.writer.map(|w| w.2),
            r.tlog_frames
        ));
    }
    // Setpoints as received, while docking and before the reboot (a loss burst thins them).
    let received: Vec<f64> = flight::setpoint_times(&sitl.setpoints)
        .into_iter()
        .filter(|t| *t >= service_epoch + from + 2.0 && *t < sitl_epoch + reboot_at)
        .collect();
    r.max_setpoint_gap_s = received.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    let truth = flight::truth_rows(&sitl.truth);
    // Faults: what the records say.
    for (i, (at, fault)) in plan.iter().enumerate() {
        let next = plan.get(i + 1).map_or(length_s, |n| n.0);
        let outcome = judge(
            *at, *fault, next, offset, &records, &truth, &received, sitl_epoch, &log, o.rate_hz,
        );
        if !outcome.handled {
            r.problems
                .push(format!("{} at {at:.0} s: {}", outcome.what, outcome.how));
        }
        r.faults.push(outcome);
    }
    drop(sitl);
    Ok(r)
}

/// Records whose service time falls in the SITL-time window [a, b).
fn between(records: &[serde_json::Value], offset: f64, a: f64, b: f64) -> Vec<&serde_json::Value> {
    records
        .iter()
        .filter(|r| {
            r["t_s"]
                .as_f64()
                .is_some_and(|t| t + offset >= a && t + offset < b)
        })
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn judge(
    at: f64,
    fault: Fault,
    next: f64,
    offset: f64,
    records: &[serde_json::Value],
    truth: &[[f64; 4]],
    received: &[f64],
    sitl_epoch: f64,
    log: &str,
    rate_hz: f64,
) -> FaultOutcome {
    let stepping = |a: f64, b: f64| {
        between(records, offset, a, b)
            .iter()
            .filter(|r| !r["k"].is_null())
            .count()
    };
    let error_at = |t: f64| {
        truth
            .iter()
            .find(|row| row[0] >= t)
            .map_or(f64::NAN, flight::docking_error)
    };
    let (handled, how) = match fault {
        Fault::UwbDropout { seconds } => {
            // Inside the dropout, clear of its edges (the two clocks' offset is known to
            // about a tenth of a second).
            let during = between(records, offset, at + 0.8, at + seconds - 0.3);
            let stale = during
                .iter()
                .filter(|r| r["failsafe"] == "range_stale")
                .count();
            let moving = during
                .iter()
                .filter(|r| {
                    r["failsafe"] == "range_stale"
                        && r["sent_m_s"] != serde_json::json!([0.0, 0.0, 0.0])
                })
                .count();
            let stepped = during.iter().filter(|r| !r["k"].is_null()).count();
            let after = stepping(at + seconds + 1.0, next);
            (
                stale > 0 && moving == 0 && stepped == 0 && after > 0,
                format!(
                    "range_stale in {stale} periods (zero velocity, law not stepped: {}), law resumed for {after} periods after",
                    moving == 0 && stepped == 0
                ),
            )
        }
        Fault::LossBurst { seconds, pct } => {
            let got = received
                .iter()
                .filter(|t| **t >= sitl_epoch + at && **t < sitl_epoch + at + seconds)
                .count();
            let expected = seconds * rate_hz;
            let during = between(records, offset, at, at + seconds);
            let lost_link = during
                .iter()
                .filter(|r| r["failsafe"] == "link_lost")
                .count();
            let stepped = during.iter().filter(|r| !r["k"].is_null()).count();
            let after = stepping(at + seconds, next);
            (
                got > 0 && after > 0,
                format!(
                    "the SITL received {got} setpoints of {expected:.0} sent ({:.0} %, {pct:.0} % dropped); law stepped {stepped} periods during, link_lost {lost_link}; docking went on ({after} periods after)",
                    100.0 * got as f64 / expected
                ),
            )
        }
        Fault::EstimateJump => {
            // The autopilot's estimate moves by 1 m: until the estimator re-anchors, the vehicle
            // docks 1 m off. Handled: the law keeps flying and the true error is coming back
            // (below 3/4 of the jump by the next fault).
            let before = error_at(at - 1.0);
            let peak = truth
                .iter()
                .filter(|row| row[0] >= at && row[0] < next)
                .map(flight::docking_error)
                .fold(0.0, f64::max);
            let mid = error_at(at + (next - at) / 2.0);
            let later = error_at(next - 1.0);
            let after = stepping(at + 1.0, next);
            (
                after > 0 && later < 0.75,
                format!(
                    "true docking error {before:.2} m before, peak {peak:.2} m, {mid:.2} m {:.0} s and {later:.2} m {:.0} s after; the law kept stepping ({after} periods)",
                    (next - at) / 2.0,
                    next - 1.0 - at
                ),
            )
        }
        Fault::Reboot => {
            // Silent: position_stale after its 0.5 s, link_lost after 3 s without a heartbeat.
            // Clear of the silence's end, as for the dropout: the record of the mission's end
            // (the rebooted autopilot's first heartbeat says disarmed) can fall right on it.
            let silent = between(records, offset, at + 0.8, at + 3.0 - 0.3);
            let stopped = silent
                .iter()
                .filter(|r| r["failsafe"] == "position_stale" || r["failsafe"] == "link_lost")
                .count();
            let moving = silent
                .iter()
                .filter(|r| {
                    !r["k"].is_null() || r["sent_m_s"] != serde_json::json!([0.0, 0.0, 0.0])
                })
                .count();
            let ended = log.contains("the vehicle disarmed during the mission")
                && log.contains("vehicle_disarmed");
            (
                stopped > 0 && moving == 0 && ended,
                format!(
                    "zero velocity, law not stepped while silent ({stopped} periods of position_stale / link_lost, {moving} otherwise), then the mission ended: vehicle_disarmed ({ended})"
                ),
            )
        }
    };
    FaultOutcome {
        at_s: at,
        what: fault.describe(),
        handled,
        how,
    }
}
