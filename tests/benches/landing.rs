//! Landing bench (issue #24): the realistic 2-D docking mission flown end to end against
//! `rangedock-sitl` with `on_docked = "land"`, 10 seeds per row, and where the vehicle touched
//! down against the true docking point. Rows: each personality with the autopilot's precision
//! landing fed LANDING_TARGET (PX4 Precision Land; ArduCopter LAND with `PLND_ENABLED` = 1,
//! `PLND_TYPE` = 1), rangedock's own descent on its estimate (ArduCopter without precision
//! landing), `landing = "plain"` (LAND where it docked), and the two precision landings with the
//! vehicle's position estimate exact. Prints a Markdown table; asserts nothing.
//!
//! ```text
//! cargo build --release --workspace        # rangedock and rangedock-sitl
//! cargo bench --bench landing              # about 15 min; -- --seeds N for fewer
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
//! the vehicle's position-estimate error at that step (from its step log and the truth), the
//! touchdown's distance to that estimate (what the landing itself adds), and where an ideal
//! estimator would have touched down ([`ideal_touchdown_m`]: the floor the position-estimate
//! error sets).

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[path = "support/sitl_run.rs"]
mod sitl_run;
use sitl_run::{
    Killed, Result, binaries, fly_rows, median_and_worst, mission_law, start_sitl, step_records,
};

/// The SITL's landmark (its default, m north/east).
const LANDMARK: [f64; 2] = [5.0, 5.0];

/// Flights run side by side (each is two light processes in real time).
const PARALLEL: usize = 4;

struct Row {
    label: &'static str,
    autopilot: &'static str,
    sitl_args: &'static [&'static str],
    landing: &'static str,
    /// The vehicle's position estimate wanders as the realistic sensors say (false: it is the
    /// truth exactly; the UWB errors stay).
    position_error: bool,
}

const ROWS: [Row; 7] = [
    Row {
        label: "PX4, Precision Land on LANDING_TARGET",
        autopilot: "px4",
        sitl_args: &[],
        landing: "precision",
        position_error: true,
    },
    Row {
        label: "PX4, plain LAND where it docked",
        autopilot: "px4",
        sitl_args: &[],
        landing: "plain",
        position_error: true,
    },
    Row {
        label: "ArduPilot, LAND with PLND_ENABLED on LANDING_TARGET",
        autopilot: "ardupilot",
        sitl_args: &["--param", "PLND_ENABLED=1", "--param", "PLND_TYPE=1"],
        landing: "precision",
        position_error: true,
    },
    Row {
        label: "ArduPilot without precision landing: rangedock's descent",
        autopilot: "ardupilot",
        sitl_args: &[],
        landing: "precision",
        position_error: true,
    },
    Row {
        label: "ArduPilot, plain LAND where it docked",
        autopilot: "ardupilot",
        sitl_args: &[],
        landing: "plain",
        position_error: true,
    },
    Row {
        label: "PX4, Precision Land, position estimate without error",
        autopilot: "px4",
        sitl_args: &[],
        landing: "precision",
        position_error: false,
    },
    Row {
        label: "ArduPilot, LAND with PLND_ENABLED, position estimate without error",
        autopilot: "ardupilot",
        sitl_args: &["--param", "PLND_ENABLED=1", "--param", "PLND_TYPE=1"],
        landing: "precision",
        position_error: false,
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

/// The first true position on the ground after the vehicle had flown (t_s, n, e).
fn touchdown(rows: &[[f64; 4]]) -> Option<[f64; 3]> {
    let flown = rows.iter().position(|p| p[3] < -1.0)?;
    rows[flown..]
        .iter()
        .find(|p| p[3] > -0.02)
        .map(|p| [p[0], p[1], p[2]])
}

/// What an ideal estimator averages the vehicle's position-estimate error over before
/// docking (s): several of the Gauss–Markov part's 2-s correlation times.
const IDEAL_AVERAGE_S: f64 = 10.0;

/// Per step of the service's log with a LOCAL_POSITION_NED: its autopilot time (s), the phase,
/// the position-estimate error there (estimate − truth, n, e) and the docking point the service
/// estimated (its own frame), when it had one.
struct Step {
    t_s: f64,
    phase: String,
    error_m: [f64; 2],
    estimate_m: Option<[f64; 2]>,
}

/// The true position (n, e) at `t_s`, interpolated between the truth rows around it (the
/// vehicle moves up to 7.5 cm between two rows at the speed bound).
fn truth_at(rows: &[[f64; 4]], t_s: f64) -> Option<[f64; 2]> {
    let after = rows.iter().position(|r| r[0] >= t_s)?;
    let b = rows[after];
    let Some(a) = after.checked_sub(1).map(|i| rows[i]) else {
        return Some([b[1], b[2]]);
    };
    let w = if b[0] > a[0] {
        (t_s - a[0]) / (b[0] - a[0])
    } else {
        1.0
    };
    Some([a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2])])
}

