//! Statistics the studies and the Monte Carlo share.

/// The Wilson score interval of `k` successes in `n` trials at `z` standard deviations.
pub fn wilson(k: usize, n: usize, z: f64) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (n, p) = (n as f64, k as f64 / n as f64);
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wilson_interval_matches_its_closed_form() {
        // 8 of 10 at 95 %: 0.4902 … 0.9433 (Wilson 1927; Newcombe 1998, table I).
        let [lo, hi] = wilson(8, 10, 1.959_963_985);
        assert!(
            (lo - 0.4902).abs() < 5e-4 && (hi - 0.9433).abs() < 5e-4,
            "{lo} {hi}"
        );
        assert_eq!(wilson(0, 0, 1.96), [0.0, 1.0]);
        let [lo, hi] = wilson(100, 100, 1.959_963_985);
        assert!(
            (hi - 1.0).abs() < 1e-12 && (lo - 0.9630).abs() < 5e-4,
            "{lo} {hi}"
        );
    }
}
