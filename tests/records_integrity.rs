//! Nothing lost (issue 12, items 4 and 5): after SIGTERM, SIGKILL and a full disk the step log
//! and the tlog are valid up to their last whole record (every step-log line parses and
//! replays; pymavlink reads the whole tlog), and a service that cannot log keeps flying, says so
//! once and counts what it lost. Plus 90 s of the soak (`cargo bench --bench soak` runs
//! the hour). Real processes against `rangedock-sitl`, as in `tests/service_sitl.rs`; the full
//! disk is `RLIMIT_FSIZE`, set on the running service with `prlimit --pid` (no root needed).

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::io::Cursor;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant, SystemTime};

#[path = "support/flight.rs"]
mod flight;
#[path = "../sitl/tests/support/python.rs"]
mod peers_python;
#[path = "support/soak.rs"]
mod soak;

use flight::Binaries;

fn binaries() -> Binaries {
    Binaries::beside(env!("CARGO_BIN_EXE_rangedock")).unwrap()
}

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

/// The SITL, a mission at `period_s` landing when docked, and the service started.
fn fly(name: &str, period_s: f64) -> (std::path::PathBuf, flight::Sitl, flight::Service, Binaries) {
    let bin = binaries();
    let dir = flight::temp_dir(name);
    let sitl = flight::start_sitl(&bin, &dir, &[]).unwrap();
    let config = dir.join("mission.toml");
    std::fs::write(
        &config,
        flight::mission_text(
            &format!("udpout:{}", sitl.local),
            &sitl.uwb_link,
            &dir.join("logs"),
            period_s,
            "on_docked = \"land\"\nlanding = \"plain\"",
        ),
    )
    .unwrap();
    let service = flight::start_service(&bin, &dir, &config, None).unwrap();
    (dir, sitl, service, bin)
}

