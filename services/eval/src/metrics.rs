//! Paper Sec. IV-C metrics on hand: inclusion of V_t in the union of the confidence ellipses,
//! stepwise validity, and Wilson intervals for rates.

use shared_types::{Component, Point2};

/// Fraction of `points` inside the union of the `tau`-ellipses of `components` (1 when there
/// are no points: nothing to cover).
pub fn inclusion_rate(components: &[Component], points: &[Point2], tau: f64) -> f64 {
    if points.is_empty() {
        return 1.0;
    }
    let prec = Precisions::new(components);
    let inside = points.iter().filter(|p| prec.nearest_d2(p) <= tau).count();
    inside as f64 / points.len() as f64
}

/// The components' inverse covariances, computed once for many points.
pub struct Precisions(Vec<([f64; 2], [f64; 3])>);

impl Precisions {
    pub fn new(components: &[Component]) -> Self {
        Self(
            components
                .iter()
                .map(|c| {
                    let [xx, xy, yy] = c.cov.map(|v| v as f64);
                    let det = xx * yy - xy * xy;
                    (c.mean.map(|v| v as f64), [yy / det, -xy / det, xx / det])
                })
                .collect(),
        )
    }

    /// The smallest squared Mahalanobis distance of `p` to a component (infinity without a
    /// component; a degenerate one, whose distance is not a number, is skipped).
    pub fn nearest_d2(&self, p: &Point2) -> f64 {
        self.0
            .iter()
            .map(|(m, i)| {
                let (dx, dy) = (p.x as f64 - m[0], p.y as f64 - m[1]);
                i[0] * dx * dx + 2.0 * i[1] * dx * dy + i[2] * dy * dy
            })
            .filter(|d| !d.is_nan())
            .fold(f64::INFINITY, f64::min)
    }
}

/// 95 % Wilson score interval of `successes` out of `n`.
pub fn wilson(successes: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (z, n, p) = (1.959964, n as f64, successes as f64 / n as f64);
    let centre = (p + z * z / (2.0 * n)) / (1.0 + z * z / n);
    let half = z * ((p * (1.0 - p) + z * z / (4.0 * n)) / n).sqrt() / (1.0 + z * z / n);
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// Resamples behind every trial interval (`group_bootstrap`) of the reports.
pub const BOOTSTRAP_RESAMPLES: usize = 2000;

/// 95 % percentile-bootstrap interval of the pooled rate sum(successes) / sum(n) over groups
/// `(successes, n)` resampled whole (trials, not steps: the steps of one trial are not
/// independent, so a step-level interval such as `wilson` is far too narrow for them).
/// Deterministic: the resampling uses a fixed seed.
pub fn group_bootstrap(groups: &[[usize; 2]], resamples: usize) -> [f64; 2] {
    use rand::{Rng, SeedableRng};
    if groups.iter().map(|g| g[1]).sum::<usize>() == 0 || resamples == 0 {
        return [0.0, 1.0];
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x6d69_7063);
    let mut rates: Vec<f64> = (0..resamples)
        .map(|_| {
            let (mut k, mut n) = (0usize, 0usize);
            for _ in 0..groups.len() {
                let g = groups[rng.random_range(0..groups.len())];
                k += g[0];
                n += g[1];
            }
            if n == 0 { 1.0 } else { k as f64 / n as f64 }
        })
        .collect();
    rates.sort_by(f64::total_cmp);
    let at = |q: f64| rates[((q * resamples as f64) as usize).min(resamples - 1)];
    [at(0.025), at(0.975)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_circle_inside_a_square_of_points() {
        // Unit-variance component, tau = 1: the unit disk. A lattice over [-1, 1]^2 has
        // pi/4 of its points inside.
        let c = [Component { mean: [0.0, 0.0], cov: [1.0, 0.0, 1.0], weight: 1.0 }];
        let n = 400;
        let pts: Vec<Point2> = (0..n * n)
            .map(|k| Point2 {
                x: -1.0 + 2.0 * ((k % n) as f32 + 0.5) / n as f32,
                y: -1.0 + 2.0 * ((k / n) as f32 + 0.5) / n as f32,
            })
            .collect();
        let r = inclusion_rate(&c, &pts, 1.0);
        assert!((r - std::f64::consts::FRAC_PI_4).abs() < 2e-3, "{r}");
        assert_eq!(inclusion_rate(&[], &pts, 5.99), 0.0);
        assert_eq!(inclusion_rate(&c, &[], 5.99), 1.0);
    }

    #[test]
    fn wilson_intervals() {
        let [lo, hi] = wilson(19, 20);
        assert!((lo - 0.7639).abs() < 1e-3 && (hi - 0.9911).abs() < 1e-3, "{lo} {hi}");
        assert_eq!(wilson(0, 0), [0.0, 1.0]);
    }

    #[test]
    fn a_rate_carried_by_one_group_gets_a_wide_trial_interval() {
        // 20 trials of 100 steps, 96 % valid in all: every trial alike, or all 80 invalid
        // steps in one trial. Wilson over the 2,000 steps is the same for both.
        let even = vec![[96, 100]; 20];
        let mut one = vec![[100, 100]; 20];
        one[7] = [20, 100];
        let [lo_e, hi_e] = group_bootstrap(&even, 2000);
        let [lo_o, hi_o] = group_bootstrap(&one, 2000);
        assert!((lo_e - 0.96).abs() < 1e-9 && (hi_e - 0.96).abs() < 1e-9, "{lo_e} {hi_e}");
        // One bad trial in 20: resamples hold it 0-3 times, so the rate spans about 88-100 %.
        assert!(lo_o < 0.92 && hi_o > 0.99 && hi_o <= 1.0, "{lo_o} {hi_o}");
        let [w_lo, w_hi] = wilson(1920, 2000);
        assert!(w_hi - w_lo < 0.02 && hi_o - lo_o > 0.06, "{w_lo} {w_hi}");
        assert_eq!(group_bootstrap(&[], 100), [0.0, 1.0]);
        assert_eq!(group_bootstrap(&one, 2000), [lo_o, hi_o], "deterministic");
    }
}
