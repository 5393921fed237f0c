//! The arena and the confidence level every stage shares.

/// The arena is the square [-ARENA_HALF, ARENA_HALF]^2 (m), walled: scenes are generated and
/// checked inside it, the occupancy grid covers exactly it (config validation refuses another
/// `grid.half_extent`), the planner keeps the robot inside it and the networks normalise
/// positions by it.
pub const ARENA_HALF: f64 = 5.0;

/// chi^2 quantile with 2 degrees of freedom: tau = -2 ln(1 - rho), the squared Mahalanobis
/// radius of a Gaussian's rho confidence ellipse.
pub fn chi2_2(rho: f64) -> f64 {
    -2.0 * (-rho).ln_1p()
}

#[cfg(test)]
mod tests {
    #[test]
    fn chi2_quantile_of_95_percent() {
        assert!((super::chi2_2(0.95) - 5.991464547).abs() < 1e-8);
    }
}
