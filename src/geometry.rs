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
