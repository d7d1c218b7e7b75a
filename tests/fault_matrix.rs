//! The fault matrix: one docking flight per fault, `rangedock run` against the SITL (real
//! processes, MAVLink over loopback, the tag on a pty), each judged on the vehicle's true state
//! (`--truth-out`) as well as on the service's own records. The flights run concurrently (they
//! mostly wait on simulated time); the test prints the table scenario → expected → observed
//! that README's "Safety and failure behaviour" shows, and fails naming every scenario that
//! did not behave.
//!
//! Faults covered elsewhere, by tests of their own in `tests/service_sitl.rs`: a 3-s UWB
//! dropout, pilot override, autopilot reboot (ArduPilot), geofence, SIGTERM (PX4).

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::time::Duration;

use mavlink::MavHeader;
use mavlink::dialects::common::{
    HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState,
    MavType,
};

mod support;
use support::sitl_flight::*;

const OFFSET: [f64; 3] = [6.0, -3.0, 0.0];
/// The tolerance every docking scenario is held to (m, true horizontal error).
const TOLERANCE_M: f64 = 0.3;

/// What a scenario's flight left behind.
struct Flight {
    dir: std::path::PathBuf,
    sitl: Sitl,
    run: Run,
    exit_code: Option<i32>,
    /// With a spoofer: how many datagrams it received from the service.
    spoofer_heard: Option<usize>,
    /// Killed or stopped: the SITL's simulation time then (its newest truth row).
    stopped_at_s: Option<f64>,
}

/// The newest simulation time the SITL wrote to its truth file (s).
fn newest_truth_s(sitl: &Sitl) -> f64 {
    truth_timed(&sitl.truth)
        .last()
        .map_or(f64::NEG_INFINITY, |(t, _)| *t)
}

/// Waits until the SITL has flown `seconds` of simulation time past `from_s`.
fn wait_simulated(sitl: &Sitl, from_s: f64, seconds: f64) {
    wait_until(Duration::from_secs_f64(3.0 * seconds + 10.0), || {
        newest_truth_s(sitl) >= from_s + seconds
    });
}

impl Flight {
    fn log(&self) -> String {
        self.run.log()
    }

    fn error_m(&self) -> f64 {
        docking_error(last_truth(&self.sitl.truth), OFFSET, 2)
    }

    fn last_counters(&self) -> serde_json::Value {
        records(&self.dir)
            .last()
            .map(|r| r["input"]["counters"].clone())
            .unwrap_or_default()
    }

    fn failsafe_periods(&self, name: &str) -> usize {
        records(&self.dir)
            .iter()
            .filter(|r| r["failsafe"] == name)
            .count()
    }

    /// The largest true horizontal displacement between `from_s` and the last truth row.
    fn moved_after(&self, from_s: f64) -> f64 {
        let rows = truth_timed(&self.sitl.truth);
        let Some(start) = rows.iter().find(|(t, _)| *t >= from_s) else {
            return f64::NAN;
        };
        rows.iter()
            .filter(|(t, _)| *t >= from_s)
            .map(|(_, p)| ((p[0] - start.1[0]).powi(2) + (p[1] - start.1[1]).powi(2)).sqrt())
            .fold(0.0, f64::max)
    }

    fn docked(&self) -> Result<String, String> {
        let error = self.error_m();
        if self.exit_code != Some(0) || !self.log().contains("docking -> docked") {
            return Err(format!("exit {:?}, not docked", self.exit_code));
        }
        if error >= TOLERANCE_M {
            return Err(format!("docked {error:.3} m from the true point"));
        }
        Ok(format!("docked, true error {error:.3} m"))
    }
}

/// What a scenario does during its flight.
#[derive(Clone, Copy)]
enum During {
    Nothing,
    /// SIGKILL the service this long after docking began; then watch the vehicle 8 s.
    KillAfterDockingS(f64),
    /// The same with SIGTERM.
    TermAfterDockingS(f64),
    /// A spoofer writes to the service's port from before the autopilot is up.
    Spoofer,
}

#[derive(Clone)]
struct Scenario {
    name: &'static str,
    expected: &'static str,
    autopilot: &'static str,
    sitl: &'static [&'static str],
    /// Lines added to the mission's `[service]`.
    service: &'static str,
    during: During,
    judge: fn(&Flight) -> Result<String, String>,
}