/// Waits until the step log holds `n` records in which the law stepped.
fn wait_core_steps(logs: &Path, n: usize) {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let stepped = flight::log_files(logs)
            .ok()
            .and_then(|(steps, _)| flight::check_step_log(&steps).ok())
            .map_or(0, |c| {
                c.records.iter().filter(|r| !r["k"].is_null()).count()
            });
        if stepped >= n {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "the law stepped only {stepped} times"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The tlog as pymavlink reads it: every frame, nothing it cannot parse.
fn assert_pymavlink_reads_all(tlog: &Path, frames: u64) {
    let python = peers_python::python(&["pymavlink"]);
    let read = flight::pymavlink_read(&python, tlog).unwrap();
    assert_eq!(
        read.bad_data,
        0,
        "pymavlink found bad data in {}",
        tlog.display()
    );
    assert_eq!(
        read.messages, frames,
        "pymavlink read {} messages of {frames} frames",
        read.messages
    );
}

#[test]
fn a_step_log_cut_short_replays_up_to_its_last_whole_record() {
    let golden =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/sitl-px4-dock.steps.jsonl");
    let text = std::fs::read_to_string(golden).unwrap();
    let whole =
        rangedock::service::replay::replay_from(Cursor::new(&text), Path::new("whole")).unwrap();
    assert!(!whole.truncated_tail && whole.ticks > 100);
    // A kill inside the last write: the last line stops half way, with no newline.
    let last_start = text.trim_end().rfind('\n').unwrap() + 1;
    let cut = &text[..last_start + (text.len() - last_start) / 2];
    let report =
        rangedock::service::replay::replay_from(Cursor::new(cut), Path::new("cut")).unwrap();
    assert!(report.truncated_tail);
    assert_eq!(report.ticks, whole.ticks - 1);
    assert_eq!(report.mismatches, 0);
    // The same half line anywhere else is an error naming its line, not a tolerated tail.
    let middle = format!("{cut}\n{}", &text[last_start..]);
    let error = rangedock::service::replay::replay_from(Cursor::new(middle), Path::new("middle"))
        .unwrap_err()
        .to_string();
    let line = text[..last_start].lines().count() + 1;
    assert!(error.contains(&format!("middle:{line}:")), "{error}");
}

#[test]
fn sigterm_leaves_every_record_whole_and_accounted_for() {
    let (dir, _sitl, mut service, bin) = fly("sigterm", 0.02);
    service
        .wait_for("-> docking", Duration::from_secs(60))
        .unwrap();
    wait_core_steps(&dir.join("logs"), 100);
    service.signal("TERM").unwrap();
    let status = service.wait_exit(Duration::from_secs(10)).unwrap();
    assert_eq!(status.code(), Some(0), "{}", service.log());
    let log = service.log();
    let (steps_path, tlog_path) = flight::log_files(&dir.join("logs")).unwrap();
    // Every line whole and parsing, none cut short after a clean stop.
    let steps = flight::check_step_log(&steps_path).unwrap();
    assert!(!steps.cut_short);
    // The writer's account matches the files exactly: nothing lost, nothing half written.
    let (taken, steps_lost, frames, frames_lost) =
        flight::records_closed(&log).unwrap_or_else(|| panic!("no `records closed`:\n{log}"));
    assert_eq!((steps_lost, frames_lost), (0, 0), "{log}");
    assert_eq!(steps.records.len() as u64, taken);
    let tlog = flight::check_tlog(&tlog_path).unwrap();
    assert_eq!(tlog.tail_bytes, 0);
    assert_eq!(tlog.frames, frames);
    assert_eq!(tlog.last_setpoint, Some([0.0, 0.0, 0.0]));
    assert_pymavlink_reads_all(&tlog_path, frames);
    let (ticks, mismatches, cut) = flight::replay(&bin, &steps_path).unwrap();
    assert_eq!((ticks, mismatches, cut), (taken, 0, false));
}

#[test]
fn sigkill_leaves_the_records_valid_up_to_the_last_whole_record() {
    let (dir, _sitl, mut service, bin) = fly("sigkill", 0.02);
    service
        .wait_for("-> docking", Duration::from_secs(60))
        .unwrap();
    wait_core_steps(&dir.join("logs"), 100);
    // Not a synchronisation: a deliberate, run-dependent phase within the writer's
    // quarter-second cycle, so that runs kill it mid-drain as well as between drains.
    std::thread::sleep(Duration::from_millis(u64::from(std::process::id() % 250)));
    service.signal("KILL").unwrap();
    let status = service.wait_exit(Duration::from_secs(10)).unwrap();
    assert_eq!(status.code(), None, "killed by a signal");
    let (steps_path, tlog_path) = flight::log_files(&dir.join("logs")).unwrap();
    // Every line parses but, at most, a last one without its newline.
    let steps = flight::check_step_log(&steps_path).unwrap();
    assert!(steps.records.len() > 100);
    let (ticks, mismatches, cut) = flight::replay(&bin, &steps_path).unwrap();
    assert_eq!(ticks, steps.records.len() as u64);
    assert_eq!(mismatches, 0);
    assert_eq!(cut, steps.cut_short);
    // The tlog: whole frames, at most the last one cut short; pymavlink reads every whole one.
    let tlog = flight::check_tlog(&tlog_path).unwrap();
    assert!(tlog.frames > 500, "{} frames", tlog.frames);
    assert_pymavlink_reads_all(&tlog_path, tlog.frames);
}

#[test]
fn a_full_disk_loses_whole_records_counts_them_and_the_flight_goes_on() {
    let period_s = 0.1;
    let (dir, sitl, mut service, bin) = fly("fulldisk", period_s);
    let logs = dir.join("logs");
    service
        .wait_for("-> docking", Duration::from_secs(60))
        .unwrap();
    wait_core_steps(&logs, 10);
    // WHEN the files may grow only a little more (RLIMIT_FSIZE on the running service: writes
    // past it fail with EFBIG, after SIGXFSZ, which kills a process that does not handle it)
    let (steps_path, tlog_path) = flight::log_files(&logs).unwrap();
    let size = |p: &Path| std::fs::metadata(p).unwrap().len();
    // Past the smaller file by 16 KiB: that one fills a few seconds later, the larger one can
    // grow no more at once (which is larger depends on the streams the autopilot sends).
    let (steps_at_limit, tlog_at_limit) = (size(&steps_path), size(&tlog_path));
    let limit = steps_at_limit.min(tlog_at_limit) + 16 * 1024;
    let status = Command::new("prlimit")
        .args(["--pid", &service.pid().to_string()])
        .arg(format!("--fsize={limit}:{limit}"))
        .status()
        .expect("prlimit (util-linux) is needed to limit the service's file size");
    assert!(status.success());
    let limited_at = unix_now();
    // THEN the mission still docks and lands, finishing normally
    let status = service.wait_exit(Duration::from_secs(120)).unwrap();
    let log = service.log();
    assert_eq!(status.code(), Some(0), "{log}");
    assert!(log.contains("docking -> docked"), "{log}");
    let truth = flight::truth_rows(&sitl.truth);
    let docked = truth
        .iter()
        .rev()
        .find(|r| -r[3] > 1.0)
        .expect("never airborne");
    let error = flight::docking_error(docked);
    assert!(error < 0.3, "true docking error {error} m");
    // and the setpoints never waited for the disk: received at the service's rate throughout
    let received: Vec<f64> = flight::setpoint_times(&sitl.setpoints)
        .into_iter()
        .filter(|t| *t >= limited_at)
        .collect();
    let span = received.last().unwrap() - limited_at;
    let gap = received.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    assert!(
        span > 5.0,
        "the limit hit {span} s before the end: it must hit mid-flight"
    );
    assert!(
        gap < 0.5,
        "a {gap} s gap between setpoints after the disk filled"
    );
    assert!(
        received.len() as f64 >= 0.9 * span / period_s,
        "{} setpoints in {span} s",
        received.len()
    );
    // It said so once, and counted the lost records.
    assert_eq!(
        log.matches("cannot write the flight records").count(),
        1,
        "{log}"
    );
    let (taken, steps_lost, frames, frames_lost) = flight::records_closed(&log).unwrap();
    assert!(steps_lost > 0 && frames_lost > 0, "{log}");
    let counted: u64 = log
        .lines()
        .rev()
        .find_map(|l| l.split("records dropped ").nth(1))
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("no counters line:\n{log}"));
    assert!(counted > 0, "{log}");
    // The files stop at the limit, every record in them whole: the step log is a replayable
    // prefix of the flight, the tlog every frame that fitted.
    assert!(size(&steps_path) <= limit.max(steps_at_limit));
    assert!(size(&tlog_path) <= limit.max(tlog_at_limit));
    let steps = flight::check_step_log(&steps_path).unwrap();
    assert!(!steps.cut_short);
    assert_eq!(steps.records.len() as u64, taken - steps_lost);
    let last_t = steps.records.last().unwrap()["t_s"].as_f64().unwrap();
    let first_t = steps.records.first().unwrap()["t_s"].as_f64().unwrap();
    let flown = std::fs::read_to_string(&sitl.setpoints)
        .unwrap()
        .lines()
        .count();
    assert!(
        last_t - first_t < (taken as f64) * period_s - 5.0,
        "the step log was not cut: {last_t} s of {flown} setpoints"
    );
    let (ticks, mismatches, cut) = flight::replay(&bin, &steps_path).unwrap();
    assert_eq!(
        (ticks, mismatches, cut),
        (steps.records.len() as u64, 0, false)
    );
    let tlog = flight::check_tlog(&tlog_path).unwrap();
    assert_eq!(tlog.tail_bytes, 0);
    assert_eq!(tlog.frames, frames - frames_lost);
    assert_pymavlink_reads_all(&tlog_path, tlog.frames);
}

/// 90 s of the soak: one segment, a fault every 15 s, ending with a reboot.
#[test]
fn soak_ninety_seconds_with_faults_keeps_memory_flat_and_records_complete() {
    let bin = binaries();
    let dir = flight::temp_dir("soak");
    let o = soak::SoakOptions {
        // 90 s at a fault every 15 s: four faults and the reboot, the shortest soak that has
        // every kind (the hour-long one is `cargo bench --bench soak`).
        duration_s: 90.0,
        segments: 1,
        fault_every_s: 15.0,
        rate_hz: 50.0,
        dir: dir.clone(),
        python: peers_python::python(&["pymavlink"]),
    };
    let report = soak::run(&bin, &o, &mut |_, _| {}).unwrap();
    report.print();
    let s = &report.segments[0];
    assert_eq!(s.panics, 0);
    assert!(s.faults.len() >= 5, "{:?}", s.faults);
    assert!(s.faults.iter().all(|f| f.handled), "{:?}", s.faults);
    // Memory: no growth beyond 1 MiB from docking to the end (an allocator settling, not a leak).
    assert!(s.rss_start_kib > 0);
    assert!(
        s.rss_end_kib <= s.rss_start_kib + 1024,
        "RSS {} → {} KiB",
        s.rss_start_kib,
        s.rss_end_kib
    );
    assert!(s.step_records > 3000 && s.pymavlink_messages > 5_000);
    assert!(report.problems().is_empty(), "{:#?}", report.problems());
    let _ = std::fs::remove_dir_all(dir);
}
