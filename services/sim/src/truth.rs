//! Ground truth per step: footprint samples V_t of the obstacles the camera sees, the free
//! cells Omega_neg, and the collision check of the robot disk.

use shared_types::config::TruthConfig;
use shared_types::{GridSpec, Point2};

use crate::scene::Scene;

pub struct GroundTruth {
    /// Footprint lattice samples of each obstacle.
    samples: Vec<Vec<Point2>>,
    spacing: f64,
    min_hits: u32,
    grid: GridSpec,
    /// 1 where a cell centre lies outside every footprint by more than one cell.
    free: Vec<u8>,
}

impl GroundTruth {
    pub fn new(scene: &Scene, config: &TruthConfig, grid: GridSpec) -> Self {
        let h = config.sample_spacing;
        let samples = scene
            .obstacles
            .iter()
            .map(|o| {
                let rects = o.footprint();
                let (lo, hi) = o.bounds();
                // A world-aligned lattice, so neighbouring obstacles share the same sample points.
                let range = |a: f64, b: f64| ((a / h - 0.5).floor() as i64)..=((b / h - 0.5).ceil() as i64);
                let mut pts = Vec::new();
                for j in range(lo[1], hi[1]) {
                    for i in range(lo[0], hi[0]) {
                        let p = [(i as f64 + 0.5) * h, (j as f64 + 0.5) * h];
                        if rects.iter().any(|r| r.contains(p)) {
                            pts.push(Point2 { x: p[0] as f32, y: p[1] as f32 });
                        }
                    }
                }
                pts
            })
            .collect();
        let cs = grid.cell_size as f64;
        let free = (0..grid.cells_y)
            .flat_map(|j| (0..grid.cells_x).map(move |i| (i, j)))
            .map(|(i, j)| {
                let c = [
                    grid.origin[0] as f64 + (i as f64 + 0.5) * cs,
                    grid.origin[1] as f64 + (j as f64 + 0.5) * cs,
                ];
                u8::from(scene.clearance(c) > cs)
            })
            .collect();
        Self { samples, spacing: h, min_hits: config.min_visible_hits, grid, free }
    }

    /// Indices of the obstacles seen this step, from the camera's per-obstacle returns.
    pub fn visible(&self, hits: &[u32]) -> Vec<usize> {
        hits.iter().enumerate().filter(|(_, n)| **n >= self.min_hits).map(|(i, _)| i).collect()
    }

    /// V_t: the footprint samples of the visible obstacles, into `out`.
    pub fn points(&self, visible: &[usize], out: &mut Vec<Point2>) {
        out.clear();
        for &i in visible {
            out.extend_from_slice(&self.samples[i]);
        }
    }

    pub fn samples(&self, obstacle: usize) -> &[Point2] {
        &self.samples[obstacle]
    }

    /// Footprint area estimated from the lattice (m^2).
    pub fn area(&self, visible: &[usize]) -> f64 {
        visible.iter().map(|&i| self.samples[i].len()).sum::<usize>() as f64 * self.spacing * self.spacing
    }

    /// Omega_neg on the occupancy grid (1 = certainly free), row-major like the map.
    pub fn free_cells(&self) -> &[u8] {
        &self.free
    }

    pub fn grid(&self) -> &GridSpec {
        &self.grid
    }
}

/// True when the robot disk touches or overlaps a footprint.
pub fn collides(scene: &Scene, position: [f64; 2], radius: f64) -> bool {
    scene.clearance(position) <= radius
}
