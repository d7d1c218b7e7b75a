//! What the end-to-end benches share: the two release binaries, a child process killed with
//! its owner, the realistic sensors' SITL flags, and a SITL started with its link address read
//! from its `MAVLINK` line.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

pub type Result<T> = std::result::Result<T, String>;

/// The SITL's sensors as the realistic missions assume them: UWB σ = 0.1 m with 2 % NLOS
/// outliers of +1…5 m, the position estimate's 5 mm white, 3 cm Gauss–Markov (τ = 2 s) and
/// 5 mm/√s random-walk errors. The UWB flags come first ([`UWB_FLAGS`] of them).
pub const REALISTIC_SENSORS: [&str; 12] = [
    "--uwb-noise-std-m",
    "0.1",
    "--uwb-outlier-prob",
    "0.02",
    "--pos-white-std-m",
    "0.005",
    "--pos-markov-std-m",
    "0.03",
    "--pos-markov-tau-s",
    "2",
    "--pos-drift-m-per-sqrt-s",
    "0.005",
];

/// How many of [`REALISTIC_SENSORS`]' words are the UWB's (the rest are the position
/// estimate's).
#[allow(dead_code)] // not every bench that includes this file uses it
pub const UWB_FLAGS: usize = 4;

/// `rangedock` and `rangedock-sitl` from the same release build.
pub fn binaries() -> Result<(PathBuf, PathBuf)> {
    let rangedock = PathBuf::from(env!("CARGO_BIN_EXE_rangedock"));
    let sitl = rangedock.with_file_name("rangedock-sitl");
    if !sitl.exists() {
        return Err(format!(
            "{} not built: cargo build --release --workspace",
            sitl.display()
        ));
    }
    Ok((rangedock, sitl))
}

/// A child process, killed and reaped when this goes out of scope (also on a panic).
pub struct Killed(pub Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `sitl` for one vehicle with `args` (PX4 over UDP, ArduPilot over TCP), its tag on
/// `tag`; returns the process and the URL the service connects with.
pub fn start_sitl(
    sitl: &Path,
    autopilot: &str,
    tag: &Path,
    args: &[&str],
) -> Result<(Killed, String)> {
    // PX4: the SITL sends to this sink until the service's first datagram latches it.
    let sink = std::net::UdpSocket::bind("127.0.0.1:0").map_err(|e| e.to_string())?;
    let remote = sink.local_addr().map_err(|e| e.to_string())?.to_string();
    let transport: Vec<&str> = if autopilot == "px4" {
        vec!["--udp-bind", "127.0.0.1:0", "--udp-remote", &remote]
    } else {
        vec!["--tcp-listen", "127.0.0.1:0"]
    };
    let mut child = Command::new(sitl)
        .args(["--autopilot", autopilot])
        .args(&transport)
        .args(args)
        .arg("--uwb-link")
        .arg(tag)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| e.to_string())?;
    let stdout = child.stdout.take().ok_or("no SITL stdout")?;
    let process = Killed(child);
    let endpoint = rangedock::demo::wait_for_sitl(stdout, Duration::from_secs(30))?
        .into_iter()
        .find(|e| e.vehicle == 1)
        .ok_or("no MAVLINK line")?;
    let url = match endpoint.remote {
        Some(_) => format!("udpout:{}", endpoint.address),
        None => format!("tcpout:{}", endpoint.address),
    };
    Ok((process, url))
}

/// The records of the service's step log in `logs` (its `*.steps.jsonl`, the header line
/// skipped; a line that does not parse is left out), or `None` without one.
pub fn step_records(logs: &Path) -> Option<Vec<serde_json::Value>> {
    let log = std::fs::read_dir(logs)
        .ok()?
        .flatten()
        .map(|e| e.path())
        .find(|p| p.to_string_lossy().ends_with(".steps.jsonl"))?;
    let text = std::fs::read_to_string(log).ok()?;
    Some(
        text.lines()
            .skip(1)
            .filter_map(|line| serde_json::from_str(line).ok())
            .collect(),
    )
}

/// A shipped mission's law (everything before its `[sim]`), read from `config/`.
pub fn mission_law(file: &str) -> Result<String> {
    let path = format!("{}/config/{file}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{path}: {e}"))?;
    Ok(text.split("\n[sim]").next().unwrap_or(&text).to_owned())
}

