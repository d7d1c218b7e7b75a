//! `rangedock run` end to end against the SITL stub autopilot (`rangedock-sitl`): real
//! processes, MAVLink over loopback UDP (PX4 personality) or TCP (ArduPilot personality), the
//! UWB tag on a real pseudo-terminal. Ports are picked free at run time; every wait is on an
//! observable condition with a deadline.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

#[path = "../sitl/tests/support/python.rs"]
mod peers_python;
use peers_python::python;
mod support;
use support::sitl_flight::*;

/// `on_docked = "land"` with the autopilot's precision landing (`sitl_args` enable it on
/// ArduPilot; the PX4 SITL has it): LANDING_TARGET on the estimate, touchdown on the docking
/// point.
fn dock_and_land(autopilot: &str, sitl_args: &[&str]) {
    let dir = temp_dir(&format!("dock-{autopilot}"));
    let sitl = start_sitl(&dir, autopilot, sitl_args);
    let config = precise_landing(mission(&dir, &sitl, MISSION_2D));
    // A take-off altitude that differs from every default (the mission's and the SITL's
    // 2.5 m): PX4 reads NAV_TAKEOFF's altitude as AMSL, ArduPilot as above home.
    let text = std::fs::read_to_string(&config).unwrap().replace(
        "takeoff_alt_m = 2.5",
        &format!("takeoff_alt_m = {TAKEOFF_ALT_M}"),
    );
    std::fs::write(&config, text).unwrap();
    let mut run = start_service(&dir, &config);
    // WHEN the service engages on its own and docks
    let status = run.wait_exit(Duration::from_secs(120));
    // THEN it finishes cleanly within the stated tolerance of the true docking point
    assert!(status.success(), "{status}:\n{}", run.log());
    let log = run.log();
    assert!(log.contains("docking -> docked"), "{log}");
    assert!(log.contains("precision landing: the autopilot's"), "{log}");
    assert!(log.contains("docked -> landing"), "{log}");
    assert_touchdown_within(&sitl, 0.2, &format!("e2e {autopilot}"), &log);
    // It climbed to the mission's take-off altitude (the 2-D law then holds it).
    let highest = truth_rows(&sitl.truth)
        .iter()
        .map(|p| -p[2])
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        (highest - TAKEOFF_ALT_M).abs() < 0.4,
        "highest true altitude {highest} m, take-off altitude {TAKEOFF_ALT_M} m"
    );
    // The take-off is vertical: where the vehicle first moves sideways, docking has begun, and
    // by then it is at the take-off altitude (never docking from the ground).
    let rows = truth_rows(&sitl.truth);
    let start = rows[0];
    let moved = rows
        .iter()
        .find(|p| ((p[0] - start[0]).powi(2) + (p[1] - start[1]).powi(2)).sqrt() > 0.3)
        .expect("the vehicle never moved sideways");
    assert!(
        (-moved[2] - TAKEOFF_ALT_M).abs() < 0.4,
        "at {} m when docking began",
        -moved[2]
    );
    // and its setpoints never exceeded U, and replay reproduces them
    for r in records(&dir) {
        if let Some(v) = r["sent_m_s"].as_array() {
            let speed: f64 = v
                .iter()
                .map(|x| x.as_f64().unwrap().powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(speed <= 0.75 + 1e-9, "{speed}");
        }
    }
    // One NAV_TAKEOFF: ArduCopter stays landed for 3.0 s after its ACK (spool-up, throttle
    // slew), and a re-send meanwhile is refused (issue: the confirmation raced it).
    assert_eq!(sent_count(&dir, "Takeoff"), 1, "{log}");
    assert_replays_exactly(&dir);
}

/// The mission at `path` with `landing = "precision"` (the shared missions land plainly).
fn precise_landing(path: PathBuf) -> PathBuf {
    let text = std::fs::read_to_string(&path).unwrap();
    let precise = text.replace("landing = \"plain\"", "landing = \"precision\"");
    assert_ne!(text, precise, "the shared mission no longer lands plainly");
    std::fs::write(&path, precise).unwrap();
    path
}

