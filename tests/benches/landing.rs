//! Landing bench (issue #24): the realistic 2-D docking mission flown end to end against
//! `rangedock-sitl` with `on_docked = "land"`, 10 seeds per row, and where the vehicle touched
//! down against the true docking point. Rows: each personality with the autopilot's precision
//! landing fed LANDING_TARGET (PX4 Precision Land; ArduCopter LAND with `PLND_ENABLED` = 1,
//! `PLND_TYPE` = 1), rangedock's own descent on its estimate (ArduCopter without precision
//! landing), and `landing = "plain"` (LAND where it docked). Prints a Markdown table; asserts
//! nothing.
//!
//! ```text
//! cargo build --release --workspace        # rangedock and rangedock-sitl
//! cargo bench --bench landing              # about 12 min; -- --seeds N for fewer
//! cargo bench --bench landing -- --rows 0,1  # some rows only (0-based, as printed)
//! RANGEDOCK_BENCH_KEEP=1 cargo bench …       # keep each flight's logs and records in the temp dir
//! ```
//!
//! The mission is `config/realistic-2d.toml`'s law (robust estimator) with the SITL set up as
//! the realistic sensors say: UWB σ = 0.1 m with 2 % NLOS outliers of +1…5 m, the position
//! estimate's 5 mm white, 3 cm Gauss–Markov (τ = 2 s) and 5 mm/√s random-walk errors. Per
//! flight the SITL's seed is the row's seed; the touchdown is the first true position on the
//! ground after the flight (`--truth-out`), its horizontal distance to landmark + x* (the
//! SITL's landmark (5, 5) and the mission's x* = (5√3, −5)). Beside it, where that error comes
//! from: the service's last estimate of the docking point, carried into the true frame with
//! the vehicle's position-estimate error at that step (from its step log and the truth), and
//! the touchdown's distance to that estimate (what the landing itself adds).

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[path = "support/sitl_run.rs"]
mod sitl_run;
use sitl_run::{Killed, Result, binaries, fly_rows, median_and_worst, mission_law, start_sitl};

/// The SITL's landmark (its default, m north/east).
const LANDMARK: [f64; 2] = [5.0, 5.0];

/// Flights run side by side (each is two light processes in real time).
const PARALLEL: usize = 4;

struct Row {
    label: &'static str,
    autopilot: &'static str,
    sitl_args: &'static [&'static str],
    landing: &'static str,
}

const ROWS: [Row; 5] = [
    Row {
        label: "PX4, Precision Land on LANDING_TARGET",
        autopilot: "px4",
        sitl_args: &[],
        landing: "precision",
    },
    Row {
        label: "PX4, plain LAND where it docked",
        autopilot: "px4",
        sitl_args: &[],
        landing: "plain",
    },
    Row {
        label: "ArduPilot, LAND with PLND_ENABLED on LANDING_TARGET",
        autopilot: "ardupilot",
        sitl_args: &["--param", "PLND_ENABLED=1", "--param", "PLND_TYPE=1"],
        landing: "precision",
    },
    Row {
        label: "ArduPilot without precision landing: rangedock's descent",
        autopilot: "ardupilot",
        sitl_args: &[],
        landing: "precision",
    },
    Row {
        label: "ArduPilot, plain LAND where it docked",
        autopilot: "ardupilot",
        sitl_args: &[],
        landing: "plain",
    },
];

/// The shipped realistic 2-D law, without its `[sim]`, with the service sections for the SITL.
fn mission(url: &str, tag: &Path, landing: &str) -> Result<String> {
    let law = mission_law("realistic-2d.toml")?;
    Ok(format!(
        "{law}\n[autopilot]\nurl = \"{url}\"\n[uwb]\nport = \"{}\"\nprotocol = \"nlink\"\n\
         [service]\nengage = \"auto\"\ntakeoff_alt_m = 2.5\non_docked = \"land\"\n\
         landing = \"{landing}\"\n",
        tag.display()
    ))
}

/// Every truth row: (t_s, n, e, d).
fn truth_rows(truth: &Path) -> Vec<[f64; 4]> {
    let text = std::fs::read_to_string(truth).unwrap_or_default();
    text.lines()
        .filter(|l| !l.starts_with('t'))
        .filter_map(|l| {
            let v: Vec<f64> = l.split(',').filter_map(|x| x.trim().parse().ok()).collect();
            (v.len() == 5).then(|| [v[0], v[2], v[3], v[4]])
        })
        .collect()
}

/// The first true position on the ground after the vehicle had flown (n, e).
fn touchdown(rows: &[[f64; 4]]) -> Option<[f64; 2]> {
    let flown = rows.iter().position(|p| p[3] < -1.0)?;
    rows[flown..]
        .iter()
        .find(|p| p[3] > -0.02)
        .map(|p| [p[1], p[2]])
}

