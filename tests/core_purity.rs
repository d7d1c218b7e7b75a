//! The cores (`src/docking`, `src/formation`, the service's mission controller with the
//! telemetry plan and the formation agent it runs, its safety gate, and the vocabulary they all
//! speak) must stay pure: no async runtime, no MAVLink, no clock, no I/O, no logging. Every file
//! of those folders is read, so a new file is covered the day it is added. This fails the build
//! when someone reaches for one.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::{Path, PathBuf};

const FORBIDDEN: &[&str] = &[
    "tokio",
    "mavlink",
    "serialport",
    "tracing",
    "std::time",
    "std::io",
    "std::net",
    "std::fs",
    "std::thread",
    "std::process",
    "std::env",
    "Instant",
    "SystemTime",
    "println!",
    "eprintln!",
    "print!",
    "dbg!",
];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn core_modules_use_no_io_clock_runtime_or_logging() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    for core in ["docking", "formation", "service/control", "vocabulary"] {
        rust_files(&root.join(core), &mut files);
    }
    // The service's other decisions: the streams it asks for, the formation agent, the gate.
    for file in [
        "service/streams.rs",
        "service/formation_law.rs",
        "safety.rs",
        "geometry.rs",
    ] {
        files.push(root.join(file));
    }
    assert!(
        files.iter().all(|f| f.is_file()),
        "a core file was moved: update this list"
    );
    for core in [
        "docking/mod.rs",
        "formation/mod.rs",
        "formation/paper.rs",
        "formation/robust.rs",
        "service/control/mod.rs",
        "service/control/state.rs",
        "service/control/engage.rs",
        "vocabulary/vehicle.rs",
        "vocabulary/period.rs",
    ] {
        assert!(
            files.iter().any(|f| f.ends_with(core)),
            "{core} was not found"
        );
    }
    let mut violations = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        for (number, line) in text.lines().enumerate() {
            for word in FORBIDDEN {
                if line.contains(word) {
                    violations.push(format!("{}:{}: {word}", file.display(), number + 1));
                }
            }
        }
    }
    assert!(
        violations.is_empty(),
        "impure core:\n{}",
        violations.join("\n")
    );
}