/// The 2-D missions' touchdown (waited for in the truth) within `tolerance_m` of the true
/// docking point; `log` for the failure message.
fn assert_touchdown_within(sitl: &Sitl, tolerance_m: f64, label: &str, log: &str) {
    let landed = touchdown(&sitl.truth, Duration::from_secs(20));
    let error = docking_error(landed, [6.0, -3.0, 0.0], 2);
    println!("{label}: touchdown {error:.3} m from the true docking point");
    assert!(
        error < tolerance_m,
        "touchdown {error} m from the docking point\n{log}"
    );
}

#[test]
fn docks_a_2d_mission_on_px4_and_lands() {
    dock_and_land("px4", &[]);
}

#[test]
fn docks_a_2d_mission_on_ardupilot_and_lands() {
    dock_and_land(
        "ardupilot",
        &["--param", "PLND_ENABLED=1", "--param", "PLND_TYPE=1"],
    );
}

/// A 3-D mission on `autopilot` that holds after docking, flown to its exit: the docking point
/// is 4 m above the ground-level anchor (down = −4). Hold (not land), so the vehicle stays
/// where it docked and the last true position judges the docking point: a fly-through would
/// not pass.
fn dock_3d_and_hold(name: &str, autopilot: &str) -> (PathBuf, Sitl, Run) {
    let dir = temp_dir(name);
    let sitl = start_sitl(&dir, autopilot, &[]);
    let config = mission(&dir, &sitl, "dimension = 3\noffset_m = [6.0, -3.0, -4.0]");
    let text = std::fs::read_to_string(&config)
        .unwrap()
        .replace("on_docked = \"land\"", HOLD_3S);
    std::fs::write(&config, text).unwrap();
    let mut run = start_service(&dir, &config);
    let status = run.wait_exit(Duration::from_secs(150));
    assert!(status.success(), "{status}:\n{}", run.log());
    (dir, sitl, run)
}

#[test]
fn docks_a_3d_mission_on_px4() {
    let (dir, sitl, run) = dock_3d_and_hold("dock-3d", "px4");
    let error = docking_error(last_truth(&sitl.truth), [6.0, -3.0, -4.0], 3);
    assert!(error < 0.5, "true docking error {error} m\n{}", run.log());
    assert!(run.log().contains("docking -> docked"));
    assert!(
        run.log().contains("vehicle mode AUTO.LOITER"),
        "{}",
        run.log()
    );
    assert_replays_exactly(&dir);
}

/// `on_docked = "hold"` with rangedock's own hold cut to 3 s (default 10 s).
const HOLD_3S: &str = "on_docked = \"hold\"\ndocked_hold_after_s = 3.0";

/// Field defect: "hold" on ArduCopter was LOITER, which flies the throttle stick as a climb
/// rate; with the channel at its minimum (no RC) the vehicle sank to the ground after docking.
/// Now rangedock holds it on its estimate of the docking point, then hands it to BRAKE.
#[test]
fn docks_a_3d_mission_on_ardupilot_and_the_vehicle_stays_where_it_docked() {
    let (dir, sitl, run) = dock_3d_and_hold("dock-3d-ardupilot", "ardupilot");
    let log = run.log();
    assert!(log.contains("docking -> docked"), "{log}");
    assert!(log.contains("vehicle mode BRAKE"), "{log}");
    // rangedock kept sending setpoints on the docking point after "docked".
    let records = records(&dir);
    let docked = records
        .iter()
        .position(|r| r["phase"] == "docked")
        .expect("a docked period");
    let held = records[docked..]
        .iter()
        .filter(|r| r["phase"] == "docked" && !r["sent_m_s"].is_null() && !r["k"].is_null())
        .count();
    assert!(held >= 25, "{held} periods held on the estimate");
    // Four more seconds of the SITL's flight after rangedock exited: the vehicle is still there.
    let exited_at = truth_timed(&sitl.truth).last().unwrap().0;
    wait_until(Duration::from_secs(30), || {
        truth_timed(&sitl.truth)
            .last()
            .is_some_and(|(t, _)| *t > exited_at + 4.0)
    });
    let error = docking_error(last_truth(&sitl.truth), [6.0, -3.0, -4.0], 3);
    assert!(
        error < 0.5,
        "true docking error 4 s after exit {error} m\n{log}"
    );
    assert_replays_exactly(&dir);
}

