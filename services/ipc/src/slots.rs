//! Slots of the anchored GM-IPC head: the perceived clusters of an occupancy map, each described
//! in its view frame (origin at the cluster's centroid, first axis along the ray from the robot,
//! second axis to its left), so the network can place components where the hidden part of an
//! obstacle is (behind what the camera saw) instead of growing one ellipse over the arena.
//!
//! Plain CPU code: clustering is not differentiable and needs none of burn; the network reads
//! the features and frames as constant inputs.

/// Occupied cells closer than this (in cells, Chebyshev) belong to one cluster: a one-cell gap
/// left by dropout or a thin leg does not split a piece of furniture.
pub const LINK_CELLS: i64 = 2;
/// Features per slot (see `Slot::features`).
pub const SLOT_FEATURES: usize = 18;
/// The shape features (`Slot::shape`): a SHAPE_SIDE x SHAPE_SIDE grid over the cluster's extent.
pub const SHAPE_SIDE: usize = 3;
pub const SHAPE_FEATURES: usize = SHAPE_SIDE * SHAPE_SIDE;
/// How far past the cluster's far edge and beside its sides `Slot::seen_grid` looks (m).
pub const SEEN_BEHIND: f64 = 2.0;
pub const SEEN_SIDE: f64 = 1.25;
/// Camera half field of view (rad) and range (m), for the in-view feature.
const HALF_FOV: f64 = std::f64::consts::FRAC_PI_4;
const RANGE: f64 = 6.0;
use shared_types::ARENA_HALF;
use shared_types::heights::code_height;

/// One perceived cluster in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Slot {
    pub centroid: [f64; 2],
    /// Unit vector from the robot to the centroid (the view frame's first axis).
    pub axis: [f64; 2],
    /// Second central moment in the view frame (along, cross, lateral), cells as squares (m^2).
    pub moment: [f64; 3],
    /// Extent of the cells in the view frame relative to the centroid: min/max along, min/max
    /// lateral (m), cell half-size included.
    pub extent: [f64; 4],
    pub cells: usize,
    /// Fraction of its cells the camera sees from here (inside the field of view and range).
    pub in_view: f64,
    /// World bounding box of its cells (lo, hi), cell squares included.
    pub bounds: ([f64; 2], [f64; 2]),
    /// Centroid distance to the nearest other cluster (m), 5 without one.
    pub neighbour: f64,
    /// Centres of its cells (m).
    pub members: Vec<[f64; 2]>,
    /// How full each cell of a SHAPE_SIDE x SHAPE_SIDE grid over `extent` is (0-1; along
    /// the ray from near to far, then lateral from right to left): an L's open corner is an
    /// empty cell, which its moment and extent cannot show.
    pub shape: [f64; SHAPE_FEATURES],
    /// Mean height (m) of the cells in each cell of the same grid (0 where none, and where the
    /// map carries no heights): an L's backs stand along its outer edges, its seats face the
    /// inner corner, and a box cut round nothing holds only floor.
    pub heights: [f64; SHAPE_FEATURES],
}

/// The robot pose the frames are taken from.
#[derive(Debug, Clone, Copy)]
pub struct Pose {
    pub position: [f64; 2],
    pub velocity: [f64; 2],
    pub heading: f64,
}

impl Pose {
    pub fn of(r: &shared_types::RobotState) -> Self {
        Self {
            position: r.position.map(f64::from),
            velocity: r.velocity.map(f64::from),
            heading: r.heading as f64,
        }
    }
}

/// Centre (m) of cell `c` of a `g` x `g` map over the arena (row-major, x fastest).
pub fn cell_centre(c: usize, g: usize) -> [f64; 2] {
    let cs = 2.0 * ARENA_HALF / g as f64;
    [-ARENA_HALF + ((c % g) as f64 + 0.5) * cs, -ARENA_HALF + ((c / g) as f64 + 0.5) * cs]
}

/// The camera's view wedge from a pose: what lies within `range` and `half_fov` of the heading.
pub struct View {
    position: [f64; 2],
    heading: [f64; 2],
    cos_half: f64,
    range: f64,
}

