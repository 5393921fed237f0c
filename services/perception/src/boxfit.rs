//! Oriented boxes around clusters: the minimum-area rectangle of the cluster's footprint
//! (convex hull, then each hull edge as a candidate orientation), the height from its points.

use serde::Serialize;

/// An obstacle box in the world frame (upright, yaw about z).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DetectedBox {
    pub center: [f32; 3],
    pub half: [f32; 3],
    pub yaw: f32,
    /// Voxels of the cluster it came from (0 for a false box).
    pub voxels: u32,
    /// Made up by the error model.
    pub false_positive: bool,
}

impl DetectedBox {
    fn local(&self, p: [f32; 2]) -> [f32; 2] {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (p[0] - self.center[0], p[1] - self.center[1]);
        [c * dx + s * dy, -s * dx + c * dy]
    }

    /// Whether a world point lies in the box (its bottom is taken down to the floor, so the
    /// floor points under and beside furniture inside the box belong to y-hat too).
    pub fn contains(&self, p: [f32; 3]) -> bool {
        let [x, y] = self.local([p[0], p[1]]);
        x.abs() <= self.half[0] && y.abs() <= self.half[1] && p[2] <= self.center[2] + self.half[2]
    }

    pub fn footprint_contains(&self, p: [f32; 2]) -> bool {
        let [x, y] = self.local(p);
        x.abs() <= self.half[0] && y.abs() <= self.half[1]
    }

    /// `contains` with the yaw's sine and cosine taken once, for testing many points.
    pub fn tester(&self) -> BoxTester {
        let (sin, cos) = self.yaw.sin_cos();
        BoxTester { center: self.center, half: self.half, sin, cos }
    }
}

/// How far round a box (m, horizontally) its supporting returns may lie: the error model's
/// jitter (centre sd 5 cm) moves a box off its cluster (a chair leg's 5 cm box lost all of
/// them), a false box over bare floor stays bare.
const SUPPORT_MARGIN: f32 = 0.2;

/// Drops the boxes with fewer than `need` of the returns `above_floor` inside (or within
/// `SUPPORT_MARGIN` of their sides; 0 keeps all): a box over bare floor holds floor returns
/// only. Returns how many it dropped.
pub fn drop_unsupported(boxes: &mut Vec<DetectedBox>, above_floor: &[[f32; 3]], need: usize) -> usize {
    if need == 0 {
        return 0;
    }
    let before = boxes.len();
    boxes.retain(|b| {
        let grown =
            DetectedBox { half: [b.half[0] + SUPPORT_MARGIN, b.half[1] + SUPPORT_MARGIN, b.half[2]], ..*b };
        let t = grown.tester();
        above_floor.iter().filter(|p| t.contains(**p)).take(need).count() >= need
    });
    before - boxes.len()
}

#[derive(Debug, Clone, Copy)]
pub struct BoxTester {
    center: [f32; 3],
    half: [f32; 3],
    sin: f32,
    cos: f32,
}

impl BoxTester {
    /// The same test as `DetectedBox::contains`.
    pub fn contains(&self, p: [f32; 3]) -> bool {
        let (s, c) = (self.sin, self.cos);
        let (dx, dy) = (p[0] - self.center[0], p[1] - self.center[1]);
        let (x, y) = (c * dx + s * dy, -s * dx + c * dy);
        x.abs() <= self.half[0] && y.abs() <= self.half[1] && p[2] <= self.center[2] + self.half[2]
    }
}

