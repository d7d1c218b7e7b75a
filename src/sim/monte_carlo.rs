//! Monte-Carlo runs of the closed loop: N seeded runs spread over the CPU's cores, summarised by
//! median / p90 / max.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use super::{SimError, SimOutcome, run};
use crate::mission::{DEFAULT_DOCKED_HOLD_S, DEFAULT_DOCKED_THRESHOLD_M, Mission, SimWorld};

/// The per-run numbers the summary is made of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunMetrics {
    pub seed: u64,
    pub final_error_m: f64,
    pub rms_error_last_60s_m: f64,
    pub settle_time_0_5m_s: Option<f64>,
    pub settle_time_0_1m_s: Option<f64>,
    pub lower_bound_s: f64,
    /// The robust estimator's final range-bias estimate and its std (m), when it has one.
    pub range_bias: Option<(f64, f64)>,
    /// The first estimate's time (s), for the estimators that report one.
    pub first_estimate_s: Option<f64>,
    /// When the service's default rule (ξ < 0.15 m for 3 s) would have declared docked (s).
    pub docked_s: Option<f64>,
}

impl RunMetrics {
    pub fn of(outcome: &SimOutcome) -> Self {
        Self {
            seed: outcome.world.seed,
            final_error_m: outcome.final_error_m(),
            rms_error_last_60s_m: outcome.rms_error_last_s(60.0),
            settle_time_0_5m_s: outcome.settle_time_s(0.5),
            settle_time_0_1m_s: outcome.settle_time_s(0.1),
            lower_bound_s: outcome.lower_bound_s(),
            range_bias: outcome.final_range_bias(),
            first_estimate_s: outcome.first_estimate_s(),
            docked_s: outcome.docked_s(DEFAULT_DOCKED_THRESHOLD_M, DEFAULT_DOCKED_HOLD_S),
        }
    }

    /// Settled within 0.5 m before the end and stayed there.
    pub fn is_converged(&self) -> bool {
        self.settle_time_0_5m_s.is_some()
    }
}

/// Median, 90th percentile and maximum; a run that never settled counts as +∞ (and makes the
/// statistic `None` once it reaches that rank).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    pub median: Option<f64>,
    pub p90: Option<f64>,
    pub max: Option<f64>,
}

impl Spread {
    pub fn of(values: impl Iterator<Item = Option<f64>>) -> Self {
        let mut v: Vec<f64> = values.map(|x| x.unwrap_or(f64::INFINITY)).collect();
        v.sort_by(f64::total_cmp);
        let pick = |q: f64| -> Option<f64> {
            if v.is_empty() {
                return None;
            }
            // Nearest-rank quantile.
            let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
            let x = v[rank - 1];
            x.is_finite().then_some(x)
        };
        Spread {
            median: pick(0.5),
            p90: pick(0.9),
            max: pick(1.0),
        }
    }

    pub fn to_json(self) -> serde_json::Value {
        serde_json::json!({ "median": self.median, "p90": self.p90, "max": self.max })
    }
}

/// The summary of N runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    pub runs: Vec<RunMetrics>,
}

impl Summary {
    pub fn converged_fraction(&self) -> f64 {
        let n = self.runs.iter().filter(|r| r.is_converged()).count();
        n as f64 / self.runs.len().max(1) as f64
    }

    pub fn to_json(&self) -> serde_json::Value {
        let r = &self.runs;
        let ratio = |t: Option<f64>, m: &RunMetrics| t.map(|t| t / m.lower_bound_s);
        serde_json::json!({
            "runs": r.len(),
            "converged_fraction": self.converged_fraction(),
            "final_error_m": Spread::of(r.iter().map(|m| Some(m.final_error_m))).to_json(),
            "rms_error_last_60s_m": Spread::of(r.iter().map(|m| Some(m.rms_error_last_60s_m))).to_json(),
            "settle_time_0_5m_s": Spread::of(r.iter().map(|m| m.settle_time_0_5m_s)).to_json(),
            "settle_time_0_1m_s": Spread::of(r.iter().map(|m| m.settle_time_0_1m_s)).to_json(),
            "settle_time_0_5m_s_over_lower_bound": Spread::of(r.iter().map(|m| ratio(m.settle_time_0_5m_s, m))).to_json(),
            "settle_time_0_1m_s_over_lower_bound": Spread::of(r.iter().map(|m| ratio(m.settle_time_0_1m_s, m))).to_json(),
            "first_estimate_s": Spread::of(r.iter().map(|m| m.first_estimate_s)).to_json(),
            "docked_s": Spread::of(r.iter().map(|m| m.docked_s)).to_json(),
            "lower_bound_s": r.first().map(|m| m.lower_bound_s),
            "seeds": r.iter().map(|m| m.seed).collect::<Vec<_>>(),
        })
    }
}

/// Runs seeds `world.seed`, `world.seed + 1`, … on `threads` worker threads. `on_done` is called
/// after each run with the number finished so far (for progress display).
pub fn run_many(
    mission: &Mission,
    world: &SimWorld,
    runs: usize,
    threads: usize,
    on_done: &(dyn Fn(usize) + Sync),
) -> Result<Summary, SimError> {
    let results = each_seed(runs, threads, on_done, |i| {
        let mut w = *world;
        w.seed = world.seed.wrapping_add(i as u64);
        run(mission, &w).map(|o| RunMetrics::of(&o))
    });
    let mut collected = results;
    collected.sort_by_key(|r| r.as_ref().map_or(0, |m| m.seed));
    let runs = collected.into_iter().collect::<Result<Vec<_>, _>>()?;
    Ok(Summary { runs })
}

/// Runs `run_one(0)`, `run_one(1)`, … `run_one(runs − 1)` on `threads` worker threads and
/// returns the results in the order they finished. `on_done` is called after each run with
/// the number finished so far (for progress display).
pub fn each_seed<T: Send>(
    runs: usize,
    threads: usize,
    on_done: &(dyn Fn(usize) + Sync),
    run_one: impl Fn(usize) -> T + Sync,
) -> Vec<T> {
    let next = AtomicUsize::new(0);
    let finished = AtomicUsize::new(0);
    let results = Mutex::new(Vec::with_capacity(runs));
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, runs.max(1)) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= runs {
                        break;
                    }
                    let result = run_one(i);
                    if let Ok(mut all) = results.lock() {
                        all.push(result);
                    }
                    on_done(finished.fetch_add(1, Ordering::Relaxed) + 1);
                }
            });
        }
    });
    results.into_inner().unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_uses_nearest_rank_and_treats_never_as_infinite() {
        let s = Spread::of((1..=10).map(|x| Some(f64::from(x))));
        assert_eq!(s.median, Some(5.0));
        assert_eq!(s.p90, Some(9.0));
        assert_eq!(s.max, Some(10.0));
        let s = Spread::of([Some(1.0), None, Some(2.0)].into_iter());
        assert_eq!(s.median, Some(2.0));
        assert_eq!(s.max, None);
    }
}
