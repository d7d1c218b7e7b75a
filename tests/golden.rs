//! Golden scenarios: behaviour changes fail CI until someone re-blesses them.
//!
//! - Seeded `rangedock simulate` runs of shipped missions, compared field by field with the
//!   summaries in `tests/golden/*.json` (relative tolerance [`REL_TOL`]: the runs are
//!   deterministic; the tolerance only absorbs last-digit differences of libm across machines).
//! - A step log recorded from a SITL flight (`tests/golden/sitl-px4-dock.steps.jsonl`), replayed
//!   through the mission controller: every message it sent must come out again, bit for bit.
//!
//! To re-bless after an intended change: `RANGEDOCK_BLESS=1 cargo test --test golden`, then
//! review the diff of `tests/golden/` and say why in the commit. The flight is re-blessed from a
//! fresh step log of the PX4 end-to-end test (`cargo test --test service_sitl`, logs under the
//! temp dir `rangedock-e2e-dock-px4-*`): `RANGEDOCK_BLESS_STEPLOG=PATH RANGEDOCK_BLESS=1 cargo
//! test --test golden` copies it, with the machine's paths in its header made neutral.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::PathBuf;
use std::process::Command;

const REL_TOL: f64 = 1e-9;

/// (mission, seed, golden file)
const SIMULATIONS: &[(&str, u64, &str)] = &[
    ("paper-2d.toml", 1, "simulate-paper-2d-seed1.json"),
    ("realistic-2d.toml", 3, "simulate-realistic-2d-seed3.json"),
    ("realistic-3d.toml", 5, "simulate-realistic-3d-seed5.json"),
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn blessing() -> bool {
    std::env::var_os("RANGEDOCK_BLESS").is_some()
}

/// Compares two JSON values; numbers within `REL_TOL`, everything else exactly.
fn diff(path: &str, want: &serde_json::Value, got: &serde_json::Value, out: &mut Vec<String>) {
    use serde_json::Value;
    match (want, got) {
        (Value::Number(a), Value::Number(b)) => {
            let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
            if (a - b).abs() > REL_TOL * a.abs().max(b.abs()).max(1e-12) {
                out.push(format!("{path}: blessed {a}, now {b}"));
            }
        }
        (Value::Object(a), Value::Object(b)) => {
            for (key, value) in a {
                match b.get(key) {
                    Some(other) => diff(&format!("{path}.{key}"), value, other, out),
                    None => out.push(format!("{path}.{key}: missing now")),
                }
            }
            for key in b.keys().filter(|k| !a.contains_key(*k)) {
                out.push(format!("{path}.{key}: new, not blessed"));
            }
        }
        (Value::Array(a), Value::Array(b)) if a.len() == b.len() => {
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                diff(&format!("{path}[{i}]"), x, y, out);
            }
        }
        (a, b) if a == b => {}
        (a, b) => out.push(format!("{path}: blessed {a}, now {b}")),
    }
}

#[test]
fn seeded_simulations_match_their_blessed_summaries() {
    let mut failures = Vec::new();
    for (mission, seed, golden) in SIMULATIONS {
        let out = Command::new(env!("CARGO_BIN_EXE_rangedock"))
            .args([
                "simulate",
                "--json",
                "--seed",
                &seed.to_string(),
                "--config",
            ])
            .arg(root().join("config").join(mission))
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{mission}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let path = root().join("tests/golden").join(golden);
        if blessing() {
            std::fs::write(&path, serde_json::to_string_pretty(&got).unwrap() + "\n").unwrap();
            continue;
        }
        let want: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(&path)
                .unwrap_or_else(|e| panic!("{}: {e} (bless it first)", path.display())),
        )
        .unwrap();
        let mut diffs = Vec::new();
        diff(mission, &want, &got, &mut diffs);
        if !diffs.is_empty() {
            failures.push(diffs.join("\n"));
        }
    }
    assert!(
        failures.is_empty(),
        "behaviour changed (re-bless if intended):\n{}",
        failures.join("\n")
    );
}

/// Copies a fresh step log as the blessed flight, with its header's paths made neutral.
fn bless_flight(from: &std::path::Path, to: &std::path::Path) {
    let text = std::fs::read_to_string(from).unwrap();
    let (first, rest) = text.split_once('\n').unwrap();
    let mut header: serde_json::Value = serde_json::from_str(first).unwrap();
    let mission = header["header"]["mission_toml"]
        .as_str()
        .unwrap()
        .to_owned();
    let neutral: Vec<String> = mission
        .lines()
        .map(|line| match line.split_once('=') {
            Some((key, _)) if key.trim() == "log_dir" => "log_dir = \"logs\"".to_owned(),
            Some((key, _)) if key.trim() == "port" => "port = \"/dev/ttyUWB0\"".to_owned(),
            _ => line.to_owned(),
        })
        .collect();
    header["header"]["mission_toml"] = serde_json::Value::String(neutral.join("\n") + "\n");
    header["header"]["rangedock_version"] = serde_json::Value::String("golden".to_owned());
    std::fs::write(to, format!("{header}\n{rest}")).unwrap();
}

#[test]
fn a_recorded_sitl_flight_replays_bit_for_bit() {
    let log = root().join("tests/golden/sitl-px4-dock.steps.jsonl");
    if blessing()
        && let Some(fresh) = std::env::var_os("RANGEDOCK_BLESS_STEPLOG")
    {
        bless_flight(std::path::Path::new(&fresh), &log);
    }
    let report = rangedock::service::replay::replay(&log).unwrap();
    assert_eq!(
        report.mismatches, 0,
        "the controller no longer sends what it sent in this flight; first difference: {:?}",
        report.first_mismatch
    );
    // The flight engaged, docked and landed: hundreds of periods, most of them core steps.
    assert!(report.ticks > 200, "{report:?}");
    assert!(report.core_steps > 100, "{report:?}");
}
