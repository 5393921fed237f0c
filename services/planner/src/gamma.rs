//! Adaptive relaxation (paper eqs. 19-20, with DESIGN.md erratum 2): the confidences rho_i
//! (component weights) averaged with inverse-distance weights w_i = 1 / (|x - c_i| + eps),
//! rho_bar = sum w_i rho_i / sum w_i, mapped linearly from [rho_min, rho_max] onto
//! [gamma_min, gamma_max] (clamped). Low confidence nearby gives a small gamma: a tighter
//! constraint and a wider berth.

use shared_types::config::PlannerConfig;

use crate::ellipse::Ellipse;

/// gamma for the robot at `x` among `ellipses`; gamma_max when there are none.
pub fn adaptive_gamma(x: [f64; 2], ellipses: &[Ellipse], c: &PlannerConfig) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for e in ellipses {
        let w = 1.0 / ((x[0] - e.center[0]).hypot(x[1] - e.center[1]) + c.distance_epsilon);
        num += w * e.weight;
        den += w;
    }
    if den == 0.0 {
        return c.gamma_max;
    }
    let rho_bar = num / den;
    let t = ((rho_bar - c.rho_min) / (c.rho_max - c.rho_min)).clamp(0.0, 1.0);
    c.gamma_min + (c.gamma_max - c.gamma_min) * t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(center: [f64; 2], weight: f64) -> Ellipse {
        Ellipse { center, a: 0.5, b: 0.5, theta: 0.0, weight }
    }

    #[test]
    fn near_low_confidence_tightens_and_receding_relaxes() {
        let c = PlannerConfig::default();
        let far_confident = e([0.0, 5.0], 1.0);
        let mut last = 0.0;
        // A low-confidence component moving away from the robot at the origin.
        for (i, d) in [0.2, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0].into_iter().enumerate() {
            let g = adaptive_gamma([0.0, 0.0], &[e([d, 0.0], 0.55), far_confident], &c);
            if i == 0 {
                assert!(g - c.gamma_min < 0.2 * (c.gamma_max - c.gamma_min), "near: {g}");
            } else {
                assert!(g > last, "gamma grows as it recedes: {g} after {last}");
            }
            last = g;
        }
        assert!(last > c.gamma_min + 0.5 * (c.gamma_max - c.gamma_min), "far: {last}");
    }

    #[test]
    fn bounds_hold() {
        let c = PlannerConfig::default();
        assert_eq!(adaptive_gamma([0.0, 0.0], &[], &c), c.gamma_max);
        assert_eq!(adaptive_gamma([0.0, 0.0], &[e([1.0, 0.0], 0.1)], &c), c.gamma_min);
        assert_eq!(adaptive_gamma([0.0, 0.0], &[e([1.0, 0.0], 1.0)], &c), c.gamma_max);
    }
}
