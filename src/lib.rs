//! rangedock: range-only relative docking of a drone next to a UWB beacon it cannot locate.
//!
//! Implements Cao, Qiu & Xie, "Relative docking and formation control via range and odometry
//! measurements", IEEE TCNS 7(2), 2020. Equation numbers in this crate refer to that paper.
//!
//! Module map and data flow:
//!
//! ```text
//! mission (TOML) ──> mission::Mission (validated once: (14), (15), a, n̄, vector lengths)
//!                        │
//!   range d_k ──┐        v
//!               ├──> docking::DockingLaw::step  (PURE: (8) estimator, (9) excitation,
//!   φ_{k−1} ────┘         │                         (10)–(12) saturated controller, triggers)
//!                         v
//!                  velocity setpoint ū_k, ‖ū_k‖ ≤ U
//! ```
//!
//! - [`docking`]: the pure core (no I/O, clock, logging or async).
//! - [`geometry`]: NED vectors and the mission dimension.
//! - [`mission`]: TOML mission files → validated domain types.
//! - [`plant`]: vehicle, position-estimate and UWB range models (pure, seeded), shared with the SITL;
//!   the range-error model fitted to recorded data, its fit and the recordings' CSV reader.
//! - [`uwb`]: sans-IO decoders and encoders of real UWB modules' serial formats, and the
//!   serial reader that survives unplugs.
//! - [`init`]: the commented starting mission `rangedock init` writes.
//! - [`report::flight`]: the summary and picture of a flown mission from its step log.
//! - [`rng`]: the seeded random generator of every simulation (a leaf; `sim::rng` re-exports it).
//! - [`sim`]: the offline closed loop on the paper's plant (1), with seeded noise as in Sec. V;
//!   the estimators replayed on recorded flights (`rangedock estimate`).
//! - [`vocabulary`]: what the autopilot adapter and the mission controller both speak (vehicle
//!   events and commands, one period's record), below both.
//! - [`autopilot`]: MAVLink ↔ vocabulary, the formation payload, signing, the link task.
//! - [`flightlog`]: the step log and tlog, and their writer thread.
//! - [`service`]: `rangedock run`: the pure mission controller and the async shell around it.
//!
//! The layers, bottom to top, and what each may use: README "Layout" (`tests/layers.rs`
//! checks it).

pub mod autopilot;
pub mod demo;
pub mod docking;
pub mod flightlog;
pub mod formation;
pub mod geometry;
pub mod init;
pub mod mission;
pub mod plant;
pub mod report;
pub mod rng;
pub mod safety;
pub mod service;
pub mod sim;
pub mod stats;
pub mod uwb;
pub mod vocabulary;