fn fly(scenario: &Scenario) -> Flight {
    let dir = temp_dir(&format!("matrix-{}", scenario.name.replace(' ', "-")));
    let udpin = matches!(scenario.during, During::Spoofer).then(free_udp_port);
    let stop_spoofing = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let spoofed = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let spoofer = udpin.map(|port| {
        let stop = std::sync::Arc::clone(&stop_spoofing);
        let sent = std::sync::Arc::clone(&spoofed);
        std::thread::spawn(move || spoof(port, &stop, &sent))
    });
    if spoofer.is_some() {
        // The spoofer is heard first: it is on the port before the SITL starts.
        wait_until(Duration::from_secs(5), || {
            spoofed.load(std::sync::atomic::Ordering::Relaxed) >= 10
        });
    }
    let sitl = start_sitl_for(&dir, scenario.autopilot, scenario.sitl, udpin);
    let config = mission(&dir, &sitl, "dimension = 2\noffset_m = [6.0, -3.0]");
    let mut text = std::fs::read_to_string(&config)
        .unwrap()
        .replace("[service]\n", &format!("[service]\n{}\n", scenario.service));
    if udpin.is_some() {
        // Named: the spoofer's system 7 heartbeat must not be taken for ours.
        text = text.replace("[autopilot]\n", "[autopilot]\nsystem_id = 1\n");
    }
    std::fs::write(&config, text).unwrap();
    let mut run = start_service(&dir, &config);
    let mut stopped_at_s = None;
    let exit_code = match scenario.during {
        During::KillAfterDockingS(after) | During::TermAfterDockingS(after) => {
            run.wait_for("engaging -> docking", Duration::from_secs(60));
            wait_simulated(&sitl, newest_truth_s(&sitl), after);
            let status = if matches!(scenario.during, During::KillAfterDockingS(_)) {
                run.child.kill().unwrap();
                run.child.wait().unwrap()
            } else {
                run.terminate(Duration::from_secs(10))
            };
            let stopped = newest_truth_s(&sitl);
            stopped_at_s = Some(stopped);
            // Watch the vehicle for 8 s of its flight after that.
            wait_simulated(&sitl, stopped, 8.0);
            status.code()
        }
        During::Nothing | During::Spoofer => run.wait_exit(Duration::from_secs(150)).code(),
    };
    stop_spoofing.store(true, std::sync::atomic::Ordering::Relaxed);
    let spoofer_heard = spoofer.map(|s| s.join().unwrap());
    Flight {
        dir,
        sitl,
        run,
        exit_code,
        spoofer_heard,
        stopped_at_s,
    }
}

/// Another vehicle's autopilot (system 7) and a second component of ours (191) claiming to
/// be an autopilot, both reporting a position far away, at 20 Hz to the service's port until
/// `stop`. Returns how many datagrams the service sent it.
fn spoof(
    port: u16,
    stop: &std::sync::atomic::AtomicBool,
    sent: &std::sync::atomic::AtomicU64,
) -> usize {
    let socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    socket.set_nonblocking(true).unwrap();
    let mut heard = 0;
    let mut buffer = [0u8; 512];
    let heartbeat = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    });
    let mut frames = Vec::new();
    for (system_id, component_id) in [(7, 1), (1, 191)] {
        let header = MavHeader {
            system_id,
            component_id,
            sequence: 0,
        };
        let position = MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms: 1,
            x: 30.0,
            y: -40.0,
            z: -9.0,
            vx: 2.0,
            vy: 0.0,
            vz: 0.0,
        });
        for message in [&heartbeat, &position] {
            let mut bytes = Vec::new();
            mavlink::write_v2_msg(&mut bytes, header, message).unwrap();
            frames.push(bytes);
        }
    }
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        for frame in &frames {
            let _ = socket.send_to(frame, ("127.0.0.1", port));
        }
        sent.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        while socket.recv_from(&mut buffer).is_ok() {
            heard += 1;
        }
        // The 20 Hz of a real autopilot's position stream.
        std::thread::sleep(Duration::from_millis(50));
    }
    heard
}