impl View {
    pub fn new(pose: &Pose, half_fov: f64, range: f64) -> Self {
        let heading = [pose.heading.cos(), pose.heading.sin()];
        Self { position: pose.position, heading, cos_half: half_fov.cos(), range }
    }

    pub fn sees(&self, p: [f64; 2]) -> bool {
        let r = [p[0] - self.position[0], p[1] - self.position[1]];
        let dist = (r[0] * r[0] + r[1] * r[1]).sqrt();
        let cos = (r[0] * self.heading[0] + r[1] * self.heading[1]) / dist.max(1e-9);
        dist <= self.range && cos >= self.cos_half
    }
}

/// Clusters of the occupied cells of a `g` x `g` map over [-5, 5]^2 (row-major, x fastest),
/// largest in-view support first, at most `max` of them.
pub fn extract(cells: &[u8], g: usize, pose: &Pose, max: usize) -> Vec<Slot> {
    let cs = 2.0 * ARENA_HALF / g as f64;
    let centre = |c: usize| cell_centre(c, g);
    let view = View::new(pose, HALF_FOV, RANGE);
    let mut label = vec![u32::MAX; cells.len()];
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut stack = Vec::new();
    for start in 0..cells.len().min(g * g) {
        if cells[start] == 0 || label[start] != u32::MAX {
            continue;
        }
        let id = groups.len() as u32;
        label[start] = id;
        stack.push(start);
        let mut members = Vec::new();
        while let Some(c) = stack.pop() {
            members.push(c);
            let (i, j) = ((c % g) as i64, (c / g) as i64);
            for dj in -LINK_CELLS..=LINK_CELLS {
                for di in -LINK_CELLS..=LINK_CELLS {
                    let (ni, nj) = (i + di, j + dj);
                    if ni < 0 || nj < 0 || ni >= g as i64 || nj >= g as i64 {
                        continue;
                    }
                    let n = nj as usize * g + ni as usize;
                    if cells[n] != 0 && label[n] == u32::MAX {
                        label[n] = id;
                        stack.push(n);
                    }
                }
            }
        }
        groups.push(members);
    }
    let heading = [pose.heading.cos(), pose.heading.sin()];
    let mut slots: Vec<Slot> = groups
        .iter()
        .map(|members| {
            let n = members.len() as f64;
            let pts: Vec<[f64; 2]> = members.iter().map(|&c| centre(c)).collect();
            let c = pts.iter().fold([0.0, 0.0], |a, p| [a[0] + p[0] / n, a[1] + p[1] / n]);
            let ray = [c[0] - pose.position[0], c[1] - pose.position[1]];
            let len = (ray[0] * ray[0] + ray[1] * ray[1]).sqrt();
            let axis = if len > 1e-6 { [ray[0] / len, ray[1] / len] } else { heading };
            let (mut m, mut ext) = ([0.0; 3], [f64::MAX, f64::MIN, f64::MAX, f64::MIN]);
            let mut seen = 0usize;
            let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
            for p in &pts {
                let [a, b] = in_frame(*p, c, axis);
                m = [m[0] + a * a / n, m[1] + a * b / n, m[2] + b * b / n];
                ext = [ext[0].min(a), ext[1].max(a), ext[2].min(b), ext[3].max(b)];
                for k in 0..2 {
                    lo[k] = lo[k].min(p[k] - cs / 2.0);
                    hi[k] = hi[k].max(p[k] + cs / 2.0);
                }
                seen += usize::from(view.sees(*p));
            }
            let square = cs * cs / 12.0;
            let h = cs / 2.0;
            let extent = [ext[0] - h, ext[1] + h, ext[2] - h, ext[3] + h];
            let (shape, heights) = grids_of(&pts, members.iter().map(|&m| cells[m]), c, axis, extent, cs);
            Slot {
                centroid: c,
                axis,
                moment: [m[0] + square, m[1], m[2] + square],
                shape,
                heights,
                extent,
                cells: members.len(),
                in_view: seen as f64 / n,
                bounds: (lo, hi),
                neighbour: 5.0,
                members: pts,
            }
        })
        .collect();
    for i in 0..slots.len() {
        let ci = slots[i].centroid;
        let near = slots
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != i)
            .map(|(_, s)| ((s.centroid[0] - ci[0]).powi(2) + (s.centroid[1] - ci[1]).powi(2)).sqrt())
            .fold(5.0f64, f64::min);
        slots[i].neighbour = near;
    }
    // Most seen first: the clusters the camera sees now are the ones V_t asks to bound.
    slots.sort_by(|a, b| {
        let (sa, sb) = (a.in_view * a.cells as f64, b.in_view * b.cells as f64);
        sb.total_cmp(&sa).then(b.cells.cmp(&a.cells)).then(a.centroid[0].total_cmp(&b.centroid[0]))
    });
    slots.truncate(max);
    slots
}