/// The docking point as the service last estimated it, carried into the true frame with the
/// vehicle's position-estimate error at that step (n, e): the last step record with a q̂ and
/// the LOCAL_POSITION_NED it consumed, against the truth row of that autopilot time.
fn last_estimate_in_truth(logs: &Path, rows: &[[f64; 4]]) -> Option<[f64; 2]> {
    let log = std::fs::read_dir(logs)
        .ok()?
        .flatten()
        .map(|e| e.path())
        .find(|p| p.to_string_lossy().ends_with(".steps.jsonl"))?;
    let text = std::fs::read_to_string(log).ok()?;
    let mut found = None;
    for line in text.lines().skip(1) {
        let Ok(r) = serde_json::from_str::<serde_json::Value>(line) else {
            continue;
        };
        let (Some(q), Some(p)) = (r["q_hat_m"].as_array(), r["p_m"].as_array()) else {
            continue;
        };
        let estimate = [
            p[0].as_f64()? - q[0].as_f64()?,
            p[1].as_f64()? - q[1].as_f64()?,
        ];
        let position = r["input"]["events"].as_array()?.iter().find_map(|e| {
            let pos = &e["event"]["Position"];
            Some((
                pos["time_boot_ms"].as_f64()? / 1000.0,
                pos["position_m"].as_array()?.clone(),
            ))
        });
        if let Some((t, at)) = position {
            found = Some((estimate, t, [at[0].as_f64()?, at[1].as_f64()?]));
        }
    }
    let (estimate, t, at) = found?;
    let truth = rows
        .iter()
        .min_by(|a, b| (a[0] - t).abs().total_cmp(&(b[0] - t).abs()))?;
    Some([
        estimate[0] - (at[0] - truth[1]),
        estimate[1] - (at[1] - truth[2]),
    ])
}

/// One flight's figures (m): the touchdown's distance to the true docking point, the last
/// estimate's (in the true frame), and the touchdown's to that estimate.
#[derive(Clone, Copy)]
struct Landed {
    touchdown_m: f64,
    estimate_m: Option<f64>,
    from_estimate_m: Option<f64>,
}

/// One flight.
fn fly(index: usize, row: &Row, seed: u64) -> Result<Landed> {
    let (rangedock, sitl) = binaries()?;
    let dir = std::env::temp_dir().join(format!(
        "rangedock-landing-bench-{}-row{index}-{seed}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let (tag, truth) = (dir.join("tag"), dir.join("truth.csv"));
    let seed_text = seed.to_string();
    let truth_text = truth.to_string_lossy().into_owned();
    let mut args = vec!["--seed", &seed_text, "--duration-s", "400"];
    args.extend(sitl_run::REALISTIC_SENSORS);
    args.extend(row.sitl_args);
    args.extend(["--truth-out", &truth_text]);
    let (_sitl, url) = start_sitl(&sitl, row.autopilot, &tag, &args)?;
    let config = dir.join("mission.toml");
    let mut text = mission(&url, &tag, row.landing)?;
    text.push_str(&format!("log_dir = \"{}\"\n", dir.join("logs").display()));
    let x = rangedock::mission::Mission::from_toml_str(&text)
        .map_err(|e| e.to_string())?
        .docking
        .offset_m;
    let docking_point = [LANDMARK[0] + x.x, LANDMARK[1] + x.y];
    std::fs::write(&config, text).map_err(|e| e.to_string())?;
    let service = Command::new(&rangedock)
        .args(["run", "--config"])
        .arg(&config)
        .stdout(Stdio::null())
        .stderr(Stdio::from(
            std::fs::File::create(dir.join("rangedock.log")).map_err(|e| e.to_string())?,
        ))
        .spawn()
        .map_err(|e| e.to_string())?;
    let mut service = Killed(service);
    let deadline = Instant::now() + Duration::from_secs(300);
    loop {
        if let Some(status) = service.0.try_wait().map_err(|e| e.to_string())? {
            if !status.success() {
                return Err(format!("seed {seed}: rangedock exited {status}"));
            }
            // The service is done once the autopilot lands; the vehicle may still descend.
            let down_by = Instant::now() + Duration::from_secs(20);
            while Instant::now() < down_by {
                let rows = truth_rows(&truth);
                if let Some(p) = touchdown(&rows) {
                    let distance = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
                    let estimate = last_estimate_in_truth(&dir.join("logs"), &rows);
                    let landed = Landed {
                        touchdown_m: distance(p, docking_point),
                        estimate_m: estimate.map(|e| distance(e, docking_point)),
                        from_estimate_m: estimate.map(|e| distance(p, e)),
                    };
                    if std::env::var_os("RANGEDOCK_BENCH_KEEP").is_none() {
                        let _ = std::fs::remove_dir_all(&dir);
                    }
                    return Ok(landed);
                }
                std::thread::sleep(Duration::from_millis(200));
            }
            return Err(format!("seed {seed}: no touchdown in {}", truth.display()));
        }
        if Instant::now() > deadline {
            return Err(format!(
                "seed {seed}: not done in 300 s ({})",
                dir.display()
            ));
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn main() -> Result<()> {
    let (seeds, results, elapsed) = fly_rows(10, &ROWS, PARALLEL, |row| row.label.to_owned(), fly)?;
    println!(
        "realistic-2d in the SITL, {seeds} seeds per row, touchdown's horizontal distance to the true docking point ({:.0} s)",
        elapsed.as_secs_f64()
    );
    println!();
    println!(
        "| landing | flights landed | touchdown to the docking point, median / worst | the last estimate's error | touchdown to the estimate |"
    );
    println!("|---|---|---|---|---|");
    for (row, flights) in ROWS.iter().zip(results).filter(|(_, e)| !e.is_empty()) {
        let landed: Vec<Landed> = flights.iter().flatten().copied().collect();
        let spread = |values: Vec<f64>| median_and_worst(&values, 3, " m");
        println!(
            "| {} | {}/{} | {} | {} | {} |",
            row.label,
            landed.len(),
            flights.len(),
            spread(landed.iter().map(|l| l.touchdown_m).collect()),
            spread(landed.iter().filter_map(|l| l.estimate_m).collect()),
            spread(landed.iter().filter_map(|l| l.from_estimate_m).collect()),
        );
    }
    Ok(())
}
