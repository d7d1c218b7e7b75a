//! Robust statistics shared by the tag calibration and the range-model fit: the median and the
//! median absolute deviation scaled to a normal σ. Pure; uses nothing of ours.

/// Median of `values` (sorted in place; the mean of the middle two for an even count); 0 when
/// empty.
pub fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// 1.4826 × the median absolute deviation from the median: σ for normal data.
pub fn robust_std(values: &[f64]) -> f64 {
    let centre = median(&mut values.to_vec());
    let mut deviations: Vec<f64> = values.iter().map(|v| (v - centre).abs()).collect();
    1.4826 * median(&mut deviations)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts_and_the_normal_scale_of_the_mad() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&mut []), 0.0);
        // |x − 3| = 2, 1, 0, 1, 2: MAD 1.
        assert_eq!(robust_std(&[1.0, 2.0, 3.0, 4.0, 5.0]), 1.4826);
    }
}