/// World point `p` in the view frame at centroid `c` with first axis `axis` (along, lateral).
fn in_frame(p: [f64; 2], c: [f64; 2], axis: [f64; 2]) -> [f64; 2] {
    let d = [p[0] - c[0], p[1] - c[1]];
    [d[0] * axis[0] + d[1] * axis[1], -d[0] * axis[1] + d[1] * axis[0]]
}

/// `Slot::shape` and `Slot::heights` in one pass over the cells (`pts` their centres, `codes`
/// their bytes). Shape: cells in each grid cell times a cell's area over the grid cell's area;
/// each grid cell is at least a map cell wide, so a thin cluster's one row of cells reads as
/// full. Heights: the mean height of the cells in each grid cell.
fn grids_of(
    pts: &[[f64; 2]],
    codes: impl Iterator<Item = u8>,
    c: [f64; 2],
    axis: [f64; 2],
    extent: [f64; 4],
    cs: f64,
) -> ([f64; SHAPE_FEATURES], [f64; SHAPE_FEATURES]) {
    let n = SHAPE_SIDE as f64;
    let (wa, wb) = ((extent[1] - extent[0]) / n, (extent[3] - extent[2]) / n);
    let (mut count, mut sum) = ([0usize; SHAPE_FEATURES], [0.0; SHAPE_FEATURES]);
    for (&p, code) in pts.iter().zip(codes) {
        // Along the ray from near to far, then lateral from right to left.
        let [a, b] = in_frame(p, c, axis);
        let i = (((a - extent[0]) / wa).floor().max(0.0) as usize).min(SHAPE_SIDE - 1);
        let j = (((b - extent[2]) / wb).floor().max(0.0) as usize).min(SHAPE_SIDE - 1);
        let k = i * SHAPE_SIDE + j;
        count[k] += 1;
        sum[k] += code_height(code).map_or(0.0, f64::from);
    }
    let cell_area = wa.max(cs) * wb.max(cs);
    let shape = count.map(|k| (k as f64 * cs * cs / cell_area).min(1.0));
    let heights = std::array::from_fn(|k| if count[k] > 0 { sum[k] / count[k] as f64 } else { 0.0 });
    (shape, heights)
}

impl Slot {
    /// The network's input for this slot: every length in metres, every direction in the view
    /// frame (so the features do not change when the whole scene turns about the robot).
    pub fn features(&self, pose: &Pose, clusters: usize) -> [f32; SLOT_FEATURES] {
        let [ux, uy] = self.axis;
        let ray = [self.centroid[0] - pose.position[0], self.centroid[1] - pose.position[1]];
        let dist = (ray[0] * ray[0] + ray[1] * ray[1]).sqrt();
        let (hc, hs) = (pose.heading.cos(), pose.heading.sin());
        // Bearing of the cluster relative to the heading.
        let (bc, bs) = (ux * hc + uy * hs, uy * hc - ux * hs);
        let v = pose.velocity;
        let [sa, sab, sb] = self.moment;
        [
            (dist / ARENA_HALF) as f32,
            bc as f32,
            bs as f32,
            ((1.0 + self.cells as f64).ln() / 5.0) as f32,
            sa.sqrt() as f32,
            (sab / (sa * sb).sqrt().max(1e-9)) as f32,
            sb.sqrt() as f32,
            self.extent[0] as f32,
            self.extent[1] as f32,
            self.extent[2] as f32,
            self.extent[3] as f32,
            self.in_view as f32,
            (self.centroid[0] / ARENA_HALF) as f32,
            (self.centroid[1] / ARENA_HALF) as f32,
            ((v[0] * ux + v[1] * uy) / 0.4) as f32,
            ((-v[0] * uy + v[1] * ux) / 0.4) as f32,
            (clusters as f64 / 4.0) as f32,
            (self.neighbour / ARENA_HALF) as f32,
        ]
    }

