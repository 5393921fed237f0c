//! Free space the camera sees now trims the learned sets: the part of a served ellipse that
//! the camera looks through this frame (floor in view and in range, before the first perceived
//! cell along the ray, that cell grown by `DILATE_CELLS`) holds no obstacle the map knows of,
//! so each ellipse is refitted over what is left of it, where that is smaller.
//!
//! Why: a network's ellipse grows as far towards the robot as it grows behind the face the
//! camera saw (where its uncertainty is: the hidden part), and the calibrated scale grows both;
//! the robot-side half is then what closes the way (docs/RESULTS.md, session 13).

use crate::em::{Gaussian, cover, mahalanobis2};
use crate::slots::{Pose, cell_centre};
use shared_types::ARENA_HALF;

/// Perceived cells stop rays this many cells early: a jittered box can be smaller than the
/// furniture, whose edge then lies in the cells just in front of it.
const DILATE_CELLS: i64 = 2;
/// Free space counts out to this distance only (m): far obstacles are missed more often, and
/// a missed one lets the rays through.
const CARVE_RANGE: f64 = 4.0;
/// Angular step of the rays (rad): a cell at CARVE_RANGE spans about four of them.
const RAY_STEP: f64 = 0.5 * std::f64::consts::PI / 180.0;
/// An ellipse less than this fraction of which is seen free is left as it was.
const MIN_CARVED: f64 = 0.05;

/// The free space of one frame and the trimming of the sets against it.
pub struct Carver {
    g: usize,
    cell: f64,
    tau: f64,
    half_fov: f64,
    /// The floor is seen from this distance on (m): the lower edge of the view, or range_min.
    near: f64,
    free: Vec<bool>,
    blocked: Vec<bool>,
}

impl Carver {
    /// For `g` x `g` maps over the arena and a camera of horizontal field of view `hfov` (rad),
    /// vertical `vfov` (rad) at `mount` m above the floor, seeing from `range_min` m.
    pub fn new(g: usize, tau: f64, hfov: f64, vfov: f64, mount: f64, range_min: f64) -> Self {
        let near = (mount / (vfov / 2.0).tan()).max(range_min);
        Self {
            g,
            cell: 2.0 * ARENA_HALF / g as f64,
            tau,
            half_fov: hfov / 2.0,
            near,
            free: vec![false; g * g],
            blocked: vec![false; g * g],
        }
    }

    fn index(&self, p: [f64; 2]) -> Option<usize> {
        let (i, j) = ((p[0] + ARENA_HALF) / self.cell, (p[1] + ARENA_HALF) / self.cell);
        let g = self.g as f64;
        (i >= 0.0 && j >= 0.0 && i < g && j < g).then(|| j as usize * self.g + i as usize)
    }

    /// Marks the cells the camera sees the floor of from `pose` through the map `cells`.
    pub fn look(&mut self, cells: &[u8], pose: &Pose) {
        let g = self.g;
        self.free.fill(false);
        self.blocked.fill(false);
        for (c, _) in cells.iter().enumerate().filter(|(_, v)| **v != 0).take(g * g) {
            let (ci, cj) = ((c % g) as i64, (c / g) as i64);
            for dj in -DILATE_CELLS..=DILATE_CELLS {
                for di in -DILATE_CELLS..=DILATE_CELLS {
                    let (i, j) = (ci + di, cj + dj);
                    if i >= 0 && j >= 0 && i < g as i64 && j < g as i64 {
                        self.blocked[j as usize * g + i as usize] = true;
                    }
                }
            }
        }
        let rays = (2.0 * self.half_fov / RAY_STEP).ceil() as usize;
        let step = self.cell / 3.0;
        for r in 0..=rays {
            let a = pose.heading - self.half_fov + r as f64 * RAY_STEP;
            let (dx, dy) = (a.cos(), a.sin());
            let mut d = step;
            while d <= CARVE_RANGE {
                let p = [pose.position[0] + dx * d, pose.position[1] + dy * d];
                let Some(c) = self.index(p) else { break };
                if self.blocked[c] {
                    break;
                }
                if d >= self.near {
                    self.free[c] = true;
                }
                d += step;
            }
        }
    }

