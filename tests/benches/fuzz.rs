//! The fuzz targets of `tests/fuzzing/targets.rs` at full length: `cargo bench --bench fuzz`
//! (10⁶ cases per target; `-- CASES [SEED]` to change). Prints one row per target.

#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../fuzzing/targets.rs"]
mod fuzz;

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let cases = args
        .first()
        .and_then(|a| a.parse().ok())
        .unwrap_or(1_000_000);
    let seed = args
        .get(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(20_261_216);
    println!("fuzz: {cases} cases per target, seed {seed}");
    println!(
        "{:<24} {:>9} {:>9}  what the cases did",
        "target", "cases", "seconds"
    );
    for r in fuzz::run_all(cases, seed) {
        println!(
            "{:<24} {:>9} {:>9.1}  {}",
            r.target, r.cases, r.seconds, r.detail
        );
    }
    println!("no panic, no property violation");
}
