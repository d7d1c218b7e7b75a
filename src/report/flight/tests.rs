//! The flight report's unit tests.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use super::*;

#[test]
fn truth_is_interpolated_between_rows_and_held_at_the_ends() {
    let t = TruthFrame {
        rows: vec![(0.0, [0.0, 0.0, 0.0]), (1.0, [2.0, 4.0, 0.0])],
        target_m: [0.0; 3],
        anchor_m: [0.0; 3],
    };
    assert_eq!(t.at(0.5), Some([1.0, 2.0, 0.0]));
    assert_eq!(t.at(-1.0), Some([0.0, 0.0, 0.0]));
    assert_eq!(t.at(3.0), Some([2.0, 4.0, 0.0]));
}

#[test]
fn positions_parse_with_two_or_three_components() {
    assert_eq!(parse_position("5,5"), Ok([5.0, 5.0, 0.0]));
    assert_eq!(parse_position(" 1, -2 ,3"), Ok([1.0, -2.0, 3.0]));
    assert!(parse_position("1").is_err());
    assert!(parse_position("1,x").is_err());
    assert!(parse_position("1,NaN").is_err());
}
