//! The bottom of the house: the types that the layers above exchange, importing nothing of ours
//! above them.
//!
//! - [`vehicle`]: vehicle events and commands, flight modes, landed state, autopilot kind,
//!   command acks, severities, outgoing messages.
//! - [`period`]: one control period's inputs and its step record, and how a mission ended.

pub mod period;
pub mod vehicle;
