//! Formation missions on disk, Monte-Carlo runs of them on threads and the picture of a run:
//! the I/O half of [`crate::formation`], which stays pure. The `rangedock check` and
//! `rangedock simulate` commands print what [`crate::formation::summary`] says.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use crate::formation::mission::{FormationMission, FormationWorld};
use crate::formation::sim::{self, FormationOutcome, FormationSimError};
use crate::formation::summary::FormationSummary;
use crate::geometry::{Dimension, Ned};
use crate::mission::MissionError;
use crate::sim::monte_carlo::each_seed;

use super::plot;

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
    let mut collected = each_seed(runs, threads, on_done, |i| {
        let mut w = world.clone();
        w.world.seed = world.world.seed.wrapping_add(i as u64);
        sim::run(mission, &w).map(|o| (o.seed, o.worst()))
    })
    .into_iter()
    .collect::<Result<Vec<_>, _>>()?;
    collected.sort_by_key(|(seed, _)| *seed);
    Ok(FormationSummary {
        seeds: collected.iter().map(|(s, _)| *s).collect(),
        worst: collected.into_iter().map(|(_, w)| w).collect(),
    })
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(0, 128, 0),
    RGBColor(0, 90, 200),
    RGBColor(200, 120, 0),
    RGBColor(140, 0, 160),
    RGBColor(0, 150, 150),
    RGBColor(120, 120, 120),
];

/// The formation drawn like the paper's Figs. 7–8, as an SVG document: each robot's path, its
/// desired position p* + x_i* (circle), where it ended (filled triangle) and the landmark
/// (cross). In 3-D the axes are (north, down, east) with down drawn upwards, as in the docking
/// plot. Errors are plotters' messages.
pub fn render_svg(outcome: &FormationOutcome, dimension: Dimension) -> Result<String, String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, plot::SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut all: Vec<Ned> = vec![outcome.landmark_m];
        for a in &outcome.agents {
            all.extend(a.positions_m.iter().copied());
            all.push(a.target_m);
        }
        let caption = format!(
            "rangedock: {}-D formation of {}, worst final error {:.3} m",
            dimension.n(),
            outcome.agents.len(),
            outcome.worst().final_error_m
        );
        match dimension {
            Dimension::Two => {
                let mut chart = plot::chart_2d(&root, &caption, &all)?;
                draw_agents(&mut chart, outcome, plot::ne)?;
                plot::legend(&mut chart)?;
            }
            Dimension::Three => {
                let mut chart = plot::chart_3d(&root, &caption, &all)?;
                draw_agents(&mut chart, outcome, plot::nde)?;
                plot::legend(&mut chart)?;
            }
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

/// Each agent's path, target and end, then the landmark, drawn where `project` puts a position.
fn draw_agents<'a, DB: plot::Backend + 'a, CT: plot::Coords>(
    chart: &mut ChartContext<'a, DB, CT>,
    outcome: &FormationOutcome,
    project: impl Fn(&Ned) -> CT::From,
) -> Result<(), String> {
    for (i, a) in outcome.agents.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        plot::path(
            chart,
            &a.positions_m,
            &project,
            colour,
            format!("agent {}", a.id),
        )?;
        chart
            .draw_series([Circle::new(project(&a.target_m), 8, RED.stroke_width(2))])
            .map_err(|e| e.to_string())?;
        if let Some(last) = a.positions_m.last() {
            chart
                .draw_series([TriangleMarker::new(project(last), 6, RED.filled())])
                .map_err(|e| e.to_string())?;
        }
    }
    plot::landmark(chart, project(&outcome.landmark_m))
}