/// Field defect: with a shipped mission (no `system_id`) a second sender on the UDP port whose
/// heartbeat came first (system 42, claiming to be an armed PX4 in OFFBOARD, streaming
/// positions) was pinned and "docked", while the real vehicle never moved.
#[test]
fn a_spoofer_heard_first_is_not_flown_with_the_shipped_mission() {
    let dir = temp_dir("spoofer");
    let port = free_udp_port();
    let sitl = start_sitl_for(&dir, "px4", &[], Some(port));
    let spoofer = Spoofer::start(port);
    let shipped = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("config/sitl-px4.toml"),
    )
    .unwrap();
    assert!(
        !shipped.contains("system_id"),
        "the shipped mission names no system"
    );
    let text = shipped
        .lines()
        .map(|line| match line.split_once('=') {
            Some((key, _)) if key.trim() == "url" => format!("url = \"{}\"", sitl.url),
            Some((key, _)) if key.trim() == "port" => {
                format!("port = \"{}\"", sitl.uwb_link.display())
            }
            Some((key, _)) if key.trim() == "log_dir" => {
                format!("log_dir = \"{}\"", dir.join("logs").display())
            }
            _ => line.to_owned(),
        })
        .collect::<Vec<_>>()
        .join("\n");
    let config = dir.join("mission.toml");
    std::fs::write(&config, text).unwrap();
    // The spoofer is on the port before the service listens.
    wait_until(Duration::from_secs(5), || spoofer.sent() > 20);
    let mut run = start_service(&dir, &config);
    let status = run.wait_exit(Duration::from_secs(120));
    let log = run.log();
    assert!(status.success(), "{status}:\n{log}");
    assert!(log.contains("flying the autopilot of system 1"), "{log}");
    assert!(log.contains("vehicle 1 found"), "{log}");
    assert!(!log.contains("vehicle 42 found"), "{log}");
    let error = docking_error(last_truth(&sitl.truth), [6.0, -3.0, 0.0], 2);
    assert!(error < 0.3, "true docking error {error} m\n{log}");
}

/// A second MAVLink sender on the service's UDP port: system 42, an armed PX4 in OFFBOARD,
/// in the air, at 20 Hz.
struct Spoofer {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    sent: std::sync::Arc<std::sync::atomic::AtomicU64>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Spoofer {
    fn start(port: u16) -> Self {
        use mavlink::dialects::common::{
            EXTENDED_SYS_STATE_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot,
            MavLandedState, MavMessage, MavModeFlag, MavState, MavType,
        };
        use std::sync::atomic::Ordering;
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let sent = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let (stop_flag, counter) = (stop.clone(), sent.clone());
        let thread = std::thread::spawn(move || {
            let socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
            let header = mavlink::MavHeader {
                system_id: 42,
                component_id: 1,
                sequence: 0,
            };
            let messages = |n: u64| {
                [
                    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                        custom_mode: 6 << 16,
                        mavtype: MavType::MAV_TYPE_QUADROTOR,
                        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
                        base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                            | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                        system_status: MavState::MAV_STATE_ACTIVE,
                        mavlink_version: 3,
                    }),
                    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                        time_boot_ms: (n * 50) as u32,
                        z: -2.5,
                        ..Default::default()
                    }),
                    MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                        landed_state: MavLandedState::MAV_LANDED_STATE_IN_AIR,
                        ..Default::default()
                    }),
                ]
            };
            let mut n = 0u64;
            while !stop_flag.load(Ordering::Relaxed) {
                let mut datagram = Vec::new();
                for message in messages(n) {
                    mavlink::write_versioned_msg(
                        &mut datagram,
                        mavlink::MavlinkVersion::V2,
                        header,
                        &message,
                    )
                    .unwrap();
                }
                // Refused while nothing listens yet: it keeps trying.
                let _ = socket.send_to(&datagram, ("127.0.0.1", port));
                n += 1;
                counter.fetch_add(1, Ordering::Relaxed);
                std::thread::sleep(Duration::from_millis(50));
            }
        });
        Self {
            stop,
            sent,
            thread: Some(thread),
        }
    }

    fn sent(&self) -> u64 {
        self.sent.load(std::sync::atomic::Ordering::Relaxed)
    }
}

