//! rangedock-sitl: the SITL stub autopilot (a simulated PX4/ArduPilot vehicle and UWB tag).
//!
//! This crate is a placeholder in the workspace until the SITL issue fills it; it builds and runs
//! but simulates nothing yet.
