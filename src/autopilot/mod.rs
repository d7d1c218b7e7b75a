//! The autopilot side: pure MAVLink translation ([`translate`]) and the async link ([`link`]).
//! (Named `autopilot`, not `mavlink`, so that `use mavlink::…` stays unambiguous.)

pub mod link;
pub mod translate;

pub use translate::{AutopilotKind, FlightMode, VehicleEvent};
