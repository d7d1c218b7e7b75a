//! The `rangedock` binary as a user runs it.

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
    let dir = std::env::temp_dir().join(format!("rangedock-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn check_accepts_paper_config_and_prints_conditions() {
    let out = rangedock()
        .args(["check", "--config"])
        .arg(config("paper-2d.toml"))
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("(14) γ(TU)² = 0.056250 < 2"), "{text}");
    assert!(text.contains("(15) C = 1 < β = 2 < 1/T = 10"), "{text}");
}

#[test]
fn invalid_config_exits_non_zero_with_one_line_naming_key_and_equation() {
    let dir = temp_dir("invalid");
    let text = std::fs::read_to_string(config("paper-2d.toml")).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, text.replace("gamma = 10.0", "gamma = 400.0")).unwrap();
    for command in ["check", "simulate"] {
        let out = rangedock()
            .args([command, "--config"])
            .arg(&bad)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2));
        let stderr = String::from_utf8(out.stderr).unwrap();
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(
            stderr.contains("gains.gamma = 400") && stderr.contains("(14)"),
            "{stderr}"
        );
    }
}

#[test]
fn simulate_json_reports_the_required_fields() {
    let out = rangedock()
        .args(["simulate", "--json", "--config"])
        .arg(config("paper-2d.toml"))
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["steps"], 6000);
    assert_eq!(v["duration_s"], 600.0);
    assert!(v["final_error_m"].as_f64().unwrap() < 0.1);
    assert!(v["settle_time_0_1m_s"].as_f64().unwrap() > 100.0);
    assert!(v["settle_time_0_01m_s"].is_null());
    let bound = v["lower_bound_s"].as_f64().unwrap();
    assert!((bound - 18.2137).abs() < 1e-3, "{bound}");
}

#[test]
fn flags_override_the_sim_section() {
    let out = rangedock()
        .args(["simulate", "--json", "--duration-s", "12.5", "--seed", "9"])
        .args([
            "--range-noise-std-m",
            "0.01",
            "--odometry-noise-std-m",
            "0.02",
            "--config",
        ])
        .arg(config("paper-3d.toml"))
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["steps"], 125);
    assert_eq!(v["seed"], 9);
    assert_eq!(v["range_noise_std_m"], 0.01);
    assert_eq!(v["odometry_noise_std_m"], 0.02);
}

#[test]
fn invalid_flag_value_is_rejected() {
    let out = rangedock()
        .args(["simulate", "--range-noise-std-m", "-1", "--config"])
        .arg(config("paper-2d.toml"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8(out.stderr)
            .unwrap()
            .contains("sim.range_noise_std_m")
    );
}

#[test]
fn simulate_writes_csv_and_svg() {
    let dir = temp_dir("outputs");
    for (name, columns) in [("paper-2d.toml", 10), ("paper-3d.toml", 13)] {
        let csv = dir.join(format!("{name}.csv"));
        let svg = dir.join(format!("{name}.svg"));
        let out = rangedock()
            .args(["simulate", "--duration-s", "30", "--config"])
            .arg(config(name))
            .arg("--csv")
            .arg(&csv)
            .arg("--plot")
            .arg(&svg)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = std::fs::read_to_string(&csv).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(header.len(), columns, "{header:?}");
        assert_eq!(header[0], "k");
        assert!(header.contains(&"xi_m") && header.contains(&"q_hat_n"));
        assert_eq!(lines.count(), 300);
        let picture = std::fs::read_to_string(&svg).unwrap();
        assert!(picture.starts_with("<svg") && picture.contains("landmark p*"));
    }
}

/// A malformed `autopilot.url` is an error at load (exit 2, naming the key), never a link that
/// retries forever.
#[test]
fn malformed_link_url_is_refused_at_load() {
    let dir = temp_dir("bad-url");
    let base = std::fs::read_to_string(config("sitl-px4.toml")).unwrap();
    let good = base
        .lines()
        .find(|l| l.trim_start().starts_with("url"))
        .expect("sitl-px4.toml names autopilot.url")
        .to_owned();
    for bad in [
        "udpin:0.0.0.0",
        "udpin:127.0.0.1:14540x",
        "tcpout:localhost:99999",
        "udpout::14540",
        "serial:/dev/ttyAMA0",
        "serial:/dev/ttyAMA0:fast",
        "http:example:80",
    ] {
        let path = dir.join("bad-url.toml");
        std::fs::write(&path, base.replace(&good, &format!("url = \"{bad}\""))).unwrap();
        let mut child = rangedock()
            .args(["run", "--config"])
            .arg(&path)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        let status = loop {
            if let Some(status) = child.try_wait().unwrap() {
                break status;
            }
            if std::time::Instant::now() > deadline {
                let _ = child.kill();
                panic!("`{bad}` was not refused: rangedock kept running");
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        };
        let mut stderr = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
        assert_eq!(status.code(), Some(2), "{bad}: {stderr}");
        assert!(stderr.contains("autopilot.url"), "{bad}: {stderr}");
    }
}
