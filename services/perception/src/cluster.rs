//! Voxel downsampling and Euclidean clustering on a hash grid: each voxel is compared only with
//! the voxels of the 27 grid cells around it, so the cost grows with the number of voxels, not
//! its square. Both grids are dense arrays over the frame's box (crate::cells): with SipHash
//! maps, clustering was 1.3-1.9 ms of a 2.6 ms frame when furniture filled the view
//! (docs/BENCHMARKS.md, session 8).

use crate::cells::{CellMap, Key};

fn key(p: [f32; 3], size: f32) -> Key {
    (floor(p[0] / size), floor(p[1] / size), floor(p[2] / size))
}

/// `x.floor() as i32` without the libm call that baseline x86-64 (no SSE4.1) makes for
/// `floor`: a third of the voxel grid's time.
fn floor(x: f32) -> i32 {
    let t = x as i32;
    if x < t as f32 { t.saturating_sub(1) } else { t }
}

/// Reusable buffers, so a frame allocates nothing once they have grown.
#[derive(Default)]
pub struct Clusterer {
    keys: Vec<Key>,
    voxel_of: CellMap,
    voxels: Vec<[f32; 3]>,
    counts: Vec<u32>,
    /// Grid cell -> index into `runs`.
    cells: CellMap,
    /// Ranges of `order` holding each cell's voxels.
    runs: Vec<(u32, u32)>,
    cell_keys: Vec<Key>,
    order: Vec<(Key, u32)>,
    parent: Vec<usize>,
    labels: Vec<usize>,
}

/// Cell offsets after (0, 0, 0) in lexicographic order within two cells per axis: each pair of
/// neighbouring cells is visited once.
const FORWARD: [(i32, i32, i32); 62] = {
    let mut out = [(0, 0, 0); 62];
    let mut n = 0;
    let mut dx = -2;
    while dx <= 2 {
        let mut dy = -2;
        while dy <= 2 {
            let mut dz = -2;
            while dz <= 2 {
                if dx > 0 || (dx == 0 && (dy > 0 || (dy == 0 && dz > 0))) {
                    out[n] = (dx, dy, dz);
                    n += 1;
                }
                dz += 1;
            }
            dy += 1;
        }
        dx += 1;
    }
    out
};

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

impl Clusterer {
    /// Averages the points of each `voxel`-sized cell; returns the voxel centroids.
    pub fn downsample(&mut self, points: &[[f32; 3]], voxel: f32) -> &[[f32; 3]] {
        self.voxels.clear();
        self.counts.clear();
        self.keys.clear();
        self.keys.extend(points.iter().map(|&p| key(p, voxel)));
        self.voxel_of.reset(&self.keys, 0);
        for (&p, &k) in points.iter().zip(&self.keys) {
            let i = self.voxel_of.get_or_insert_with(k, || {
                self.voxels.push([0.0; 3]);
                self.counts.push(0);
                (self.voxels.len() - 1) as u32
            }) as usize;
            for d in 0..3 {
                self.voxels[i][d] += p[d];
            }
            self.counts[i] += 1;
        }
        for (v, &n) in self.voxels.iter_mut().zip(&self.counts) {
            for c in v.iter_mut() {
                *c /= n as f32;
            }
        }
        &self.voxels
    }

    /// Clusters of the downsampled voxels (connected components of "within `radius`"): index
    /// lists in increasing order, each with at least `min_size` voxels, in order of their
    /// smallest index.
    ///
    /// On a grid of cells `radius / sqrt(3)` wide, every two voxels of one cell are within
    /// `radius`, so a cell is joined without a distance test, and two cells (at most two cells
    /// apart per axis) are joined at the first close pair found, or not tested at all when they
    /// are joined already. The components are exactly those of testing every pair.
    pub fn clusters(&mut self, radius: f32, min_size: usize) -> Vec<Vec<usize>> {
        let n = self.voxels.len();
        let cell = (radius / 3f32.sqrt() * 0.999).max(1e-6);
        self.order.clear();
        self.order.extend(self.voxels.iter().enumerate().map(|(i, &v)| (key(v, cell), i as u32)));
        self.order.sort_unstable();
        self.parent.clear();
        self.parent.extend(0..n);
        self.runs.clear();
        self.cell_keys.clear();
        let mut start = 0;
        for run in self.order.chunk_by(|a, b| a.0 == b.0) {
            self.runs.push((start, run.len() as u32));
            self.cell_keys.push(run[0].0);
            start += run.len() as u32;
            // Sorted by index within a cell: the first is the smallest, every other joins it.
            for &(_, j) in &run[1..] {
                self.parent[j as usize] = run[0].1 as usize;
            }
        }
        self.cells.reset(&self.cell_keys, 2);
        for (c, &k) in self.cell_keys.iter().enumerate() {
            self.cells.get_or_insert_with(k, || c as u32);
        }
        let r2 = radius * radius;
        for a in self.order.chunk_by(|a, b| a.0 == b.0) {
            let (x, y, z) = a[0].0;
            for &(dx, dy, dz) in FORWARD.iter() {
                let Some(c) = self.cells.get((x + dx, y + dy, z + dz)) else { continue };
                let (at, len) = self.runs[c as usize];
                let b = &self.order[at as usize..(at + len) as usize];
                let (ra, rb) =
                    (find(&mut self.parent, a[0].1 as usize), find(&mut self.parent, b[0].1 as usize));
                if ra == rb {
                    continue;
                }
                let close = a.iter().any(|&(_, i)| {
                    let v = self.voxels[i as usize];
                    b.iter().any(|&(_, j)| {
                        let w = self.voxels[j as usize];
                        (v[0] - w[0]).powi(2) + (v[1] - w[1]).powi(2) + (v[2] - w[2]).powi(2) <= r2
                    })
                });
                if close {
                    self.parent[ra.max(rb)] = ra.min(rb);
                }
            }
        }
        // Every root is its component's smallest index (unions keep the smaller), so labels in
        // index order give clusters in order of their smallest voxel: deterministic.
        self.labels.clear();
        self.labels.resize(n, usize::MAX);
        let mut out: Vec<Vec<usize>> = Vec::new();
        for i in 0..n {
            let root = find(&mut self.parent, i);
            if self.labels[root] == usize::MAX {
                self.labels[root] = out.len();
                out.push(Vec::new());
            }
            out[self.labels[root]].push(i);
        }
        out.retain(|c| c.len() >= min_size);
        out
    }

