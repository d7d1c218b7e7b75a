//! `rangedock check` and `rangedock simulate` on formation missions, as a user runs them.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::PathBuf;
use std::process::Command;

fn rangedock() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rangedock"))
}

fn config(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("config")
        .join(name)
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "rangedock-formation-cli-{name}-{}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn check_prints_the_layers_and_each_agents_lower_bound() {
    let out = rangedock()
        .args(["check", "--config"])
        .arg(config("paper-formation-2d.toml"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("𝒱_0 = {0 (landmark)}, 𝒱_1 = {1, 2}, 𝒱_2 = {3}"),
        "{text}"
    );
    assert!(text.contains("(25) γ(2TU)² = 0.225000 < 2"), "{text}");
    // ‖(0, 0) − ((5, 5) + (0, 10))‖ / 0.75 = √250 / 0.75.
    assert!(
        text.contains("agent 1: layer 1") && text.contains("lower bound 21.082 s"),
        "{text}"
    );
    assert!(text.contains("agent 3: layer 2"), "{text}");
}

#[test]
fn an_invalid_graph_exits_2_with_one_line_naming_the_key() {
    let dir = temp_dir("cycle");
    let text = std::fs::read_to_string(config("paper-formation-2d.toml")).unwrap();
    let bad = dir.join("cycle.toml");
    let cyclic = text.replacen(
        "neighbors = [{ id = 0, weight = 0.25 }]     # a_10",
        "neighbors = [{ id = 3, weight = 0.25 }]     # a_10",
        1,
    );
    assert_ne!(cyclic, text);
    std::fs::write(&bad, cyclic).unwrap();
    for command in ["check", "simulate"] {
        let out = rangedock()
            .args([command, "--config"])
            .arg(&bad)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{command}");
        let stderr = String::from_utf8(out.stderr).unwrap();
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(
            stderr.starts_with("error: agents[id=1].neighbors") && stderr.contains("acyclic"),
            "{stderr}"
        );
    }
}

#[test]
fn check_warns_of_targets_closer_than_the_guard_naming_both_vehicles() {
    // x_1* = (0, 10), x_2* = (−10, 0), x_3* = (10, 0): 1–2 and 1–3 are √200 = 14.14 m apart,
    // 2–3 are 20 m. Agents 1 and 2 range only the beacon; agent 3 ranges both.
    let dir = temp_dir("separation");
    let text = std::fs::read_to_string(config("paper-formation-2d.toml")).unwrap();
    let guarded = dir.join("guarded.toml");
    std::fs::write(
        &guarded,
        format!("{text}\n[formation]\nmin_separation_m = 15.0\n"),
    )
    .unwrap();
    let out = rangedock()
        .args(["check", "--config"])
        .arg(&guarded)
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("separation guard: 15 m"), "{text}");
    let warnings: Vec<&str> = text.lines().filter(|l| l.contains("warning:")).collect();
    assert_eq!(warnings.len(), 2, "{text}");
    assert!(
        warnings[0].contains("agents 1 and 2: their targets are 14.14 m apart")
            && warnings[0].contains("do not range each other"),
        "{text}"
    );
    assert!(
        warnings[1].contains("agents 1 and 3") && warnings[1].contains("agent 3 ranges the other"),
        "{text}"
    );
    // Without the key: no guard line, no such warning.
    let out = rangedock()
        .args(["check", "--config"])
        .arg(config("paper-formation-2d.toml"))
        .output()
        .unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        !text.contains("separation") && !text.contains("warning:"),
        "{text}"
    );
}

#[test]
fn simulate_prints_the_issues_json_keys_and_draws_the_formation() {
    let dir = temp_dir("simulate");
    let plot = dir.join("formation.svg");
    let out = rangedock()
        .args(["simulate", "--json", "--duration-s", "120", "--config"])
        .arg(config("paper-formation-2d.toml"))
        .arg("--plot")
        .arg(&plot)
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let agents = value["agents"].as_array().unwrap();
    assert_eq!(agents.len(), 3);
    for key in [
        "final_error_m",
        "settle_time_0_5m_s",
        "settle_time_0_1m_s",
        "lower_bound_s",
        "rms_error_last_60s_m",
    ] {
        assert!(
            agents.iter().all(|a| a.get(key).is_some()),
            "agents lack {key}"
        );
        assert!(value["worst"].get(key).is_some(), "worst lacks {key}");
    }
    assert_eq!(agents[2]["id"], 3);
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(
        svg.contains("agent 3") && svg.contains("landmark"),
        "plot lacks labels"
    );
}

#[test]
fn simulate_runs_reports_the_worst_agents_spread() {
    let out = rangedock()
        .args([
            "simulate",
            "--json",
            "--runs",
            "3",
            "--duration-s",
            "60",
            "--config",
        ])
        .arg(config("realistic-formation-2d.toml"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(value["runs"], 3);
    assert_eq!(value["seeds"], serde_json::json!([1, 2, 3]));
    let rms = &value["worst"]["rms_error_last_60s_m"];
    let (median, max) = (
        rms["median"].as_f64().unwrap(),
        rms["max"].as_f64().unwrap(),
    );
    assert!(median > 0.0 && median <= max, "{rms}");
}

#[test]
fn overrides_are_refused_not_ignored() {
    let out = rangedock()
        .args(["check", "--set", "gains.gamma=5", "--config"])
        .arg(config("paper-formation-2d.toml"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(stderr.contains("not supported for formation"), "{stderr}");
}

#[test]
fn run_on_a_formation_mission_needs_an_agent_that_exists_and_a_tag() {
    // No --agent: one vehicle per service.
    let out = rangedock()
        .args(["run", "--config"])
        .arg(config("realistic-formation-2d.toml"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("pass --agent ID"));
    // An id no [[agents]] has.
    let out = rangedock()
        .args(["run", "--agent", "9", "--config"])
        .arg(config("realistic-formation-2d.toml"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--agent = 9: no [[agents]] has this id")
    );
    // The shipped file names no tag port: this vehicle's must come from the file or --set.
    let out = rangedock()
        .args(["run", "--agent", "1", "--config"])
        .arg(config("realistic-formation-2d.toml"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("uwb.port"),
        "{out:?}"
    );
    // --set outside autopilot/uwb/service is refused, naming the allowed keys.
    let out = rangedock()
        .args(["run", "--agent", "1", "--set", "gains.gamma=5", "--config"])
        .arg(config("realistic-formation-2d.toml"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("--set autopilot.KEY"));
}

#[test]
fn agent_is_refused_on_a_docking_mission() {
    let out = rangedock()
        .args(["run", "--agent", "1", "--config"])
        .arg(config("paper-2d.toml"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("--agent is for formation missions"));
}