    /// Refits every component over the part of its tau-ellipse not seen free (see `look`),
    /// where the refit is smaller; drops a component whose ellipse is all seen free.
    pub fn apply(&self, comps: &mut Vec<Gaussian>) {
        let h = self.cell / 2.0;
        let mut kept = Vec::new();
        comps.retain_mut(|g| {
            let hw = [(self.tau * g.cov[0]).sqrt(), (self.tau * g.cov[2]).sqrt()];
            let n = [(hw[0] / h).ceil() as i64, (hw[1] / h).ceil() as i64];
            kept.clear();
            let (mut inside, mut carved) = (0usize, 0usize);
            for j in -n[1]..=n[1] {
                for i in -n[0]..=n[0] {
                    let p = [g.mean[0] + i as f64 * h, g.mean[1] + j as f64 * h];
                    if mahalanobis2(g, p) > self.tau {
                        continue;
                    }
                    inside += 1;
                    if self.index(p).is_some_and(|c| self.free[c]) {
                        carved += 1;
                    } else {
                        kept.push(p);
                    }
                }
            }
            if inside == 0 || (carved as f64) < MIN_CARVED * inside as f64 {
                return true;
            }
            if kept.is_empty() {
                return false;
            }
            if let Some(refit) = self.refit(&kept, h, g.weight) {
                let det = |c: &[f64; 3]| c[0] * c[2] - c[1] * c[1];
                if det(&refit.cov) < det(&g.cov) {
                    *g = refit;
                }
            }
            true
        });
    }

    /// The smallest ellipse (Khachiyan's algorithm on the convex hull) holding the squares
    /// `h` wide centred on the lattice points `pts`, as a component at tau.
    fn refit(&self, pts: &[[f64; 2]], h: f64, weight: f64) -> Option<Gaussian> {
        let corners: Vec<[f64; 2]> = pts
            .iter()
            .flat_map(|c| {
                [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)]
                    .map(|(a, b)| [c[0] + a * h / 2.0, c[1] + b * h / 2.0])
            })
            .collect();
        let hull = convex_hull(&corners);
        let (centre, shape) = min_ellipse(&hull)?;
        // (x - c)^T A (x - c) <= 1 is d^2 <= tau for Sigma = A^-1 / tau.
        let det = shape[0] * shape[2] - shape[1] * shape[1];
        let cov = [shape[2] / det / self.tau, -shape[1] / det / self.tau, shape[0] / det / self.tau];
        let mut one = [Gaussian { mean: centre, cov, weight, support: pts.len() }];
        cover(&mut one, &hull, self.tau);
        let [g] = one;
        g.cov.iter().chain(&g.mean).all(|v| v.is_finite()).then_some(g)
    }

    /// Whether the floor at `p` was seen this frame (for tests and pictures).
    pub fn is_free(&self, p: [f64; 2]) -> bool {
        self.index(p).is_some_and(|c| self.free[c])
    }

    /// Cell centres seen free this frame.
    pub fn free_cells(&self) -> impl Iterator<Item = [f64; 2]> + '_ {
        (0..self.free.len()).filter(|&c| self.free[c]).map(|c| cell_centre(c, self.g))
    }
}

/// Counter-clockwise convex hull (Andrew's monotone chain).
fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross =
        |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> =
            if pass == 0 { Box::new(p.iter()) } else { Box::new(p.iter().rev()) };
        for &q in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// The minimum-area ellipse {(x - c)^T A (x - c) <= 1} round `points` (Khachiyan, to 1e-3):
/// the centre and A as (xx, xy, yy). None for fewer than three points or a degenerate set.
fn min_ellipse(points: &[[f64; 2]]) -> Option<([f64; 2], [f64; 3])> {
    let n = points.len();
    if n < 3 {
        return None;
    }
    let mut u = vec![1.0 / n as f64; n];
    for _ in 0..500 {
        // X = sum u_i q_i q_i^T with q = (x, y, 1).
        let mut x = [[0.0f64; 3]; 3];
        for (p, &w) in points.iter().zip(&u) {
            let q = [p[0], p[1], 1.0];
            for a in 0..3 {
                for b in 0..3 {
                    x[a][b] += w * q[a] * q[b];
                }
            }
        }
        let inv = invert3(x)?;
        let (mut best, mut m) = (0, f64::MIN);
        for (i, p) in points.iter().enumerate() {
            let q = [p[0], p[1], 1.0];
            let v: f64 = (0..3).map(|a| (0..3).map(|b| q[a] * inv[a][b] * q[b]).sum::<f64>()).sum();
            if v > m {
                (best, m) = (i, v);
            }
        }
        let step = (m - 3.0) / (3.0 * (m - 1.0));
        if step < 1e-3 {
            break;
        }
        u.iter_mut().for_each(|w| *w *= 1.0 - step);
        u[best] += step;
    }
    let c = points.iter().zip(&u).fold([0.0, 0.0], |a, (p, &w)| [a[0] + w * p[0], a[1] + w * p[1]]);
    let mut s = [0.0f64; 3];
    for (p, &w) in points.iter().zip(&u) {
        let d = [p[0] - c[0], p[1] - c[1]];
        s = [s[0] + w * d[0] * d[0], s[1] + w * d[0] * d[1], s[2] + w * d[1] * d[1]];
    }
    let det = s[0] * s[2] - s[1] * s[1];
    (det > 1e-12).then(|| (c, [s[2] / det / 2.0, -s[1] / det / 2.0, s[0] / det / 2.0]))
}