/// Median and largest of `values` with `decimals` places, as "m / w" and `unit`, or "–" when
/// there are none.
pub fn median_and_worst(values: &[f64], decimals: usize, unit: &str) -> String {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    match (v.get(v.len().saturating_sub(1) / 2), v.last()) {
        (Some(m), Some(w)) => format!("{m:.decimals$} / {w:.decimals$}{unit}"),
        _ => "–".to_owned(),
    }
}

/// `--seeds N` (default `default_seeds`) and `--rows I,J,…` (0-based, below `row_count`;
/// default all) from the bench's command line.
fn seeds_and_rows(default_seeds: u64, row_count: usize) -> Result<(u64, Vec<usize>)> {
    let mut args = std::env::args().skip(1);
    let mut seeds = default_seeds;
    let mut rows: Vec<usize> = (0..row_count).collect();
    while let Some(a) = args.next() {
        match a.as_str() {
            "--bench" => {}
            "--rows" => {
                rows = args
                    .next()
                    .ok_or("--rows needs a list")?
                    .split(',')
                    .map(|r| r.trim().parse().ok().filter(|&r| r < row_count))
                    .collect::<Option<_>>()
                    .ok_or("--rows: 0-based row numbers")?;
            }
            "--seeds" => {
                seeds = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .ok_or("--seeds needs a number")?;
            }
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok((seeds, rows))
}

/// Flies `fly(row, seed)` for seeds 1…`seeds` of every row in `rows`, `parallel` flights at a
/// time, each worker taking the next flight as its last one ends. Per row (indexed as `rows`'
/// values, `row_count` in all), the outcomes in the order they ended; a failed flight is `None`
/// and its error goes to stderr under `label(row)`.
fn fly_all<T: Send>(
    rows: &[usize],
    row_count: usize,
    seeds: u64,
    parallel: usize,
    label: impl Fn(usize) -> String + Sync,
    fly: impl Fn(usize, u64) -> Result<T> + Sync,
) -> Vec<Vec<Option<T>>> {
    let jobs: Vec<(usize, u64)> = rows
        .iter()
        .flat_map(|&r| (1..=seeds).map(move |s| (r, s)))
        .collect();
    let next = std::sync::Mutex::new(jobs.into_iter());
    let results = std::sync::Mutex::new((0..row_count).map(|_| Vec::new()).collect::<Vec<_>>());
    std::thread::scope(|scope| {
        for _ in 0..parallel {
            scope.spawn(|| {
                loop {
                    let job = next.lock().map(|mut j| j.next()).ok().flatten();
                    let Some((r, seed)) = job else { break };
                    let outcome = fly(r, seed);
                    if let Err(e) = &outcome {
                        eprintln!("{}: {e}", label(r));
                    }
                    if let Ok(mut all) = results.lock() {
                        all[r].push(outcome.ok());
                    }
                }
            });
        }
    });
    results.into_inner().unwrap_or_default()
}

/// What [`fly_rows`] flew: the seed count, each row's outcomes (a failed flight is `None`) and
/// the wall time.
pub type Flights<T> = (u64, Vec<Vec<Option<T>>>, Duration);

/// The bench's flights: `--seeds N` (default `default_seeds`) of each row `--rows` picks from
/// `rows` (default all), flown by [`fly_all`] as `fly(index, row, seed)`; the outcomes are indexed as
/// `rows`.
pub fn fly_rows<R: Sync, T: Send>(
    default_seeds: u64,
    rows: &[R],
    parallel: usize,
    label: impl Fn(&R) -> String + Sync,
    fly: impl Fn(usize, &R, u64) -> Result<T> + Sync,
) -> Result<Flights<T>> {
    let (seeds, selected) = seeds_and_rows(default_seeds, rows.len())?;
    let started = std::time::Instant::now();
    let results = fly_all(
        &selected,
        rows.len(),
        seeds,
        parallel,
        |r| label(&rows[r]),
        |r, seed| fly(r, &rows[r], seed),
    );
    Ok((seeds, results, started.elapsed()))
}