    pub fn voxels(&self) -> &[[f32; 3]] {
        &self.voxels
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn separate_blobs_make_separate_clusters() {
        let mut pts = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                pts.push([i as f32 * 0.02, j as f32 * 0.02, 0.5]);
                pts.push([2.0 + i as f32 * 0.02, j as f32 * 0.02, 0.5]);
            }
        }
        pts.push([10.0, 10.0, 0.5]); // a lone point: noise
        let mut c = Clusterer::default();
        let voxels = c.downsample(&pts, 0.05).len();
        assert!(voxels < pts.len());
        let clusters = c.clusters(0.15, 3);
        assert_eq!(clusters.len(), 2);
        assert_eq!(clusters.iter().map(Vec::len).sum::<usize>(), voxels - 1);
    }

    /// Connected components of "within radius" by testing every pair.
    fn brute_force(v: &[[f32; 3]], radius: f32) -> Vec<Vec<usize>> {
        let mut label: Vec<usize> = (0..v.len()).collect();
        loop {
            let mut changed = false;
            for i in 0..v.len() {
                for j in 0..v.len() {
                    let d2 = (0..3).map(|d| (v[i][d] - v[j][d]).powi(2)).sum::<f32>();
                    if d2 <= radius * radius && label[j] < label[i] {
                        label[i] = label[j];
                        changed = true;
                    }
                }
            }
            if !changed {
                break;
            }
        }
        let mut out: Vec<Vec<usize>> = Vec::new();
        let mut seen = std::collections::BTreeMap::new();
        for (i, &l) in label.iter().enumerate() {
            let k = *seen.entry(l).or_insert_with(|| {
                out.push(Vec::new());
                out.len() - 1
            });
            out[k].push(i);
        }
        out
    }

    #[test]
    fn the_cell_grid_finds_the_components_of_testing_every_pair() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for round in 0..20 {
            // Sparse to dense clouds, so chains, gaps just over the radius and blobs all occur.
            let n = 50 + round * 20;
            let side = 0.5 + round as f32 * 0.1;
            let pts: Vec<[f32; 3]> = (0..n)
                .map(|_| {
                    [rng.random_range(-side..side), rng.random_range(-side..side), rng.random_range(0.0..0.6)]
                })
                .collect();
            let mut c = Clusterer::default();
            c.downsample(&pts, 0.05);
            let voxels = c.voxels().to_vec();
            assert_eq!(c.clusters(0.15, 1), brute_force(&voxels, 0.15), "round {round}");
        }
    }

    #[test]
    fn the_fast_floor_is_floor() {
        for x in [-2.5f32, -1.0, -0.5, -0.0, 0.0, 0.3, 1.0, 7.99, -7.99, 3e9, -3e9, f32::NAN, 1e-30, -1e-30] {
            assert_eq!(floor(x), x.floor() as i32, "{x}");
        }
    }

    #[test]
    fn a_chain_of_close_points_is_one_cluster() {
        let pts: Vec<[f32; 3]> = (0..100).map(|i| [i as f32 * 0.1, 0.0, 0.3]).collect();
        let mut c = Clusterer::default();
        c.downsample(&pts, 0.05);
        assert_eq!(c.clusters(0.15, 1).len(), 1);
        assert_eq!(c.clusters(0.05, 1).len(), 100);
    }
}
