//! Frames, vectors and the mission's dimension.
//!
//! Every position, displacement and velocity in rangedock is an `nalgebra::Vector3<f64>` in the
//! local NED frame (north, east, down; metres or metres per second). A 2-D mission uses north and
//! east and keeps the down component exactly 0 inside the core, so no generic-dimension bounds
//! leak into signatures.

use nalgebra::Vector3;

/// A vector in the local NED frame (m, or m/s for velocities).
pub type Ned = Vector3<f64>;

/// The dimension n of the docking problem (paper: n = 2, 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "u8", into = "u8")]
pub enum Dimension {
    /// North and east; the down component is not controlled by the law.
    Two,
    /// North, east and down.
    Three,
}

impl Dimension {
    /// n as a number.
    pub fn n(self) -> usize {
        match self {
            Dimension::Two => 2,
            Dimension::Three => 3,
        }
    }

    /// `v` with the components outside this dimension set to zero.
    pub fn project(self, v: Ned) -> Ned {
        match self {
            Dimension::Two => Ned::new(v.x, v.y, 0.0),
            Dimension::Three => v,
        }
    }

    /// Builds a vector from a slice of exactly n components (missing ones are zero).
    /// Returns `None` when the slice length is not n.
    pub fn vector_from(self, components: &[f64]) -> Option<Ned> {
        match (self, components) {
            (Dimension::Two, [n, e]) => Some(Ned::new(*n, *e, 0.0)),
            (Dimension::Three, [n, e, d]) => Some(Ned::new(*n, *e, *d)),
            _ => None,
        }
    }

    /// The first n components of `v`.
    pub fn components(self, v: &Ned) -> &[f64] {
        &v.as_slice()[..self.n()]
    }
}

/// The 2-D law needs the horizontal range: remove the vertical separation to the anchor. When
/// the vehicle is about as high above the anchor as the range itself, the horizontal part is
/// ill-determined (an altitude error of δ shifts it by δ·Δz/d_h); it is clamped at 0.
pub fn horizontal_range(range_m: f64, vertical_separation_m: f64) -> f64 {
    (range_m * range_m - vertical_separation_m * vertical_separation_m)
        .max(0.0)
        .sqrt()
}

/// The most a horizontal range is said to move per metre of height-estimate error: where the
/// vehicle is nearly above the anchor the horizontal range says next to nothing, and a finite
/// cap keeps the estimator's arithmetic finite.
pub const MAX_HEIGHT_SENSITIVITY: f64 = 100.0;

/// A range made horizontal for the 2-D law ([`horizontal_range`]) with how far it moves per
/// metre of error of the vertical separation it was made with, |∂d_h/∂Δz| = |Δz|/d_h (capped
/// at [`MAX_HEIGHT_SENSITIVITY`]): the vehicle's height estimate's error reaches the 2-D law
/// through it.
pub fn horizontal_range_with_sensitivity(range_m: f64, vertical_separation_m: f64) -> (f64, f64) {
    let horizontal_m = horizontal_range(range_m, vertical_separation_m);
    let separation = vertical_separation_m.abs();
    let sensitivity = if separation == 0.0 {
        0.0
    } else {
        (separation / horizontal_m).min(MAX_HEIGHT_SENSITIVITY)
    };
    (horizontal_m, sensitivity)
}

impl TryFrom<u8> for Dimension {
    type Error = String;
    fn try_from(value: u8) -> Result<Self, Self::Error> {
        match value {
            2 => Ok(Dimension::Two),
            3 => Ok(Dimension::Three),
            other => Err(format!("dimension must be 2 or 3, got {other}")),
        }
    }
}

impl From<Dimension> for u8 {
    fn from(d: Dimension) -> u8 {
        d.n() as u8
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_horizontal_range_moves_by_the_separation_over_itself_per_metre_of_height_error() {
        let (horizontal, sensitivity) = horizontal_range_with_sensitivity(5.0, 3.0);
        assert!((horizontal - 4.0).abs() < 1e-12);
        assert!((sensitivity - 0.75).abs() < 1e-12);
        // The finite difference agrees: 1 cm more separation, 7.5 mm less range.
        let moved = horizontal_range(5.0, 3.01);
        assert!(((horizontal - moved) / 0.01 - sensitivity).abs() < 0.01);
        assert_eq!(horizontal_range_with_sensitivity(7.0, 0.0), (7.0, 0.0));
        assert_eq!(
            horizontal_range_with_sensitivity(7.0, -3.0).1,
            3.0 / 40f64.sqrt()
        );
        // Straight above the anchor the horizontal range says nothing: capped, finite.
        assert_eq!(
            horizontal_range_with_sensitivity(2.0, 3.0),
            (0.0, MAX_HEIGHT_SENSITIVITY)
        );
    }

    #[test]
    fn two_dimensional_projection_zeroes_down() {
        assert_eq!(
            Dimension::Two.project(Ned::new(1.0, 2.0, 3.0)),
            Ned::new(1.0, 2.0, 0.0)
        );
        assert_eq!(
            Dimension::Three.project(Ned::new(1.0, 2.0, 3.0)),
            Ned::new(1.0, 2.0, 3.0)
        );
    }

    #[test]
    fn vector_from_rejects_wrong_length() {
        assert_eq!(Dimension::Two.vector_from(&[1.0, 2.0, 3.0]), None);
        assert_eq!(Dimension::Three.vector_from(&[1.0, 2.0]), None);
        assert_eq!(
            Dimension::Two.vector_from(&[1.0, 2.0]),
            Some(Ned::new(1.0, 2.0, 0.0))
        );
        assert_eq!(
            Dimension::Two.components(&Ned::new(1.0, 2.0, 3.0)),
            &[1.0, 2.0]
        );
    }
}
