//! rangedock-sitl: a simulated PX4 / ArduPilot Copter and UWB tag that real MAVLink clients
//! (MAVSDK, pymavlink, MAVProxy, QGroundControl, rangedock itself) can fly.
//!
//! ```text
//!                 ┌──────────────── run::Sitl (one thread, explicit sim clock) ───────────────┐
//!  UDP / TCP ──>  │ link (reader threads) ─> autopilot::{px4, ardupilot} ─> world::World.step │
//!  MAVLink   <──  │ link (loss injection) <─ outbox (ACKs, STATUSTEXT, streams)               │
//!  pty (UWB) <──  │ uwb::TagEmulator <── plant::RangeModel per pair <── world range truth     │
//!                 └───────────────────────────────────────────────────────────────────────────┘
//! ```
//!
//! - [`world`]: pure, step-driven vehicles, behaviours, estimate, anchor, range truth.
//! - [`autopilot`]: pure personalities: message in → state change + messages out.
//! - [`uwb`]: NLink NodeFrame2 / DWM1001 `lec` / text encoders and the pty tag emulator.
//! - [`link`]: MAVLink transports (UDP like PX4 SITL, TCP server like ArduPilot SITL).
//! - [`mesh`]: the radio network between the vehicles' companions (formation broadcasts are
//!   relayed from each vehicle's link to every other's).
//! - [`settings`]: CLI and config file → validated settings, including the fault schedule
//!   (MAVLink loss, reboot, estimate jump, UWB dropout windows and stuck ranges).
//! - [`run`]: the real-time (or `--speedup K`) loop that wires it all.

// The stacks still speak deprecated-but-current MAVLink (SET_MODE, REQUEST_DATA_STREAM,
// BODY_NED, REQUEST_AUTOPILOT_CAPABILITIES), so the personalities must too.
#[allow(deprecated)]
pub mod autopilot;
pub mod garbage;
pub mod link;
pub mod mesh;
pub mod routing;
pub mod run;
pub mod settings;
pub mod uwb;
pub mod world;
