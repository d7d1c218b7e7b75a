//! Soak benchmark: an hour of simulated flight of `rangedock run` at 50 Hz against the SITL (PX4
//! personality), with a fault every few minutes; prints resident memory (start / end / max and
//! its slope), panics, each fault and how the records say it was handled, and whether the
//! records are complete (every step-log line parses and replays, pymavlink reads the whole
//! tlog, records against control periods). Exits 1 when a property fails. See
//! `tests/support/soak.rs` for the schedule and why the SITL runs at real time.
//!
//! ```text
//! cargo build --release -p rangedock-sitl
//! RANGEDOCK_PYTHON=target/ci-venv/bin/python cargo bench --bench soak
//! cargo bench --bench soak -- --duration-s 600 --segments 1 --fault-every-s 60   # shorter
//! ```
//!
//! `--duration-s` (or `SOAK_DURATION_S`, default 3600), `--segments` (default 2: each segment
//! is one SITL and one service process, ending with an autopilot reboot), `--fault-every-s`
//! (default 180), `--rate-hz` (default 50), `--dir` (kept files; default a temporary
//! directory, removed when everything passed).

#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../support/flight.rs"]
mod flight;
#[path = "../../sitl/tests/support/python.rs"]
mod peers_python;
#[path = "../support/soak.rs"]
mod soak;

fn options() -> Result<soak::SoakOptions, String> {
    let mut o = soak::SoakOptions {
        duration_s: std::env::var("SOAK_DURATION_S")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(3600.0),
        segments: 2,
        fault_every_s: 180.0,
        rate_hz: 50.0,
        dir: std::env::temp_dir().join(format!("rangedock-soak-{}", std::process::id())),
        python: String::new(),
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| args.next().ok_or(format!("{name} needs a value"));
        let number = |v: String| v.parse::<f64>().map_err(|e| format!("{a}: {e}"));
        match a.as_str() {
            "--bench" => {}
            "--duration-s" => o.duration_s = number(value(&a)?)?,
            "--segments" => o.segments = number(value(&a)?)? as usize,
            "--fault-every-s" => o.fault_every_s = number(value(&a)?)?,
            "--rate-hz" => o.rate_hz = number(value(&a)?)?,
            "--dir" => o.dir = value(&a)?.into(),
            other => {
                return Err(format!(
                    "unknown argument {other:?}; flags: --duration-s S, --segments N, --fault-every-s S, --rate-hz R, --dir DIR"
                ));
            }
        }
    }
    if !(o.duration_s > 0.0 && o.rate_hz > 0.0 && o.rate_hz <= 200.0 && o.segments > 0) {
        return Err("--duration-s > 0, --segments > 0 and --rate-hz in (0, 200] please".to_owned());
    }
    Ok(o)
}

fn main() {
    let mut o = match options() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("soak: {e}");
            std::process::exit(2);
        }
    };
    o.python = peers_python::python(&["pymavlink"]);
    let bin = match flight::Binaries::beside(env!("CARGO_BIN_EXE_rangedock")) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("soak: {e}");
            std::process::exit(2);
        }
    };
    let _ = std::fs::create_dir_all(&o.dir);
    println!(
        "soak: {} s simulated at {} Hz in {} segments, a fault every {} s, SITL px4 at real time; files in {}",
        o.duration_s,
        o.rate_hz,
        o.segments,
        o.fault_every_s,
        o.dir.display()
    );
    match soak::run(&bin, &o, &mut soak::print_segment) {
        Ok(report) => {
            report.print_summary();
            let problems = report.problems();
            if problems.is_empty() {
                let _ = std::fs::remove_dir_all(&o.dir);
            } else {
                println!("files kept in {}", o.dir.display());
                std::process::exit(1);
            }
        }
        Err(e) => {
            println!("soak failed: {e}; files in {}", o.dir.display());
            std::process::exit(1);
        }
    }
}
