//! Measures of how far one result is from another: for checking fast paths against references.

/// Peak signal-to-noise ratio of two 8-bit images of equal size, in dB (infinite when equal).
/// NaN for images of different sizes, which then fails every bound a test sets.
pub fn psnr_u8(a: &[u8], b: &[u8]) -> f64 {
    if a.len() != b.len() {
        return f64::NAN;
    }
    let sum: f64 = a.iter().zip(b).map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2)).sum();
    if sum == 0.0 {
        return f64::INFINITY;
    }
    let mse = sum / a.len() as f64;
    10.0 * (255.0f64 * 255.0 / mse).log10()
}

/// Mean absolute difference of two equally long sequences of values.
pub fn mean_abs_diff(a: impl IntoIterator<Item = f32>, b: impl IntoIterator<Item = f32>) -> f64 {
    let mut count = 0usize;
    let mut sum = 0.0f64;
    for (x, y) in a.into_iter().zip(b) {
        sum += f64::from((x - y).abs());
        count += 1;
    }
    if count == 0 { 0.0 } else { sum / count as f64 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn psnr_of_known_errors() {
        assert_eq!(psnr_u8(&[1, 2, 3], &[1, 2, 3]), f64::INFINITY);
        // One level off everywhere: 20 log10(255) = 48.13 dB.
        let p = psnr_u8(&[10; 100], &[11; 100]);
        assert!((p - 48.1308).abs() < 1e-3, "{p}");
    }

    #[test]
    fn mean_abs_diff_averages() {
        assert_eq!(mean_abs_diff([1.0, 2.0, 3.0], [1.0, 3.0, 5.0]), 1.0);
    }
}
