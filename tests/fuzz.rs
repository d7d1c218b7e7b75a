//! The fuzz targets of `tests/fuzzing/targets.rs`, bounded for CI: 10 000 cases each from a fixed seed
//! (the full-length run is `cargo bench --bench fuzz`, 10⁶ cases each). A case that panics or
//! breaks a property fails with its target, seed and index.

#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "fuzzing/targets.rs"]
mod fuzz;

const CASES: u64 = 10_000;

#[test]
fn every_untrusted_input_is_rejected_or_handled_without_a_panic() {
    let seed = std::env::var("RANGEDOCK_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20_261_216);
    let rows = fuzz::run_all(CASES, seed);
    for r in &rows {
        println!(
            "{:<24} {:>8} cases  {:>6.2} s  {}",
            r.target, r.cases, r.seconds, r.detail
        );
    }
    assert_eq!(rows.len(), 8, "every target ran");
    // The generators reach past the front door: some messages decode, some logs replay and
    // some missions load, so the deeper code is fuzzed too.
    let detail = |t: &str| rows.iter().find(|r| r.target == t).unwrap().detail.clone();
    let leading = |d: String| d.split_whitespace().next().unwrap().parse::<u64>().unwrap();
    assert!(leading(detail("mavlink_bytes")) > CASES / 2);
    assert!(leading(detail("step_log")) > 0);
    assert!(leading(detail("mission_toml")) > 0);
    assert!(leading(detail("mavlink_messages")) == CASES);
    let docking: u64 = detail("mavlink_messages")
        .split(", ")
        .nth(1)
        .unwrap()
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        docking > CASES / 10,
        "the fuzzed controller reached docking in {docking} periods"
    );
    for uwb in [
        "uwb_bytes/dwm1001-shell",
        "uwb_bytes/dwm1001-tlv",
        "uwb_bytes/text",
    ] {
        assert!(leading(detail(uwb)) > 0, "{uwb} decoded nothing");
    }
}

#[test]
fn a_hostile_setpoint_property_violation_would_be_caught() {
    // The property check itself: a controller output above the bound must fail the case.
    let caught = std::panic::catch_unwind(|| {
        fuzz::assert_setpoints_within(
            &[rangedock::service::control::Outgoing::Setpoint {
                target_system: 1,
                time_boot_ms: 0,
                velocity_m_s: [2.0, 0.0, 0.0],
                yaw_rad: 0.0,
            }],
            1.0,
        )
    });
    assert!(caught.is_err());
}
