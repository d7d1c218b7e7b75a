//! Test harness: spawns the built `rangedock-sitl`, waits for its `READY` line, and runs the
//! Python peers against it. Every wait has a deadline.
//!
//! No port is ever chosen "free" and bound again later: whoever listens binds port 0 and
//! passes the bound port on (the simulator prints its own, a peer prints `LISTENING <port>`,
//! a test keeps its [`udp_sink`] socket open for as long as the simulator may send to it).

#![allow(dead_code)]

mod python;
#[allow(unused_imports)]
pub use python::python;

use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex, mpsc};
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

/// A bound UDP socket on 127.0.0.1 for a simulator to send to, and its address. Keep the
/// socket alive while the simulator runs: the port stays taken, so nothing else can get it.
pub fn udp_sink() -> (UdpSocket, String) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = socket.local_addr().unwrap().to_string();
    (socket, addr)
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

/// A running peer script; its stdout and stderr lines are collected, and stdout lines can be
/// waited for. Killed on drop.
pub struct Peer {
    script: String,
    args: Vec<String>,
    child: Child,
    stdout: mpsc::Receiver<String>,
    output: Arc<Mutex<Vec<String>>>,
    collectors: Vec<std::thread::JoinHandle<()>>,
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn collect(
    stream: impl std::io::Read + Send + 'static,
    output: Arc<Mutex<Vec<String>>>,
    lines: Option<mpsc::Sender<String>>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        for line in BufReader::new(stream).lines() {
            let Ok(line) = line else { return };
            output.lock().unwrap().push(line.clone());
            if let Some(tx) = &lines {
                let _ = tx.send(line);
            }
        }
    })
}

impl Peer {
    /// Starts `script` from `sitl/tests/peers` with `args`.
    pub fn spawn(python: &str, script: &str, args: &[&str]) -> Peer {
        let peers = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/peers");
        let mut child = Command::new(python)
            .arg(peers.join(script))
            .args(args)
            .current_dir(&peers)
            .env("PYTHONUNBUFFERED", "1")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let output = Arc::new(Mutex::new(Vec::new()));
        let (tx, stdout) = mpsc::channel();
        let collectors = vec![
            collect(child.stdout.take().unwrap(), output.clone(), Some(tx)),
            collect(child.stderr.take().unwrap(), output.clone(), None),
        ];
        Peer {
            script: script.to_owned(),
            args: args.iter().map(|a| a.to_string()).collect(),
            child,
            stdout,
            output,
            collectors,
        }
    }

    fn output(&self) -> String {
        self.output.lock().unwrap().join("\n")
    }

    /// The rest of the first stdout line that starts with `prefix`, waiting at most `timeout`.
    pub fn wait_line(&self, prefix: &str, timeout: Duration) -> String {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.stdout.recv_timeout(left) {
                Ok(line) => {
                    if let Some(rest) = line.strip_prefix(prefix) {
                        return rest.trim().to_owned();
                    }
                }
                Err(_) => panic!(
                    "{} printed no {prefix:?} line within {timeout:?}:\n{}",
                    self.script,
                    self.output()
                ),
            }
        }
    }

    /// Waits for the script to exit, failing the test on a non-zero exit or after `timeout`.
    pub fn finish(mut self, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        let status = loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                break Some(status);
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                let _ = self.child.wait();
                break None;
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        // The pipes are closed now: the collectors end once they have every line.
        for collector in std::mem::take(&mut self.collectors) {
            let _ = collector.join();
        }
        let output = self.output();
        let script = &self.script;
        println!("--- {script} {:?}\n{output}", self.args);
        match status {
            Some(s) if s.success() => {}
            Some(s) => panic!("{script} failed ({s}):\n{output}"),
            None => panic!("{script} timed out after {timeout:?}:\n{output}"),
        }
    }
}

/// Runs `script` from `sitl/tests/peers` with `args`, failing the test on a non-zero exit or
/// after `timeout`.
pub fn run_peer(python: &str, script: &str, args: &[&str], timeout: Duration) {
    Peer::spawn(python, script, args).finish(timeout);
}
