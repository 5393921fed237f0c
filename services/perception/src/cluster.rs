//! Voxel downsampling and Euclidean clustering on a hash grid: each voxel is compared only with
//! the voxels of the 27 grid cells around it, so the cost grows with the number of voxels, not
//! its square.

use std::collections::HashMap;

type Key = (i32, i32, i32);

fn key(p: [f32; 3], size: f32) -> Key {
    ((p[0] / size).floor() as i32, (p[1] / size).floor() as i32, (p[2] / size).floor() as i32)
}

/// Reusable buffers, so a frame allocates nothing once they have grown.
#[derive(Default)]
pub struct Clusterer {
    voxel_of: HashMap<Key, usize>,
    voxels: Vec<[f32; 3]>,
    counts: Vec<u32>,
    cells: HashMap<Key, Vec<usize>>,
    parent: Vec<usize>,
    labels: Vec<usize>,
}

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
        self.voxel_of.clear();
        self.voxels.clear();
        self.counts.clear();
        for &p in points {
            let k = key(p, voxel);
            let i = *self.voxel_of.entry(k).or_insert_with(|| {
                self.voxels.push([0.0; 3]);
                self.counts.push(0);
                self.voxels.len() - 1
            });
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

    /// Clusters of the downsampled voxels: index lists, each with at least `min_size` voxels.
    pub fn clusters(&mut self, radius: f32, min_size: usize) -> Vec<Vec<usize>> {
        let n = self.voxels.len();
        for list in self.cells.values_mut() {
            list.clear();
        }
        for (i, &v) in self.voxels.iter().enumerate() {
            self.cells.entry(key(v, radius)).or_default().push(i);
        }
        self.parent.clear();
        self.parent.extend(0..n);
        let r2 = radius * radius;
        for i in 0..n {
            let v = self.voxels[i];
            let (x, y, z) = key(v, radius);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let Some(list) = self.cells.get(&(x + dx, y + dy, z + dz)) else { continue };
                        for &j in list {
                            if j <= i {
                                continue;
                            }
                            let w = self.voxels[j];
                            let d2 = (v[0] - w[0]).powi(2) + (v[1] - w[1]).powi(2) + (v[2] - w[2]).powi(2);
                            if d2 <= r2 {
                                let (a, b) = (find(&mut self.parent, i), find(&mut self.parent, j));
                                if a != b {
                                    self.parent[a.max(b)] = a.min(b);
                                }
                            }
                        }
                    }
                }
            }
        }
        // Clusters in order of their smallest voxel index: deterministic.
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

    #[test]
    fn a_chain_of_close_points_is_one_cluster() {
        let pts: Vec<[f32; 3]> = (0..100).map(|i| [i as f32 * 0.1, 0.0, 0.3]).collect();
        let mut c = Clusterer::default();
        c.downsample(&pts, 0.05);
        assert_eq!(c.clusters(0.15, 1).len(), 1);
        assert_eq!(c.clusters(0.05, 1).len(), 100);
    }
}
