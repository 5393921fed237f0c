//! Confidence ellipses of mixture components and their barrier functions.
//!
//! Barrier (DESIGN.md erratum 1): h(x) = (x~/a)^2 + (y~/b)^2 - 1, positive outside the ellipse
//! (safe), zero on it, negative inside.

use shared_types::Component;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipse {
    pub center: [f64; 2],
    /// Semi-axes along the major and minor eigenvectors (m), a >= b.
    pub a: f64,
    pub b: f64,
    /// Angle of the major axis (rad).
    pub theta: f64,
    /// The component's weight in (0, 1]: its confidence for the adaptive relaxation.
    pub weight: f64,
}

impl Ellipse {
    /// The `tau` ellipse of a component, grown by `inflate` on both semi-axes (the robot radius:
    /// the ellipse with semi-axes a + r, b + r contains the Minkowski sum with the disk).
    pub fn from_component(c: &Component, tau: f64, inflate: f64) -> Ellipse {
        let [xx, xy, yy] = c.cov.map(|v| v as f64);
        let mean = (xx + yy) / 2.0;
        let root = ((xx - yy) * (xx - yy) / 4.0 + xy * xy).sqrt();
        let (l1, l2) = (mean + root, (mean - root).max(0.0));
        let theta = if xy.abs() > 1e-15 {
            (l1 - xx).atan2(xy)
        } else if xx >= yy {
            0.0
        } else {
            std::f64::consts::FRAC_PI_2
        };
        Ellipse {
            center: c.mean.map(|v| v as f64),
            a: (l1 * tau).sqrt() + inflate,
            b: (l2 * tau).sqrt() + inflate,
            theta,
            weight: c.weight as f64,
        }
    }

    fn local(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.theta.sin_cos();
        let (dx, dy) = (p[0] - self.center[0], p[1] - self.center[1]);
        [c * dx + s * dy, -s * dx + c * dy]
    }

    pub fn h(&self, p: [f64; 2]) -> f64 {
        let [x, y] = self.local(p);
        (x / self.a).powi(2) + (y / self.b).powi(2) - 1.0
    }

