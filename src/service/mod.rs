//! `rangedock run`: the companion-computer service.
//!
//! - [`control`]: the mission controller, pure and step-driven: every decision (phases,
//!   failsafes, engage sequences, command retries, setpoint shaping, records).
//! - [`formation_law`]: one formation agent inside the controller (tag ids → agents, neighbour
//!   clocks), pure as well.
//! - [`shell`]: the async shell around it: MAVLink link, UWB reader, ticker, records writer,
//!   systemd notifications, one cancellation path. It only moves bytes.
//! - [`streams`]: the telemetry rates the controller asks for (pure).
//! - [`replay`]: the controller re-run on a step log's recorded inputs, checked bit for bit.

pub mod control;
pub mod formation_law;
pub mod replay;
pub mod shell;
pub mod streams;

#[cfg(test)]
mod control_gcs_tests;
#[cfg(test)]
mod control_landing_tests;
#[cfg(test)]
mod control_tests;

pub use control::{ExitReason, MissionControl, Phase, horizontal_range};
pub use shell::{Agent, Endpoints, ParamsFile, ServiceError, UwbEndpoint, run, run_agent};
