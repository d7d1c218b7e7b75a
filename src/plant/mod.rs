//! Models of the world the vehicle flies in: the vehicle's motion, its autopilot's position
//! estimate, and the UWB range measurement (with a range-error model fitted to recorded data, its
//! fit, and the recordings' reader). Pure, step-driven and seeded; shared by
//! `rangedock simulate` and the SITL stub autopilot so that results carry over between them.

pub mod position_estimate;
pub mod range;
pub mod range_error;
pub mod range_fit;
pub mod recording;
pub mod vehicle;
pub mod vertical;

pub use position_estimate::{Odometry, PositionErrorParams, PositionEstimate};
pub use range::{RangeModel, RangeModelParams, RangeReading};
pub use range_error::{FittedRangeModel, RangePreset};
pub use vehicle::{MAX_STEP_S, PlantParams, Vehicle, substeps};
pub use vertical::{HeightError, HeightErrorParams, VerticalParams};