    /// How much of the floor round the cluster the camera has seen free in this trial (0-1,
    /// crate::seen; `seen` one byte per cell of the `g` x `g` map): a SHAPE_SIDE x SHAPE_SIDE
    /// grid in the view frame over its extent widened by `SEEN_SIDE` each side and deepened by
    /// `SEEN_BEHIND` (along the ray from near to far, then lateral from right to left), where
    /// a hidden wing could run.
    pub fn seen_grid(&self, seen: &[u8], g: usize) -> [f64; SHAPE_FEATURES] {
        let mut out = [0.0; SHAPE_FEATURES];
        if seen.len() != g * g {
            return out;
        }
        let cs = 2.0 * ARENA_HALF / g as f64;
        let e = self.extent;
        let (a0, a1) = (e[0], e[1] + SEEN_BEHIND);
        let (b0, b1) = (e[2] - SEEN_SIDE, e[3] + SEEN_SIDE);
        let (wa, wb) = ((a1 - a0) / SHAPE_SIDE as f64, (b1 - b0) / SHAPE_SIDE as f64);
        let [ux, uy] = self.axis;
        let corner =
            |a: f64, b: f64| [self.centroid[0] + a * ux - b * uy, self.centroid[1] + a * uy + b * ux];
        let corners = [corner(a0, b0), corner(a0, b1), corner(a1, b0), corner(a1, b1)];
        let index = |v: f64| ((v + ARENA_HALF) / cs).floor().clamp(0.0, (g - 1) as f64) as usize;
        let span = |k: usize| {
            let (lo, hi) = corners.iter().fold((f64::MAX, f64::MIN), |(l, h), p| (l.min(p[k]), h.max(p[k])));
            index(lo)..=index(hi)
        };
        let (mut count, mut free) = ([0usize; SHAPE_FEATURES], [0usize; SHAPE_FEATURES]);
        for j in span(1) {
            for i in span(0) {
                let [a, b] = in_frame(cell_centre(j * g + i, g), self.centroid, self.axis);
                if a < a0 || a >= a1 || b < b0 || b >= b1 {
                    continue;
                }
                let k = (((a - a0) / wa) as usize).min(SHAPE_SIDE - 1) * SHAPE_SIDE
                    + (((b - b0) / wb) as usize).min(SHAPE_SIDE - 1);
                count[k] += 1;
                free[k] += usize::from(seen[j * g + i] != 0);
            }
        }
        for k in 0..SHAPE_FEATURES {
            out[k] = if count[k] > 0 { free[k] as f64 / count[k] as f64 } else { 0.0 };
        }
        out
    }