/// The SITL's simulation time when the service was killed: the newest truth row then.
fn killed_at_s(flight: &Flight) -> f64 {
    flight.stopped_at_s.unwrap_or(f64::NAN)
}

fn scenarios() -> Vec<Scenario> {
    vec![
        // This flight found a defect: a NAV_TAKEOFF re-sent after its lost ACK reached PX4
        // airborne, PX4 held at 1 m and the engage gave up (fixed in the controller's engage).
        Scenario {
            name: "MAVLink loss 20 % both ways (PX4)",
            expected: "docks within 0.3 m",
            autopilot: "px4",
            sitl: &["--mavlink-loss-pct", "20"],
            service: "",
            during: During::Nothing,
            judge: Flight::docked,
        },
        Scenario {
            name: "MAVLink loss 20 % both ways (ArduPilot)",
            expected: "docks within 0.3 m",
            autopilot: "ardupilot",
            sitl: &["--mavlink-loss-pct", "20"],
            service: "",
            during: During::Nothing,
            judge: Flight::docked,
        },
        Scenario {
            name: "UWB dropout 1 s",
            expected: "holds (range_stale, zero velocity), resumes, docks",
            autopilot: "px4",
            sitl: &["--uwb-dropout", "16:17"],
            service: "",
            during: During::Nothing,
            judge: |f| {
                let held = f.failsafe_periods("range_stale");
                if held < 5 {
                    return Err(format!("held only {held} periods"));
                }
                f.docked().map(|d| format!("held {held} periods, {d}"))
            },
        },
        Scenario {
            name: "UWB dropout 10 s",
            expected: "holds, aborts after hold_limit_s = 5 with on_abort = hold (exit 3), vehicle stays",
            autopilot: "px4",
            sitl: &["--uwb-dropout", "16:26"],
            service: "hold_limit_s = 5.0\non_abort = \"hold\"",
            during: During::Nothing,
            judge: |f| aborted_and_held(f, "range_stale"),
        },
        Scenario {
            name: "UWB range stuck 10 s",
            expected: "range_stuck detected, holds, aborts after 5 s (exit 3), vehicle stays",
            autopilot: "px4",
            sitl: &["--uwb-stuck", "16:26"],
            service: "hold_limit_s = 5.0\non_abort = \"hold\"",
            during: During::Nothing,
            judge: |f| aborted_and_held(f, "range_stuck"),
        },
        Scenario {
            name: "10 % NLOS outliers (+1…5 m)",
            expected: "docks within 0.3 m",
            autopilot: "px4",
            sitl: &["--uwb-outlier-prob", "0.1"],
            service: "",
            during: During::Nothing,
            judge: Flight::docked,
        },
        Scenario {
            name: "tag unplugged 3 s, plugged back",
            expected: "holds, reopens the new device, docks",
            autopilot: "px4",
            sitl: &["--uwb-unplug", "16:19"],
            service: "",
            during: During::Nothing,
            judge: |f| {
                let disconnects = f.last_counters()["uwb_disconnects"].as_u64().unwrap_or(0);
                if disconnects == 0 {
                    return Err("no UWB disconnect counted".to_owned());
                }
                let held = f.failsafe_periods("range_stale");
                f.docked()
                    .map(|d| format!("{disconnects} disconnect, held {held} periods, {d}"))
            },
        },
        Scenario {
            name: "local position jumps 1 m (estimator reset)",
            expected: "jump taken out of the positions, docks within 0.3 m",
            autopilot: "ardupilot",
            sitl: &["--estimate-jump-at-s", "22", "--estimate-jump-m", "1,0.5,0"],
            service: "",
            during: During::Nothing,
            judge: reset_noticed_and_docked,
        },
        Scenario {
            name: "local position jumps 1 m (estimator reset, PX4)",
            expected: "jump taken out of the positions, docks within 0.3 m",
            autopilot: "px4",
            sitl: &[
                "--estimate-jump-at-s",
                "22",
                "--estimate-jump-m",
                "-0.8,0.6,0",
            ],
            service: "",
            during: During::Nothing,
            judge: reset_noticed_and_docked,
        },
        Scenario {
            name: "autopilot reboot mid-mission (PX4)",
            expected: "link lost → zero velocity; boots disarmed → ends vehicle_disarmed (exit 3)",
            autopilot: "px4",
            sitl: &["--reboot-at-s", "20", "--reboot-silence-s", "3"],
            service: "",
            during: During::Nothing,
            judge: |f| {
                let lost = f.failsafe_periods("link_lost");
                if f.exit_code != Some(3) || !f.log().contains("vehicle_disarmed") || lost == 0 {
                    return Err(format!("exit {:?}, {lost} link_lost periods", f.exit_code));
                }
                Ok(format!(
                    "{lost} periods of link_lost, then vehicle_disarmed (exit 3)"
                ))
            },
        },
        Scenario {
            name: "SIGTERM mid-mission (ArduPilot)",
            expected: "zero setpoint, vehicle handed to its hold mode, exit 0, vehicle stays",
            autopilot: "ardupilot",
            sitl: &[],
            service: "",
            during: During::TermAfterDockingS(6.0),
            judge: |f| {
                if f.exit_code != Some(0) {
                    return Err(format!("exit {:?}", f.exit_code));
                }
                killed_and_stopped(f, "its hold mode after exit 0")
            },
        },
        Scenario {
            name: "mission timeout",
            expected: "aborts as mission_timeout with on_abort = hold (exit 3), vehicle stays",
            autopilot: "px4",
            sitl: &[],
            service: "mission_timeout_s = 12.0\non_abort = \"hold\"",
            during: During::Nothing,
            judge: |f| aborted_and_held(f, "mission_timeout"),
        },
        Scenario {
            name: "garbage on the link, 20 datagrams/s",
            expected: "refused and counted, docks within 0.3 m",
            autopilot: "px4",
            sitl: &["--mavlink-garbage-hz", "20"],
            service: "",
            during: During::Nothing,
            judge: |f| {
                let c = f.last_counters();
                let refused = c["link_refused"].as_u64().unwrap_or(0);
                let parse = c["link_parse_errors"].as_u64().unwrap_or(0);
                if refused < 20 {
                    return Err(format!("only {refused} refused messages counted"));
                }
                if !f.log().contains("local position from") {
                    return Err("no late position was dropped".to_owned());
                }
                f.docked()
                    .map(|d| format!("{refused} refused, {parse} parse errors, {d}"))
            },
        },
        Scenario {
            name: "spoofer on the service's port (udpin)",
            expected: "never answered or obeyed, docks within 0.3 m",
            autopilot: "px4",
            sitl: &[],
            service: "",
            during: During::Spoofer,
            judge: |f| {
                // Before the autopilot's heartbeat the spoofer's datagrams are dropped and
                // counted; after it the kernel drops them (the socket is connected).
                let refused = f.last_counters()["link_refused"].as_u64().unwrap_or(0);
                let heard = f.spoofer_heard.unwrap_or(usize::MAX);
                if heard > 0 {
                    return Err(format!("the service sent the spoofer {heard} datagrams"));
                }
                let positions_far = records(&f.dir)
                    .iter()
                    .filter_map(|r| r["p_m"].as_array().map(|p| p[0].as_f64().unwrap()))
                    .filter(|x| *x > 20.0)
                    .count();
                if positions_far > 0 {
                    return Err(format!("{positions_far} spoofed positions used"));
                }
                f.docked().map(|d| {
                    format!(
                        "spoofer answered 0 times, {refused} datagrams dropped before the \
                         autopilot was heard, no spoofed position used, {d}"
                    )
                })
            },
        },
        Scenario {
            name: "SIGKILL of the service (PX4)",
            expected: "PX4's offboard-loss failsafe (COM_OF_LOSS_T) stops the vehicle",
            autopilot: "px4",
            sitl: &[],
            service: "",
            during: During::KillAfterDockingS(6.0),
            judge: |f| killed_and_stopped(f, "COM_OF_LOSS_T 1 s"),
        },
        Scenario {
            name: "SIGKILL of the service (ArduPilot)",
            expected: "ArduPilot's GUID_TIMEOUT stops the vehicle",
            autopilot: "ardupilot",
            sitl: &[],
            service: "",
            during: During::KillAfterDockingS(6.0),
            judge: |f| killed_and_stopped(f, "GUID_TIMEOUT 3 s"),
        },
    ]
}

