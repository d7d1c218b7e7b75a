//! Test harness: spawns the built `rangedock-sitl` on ports chosen free at run time, waits for
//! its `READY` line, and runs the Python peers against it. Every wait has a deadline.

#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A running simulator; killed on drop.
pub struct Sitl {
    child: Child,
    /// `MAVLINK` lines: (system id, transport, local address, remote address for UDP).
    pub mavlink: Vec<(u8, String, SocketAddr, Option<SocketAddr>)>,
    /// `UWB` lines: (system id, device path).
    pub uwb: Vec<(u8, String)>,
    pub log: PathBuf,
}

impl Drop for Sitl {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A UDP port on 127.0.0.1 that was free a moment ago.
pub fn free_udp_port() -> u16 {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    s.local_addr().unwrap().port()
}

/// A TCP port on 127.0.0.1 that was free a moment ago.
pub fn free_tcp_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

fn log_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("sitl-logs");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

impl Sitl {
    /// Starts the simulator with `args` and waits (≤ 10 s) for `READY`.
    pub fn start(name: &str, args: &[&str]) -> Sitl {
        let log = log_dir().join(format!("{name}.log"));
        let stderr = std::fs::File::create(&log).unwrap();
        let mut child = Command::new(env!("CARGO_BIN_EXE_rangedock-sitl"))
            .args(args)
            .stdout(Stdio::piped())
            .stderr(stderr)
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { return };
                if tx.send(line).is_err() {
                    return;
                }
            }
        });
        let mut sitl = Sitl {
            child,
            mavlink: Vec::new(),
            uwb: Vec::new(),
            log,
        };
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let line = rx
                .recv_timeout(left)
                .unwrap_or_else(|_| panic!("no READY from rangedock-sitl {args:?}"));
            let parts: Vec<&str> = line.split_whitespace().collect();
            match parts.as_slice() {
                ["READY"] => break,
                ["MAVLINK", id, kind, local, rest @ ..] => sitl.mavlink.push((
                    id.parse().unwrap(),
                    kind.to_string(),
                    local.parse().unwrap(),
                    rest.first().map(|r| r.parse().unwrap()),
                )),
                ["UWB", id, device, ..] => sitl.uwb.push((id.parse().unwrap(), device.to_string())),
                _ => {}
            }
        }
        sitl
    }

    pub fn tcp_port(&self) -> u16 {
        self.mavlink[0].2.port()
    }
}

/// The Python interpreter with the peers installed, or `None` (test skipped) when absent
/// outside CI. Under CI (`CI` set) a missing peer is a failure.
pub fn python(modules: &[&str]) -> Option<String> {
    let python = std::env::var("RANGEDOCK_PYTHON").unwrap_or_else(|_| "python3".to_owned());
    let imports = modules.join(", ");
    let ok = Command::new(&python)
        .args(["-c", &format!("import {imports}")])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if ok {
        return Some(python);
    }
    let message = format!(
        "Python peers ({imports}) not importable with {python:?}; run `bash sitl/ci.sh` and set \
         RANGEDOCK_PYTHON to the venv's python"
    );
    if std::env::var_os("CI").is_some() {
        panic!("{message}");
    }
    eprintln!("SKIPPED: {message}");
    None
}

/// Runs `script` from `sitl/tests/peers` with `args`, failing the test on a non-zero exit or
/// after `timeout`.
pub fn run_peer(python: &str, script: &str, args: &[&str], timeout: Duration) {
    let peers = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/peers");
    let out_path = log_dir().join(format!("{script}-{}.out", std::process::id()));
    let out = std::fs::File::create(&out_path).unwrap();
    let mut child = Command::new(python)
        .arg(peers.join(script))
        .args(args)
        .current_dir(&peers)
        .env("PYTHONUNBUFFERED", "1")
        .stdout(out.try_clone().unwrap())
        .stderr(out)
        .spawn()
        .unwrap();
    let deadline = Instant::now() + timeout;
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break Some(status);
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let output = std::fs::read_to_string(&out_path).unwrap_or_default();
    println!("--- {script} {args:?}\n{output}");
    match status {
        Some(s) if s.success() => {}
        Some(s) => panic!("{script} failed ({s}):\n{output}"),
        None => panic!("{script} timed out after {timeout:?}:\n{output}"),
    }
}
