//! The `rangedock` command line: the arguments ([`Cli`]), one [`run`] per command, and what a
//! command comes to ([`Outcome`], [`Error`]) mapped to the exit code in one place
//! ([`exit_code`]). This is the program's edge: the mission file is read here once per command,
//! the environment is read here, and everything below gets its inputs as parameters.

mod check;
mod mission_file;
mod outcome;
mod recordings;
mod service;
mod simulate;
mod tools;

use std::path::PathBuf;

use clap::{Parser, Subcommand, ValueEnum};

use rangedock::init::Autopilot;
use rangedock::uwb::Protocol;

pub use outcome::{Error, Outcome, exit_code};

#[derive(Parser)]
#[command(
    name = "rangedock",
    version,
    about = "Range-only relative docking to a UWB beacon"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Validate a mission file and print the derived conditions (14), (15).
    Check {
        #[arg(long)]
        config: PathBuf,
        /// Override a mission key before validation, e.g. `--set gains.gamma=5` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
    },
    /// Run the closed loop offline on the paper's plant (1), as fast as the CPU allows.
    Simulate(simulate::SimulateArgs),
    /// Fly the mission: connect to the autopilot and the UWB tag, dock, finish. Runs as a
    /// systemd service (Type=notify); SIGTERM/SIGINT stop it cleanly.
    Run {
        #[arg(long)]
        config: PathBuf,
        /// Override a mission key before validation (repeatable). With `--agent`: keys
        /// `autopilot.*`, `uwb.*` and `service.*`, for this vehicle only.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Formation missions: fly the agent with this id (each vehicle's companion runs one).
        #[arg(long, value_name = "ID")]
        agent: Option<u32>,
        /// Where parameters set from the ground station persist (read at start as overrides
        /// after `--set`); default: MISSION.params.toml next to the mission file.
        #[arg(long, value_name = "PATH")]
        params_file: Option<PathBuf>,
    },
    /// Start the SITL stub autopilot and fly a 2-D docking mission against it with the real
    /// service; print how close to the true docking point the vehicle got.
    Demo {
        /// Where to put the logs (default: a new temporary directory).
        #[arg(long)]
        dir: Option<PathBuf>,
    },
    /// Re-run the docking core on a recorded step log and check that it reproduces every
    /// setpoint exactly.
    Replay {
        /// A `*.steps.jsonl` file written by `rangedock run`.
        steplog: PathBuf,
    },
    /// Print live ranges per peer from a UWB tag, with rate and error counters: the first thing
    /// to run when wiring a tag.
    Uwb(tools::UwbArgs),
    /// Summarise a flight from its step log and, with --plot, draw it as SVG.
    Report {
        /// A `*.steps.jsonl` file written by `rangedock run`.
        steplog: PathBuf,
        /// Write the picture of the flight here.
        #[arg(long, value_name = "PATH.svg")]
        plot: Option<PathBuf>,
        /// The SITL's --truth-out CSV of the same flight: adds the true errors.
        #[arg(long, value_name = "CSV")]
        truth: Option<PathBuf>,
        /// The anchor's true position for --truth (the SITL's --landmark-m), e.g. 5,5,0.
        #[arg(
            long,
            value_name = "N,E,D",
            requires = "truth",
            allow_hyphen_values = true
        )]
        landmark_m: Option<String>,
        /// Print the summary as one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Fit the range-error model (distance-dependent bias, AR(1) noise, outlier bursts) to
    /// recorded ranges with ground truth, and print its parameters.
    FitRangeModel(recordings::FitArgs),
    /// Replay a docking estimator on a flight recording's ranges and trajectory; print the
    /// anchor estimate's error over time and beside the least-squares reference.
    Estimate(recordings::EstimateArgs),
    /// Write a commented starting mission for your autopilot and UWB tag.
    Init {
        /// px4 or ardupilot.
        #[arg(long, value_enum, ignore_case = true, hide_possible_values = true)]
        autopilot: Autopilot,
        /// Tag protocol: nlink, dwm1001-shell, dwm1001-tlv or text.
        #[arg(long, value_enum, ignore_case = true, hide_possible_values = true)]
        uwb: ProtocolArg,
        /// Where to write the mission file.
        output: PathBuf,
        /// Overwrite the file if it exists.
        #[arg(long)]
        force: bool,
    },
}

/// A UWB tag protocol as the command line spells it (with the names the mission file accepts
/// as aliases).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ProtocolArg {
    // Nooploop LinkTrack NLink.
    #[value(alias = "linktrack", alias = "nooploop")]
    Nlink,
    // DWM1001 shell `lec` stream.
    #[value(alias = "dwm1001_shell", alias = "dwm1001", alias = "lec")]
    Dwm1001Shell,
    // DWM1001 TLV `loc_get` polling.
    #[value(alias = "dwm1001_tlv", alias = "tlv")]
    Dwm1001Tlv,
    // DW1000-Arduino / TREK1000 text lines.
    #[value(alias = "dw1000", alias = "trek1000")]
    Text,
}

impl From<ProtocolArg> for Protocol {
    fn from(arg: ProtocolArg) -> Self {
        match arg {
            ProtocolArg::Nlink => Self::Nlink,
            ProtocolArg::Dwm1001Shell => Self::Dwm1001Shell,
            ProtocolArg::Dwm1001Tlv => Self::Dwm1001Tlv,
            ProtocolArg::Text => Self::Text,
        }
    }
}

/// Runs the command `cli` names.
pub fn run(cli: Cli) -> Result<Outcome, Error> {
    match cli.command {
        Command::Check { config, overrides } => check::check(&config, &overrides),
        Command::Run {
            config,
            overrides,
            agent,
            params_file,
        } => service::run(&config, &overrides, agent, params_file),
        Command::Replay { steplog } => tools::replay(&steplog),
        Command::Demo { dir } => tools::demo(dir),
        Command::Uwb(args) => tools::uwb_monitor(args),
        Command::Report {
            steplog,
            plot,
            truth,
            landmark_m,
            json,
        } => tools::report(&steplog, plot.as_deref(), truth, landmark_m, json),
        Command::Init {
            autopilot,
            uwb,
            output,
            force,
        } => tools::init(autopilot, uwb.into(), &output, force),
        Command::Simulate(args) => simulate::simulate(args),
        Command::FitRangeModel(args) => recordings::fit_range_model(args),
        Command::Estimate(args) => recordings::estimate(args),
    }
}