/// The mission ended as aborted by `failsafe` (exit 3) and the vehicle then stayed put.
fn aborted_and_held(f: &Flight, failsafe: &str) -> Result<String, String> {
    if f.exit_code != Some(3) || !f.log().contains(&format!("failsafe {failsafe}")) {
        return Err(format!("exit {:?}, no failsafe {failsafe}", f.exit_code));
    }
    if !f.log().contains("AUTO.LOITER") {
        return Err("the vehicle was not put in Hold".to_owned());
    }
    // The vehicle brakes after the abort (velocity lag 0.3 s): judge the 3 s that follow 1 s
    // of braking.
    wait_simulated(&f.sitl, newest_truth_s(&f.sitl), 4.0);
    let last_s = newest_truth_s(&f.sitl);
    let moved = f.moved_after(last_s - 3.0);
    if moved.is_nan() || moved > 0.15 {
        return Err(format!("moved {moved:.2} m after the abort"));
    }
    Ok(format!(
        "aborted ({failsafe}), then moved {moved:.3} m in 3 s"
    ))
}

/// The estimator reset was noticed and taken out: the mission docks within tolerance.
fn reset_noticed_and_docked(f: &Flight) -> Result<String, String> {
    if !f.log().contains("estimator reset") {
        return Err("the jump was not noticed".to_owned());
    }
    f.docked().map(|d| format!("reset noticed, {d}"))
}