fn cross(o: [f32; 2], a: [f32; 2], b: [f32; 2]) -> f32 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Andrew's monotone chain; counter-clockwise, without repeated end point.
pub fn convex_hull(points: &mut Vec<[f32; 2]>) -> Vec<[f32; 2]> {
    points.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    points.dedup();
    if points.len() < 3 {
        return points.clone();
    }
    let mut hull: Vec<[f32; 2]> = Vec::with_capacity(2 * points.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f32; 2]>> =
            if pass == 0 { Box::new(points.iter()) } else { Box::new(points.iter().rev()) };
        for &p in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// The box of a cluster of world points (`xyz`).
pub fn fit_box(xyz: &[[f32; 3]], voxels: u32, scratch: &mut Vec<[f32; 2]>) -> DetectedBox {
    scratch.clear();
    scratch.extend(xyz.iter().map(|p| [p[0], p[1]]));
    let hull = convex_hull(scratch);
    let (zmin, zmax) = xyz.iter().fold((f32::MAX, f32::MIN), |(lo, hi), p| (lo.min(p[2]), hi.max(p[2])));
    let mut best = (f32::MAX, 0.0f32, [0.0f32; 2], [0.0f32; 2]);
    let edges = hull.len().max(1);
    for i in 0..edges {
        let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
        let yaw = if hull.len() < 2 { 0.0 } else { (b[1] - a[1]).atan2(b[0] - a[0]) };
        let (s, c) = yaw.sin_cos();
        let (mut lo, mut hi) = ([f32::MAX; 2], [f32::MIN; 2]);
        for p in &hull {
            let q = [c * p[0] + s * p[1], -s * p[0] + c * p[1]];
            for k in 0..2 {
                lo[k] = lo[k].min(q[k]);
                hi[k] = hi[k].max(q[k]);
            }
        }
        let area = (hi[0] - lo[0]) * (hi[1] - lo[1]);
        if area < best.0 {
            best = (area, yaw, lo, hi);
        }
    }
    let (_, yaw, lo, hi) = best;
    let (s, c) = yaw.sin_cos();
    let (mx, my) = ((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0);
    // Furniture stands on the floor: a box whose points start low is extended down to it.
    let bottom = if zmin < 0.15 { 0.0 } else { zmin };
    DetectedBox {
        center: [c * mx - s * my, s * mx + c * my, (bottom + zmax) / 2.0],
        half: [
            ((hi[0] - lo[0]) / 2.0).max(0.01),
            ((hi[1] - lo[1]) / 2.0).max(0.01),
            ((zmax - bottom) / 2.0).max(0.01),
        ],
        yaw,
        voxels,
        false_positive: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_over_bare_floor_is_dropped_and_one_round_furniture_kept() {
        let b = |x: f32| DetectedBox {
            center: [x, 0.0, 0.25],
            half: [0.3, 0.3, 0.25],
            yaw: 0.3,
            voxels: 0,
            false_positive: false,
        };
        // Returns above the floor: a seat at x = 2 (six of them) and one stray return at x = -2.
        let above: Vec<[f32; 3]> =
            (0..6).map(|i| [2.0 + 0.05 * i as f32, 0.1, 0.4]).chain([[-2.0, 0.0, 0.2]]).collect();
        let mut boxes = vec![b(2.0), b(-2.0), b(0.0)];
        assert_eq!(drop_unsupported(&mut boxes, &above, 5), 2);
        assert_eq!(boxes.len(), 1);
        assert_eq!(boxes[0].center[0], 2.0);
        let mut all = vec![b(2.0), b(-2.0), b(0.0)];
        assert_eq!(drop_unsupported(&mut all, &above, 0), 0, "0 keeps every box");
        assert_eq!(all.len(), 3);
    }

    #[test]
    fn a_rotated_rectangle_of_points_gets_its_own_box() {
        let yaw: f32 = 0.6;
        let (s, c) = yaw.sin_cos();
        let mut pts = Vec::new();
        for i in 0..=30 {
            for j in 0..=10 {
                let (x, y) = (i as f32 / 30.0 * 1.2 - 0.6, j as f32 / 10.0 * 0.4 - 0.2);
                pts.push([2.0 + c * x - s * y, 1.0 + s * x + c * y, 0.3 + 0.01 * (i % 3) as f32]);
            }
        }
        let b = fit_box(&pts, 10, &mut Vec::new());
        assert!((b.center[0] - 2.0).abs() < 1e-3 && (b.center[1] - 1.0).abs() < 1e-3);
        let mut half = [b.half[0], b.half[1]];
        half.sort_by(f32::total_cmp);
        assert!((half[0] - 0.2).abs() < 1e-3 && (half[1] - 0.6).abs() < 1e-3, "{half:?}");
        assert!(b.contains([2.0, 1.0, 0.0]), "extended to the floor");
    }
}
