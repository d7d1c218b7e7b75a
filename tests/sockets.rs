//! `rangedock run` opens exactly the sockets its `[autopilot] url` needs, and nothing listens
//! beyond them: its socket file descriptors (`/proc/PID/fd`) are matched by inode against the
//! kernel's socket tables (`/proc/PID/net/{tcp,tcp6,udp,udp6,unix}`). Unix sockets are allowed
//! only unnamed and not listening (tokio's signal driver wakes itself through a socket pair); a
//! socket found in no table (netlink, raw, …) fails the test.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::collections::BTreeMap;
use std::time::Duration;

mod support;

use support::sitl_flight::*;

/// One socket of the process: protocol table, state (hex, as the kernel prints it), local and
/// remote address (hex).
#[derive(Debug, Clone, PartialEq)]
struct Socket {
    table: &'static str,
    state: String,
    local: String,
    remote: String,
}

const TCP_LISTEN: &str = "0A";
const TCP_ESTABLISHED: &str = "01";

fn sockets_of(pid: u32) -> Vec<Socket> {
    let mut tables: BTreeMap<String, Socket> = BTreeMap::new();
    // Unix: Num RefCount Protocol Flags Type St Inode [Path]; flag 0x10000 = listening.
    let unix = std::fs::read_to_string(format!("/proc/{pid}/net/unix")).unwrap();
    for line in unix.lines().skip(1) {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() < 7 {
            continue;
        }
        let listening = u32::from_str_radix(f[3], 16).unwrap_or(0) & 0x10000 != 0;
        tables.insert(
            f[6].to_owned(),
            Socket {
                table: "unix",
                state: if listening { "listening" } else { "-" }.to_owned(),
                local: f.get(7).copied().unwrap_or("").to_owned(),
                remote: String::new(),
            },
        );
    }
    for table in ["tcp", "tcp6", "udp", "udp6"] {
        let text = std::fs::read_to_string(format!("/proc/{pid}/net/{table}")).unwrap();
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split_whitespace().collect();
            if f.len() < 10 {
                continue;
            }
            tables.insert(
                f[9].to_owned(),
                Socket {
                    table,
                    state: f[3].to_owned(),
                    local: f[1].to_owned(),
                    remote: f[2].to_owned(),
                },
            );
        }
    }
    let mut found = Vec::new();
    for fd in std::fs::read_dir(format!("/proc/{pid}/fd")).unwrap() {
        let Ok(target) = std::fs::read_link(fd.unwrap().path()) else {
            continue;
        };
        let target = target.to_string_lossy().into_owned();
        let Some(inode) = target
            .strip_prefix("socket:[")
            .and_then(|s| s.strip_suffix(']'))
        else {
            continue;
        };
        let socket = tables.get(inode).unwrap_or_else(|| {
            panic!("socket {inode} is in no TCP/UDP/unix table (netlink? raw?)")
        });
        found.push(socket.clone());
    }
    found
}

/// Starts the service against a SITL, waits until it is talking to it, and returns its sockets.
fn sockets_while_running(autopilot: &str) -> Vec<Socket> {
    let dir = temp_dir(&format!("sockets-{autopilot}"));
    let sitl = start_sitl(&dir, autopilot, &[]);
    let config = mission_with_autopilot(&dir, &sitl, "");
    let mut run = start_service(&dir, &config);
    run.wait_for("MAVLink link up", Duration::from_secs(20));
    // Engaging means the autopilot's messages came in over that socket.
    run.wait_for("-> engaging", Duration::from_secs(30));
    let sockets = sockets_of(run.child.id());
    let _ = run.terminate(Duration::from_secs(10));
    let (unix, inet): (Vec<Socket>, Vec<Socket>) =
        sockets.into_iter().partition(|s| s.table == "unix");
    for s in &unix {
        assert!(
            s.local.is_empty() && s.state != "listening",
            "a named or listening unix socket: {s:?}"
        );
    }
    println!(
        "{autopilot}: internet sockets {inet:?}, {} unnamed unix sockets",
        unix.len()
    );
    inet
}

/// PX4 over `udpout:`: one UDP socket, no TCP socket at all.
#[test]
fn udpout_opens_one_udp_socket_and_nothing_else() {
    let sockets = sockets_while_running("px4");
    assert_eq!(sockets.len(), 1, "{sockets:#?}");
    assert!(sockets[0].table.starts_with("udp"), "{sockets:#?}");
}

/// ArduPilot over `tcpout:`: one connected TCP socket, no listener, no UDP socket.
#[test]
fn tcpout_opens_one_connected_tcp_socket_and_no_listener() {
    let sockets = sockets_while_running("ardupilot");
    assert_eq!(sockets.len(), 1, "{sockets:#?}");
    let s = &sockets[0];
    assert!(s.table.starts_with("tcp"), "{sockets:#?}");
    assert_eq!(s.state, TCP_ESTABLISHED, "{sockets:#?}");
    assert_ne!(s.state, TCP_LISTEN);
    assert!(!s.remote.ends_with(":0000"), "not connected: {s:?}");
}