fn invert3(m: [[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let c = |i: usize, j: usize| {
        let (a, b) = ((i + 1) % 3, (i + 2) % 3);
        let (p, q) = ((j + 1) % 3, (j + 2) % 3);
        m[a][p] * m[b][q] - m[a][q] * m[b][p]
    };
    let det = m[0][0] * c(0, 0) + m[0][1] * c(0, 1) + m[0][2] * c(0, 2);
    if !(det.abs() > 1e-18) {
        return None;
    }
    let mut out = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            out[j][i] = c(i, j) / det;
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn carver(g: usize) -> Carver {
        let (hfov, vfov) = (90f64.to_radians(), 60f64.to_radians());
        Carver::new(g, 5.991, hfov, vfov, 0.4, 0.3)
    }

    fn pose(x: f64, y: f64, heading: f64) -> Pose {
        Pose { position: [x, y], velocity: [0.0; 2], heading }
    }

    fn bar(g: usize, j: usize, i0: usize, i1: usize) -> Vec<u8> {
        let mut m = vec![0u8; g * g];
        for i in i0..i1 {
            m[j * g + i] = 1;
        }
        m
    }

    #[test]
    fn the_smallest_ellipse_of_a_square_is_its_circumcircle() {
        let sq = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [1.0, 1.0], [1.5, 0.5]];
        let hull = convex_hull(&sq);
        assert_eq!(hull.len(), 4);
        let (c, a) = min_ellipse(&hull).unwrap();
        assert!((c[0] - 1.0).abs() < 0.02 && (c[1] - 1.0).abs() < 0.02, "{c:?}");
        // A = I / r^2 with r^2 = 2.
        assert!((a[0] - 0.5).abs() < 0.02 && a[1].abs() < 0.02 && (a[2] - 0.5).abs() < 0.02, "{a:?}");
    }

    #[test]
    fn the_floor_before_a_perceived_wall_is_free_and_behind_it_is_not() {
        let g = 64;
        // A wall of cells across x at y ~ 1.1 m; the robot at (0, -2) looks along +y.
        let cells = bar(g, 39, 20, 44);
        let mut c = carver(g);
        c.look(&cells, &pose(0.0, -2.0, std::f64::consts::FRAC_PI_2));
        assert!(c.is_free([0.0, -0.5]));
        assert!(!c.is_free([0.0, -1.6]), "closer than the floor is seen");
        assert!(!c.is_free([0.0, 0.9]), "within the wall's grown margin");
        assert!(!c.is_free([0.0, 2.0]), "behind the wall");
        assert!(!c.is_free([0.0, -3.0]), "behind the robot");
        assert!(!c.is_free([3.5, -1.0]), "outside the field of view");
    }

    #[test]
    fn an_ellipse_keeps_what_is_not_seen_and_loses_area_on_the_robot_side() {
        let g = 64;
        let cells = bar(g, 39, 20, 44);
        let mut c = carver(g);
        let robot = pose(0.0, -2.5, std::f64::consts::FRAC_PI_2);
        c.look(&cells, &robot);
        // A round set about the wall, reaching 2 m towards the robot.
        let round = Gaussian { mean: [0.0, 1.2], cov: [0.7, 0.0, 0.7], weight: 0.9, support: 0 };
        let mut comps = vec![round.clone()];
        c.apply(&mut comps);
        assert_eq!(comps.len(), 1);
        let out = &comps[0];
        let det = |g: &Gaussian| g.cov[0] * g.cov[2] - g.cov[1] * g.cov[1];
        assert!(det(out) < 0.9 * det(&round), "{:?}", out.cov);
        assert_eq!(out.weight, 0.9);
        // Everything of the old ellipse that is not seen free is still inside the new one.
        for j in -40..=40 {
            for i in -40..=40 {
                let p = [i as f64 * 0.05, 1.2 + j as f64 * 0.05];
                if mahalanobis2(&round, p) <= 5.991 && !c.is_free(p) {
                    assert!(mahalanobis2(out, p) <= 5.991 * 1.01, "{p:?} lost");
                }
            }
        }
        // A set wholly in free space goes; one that sees no free space stays as it was.
        let mut comps = vec![
            Gaussian { mean: [0.0, -0.8], cov: [0.01, 0.0, 0.01], weight: 0.5, support: 0 },
            Gaussian { mean: [0.0, 3.0], cov: [0.05, 0.0, 0.05], weight: 0.5, support: 0 },
        ];
        c.apply(&mut comps);
        assert_eq!(comps.len(), 1);
        assert_eq!(comps[0].mean, [0.0, 3.0]);
        assert_eq!(comps[0].cov, [0.05, 0.0, 0.05]);
    }
}