/// The service's steps, against the truth at each step's autopilot time.
fn steps(logs: &Path, rows: &[[f64; 4]]) -> Option<Vec<Step>> {
    let mut steps = Vec::new();
    for r in step_records(logs)? {
        let Some((t_s, at)) = r["input"]["events"].as_array()?.iter().find_map(|e| {
            let pos = &e["event"]["Position"];
            let at = pos["position_m"].as_array()?;
            Some((
                pos["time_boot_ms"].as_f64()? / 1000.0,
                [at[0].as_f64()?, at[1].as_f64()?],
            ))
        }) else {
            continue;
        };
        let truth = truth_at(rows, t_s)?;
        let estimate_m = match (r["q_hat_m"].as_array(), r["p_m"].as_array()) {
            (Some(q), Some(p)) => Some([
                p[0].as_f64()? - q[0].as_f64()?,
                p[1].as_f64()? - q[1].as_f64()?,
            ]),
            _ => None,
        };
        steps.push(Step {
            t_s,
            phase: r["phase"].as_str().unwrap_or_default().to_owned(),
            error_m: [at[0] - truth[0], at[1] - truth[1]],
            estimate_m,
        });
    }
    Some(steps)
}

/// The docking point as the service last estimated it, carried into the true frame with the
/// vehicle's position-estimate error at that step (n, e).
fn last_estimate_in_truth(steps: &[Step]) -> Option<[f64; 2]> {
    let step = steps.iter().rev().find(|s| s.estimate_m.is_some())?;
    let estimate = step.estimate_m?;
    Some([estimate[0] - step.error_m[0], estimate[1] - step.error_m[1]])
}

/// Where an ideal estimator would have touched down (m from the true docking point): one that
/// knew the docking point in its own frame as well as averaging the vehicle's position-estimate
/// error over the [`IDEAL_AVERAGE_S`] before docking allows, and saw the direction to the
/// beacon (the only one a range sees) perfectly from then on, landed exactly on it. What is
/// left is the change of that error across the line of sight, from its mean before docking to
/// touchdown, which no range to one beacon can see.
fn ideal_touchdown_m(steps: &[Step], touchdown_s: f64, across: [f64; 2]) -> Option<f64> {
    let docked_s = steps
        .iter()
        .find(|s| matches!(s.phase.as_str(), "docked" | "landing" | "finishing"))?
        .t_s;
    let before: Vec<&Step> = steps
        .iter()
        .filter(|s| s.t_s <= docked_s && s.t_s >= docked_s - IDEAL_AVERAGE_S)
        .collect();
    let mean = |i: usize| before.iter().map(|s| s.error_m[i]).sum::<f64>() / before.len() as f64;
    let at_touchdown = steps.iter().min_by(|a, b| {
        (a.t_s - touchdown_s)
            .abs()
            .total_cmp(&(b.t_s - touchdown_s).abs())
    })?;
    let change = [
        at_touchdown.error_m[0] - mean(0),
        at_touchdown.error_m[1] - mean(1),
    ];
    (!before.is_empty()).then(|| (change[0] * across[0] + change[1] * across[1]).abs())
}

/// One flight's figures (m): the touchdown's distance to the true docking point, the last
/// estimate's (in the true frame), the touchdown's to that estimate, and the ideal estimator's
/// touchdown ([`ideal_touchdown_m`]).
#[derive(Clone, Copy)]
struct Landed {
    touchdown_m: f64,
    estimate_m: Option<f64>,
    from_estimate_m: Option<f64>,
    ideal_m: Option<f64>,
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
    if row.position_error {
        args.extend(sitl_run::REALISTIC_SENSORS);
    } else {
        // The SITL's own default is 2 cm of white error.
        args.extend(&sitl_run::REALISTIC_SENSORS[..sitl_run::UWB_FLAGS]);
        args.extend(["--pos-white-std-m", "0"]);
    }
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
    let across = [-x.y / x.x.hypot(x.y), x.x / x.x.hypot(x.y)];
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
                if let Some([t_s, n, e]) = touchdown(&rows) {
                    let p = [n, e];
                    let distance = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
                    let steps = steps(&dir.join("logs"), &rows).unwrap_or_default();
                    let estimate = last_estimate_in_truth(&steps);
                    let landed = Landed {
                        touchdown_m: distance(p, docking_point),
                        estimate_m: estimate.map(|e| distance(e, docking_point)),
                        from_estimate_m: estimate.map(|e| distance(p, e)),
                        ideal_m: ideal_touchdown_m(&steps, t_s, across),
                    };
                    eprintln!(
                        "{} seed {seed}: touchdown {:.3} m, ideal estimator {}",
                        row.label,
                        landed.touchdown_m,
                        landed
                            .ideal_m
                            .map_or("–".to_owned(), |v| format!("{v:.3} m"))
                    );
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
        "| landing | flights landed | touchdown to the docking point, median / worst | the last estimate's error | touchdown to the estimate | an ideal estimator's touchdown |"
    );
    println!("|---|---|---|---|---|---|");
    for (row, flights) in ROWS.iter().zip(results).filter(|(_, e)| !e.is_empty()) {
        let landed: Vec<Landed> = flights.iter().flatten().copied().collect();
        let spread = |values: Vec<f64>| median_and_worst(&values, 3, " m");
        println!(
            "| {} | {}/{} | {} | {} | {} | {} |",
            row.label,
            landed.len(),
            flights.len(),
            spread(landed.iter().map(|l| l.touchdown_m).collect()),
            spread(landed.iter().filter_map(|l| l.estimate_m).collect()),
            spread(landed.iter().filter_map(|l| l.from_estimate_m).collect()),
            spread(landed.iter().filter_map(|l| l.ideal_m).collect()),
        );
    }
    Ok(())
}