/// After SIGKILL or SIGTERM the vehicle comes to rest: in the last 3 s of the 8-s watch it moves less
/// than 0.15 m, having flown the law before.
fn killed_and_stopped(f: &Flight, by: &str) -> Result<String, String> {
    let killed = killed_at_s(f);
    let moved = f.moved_after(killed + 5.0);
    if moved.is_nan() || moved > 0.15 {
        return Err(format!(
            "still moving after the signal: {moved:.2} m in 3 s"
        ));
    }
    Ok(format!("stopped by {by}: {moved:.3} m in the last 3 s"))
}

#[test]
fn every_fault_of_the_matrix_is_handled_as_documented() {
    // For chasing one flight: RANGEDOCK_FAULTS picks the scenarios whose name holds it,
    // RANGEDOCK_FAULT_REPEAT flies each of them that many times.
    let only = std::env::var("RANGEDOCK_FAULTS").unwrap_or_default();
    let repeat: usize = std::env::var("RANGEDOCK_FAULT_REPEAT")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(1);
    let scenarios: Vec<Scenario> = scenarios()
        .into_iter()
        .filter(|s| s.name.contains(&only))
        .flat_map(|s| std::iter::repeat_n(s, repeat))
        .collect();
    assert!(!scenarios.is_empty(), "no scenario's name holds {only:?}");
    // Six flights at a time, each worker taking the next scenario as soon as its flight ends
    // (they mostly wait on simulated time, and their lengths differ).
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut results: Vec<(usize, Result<String, String>)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..6)
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(scenario) = scenarios.get(i) else {
                            return done;
                        };
                        let flight = fly(scenario);
                        let verdict = (scenario.judge)(&flight).map_err(|e| {
                            format!("{e}\n--- rangedock log:\n{}", tail(&flight.log(), 25))
                        });
                        done.push((i, verdict));
                    }
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| {
                w.join()
                    .unwrap_or_else(|_| vec![(usize::MAX, Err("panicked".to_owned()))])
            })
            .collect()
    });
    results.sort_by_key(|(i, _)| *i);
    println!("| scenario | expected | observed |\n|---|---|---|");
    let mut failures = Vec::new();
    for (i, result) in &results {
        let Some(scenario) = scenarios.get(*i) else {
            failures.push("a scenario thread panicked".to_owned());
            continue;
        };
        match result {
            Ok(observed) => println!("| {} | {} | {observed} |", scenario.name, scenario.expected),
            Err(e) => {
                println!("| {} | {} | FAILED |", scenario.name, scenario.expected);
                failures.push(format!("{}: {e}", scenario.name));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

fn tail(text: &str, lines: usize) -> String {
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}