impl Drop for Spoofer {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

#[test]
fn uwb_dropout_holds_the_vehicle_and_the_mission_still_docks() {
    let dir = temp_dir("dropout");
    // The tag goes silent for 3 s while the vehicle is on its way.
    let sitl = start_sitl(&dir, "px4", &["--uwb-dropout", "14:17"]);
    let config = mission(&dir, &sitl, MISSION_2D);
    let mut run = start_service(&dir, &config);
    let status = run.wait_exit(Duration::from_secs(120));
    assert!(status.success(), "{status}:\n{}", run.log());
    let records = records(&dir);
    let stale: Vec<&serde_json::Value> = records
        .iter()
        .filter(|r| r["failsafe"] == "range_stale")
        .collect();
    assert!(stale.len() >= 20, "{} range_stale periods", stale.len());
    for r in &stale {
        assert_eq!(r["k"], serde_json::Value::Null, "the law must not step");
        assert_eq!(r["sent_m_s"], serde_json::json!([0.0, 0.0, 0.0]));
    }
    assert!(run.log().contains("failsafe cleared"));
    let error = docking_error(last_truth(&sitl.truth), [6.0, -3.0, 0.0], 2);
    assert!(error < 0.3, "true docking error {error} m");
}

#[test]
fn pilot_override_stops_commanding_and_resumes_on_re_engage() {
    let dir = temp_dir("override");
    let sitl = start_sitl(&dir, "px4", &[]);
    let config = mission(&dir, &sitl, MISSION_2D);
    let mut run = start_service(&dir, &config);
    run.wait_for("engaging -> docking", Duration::from_secs(60));
    // WHEN the pilot switches to POSCTL mid-mission
    pilot_command(&sitl, px4_set_mode(3.0, 0.0));
    run.wait_for("docking -> paused", Duration::from_secs(5));
    // THEN the service stops sending docking setpoints (only zero velocity, for re-engage)
    wait_until(Duration::from_secs(10), || {
        records(&dir)
            .iter()
            .filter(|r| r["phase"] == "paused")
            .count()
            >= 20
    });
    let paused: Vec<serde_json::Value> = records(&dir)
        .into_iter()
        .filter(|r| r["phase"] == "paused")
        .collect();
    assert!(paused.len() >= 20);
    // PX4 keeps a zero stream (so OFFBOARD can be re-engaged); no docking step, no motion.
    assert!(
        paused
            .iter()
            .all(|r| r["k"].is_null() && r["sent_m_s"] == serde_json::json!([0.0, 0.0, 0.0]))
    );
    // WHEN the pilot re-engages OFFBOARD, THEN docking resumes and completes
    pilot_command(&sitl, px4_set_mode(6.0, 0.0));
    run.wait_for("re-engaged", Duration::from_secs(5));
    let status = run.wait_exit(Duration::from_secs(120));
    assert!(status.success(), "{}", run.log());
    assert!(run.log().contains("docking -> docked"));
}

#[test]
fn sigterm_sends_a_zero_setpoint_flushes_logs_and_exits_zero() {
    let dir = temp_dir("sigterm");
    let sitl = start_sitl(&dir, "px4", &[]);
    let config = mission(&dir, &sitl, MISSION_2D);
    let mut run = start_service(&dir, &config);
    run.wait_for("engaging -> docking", Duration::from_secs(60));
    // Mid-mission: the law has been flying for a few seconds.
    wait_until(Duration::from_secs(20), || {
        records(&dir).iter().filter(|r| !r["k"].is_null()).count() >= 30
    });
    let kill = Command::new("kill")
        .args(["-TERM", &run.child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = run.wait_exit(Duration::from_secs(10));
    assert_eq!(status.code(), Some(0), "{}", run.log());
    // After the exit every step-log line parses (flushed per line, nothing half written).
    let text = std::fs::read_to_string(step_log(&dir)).unwrap();
    for (i, line) in text.lines().enumerate() {
        assert!(
            serde_json::from_str::<serde_json::Value>(line).is_ok(),
            "line {} does not parse: {line}",
            i + 1
        );
    }
    assert!(text.lines().count() > 30);
    // The last setpoint on the wire is zero velocity (read back from the telemetry log).
    let tlog = std::fs::read_dir(dir.join("logs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "tlog"))
        .unwrap();
    let mut bytes = Vec::new();
    std::fs::File::open(&tlog)
        .unwrap()
        .read_to_end(&mut bytes)
        .unwrap();
    let last = last_setpoint(&bytes).expect("no setpoint in the tlog");
    assert_eq!(last, [0.0, 0.0, 0.0]);
    // An independent reader, pymavlink, opens the tlog too (required in CI).
    let python = python(&["pymavlink"]);
    let script = r#"
import sys
from pymavlink import mavutil
m = mavutil.mavlink_connection(sys.argv[1])
n = 0
last = None
while True:
    msg = m.recv_match()
    if msg is None:
        break
    n += 1
    if msg.get_type() == 'SET_POSITION_TARGET_LOCAL_NED':
        last = (msg.vx, msg.vy, msg.vz)
print(n, last)
"#;
    let out = Command::new(python)
        .args(["-c", script])
        .arg(&tlog)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let count: usize = text.split_whitespace().next().unwrap().parse().unwrap();
    assert!(count > 100, "pymavlink read only {count} messages");
    assert!(text.contains("(0.0, 0.0, 0.0)"), "{text}");
}

#[test]
fn autopilot_reboot_stops_the_vehicle_and_the_link_recovers() {
    let dir = temp_dir("reboot");
    // The autopilot goes silent for 3 s while docking, then boots fresh (disarmed).
    let sitl = start_sitl(
        &dir,
        "ardupilot",
        &["--reboot-at-s", "14", "--reboot-silence-s", "3"],
    );
    let config = mission(&dir, &sitl, MISSION_2D);
    let mut run = start_service(&dir, &config);
    run.wait_for("engaging -> docking", Duration::from_secs(60));
    // THEN the silence is a lost link: zero velocity, the law not stepped …
    run.wait_for("failsafe link_lost", Duration::from_secs(30));
    // … and after the reboot the vehicle talks again, disarmed: that ends the mission with its
    // own reason (not a pilot override that waits until the mission timeout).
    run.wait_for(
        "the vehicle disarmed during the mission",
        Duration::from_secs(30),
    );
    assert_eq!(run.wait_exit(Duration::from_secs(10)).code(), Some(3));
    assert!(run.log().contains("vehicle_disarmed"), "{}", run.log());
    let records = records(&dir);
    let lost: Vec<&serde_json::Value> = records
        .iter()
        .filter(|r| r["failsafe"] == "link_lost")
        .collect();
    assert!(!lost.is_empty());
    assert!(lost.iter().all(|r| r["k"].is_null()));
}

/// Walks a tlog (big-endian u64 µs timestamp + one MAVLink 2 frame, repeated) and returns the
/// velocity of the last SET_POSITION_TARGET_LOCAL_NED (id 84). Parsed by hand from the wire
/// layout, independently of the code that wrote it.
fn last_setpoint(bytes: &[u8]) -> Option<[f32; 3]> {
    let mut at = 0;
    let mut last = None;
    while at + 8 + 12 <= bytes.len() {
        let frame = &bytes[at + 8..];
        assert_eq!(frame[0], 0xFD, "not a MAVLink 2 frame at offset {at}");
        let payload_len = usize::from(frame[1]);
        let signed = frame[2] & 1 == 1;
        let message_id = u32::from(frame[7]) | u32::from(frame[8]) << 8 | u32::from(frame[9]) << 16;
        let payload = &frame[10..10 + payload_len];
        if message_id == 84 {
            // Wire order: time_boot_ms, x, y, z, vx, vy, vz, … (MAVLink 2 may trim trailing zeros).
            let mut full = payload.to_vec();
            full.resize(53, 0);
            let f = |o: usize| f32::from_le_bytes([full[o], full[o + 1], full[o + 2], full[o + 3]]);
            last = Some([f(16), f(20), f(24)]);
        }
        at += 8 + 12 + payload_len + if signed { 13 } else { 0 };
    }
    last
}

#[test]
fn bad_config_is_rejected_before_any_mavlink_traffic() {
    let dir = temp_dir("badconfig");
    let listener = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    listener
        .set_read_timeout(Some(Duration::from_millis(500)))
        .unwrap();
    let cases = [
        ("gamma = 400.0", "gains.gamma"),
        ("engage = \"sometimes\"", "service.engage"),
        ("protocol = \"morse\"", "uwb.protocol"),
    ];
    for (bad, key) in cases {
        let text = format!(
            "[mission]\ndimension = 2\noffset_m = [6.0, -3.0]\nperiod_s = 0.1\nmax_speed_m_s = 0.75\n\
             [gains]\n{gains}\nbeta = 2.0\nc = 1.0\n[excitation]\nperiod_steps = 36\n\
             [autopilot]\nurl = \"udpout:127.0.0.1:{port}\"\n[uwb]\nport = \"/dev/null\"\n{protocol}\n\
             [service]\n{engage}\n",
            gains = if bad.starts_with("gamma") {
                bad
            } else {
                "gamma = 10.0"
            },
            protocol = if bad.starts_with("protocol") { bad } else { "" },
            engage = if bad.starts_with("engage") { bad } else { "" },
        );
        let path = dir.join("bad.toml");
        std::fs::write(&path, text).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_rangedock"))
            .args(["run", "--config"])
            .arg(&path)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{bad}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(key), "{bad}: {stderr}");
        let mut buf = [0u8; 512];
        assert!(
            listener.recv(&mut buf).is_err(),
            "{bad}: MAVLink traffic was sent"
        );
    }
}

/// The demo run as `cargo run -- demo` runs it on a fresh clone: the binary in a target dir
/// with no simulator beside it, `CARGO` and `CARGO_MANIFEST_DIR` set. Here `CARGO` is a
/// stand-in that records its arguments and puts the built simulator where `--target-dir`
/// says (building it for real would take minutes; CI runs the real `cargo run --release --
/// demo` on its fresh clone).
#[test]
fn demo_builds_the_missing_simulator_through_cargo_docks_and_reports_the_true_error() {
    let dir = temp_dir("demo");
    let target = dir.join("target");
    std::fs::create_dir_all(target.join("debug")).unwrap();
    let ours = target.join("debug/rangedock");
    std::fs::copy(env!("CARGO_BIN_EXE_rangedock"), &ours).unwrap();
    let fake_cargo = dir.join("cargo");
    std::fs::write(
        &fake_cargo,
        format!(
            "#!/bin/sh\necho \"$@\" > '{args}'\nwhile [ $# -gt 0 ]; do\n  if [ \"$1\" = --target-dir ]; then out=\"$2\"; fi\n  shift\ndone\ncp '{sitl}' \"$out/debug/rangedock-sitl\"\n",
            args = dir.join("cargo-args").display(),
            sitl = sitl_binary().display()
        ),
    )
    .unwrap();
    std::fs::set_permissions(
        &fake_cargo,
        std::os::unix::fs::PermissionsExt::from_mode(0o755),
    )
    .unwrap();
    // Outside cargo, a missing simulator is a clear error.
    let out = Command::new(&ours)
        .args(["demo", "--dir"])
        .arg(dir.join("no-cargo"))
        .env_remove("CARGO")
        .env_remove("CARGO_MANIFEST_DIR")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("cargo run --release -- demo"), "{stderr}");
    let out = Command::new(&ours)
        .args(["demo", "--dir"])
        .arg(dir.join("run"))
        .env("CARGO", &fake_cargo)
        .env("CARGO_MANIFEST_DIR", env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let args = std::fs::read_to_string(dir.join("cargo-args")).unwrap();
    assert!(
        args.starts_with("build --manifest-path")
            && args.contains("-p rangedock-sitl")
            && args
                .trim_end()
                .ends_with(&format!("--target-dir {}", target.display())),
        "{args}"
    );
    assert!(text.contains("outcome Finished"), "{text}");
    let error: f64 = text
        .split("true docking error ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .unwrap()
        .parse()
        .unwrap();
    assert!(error < 0.3, "{text}");
    // The flight's picture, next to the logs.
    let plot = text
        .lines()
        .find_map(|l| l.strip_prefix("flight plot: "))
        .unwrap_or_else(|| panic!("no plot path in:\n{text}"));
    let svg = std::fs::read_to_string(plot).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("polyline"),
        "{plot}"
    );
    assert!(Path::new(plot).starts_with(dir.join("run")));
}

#[test]
fn geofence_aborts_the_mission_with_on_abort() {
    let dir = temp_dir("geofence");
    let sitl = start_sitl(&dir, "px4", &[]);
    let config = mission(&dir, &sitl, MISSION_2D);
    // A 3 m fence around the engage point: the ~7 m flight must cross it.
    let text = std::fs::read_to_string(&config).unwrap().replace(
        "[service]\n",
        "[service]\nmax_distance_m = 3.0\non_abort = \"hold\"\n",
    );
    std::fs::write(&config, text).unwrap();
    let mut run = start_service(&dir, &config);
    let status = run.wait_exit(Duration::from_secs(90));
    // THEN the mission ends as aborted (exit 3), with the vehicle handed to its Hold mode
    assert_eq!(status.code(), Some(3), "{}", run.log());
    let log = run.log();
    assert!(log.contains("failsafe geofence"), "{log}");
    assert!(log.contains("vehicle mode AUTO.LOITER"), "{log}");
    let records = records(&dir);
    let first_abort = records
        .iter()
        .position(|r| r["failsafe"] == "geofence")
        .expect("geofence in the step log");
    // No docking setpoint after the fence was crossed.
    assert!(records[first_abort..].iter().all(|r| r["k"].is_null()));
}

/// The independent pilot (pymavlink) of `tests/peers/pilot.py`.
fn run_pilot(args: &[&str]) -> Child {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/peers/pilot.py");
    Command::new(python(&["pymavlink"]))
        .arg(script)
        .args(args)
        .stdout(Stdio::null())
        .spawn()
        .unwrap()
}

/// engage = "pilot": the pilot takes off, rangedock takes over only once the vehicle is
/// airborne and settled, then docks. On ArduCopter a setpoint stream that starts on the ground
/// replaces the pilot's take-off and the vehicle disarms itself (issue #14).
fn pilot_takes_off_then_rangedock_docks(autopilot: &str, pilot_alt_m: f64) {
    let dir = temp_dir(&format!("pilot-{autopilot}"));
    let sitl = start_sitl(&dir, autopilot, &[]);
    let config = precise_landing(mission(&dir, &sitl, MISSION_2D));
    let text = std::fs::read_to_string(&config)
        .unwrap()
        .replace("engage = \"auto\"", "engage = \"pilot\"");
    std::fs::write(&config, text).unwrap();
    let mut run = start_service(&dir, &config);
    run.wait_for("wait_ranges -> ready", Duration::from_secs(30));
    let url = if autopilot == "px4" {
        format!("udpout:{}", sitl.local)
    } else {
        format!("tcp:{}", sitl.local)
    };
    let alt = pilot_alt_m.to_string();
    let mut pilot = run_pilot(&["--url", &url, "--autopilot", autopilot, "--alt", &alt]);
    run.wait_for("ready -> docking", Duration::from_secs(60));
    // When rangedock took over, the vehicle had climbed to the pilot's altitude.
    let climbed = truth_rows(&sitl.truth)
        .iter()
        .map(|p| -p[2])
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        (climbed - pilot_alt_m).abs() < 0.4,
        "altitude {climbed} m when docking started, the pilot took off to {pilot_alt_m} m\n{}",
        run.log()
    );
    let status = run.wait_exit(Duration::from_secs(150));
    assert!(status.success(), "{status}:\n{}", run.log());
    let _ = pilot.wait();
    // ArduPilot without PLND_ENABLED: rangedock descends on its estimate, then LAND.
    if autopilot == "ardupilot" {
        let log = run.log();
        assert!(log.contains("rangedock descends on its estimate"), "{log}");
        assert!(log.contains("landing -> finishing"), "{log}");
    }
    let label = format!("e2e pilot {autopilot}");
    assert_touchdown_within(&sitl, 0.3, &label, &run.log());
}

#[test]
fn ardupilot_pilot_take_off_then_docks() {
    pilot_takes_off_then_rangedock_docks("ardupilot", 3.0);
}

#[test]
fn px4_pilot_take_off_then_offboard_docks() {
    // PX4's NAV_TAKEOFF with NaN climbs to MIS_TAKEOFF_ALT (the SITL's 2.5 m).
    pilot_takes_off_then_rangedock_docks("px4", 2.5);
}
