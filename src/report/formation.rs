//! Formation missions on disk and Monte-Carlo runs of them on threads: the I/O half of
//! [`crate::formation`], which stays pure. The `rangedock check` and `rangedock simulate`
//! commands print what [`crate::formation::summary`] says.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::formation::mission::{FormationMission, FormationWorld};
use crate::formation::sim::{self, FormationSimError, WorstMetrics};
use crate::formation::summary::FormationSummary;
use crate::mission::MissionError;

/// A formation mission file as read from disk.
#[derive(Debug, Clone)]
pub struct FormationFile {
    pub path: PathBuf,
    pub text: String,
}

impl FormationFile {
    /// The file at `path`, whose text is `text`, if it is a formation mission
    /// (`[mission] mode = "formation"`); `None` otherwise.
    pub fn if_formation(path: &Path, text: &str) -> Option<Self> {
        crate::formation::mission::is_formation(text).then(|| Self {
            path: path.to_owned(),
            text: text.to_owned(),
        })
    }

    /// Validates the mission; load errors name the file.
    pub fn mission(&self) -> Result<FormationMission, MissionError> {
        crate::mission::check_mission_file_mode(&self.path)?;
        FormationMission::from_toml_str(&self.text).map_err(|e| match e {
            MissionError::Load { message, .. } => MissionError::Load {
                path: self.path.display().to_string(),
                message,
            },
            other => other,
        })
    }
}

/// Runs seeds `world.seed`, `world.seed + 1`, … on `threads` threads.
pub fn run_many(
    mission: &FormationMission,
    world: &FormationWorld,
    runs: usize,
    threads: usize,
    on_done: &(dyn Fn(usize) + Sync),
) -> Result<FormationSummary, FormationSimError> {
    let next = AtomicUsize::new(0);
    let finished = AtomicUsize::new(0);
    let results: Mutex<Vec<Result<(u64, WorstMetrics), FormationSimError>>> =
        Mutex::new(Vec::with_capacity(runs));
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, runs.max(1)) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= runs {
                        break;
                    }
                    let mut w = world.clone();
                    w.world.seed = world.world.seed.wrapping_add(i as u64);
                    let r = sim::run(mission, &w).map(|o| (o.seed, o.worst()));
                    if let Ok(mut all) = results.lock() {
                        all.push(r);
                    }
                    on_done(finished.fetch_add(1, Ordering::Relaxed) + 1);
                }
            });
        }
    });
    let mut collected = results
        .into_inner()
        .unwrap_or_default()
        .into_iter()
        .collect::<Result<Vec<_>, _>>()?;
    collected.sort_by_key(|(seed, _)| *seed);
    Ok(FormationSummary {
        seeds: collected.iter().map(|(s, _)| *s).collect(),
        worst: collected.into_iter().map(|(_, w)| w).collect(),
    })
}