    /// True when a world point lies within `margin` of a cell centre of the cluster (its
    /// bounding box first, which rejects most points at once).
    pub fn near(&self, p: [f64; 2], margin: f64) -> bool {
        let (lo, hi) = self.bounds;
        if p[0] < lo[0] - margin || p[0] > hi[0] + margin || p[1] < lo[1] - margin || p[1] > hi[1] + margin {
            return false;
        }
        let m2 = margin * margin;
        self.members.iter().any(|c| (c[0] - p[0]).powi(2) + (c[1] - p[1]).powi(2) <= m2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(g: usize, cells: &[(usize, usize)]) -> Vec<u8> {
        let mut m = vec![0u8; g * g];
        for &(i, j) in cells {
            m[j * g + i] = 1;
        }
        m
    }

    fn pose(x: f64, y: f64, heading: f64) -> Pose {
        Pose { position: [x, y], velocity: [0.0, 0.0], heading }
    }

    #[test]
    fn gaps_of_one_cell_join_wider_gaps_split() {
        let g = 32;
        // Two cells one empty cell apart, and a third four cells away.
        let m = map(g, &[(10, 10), (12, 10), (16, 10)]);
        let s = extract(&m, g, &pose(0.0, -4.0, std::f64::consts::FRAC_PI_2), 8);
        assert_eq!(s.len(), 2);
        let sizes: Vec<usize> = s.iter().map(|s| s.cells).collect();
        assert!(sizes.contains(&2) && sizes.contains(&1), "{sizes:?}");
    }

    #[test]
    fn the_view_frame_points_from_the_robot_and_a_wall_across_it_is_lateral() {
        let g = 64;
        // A horizontal bar of cells straight ahead of a robot looking along +y.
        let bar: Vec<(usize, usize)> = (20..44).map(|i| (i, 40)).collect();
        let s = extract(&map(g, &bar), g, &pose(0.0, -4.0, std::f64::consts::FRAC_PI_2), 8);
        assert_eq!(s.len(), 1);
        let s = &s[0];
        assert!((s.axis[0]).abs() < 1e-6 && (s.axis[1] - 1.0).abs() < 1e-6, "{:?}", s.axis);
        // Long across the ray, thin along it.
        assert!(s.moment[2] > 20.0 * s.moment[0], "{:?}", s.moment);
        assert_eq!(s.in_view, 1.0);
        let f = s.features(&pose(0.0, -4.0, std::f64::consts::FRAC_PI_2), 1);
        assert!(f.iter().all(|v| v.is_finite()));
        assert!((f[1] - 1.0).abs() < 1e-6, "straight ahead: {f:?}");
        // Near a cell, not merely inside the bounding box.
        let c = s.members[0];
        assert!(s.near([c[0], c[1] + 0.2], 0.3));
        assert!(!s.near([c[0], c[1] + 0.4], 0.3));
    }

    #[test]
    fn an_l_shows_its_open_corner_and_a_rectangle_is_full() {
        let g = 64;
        // Straight below the shapes' centre, so their view frame is the grid's.
        let look = pose(cell_centre(34, g)[0], -4.0, std::f64::consts::FRAC_PI_2);
        // A 12 x 12 cell L seen from below: its back along the far edge (j 48..51), its wing
        // along the right edge (i 40..43), so the near-left ninth is empty.
        let mut l: Vec<(usize, usize)> = (28..40).flat_map(|i| (48..52).map(move |j| (i, j))).collect();
        l.extend((36..40).flat_map(|i| (40..48).map(move |j| (i, j))));
        let mut s = extract(&map(g, &l), g, &look, 8);
        assert_eq!(s.len(), 1);
        s = extract(&map(g, &l), g, &pose(s[0].centroid[0], -4.0, std::f64::consts::FRAC_PI_2), 8);
        // Grid cell (along i, lateral j): near is i = 0, right (-lateral) is j = 0.
        let at = |i: usize, j: usize| s[0].shape[i * SHAPE_SIDE + j];
        assert!(at(0, 2) < 0.05, "near-left should be empty: {:?}", s[0].shape);
        assert!(at(2, 0) > 0.9 && at(2, 2) > 0.9 && at(0, 0) > 0.9, "{:?}", s[0].shape);
        let rect: Vec<(usize, usize)> = (28..40).flat_map(|i| (40..52).map(move |j| (i, j))).collect();
        let r = extract(&map(g, &rect), g, &look, 8);
        assert!(r[0].shape.iter().all(|&v| v > 0.9), "{:?}", r[0].shape);
        // A one-cell-thick wall across the ray still reads as full where it is.
        let bar: Vec<(usize, usize)> = (20..44).map(|i| (i, 40)).collect();
        let b = extract(&map(g, &bar), g, &look, 8);
        let b = extract(&map(g, &bar), g, &pose(b[0].centroid[0], -4.0, std::f64::consts::FRAC_PI_2), 8);
        let middle = &b[0].shape[SHAPE_SIDE..2 * SHAPE_SIDE];
        assert!(middle.iter().all(|&v| v > 0.9), "{:?}", b[0].shape);
        assert_eq!(b[0].shape.iter().filter(|&&v| v > 0.0).count(), SHAPE_SIDE, "{:?}", b[0].shape);
    }

    #[test]
    fn heights_show_where_the_back_stands_and_maps_without_heights_read_zero() {
        let g = 64;
        let look = pose(cell_centre(34, g)[0], -4.0, std::f64::consts::FRAC_PI_2);
        // A 12 x 12 cell block seen from below: the far third is a back (0.85 m), the rest a
        // seat (0.40 m).
        let block: Vec<(usize, usize)> = (28..40).flat_map(|i| (40..52).map(move |j| (i, j))).collect();
        let mut m = map(g, &block);
        for &(i, j) in &block {
            m[j * g + i] = shared_types::heights::height_code(if j >= 48 { 0.85 } else { 0.40 });
        }
        let s = extract(&m, g, &look, 8);
        let s = extract(&m, g, &pose(s[0].centroid[0], -4.0, std::f64::consts::FRAC_PI_2), 8);
        let at = |i: usize, j: usize| s[0].heights[i * SHAPE_SIDE + j];
        for j in 0..SHAPE_SIDE {
            assert!((at(0, j) - 0.40).abs() < 0.01 && (at(2, j) - 0.85).abs() < 0.01, "{:?}", s[0].heights);
        }
        // The same cells as plain occupancy (1): no height anywhere; the shape is unchanged.
        let plain = extract(&map(g, &block), g, &look, 8);
        assert!(plain[0].heights.iter().all(|&h| h == 0.0), "{:?}", plain[0].heights);
        assert_eq!(extract(&m, g, &look, 8)[0].shape, plain[0].shape);
    }

    #[test]
    fn the_seen_grid_shows_the_floor_seen_beside_and_behind_a_cluster() {
        let g = 64;
        // A bar across the view of a robot below it, looking along +y.
        let bar: Vec<(usize, usize)> = (28..36).map(|i| (i, 40)).collect();
        let look = pose(0.0, -4.0, std::f64::consts::FRAC_PI_2);
        let s = &extract(&map(g, &bar), g, &look, 8)[0];
        // Floor seen free only left of the bar and behind it (x < -1, y > 1).
        let seen: Vec<u8> = (0..g * g)
            .map(|c| {
                let p = cell_centre(c, g);
                u8::from(p[0] < -1.0 && p[1] > 1.0)
            })
            .collect();
        let grid = s.seen_grid(&seen, g);
        let at = |i: usize, j: usize| grid[i * SHAPE_SIDE + j];
        // Along the ray from near to far, lateral from right (+x here) to left (-x).
        assert!(at(2, 2) > 0.5, "{grid:?}");
        for (i, j) in [(0, 0), (0, 1), (1, 0), (2, 0), (2, 1)] {
            assert_eq!(at(i, j), 0.0, "({i}, {j}): {grid:?}");
        }
        assert_eq!(s.seen_grid(&[], g), [0.0; SHAPE_FEATURES]);
        assert_eq!(s.seen_grid(&vec![1; g * g], g), [1.0; SHAPE_FEATURES]);
    }

    #[test]
    fn clusters_behind_the_robot_are_out_of_view_and_sorted_last() {
        let g = 64;
        let ahead: Vec<(usize, usize)> = (30..34).map(|i| (i, 50)).collect();
        let behind: Vec<(usize, usize)> = (20..40).map(|i| (i, 10)).collect();
        let cells: Vec<_> = ahead.iter().chain(&behind).copied().collect();
        let s = extract(&map(g, &cells), g, &pose(0.0, 0.0, std::f64::consts::FRAC_PI_2), 8);
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].in_view, 1.0);
        assert_eq!(s[1].in_view, 0.0);
        assert_eq!(extract(&map(g, &cells), g, &pose(0.0, 0.0, 1.57), 1).len(), 1);
        assert!(extract(&vec![0; g * g], g, &pose(0.0, 0.0, 0.0), 8).is_empty());
    }
}
