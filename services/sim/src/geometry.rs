//! Oriented boxes (upright, rotated about z) and their 2D footprints.

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// An upright box: centre, half extents along its own axes, and yaw about the world z axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Box3 {
    pub center: [f64; 3],
    pub half: [f64; 3],
    pub yaw: f64,
}

impl Box3 {
    /// The box moved by a planar pose (rotation `yaw` about z, then translation `xy`).
    pub fn transformed(&self, xy: [f64; 2], yaw: f64) -> Box3 {
        let (s, c) = yaw.sin_cos();
        let [x, y, z] = self.center;
        Box3 {
            center: [c * x - s * y + xy[0], s * x + c * y + xy[1], z],
            half: self.half,
            yaw: self.yaw + yaw,
        }
    }

    pub fn footprint(&self) -> Rect2 {
        Rect2 { center: [self.center[0], self.center[1]], half: [self.half[0], self.half[1]], yaw: self.yaw }
    }

    /// Distance along the unit ray `origin + t * dir` to the box surface, if the ray enters it
    /// in front of the origin. A ray starting inside the box sees nothing of it.
    pub fn ray_hit(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        let (s, c) = self.yaw.sin_cos();
        let d = origin - Vector3::from(self.center);
        // Into the box frame: rotate by -yaw.
        let o = [c * d.x + s * d.y, -s * d.x + c * d.y, d.z];
        let v = [c * dir.x + s * dir.y, -s * dir.x + c * dir.y, dir.z];
        slab_hit(o, v, self.half)
    }
}

/// Slab test of the ray `o + t v` against the axis-aligned box [-half, half] (box frame): the
/// entry distance when the ray enters in front of its origin.
#[inline]
pub(crate) fn slab_hit(o: [f64; 3], v: [f64; 3], half: [f64; 3]) -> Option<f64> {
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for k in 0..3 {
        let h = half[k];
        if v[k].abs() < 1e-12 {
            if o[k].abs() > h {
                return None;
            }
            continue;
        }
        let inv = 1.0 / v[k];
        let (a, b) = ((-h - o[k]) * inv, (h - o[k]) * inv);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
        if t0 > t1 {
            return None;
        }
    }
    (t0 > 0.0).then_some(t0)
}

/// An oriented rectangle in the floor plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rect2 {
    pub center: [f64; 2],
    pub half: [f64; 2],
    pub yaw: f64,
}

impl Rect2 {
    fn local(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (p[0] - self.center[0], p[1] - self.center[1]);
        [c * dx + s * dy, -s * dx + c * dy]
    }

    pub fn contains(&self, p: [f64; 2]) -> bool {
        let [x, y] = self.local(p);
        x.abs() <= self.half[0] && y.abs() <= self.half[1]
    }

    /// Euclidean distance from `p` to the rectangle (0 inside or on it).
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        let [x, y] = self.local(p);
        let dx = (x.abs() - self.half[0]).max(0.0);
        let dy = (y.abs() - self.half[1]).max(0.0);
        dx.hypot(dy)
    }

    pub fn area(&self) -> f64 {
        4.0 * self.half[0] * self.half[1]
    }

    pub fn corners(&self) -> [[f64; 2]; 4] {
        let (s, c) = self.yaw.sin_cos();
        let [hx, hy] = self.half;
        [[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]]
            .map(|[x, y]| [self.center[0] + c * x - s * y, self.center[1] + s * x + c * y])
    }

    fn axes(&self) -> [Vector2<f64>; 2] {
        let (s, c) = self.yaw.sin_cos();
        [Vector2::new(c, s), Vector2::new(-s, c)]
    }

    /// Separating-axis overlap test (touching counts as overlapping).
    pub fn overlaps(&self, other: &Rect2) -> bool {
        let (a, b) = (self.corners(), other.corners());
        self.axes().into_iter().chain(other.axes()).all(|axis| {
            let proj = |pts: &[[f64; 2]; 4]| {
                pts.iter()
                    .map(|p| axis.x * p[0] + axis.y * p[1])
                    .fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)))
            };
            let ((a0, a1), (b0, b1)) = (proj(&a), proj(&b));
            a0 <= b1 && b0 <= a1
        })
    }

    /// Distance between two rectangles (0 when they overlap): for disjoint convex polygons
    /// it is attained at a corner of one of them.
    pub fn distance_to(&self, other: &Rect2) -> f64 {
        if self.overlaps(other) {
            return 0.0;
        }
        let d1 = self.corners().iter().map(|&p| other.distance(p)).fold(f64::MAX, f64::min);
        let d2 = other.corners().iter().map(|&p| self.distance(p)).fold(f64::MAX, f64::min);
        d1.min(d2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_hits_an_axis_aligned_box_at_the_analytic_distance() {
        let b = Box3 { center: [3.0, 0.0, 0.5], half: [0.5, 1.0, 0.5], yaw: 0.0 };
        let o = Vector3::new(0.0, 0.0, 0.5);
        assert!((b.ray_hit(&o, &Vector3::new(1.0, 0.0, 0.0)).unwrap() - 2.5).abs() < 1e-12);
        assert_eq!(b.ray_hit(&o, &Vector3::new(-1.0, 0.0, 0.0)), None);
        assert_eq!(b.ray_hit(&Vector3::new(3.0, 0.0, 0.5), &Vector3::new(1.0, 0.0, 0.0)), None);
    }

    #[test]
    fn ray_hits_a_rotated_box_at_the_analytic_distance() {
        // A 1 x 1 square rotated 45 degrees: its corner points at the origin, sqrt(0.5) from
        // the centre.
        let b = Box3 { center: [4.0, 0.0, 0.0], half: [0.5, 0.5, 1.0], yaw: std::f64::consts::FRAC_PI_4 };
        let t = b.ray_hit(&Vector3::zeros(), &Vector3::new(1.0, 0.0, 0.0)).unwrap();
        assert!((t - (4.0 - 0.5f64.sqrt())).abs() < 1e-12, "{t}");
    }

    #[test]
    fn rectangle_distances() {
        let r = Rect2 { center: [0.0, 0.0], half: [1.0, 0.5], yaw: 0.0 };
        assert_eq!(r.distance([0.5, 0.2]), 0.0);
        assert!((r.distance([2.0, 0.0]) - 1.0).abs() < 1e-12);
        assert!((r.distance([4.0, 4.5]) - 5.0).abs() < 1e-12);
        let s = Rect2 { center: [3.0, 0.0], half: [0.5, 0.5], yaw: 0.0 };
        assert!((r.distance_to(&s) - 1.5).abs() < 1e-12);
        let t = Rect2 { center: [1.2, 0.0], half: [0.5, 0.5], yaw: 0.3 };
        assert_eq!(r.distance_to(&t), 0.0);
    }
}