    /// `h` with the orientation's sine and cosine taken once, for testing many points (the
    /// guide's cells): the same arithmetic, so the same values.
    pub fn tester(&self) -> impl Fn([f64; 2]) -> f64 + '_ {
        let (s, c) = self.theta.sin_cos();
        move |p| {
            let (dx, dy) = (p[0] - self.center[0], p[1] - self.center[1]);
            let (x, y) = (c * dx + s * dy, -s * dx + c * dy);
            (x / self.a).powi(2) + (y / self.b).powi(2) - 1.0
        }
    }

    pub fn grad(&self, p: [f64; 2]) -> [f64; 2] {
        let [x, y] = self.local(p);
        let (s, c) = self.theta.sin_cos();
        let (gx, gy) = (2.0 * x / (self.a * self.a), 2.0 * y / (self.b * self.b));
        [c * gx - s * gy, s * gx + c * gy]
    }

    pub fn contains(&self, p: [f64; 2]) -> bool {
        self.h(p) <= 0.0
    }

    /// Whether the segment from `p0` to `p1` stays outside the ellipse.
    pub fn misses(&self, p0: [f64; 2], p1: [f64; 2]) -> bool {
        let ([x0, y0], [x1, y1]) = (self.local(p0), self.local(p1));
        // In the frame where the ellipse is the unit disk: the segment's nearest point to 0.
        let (u0, v0, du, dv) = (x0 / self.a, y0 / self.b, (x1 - x0) / self.a, (y1 - y0) / self.b);
        let len2 = du * du + dv * dv;
        let t = if len2 > 0.0 { (-(u0 * du + v0 * dv) / len2).clamp(0.0, 1.0) } else { 0.0 };
        let (u, v) = (u0 + t * du, v0 + t * dv);
        u * u + v * v > 1.0
    }

    pub fn area(&self) -> f64 {
        std::f64::consts::PI * self.a * self.b
    }

    /// `n` points on the boundary, evenly spaced in angle (for drawing it).
    pub fn boundary(&self, n: usize) -> Vec<[f64; 2]> {
        self.boundary_points(n).collect()
    }

    /// The points of `boundary`, without collecting them (the planner tests them every step).
    pub fn boundary_points(&self, n: usize) -> impl Iterator<Item = [f64; 2]> + '_ {
        let (s, co) = self.theta.sin_cos();
        (0..n).map(move |k| {
            let t = k as f64 / n as f64 * std::f64::consts::TAU;
            let (x, y) = (self.a * t.cos(), self.b * t.sin());
            [self.center[0] + co * x - s * y, self.center[1] + s * x + co * y]
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_and_orientation_from_the_covariance() {
        // Variances 4 and 1 along a frame rotated by 30 degrees.
        let t: f64 = 30f64.to_radians();
        let (c, s) = (t.cos(), t.sin());
        let (l1, l2) = (4.0, 1.0);
        let cov = [l1 * c * c + l2 * s * s, (l1 - l2) * c * s, l1 * s * s + l2 * c * c];
        let comp = Component { mean: [1.0, 2.0], cov: cov.map(|v| v as f32), weight: 0.7 };
        let e = Ellipse::from_component(&comp, 1.0, 0.0);
        assert!((e.a - 2.0).abs() < 1e-5 && (e.b - 1.0).abs() < 1e-5, "{e:?}");
        let ring = e.boundary(48);
        assert_eq!(ring.len(), 48);
        assert!(ring.iter().all(|&p| e.h(p).abs() < 1e-9), "every boundary point has h = 0");
        assert!(
            ((e.theta - t + std::f64::consts::PI).rem_euclid(std::f64::consts::PI) - std::f64::consts::PI)
                .abs()
                < 1e-5
        );
        // On the boundary along the major axis h = 0; outside positive, at the centre -1.
        assert!(e.h([1.0 + 2.0 * c, 2.0 + 2.0 * s]).abs() < 1e-5);
        assert!(e.h([5.0, 2.0]) > 0.0);
        assert!((e.h([1.0, 2.0]) + 1.0).abs() < 1e-12);
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let e = Ellipse { center: [0.3, -0.2], a: 1.5, b: 0.6, theta: 0.7, weight: 1.0 };
        let p = [1.1, 0.9];
        let g = e.grad(p);
        let d = 1e-6;
        let fx = (e.h([p[0] + d, p[1]]) - e.h([p[0] - d, p[1]])) / (2.0 * d);
        let fy = (e.h([p[0], p[1] + d]) - e.h([p[0], p[1] - d])) / (2.0 * d);
        assert!((g[0] - fx).abs() < 1e-6 && (g[1] - fy).abs() < 1e-6);
    }

    #[test]
    fn a_segment_misses_an_ellipse_only_when_no_point_of_it_is_inside() {
        let e = Ellipse { center: [1.0, 1.0], a: 1.0, b: 0.5, theta: 0.5, weight: 1.0 };
        // Against dense samples of each segment.
        let mut rng = 12345u64;
        let mut next = || {
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (rng >> 11) as f64 / (1u64 << 53) as f64 * 5.0 - 1.5
        };
        for _ in 0..500 {
            let (p0, p1) = ([next(), next()], [next(), next()]);
            if e.contains(p0) || e.contains(p1) {
                assert!(!e.misses(p0, p1));
                continue;
            }
            let hit = (0..=2000).any(|k| {
                let t = k as f64 / 2000.0;
                e.contains([p0[0] + t * (p1[0] - p0[0]), p0[1] + t * (p1[1] - p0[1])])
            });
            assert_eq!(e.misses(p0, p1), !hit, "{p0:?} {p1:?}");
        }
    }

    #[test]
    fn inflation_adds_the_radius_to_both_axes() {
        let comp = Component { mean: [0.0, 0.0], cov: [0.25, 0.0, 0.04], weight: 1.0 };
        let e = Ellipse::from_component(&comp, 4.0, 0.2);
        assert!((e.a - 1.2).abs() < 1e-6 && (e.b - 0.6).abs() < 1e-6);
    }
}
