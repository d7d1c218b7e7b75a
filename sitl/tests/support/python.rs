//! The Python interpreter that runs the independent peers (pymavlink, MAVSDK-Python, MAVProxy,
//! pyserial), for every test that needs one. Shared by the workspace's test crates.
//!
//! `RANGEDOCK_PYTHON` names it when set. Otherwise the peers' venv under `target/ci-venv` is
//! used, and created by `sitl/ci.sh` on first use (one process at a time, under a lock
//! directory), so that a plain `cargo test --workspace` on a fresh machine runs every peer
//! test. A peer that still cannot be imported fails the test with a message saying how to get
//! it: no peer test passes without its peer.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The workspace root: the first ancestor of this crate's manifest directory holding
/// `sitl/ci.sh`.
fn workspace_root() -> PathBuf {
    let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    here.ancestors()
        .find(|dir| dir.join("sitl/ci.sh").is_file())
        .map(Path::to_path_buf)
        .unwrap_or(here)
}

fn imports(python: &str, modules: &[&str]) -> bool {
    Command::new(python)
        .args(["-c", &format!("import {}", modules.join(", "))])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Serialises the bootstrap between the tests of one process.
static BOOTSTRAP: Mutex<()> = Mutex::new(());

/// Runs `sitl/ci.sh` (which creates or updates the venv) while holding a lock directory, so
/// that concurrent test processes do not install into the same venv at once.
fn bootstrap(root: &Path) -> Result<(), String> {
    let _in_process = BOOTSTRAP.lock().unwrap_or_else(|e| e.into_inner());
    let lock = root.join("target/ci-venv.lock");
    let _ = std::fs::create_dir_all(root.join("target"));
    let deadline = Instant::now() + Duration::from_secs(900);
    while std::fs::create_dir(&lock).is_err() {
        if Instant::now() > deadline {
            return Err(format!("{} is held for 15 minutes", lock.display()));
        }
        std::thread::sleep(Duration::from_millis(500));
    }
    eprintln!("installing the Python peers into target/ci-venv (sitl/ci.sh), once");
    let status = Command::new("bash")
        .arg(root.join("sitl/ci.sh"))
        .current_dir(root)
        .env_remove("RANGEDOCK_VENV")
        .stdout(Stdio::inherit())
        .stderr(Stdio::inherit())
        .status();
    let _ = std::fs::remove_dir(&lock);
    match status {
        Ok(s) if s.success() => Ok(()),
        Ok(s) => Err(format!("sitl/ci.sh failed ({s})")),
        Err(e) => Err(format!("cannot run bash sitl/ci.sh: {e}")),
    }
}

/// The interpreter that imports every module of `modules`; fails the test when there is none.
pub fn python(modules: &[&str]) -> String {
    if let Ok(python) = std::env::var("RANGEDOCK_PYTHON") {
        if imports(&python, modules) {
            return python;
        }
        panic!(
            "RANGEDOCK_PYTHON={python} cannot import {}: run `bash sitl/ci.sh` to install the \
             peers into target/ci-venv, or unset RANGEDOCK_PYTHON to have the tests do it",
            modules.join(", ")
        );
    }
    let root = workspace_root();
    let venv_python = root.join("target/ci-venv/bin/python");
    let venv = venv_python.display().to_string();
    if imports(&venv, modules) {
        return venv;
    }
    let outcome = bootstrap(&root);
    if outcome.is_ok() && imports(&venv, modules) {
        return venv;
    }
    panic!(
        "the Python peers ({}) are not installed and could not be installed ({}): they need \
         python3 with the venv module (Debian: apt-get install python3-venv) and access to the \
         Python package registry; then run `bash sitl/ci.sh`",
        modules.join(", "),
        outcome
            .err()
            .unwrap_or_else(|| "import still fails".to_owned())
    );
}
