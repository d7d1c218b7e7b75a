//! The autopilot side: pure MAVLink translation ([`translate`]), the formation-state payload
//! agents broadcast to each other ([`formation_wire`]) and the async link ([`link`]).
//! (Named `autopilot`, not `mavlink`, so that `use mavlink::…` stays unambiguous.)

pub mod formation_wire;
pub mod link;
pub mod signing;
pub mod translate;
pub mod udp_peer;

pub use translate::{AutopilotKind, FlightMode, VehicleEvent};
