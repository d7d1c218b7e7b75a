//! Models of the world the vehicle flies in: the vehicle's motion, its autopilot's position
//! estimate, and the UWB range measurement. Pure, step-driven and seeded; shared by
//! `rangedock simulate` and the SITL stub autopilot so that results carry over between them.

pub mod position_estimate;
pub mod range;
pub mod vehicle;
pub mod vertical;

pub use position_estimate::{Odometry, PositionErrorParams, PositionEstimate};
pub use range::{RangeModel, RangeModelParams, RangeReading};
pub use vehicle::{MAX_STEP_S, PlantParams, Vehicle, substeps};
pub use vertical::{HeightError, HeightErrorParams, VerticalParams};
