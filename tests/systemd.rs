//! The shipped systemd units: `systemd-analyze verify` accepts them, and their exposure score
//! (`systemd-analyze security --offline=true`) stays at or below 1.5.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

const UNITS: [&str; 2] = ["rangedock.service", "rangedock@.service"];

fn analyze(args: &[&str], unit: &Path) -> std::process::Output {
    Command::new("systemd-analyze")
        .args(args)
        .arg(unit)
        .output()
        .unwrap_or_else(|e| {
            panic!("systemd-analyze cannot run ({e}): install it (Debian: apt-get install systemd)")
        })
}

fn unit_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("systemd")
        .join(name)
}

#[test]
fn the_units_verify_with_the_built_binary_in_place() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("systemd-verify");
    std::fs::create_dir_all(&dir).unwrap();
    for name in UNITS {
        let text = std::fs::read_to_string(unit_path(name))
            .unwrap()
            .replace("/usr/local/bin/rangedock", env!("CARGO_BIN_EXE_rangedock"));
        // A template is verified as one of its instances.
        let copy = dir.join(name.replace("@.", "@ci."));
        std::fs::write(&copy, text).unwrap();
        let out = analyze(&["verify"], &copy);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            out.status.success() && stderr.trim().is_empty(),
            "{name}: {stderr}"
        );
    }
}

#[test]
fn the_units_exposure_is_at_most_1_5() {
    for name in UNITS {
        let out = analyze(&["security", "--offline=true"], &unit_path(name));
        let text = String::from_utf8_lossy(&out.stdout);
        let score: f64 = text
            .lines()
            .find_map(|l| l.split("Overall exposure level for ").nth(1))
            .and_then(|rest| rest.split(": ").nth(1))
            .and_then(|s| s.split_whitespace().next())
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("{name}: no exposure score in:\n{text}"));
        println!("{name}: exposure {score}");
        assert!(score <= 1.5, "{name}: exposure {score} > 1.5");
    }
}
