//! The detector error model: what a learned box detector gets wrong, seeded and configurable.
//!
//! - Missed detections: a cluster is dropped with probability
//!   miss_base + miss_sparse * exp(-voxels / miss_sparse_voxels)
//!   + miss_far_per_m * max(0, distance - miss_far_from), capped at 0.95
//!   (sparse and far clusters are missed more often).
//! - Jitter of every kept box: centre + N(0, jitter_center) per axis, each horizontal size
//!   times (1 + N(0, jitter_size)) (at least 5 cm), yaw + N(0, jitter_yaw_deg).
//! - False boxes: with probability false_box_rate per frame, one box of 0.2-0.6 m sides and
//!   0.5 m height on a random floor return within 4 m of the camera.

use rand::Rng;
use shared_types::config::PerceptionConfig;

use crate::boxfit::DetectedBox;

const MAX_MISS: f64 = 0.95;
const FALSE_BOX_RANGE: f32 = 4.0;

/// What the model did to one fitted box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    pub p_miss: f64,
    pub missed: bool,
    pub center_offset: [f32; 2],
    pub size_factor: [f32; 2],
    pub yaw_offset: f32,
}

pub fn miss_probability(cfg: &PerceptionConfig, voxels: u32, distance: f64) -> f64 {
    let p = cfg.miss_base
        + cfg.miss_sparse * (-(voxels as f64) / cfg.miss_sparse_voxels).exp()
        + cfg.miss_far_per_m * (distance - cfg.miss_far_from).max(0.0);
    p.clamp(0.0, MAX_MISS)
}

pub(crate) fn gauss(rng: &mut impl Rng) -> f64 {
    let (u1, u2): (f64, f64) = (rng.random(), rng.random());
    (-2.0 * (1.0 - u1).ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Applies misses and jitter to `fitted` (appending the survivors to `out`), then maybe a
/// false box on one of `floor` returns. Every box draws the same numbers whether or not it is
/// missed, so one box's fate never shifts another's.
pub fn apply(
    cfg: &PerceptionConfig,
    fitted: &[DetectedBox],
    camera: [f32; 2],
    floor: &[[f32; 3]],
    rng: &mut impl Rng,
    out: &mut Vec<DetectedBox>,
    outcomes: &mut Vec<Outcome>,
) {
    for b in fitted {
        let distance = ((b.center[0] - camera[0]) as f64).hypot((b.center[1] - camera[1]) as f64);
        let p_miss = miss_probability(cfg, b.voxels, distance);
        let missed = rng.random::<f64>() < p_miss;
        let center_offset =
            [(gauss(rng) * cfg.jitter_center) as f32, (gauss(rng) * cfg.jitter_center) as f32];
        let size_factor =
            [(1.0 + gauss(rng) * cfg.jitter_size) as f32, (1.0 + gauss(rng) * cfg.jitter_size) as f32];
        let yaw_offset = (gauss(rng) * cfg.jitter_yaw_deg.to_radians()) as f32;
        outcomes.push(Outcome { p_miss, missed, center_offset, size_factor, yaw_offset });
        if missed {
            continue;
        }
        let mut j = *b;
        j.center[0] += center_offset[0];
        j.center[1] += center_offset[1];
        j.half[0] = (j.half[0] * size_factor[0]).max(0.025);
        j.half[1] = (j.half[1] * size_factor[1]).max(0.025);
        j.yaw += yaw_offset;
        out.push(j);
    }
    let place = rng.random::<f64>() < cfg.false_box_rate;
    let pick: f64 = rng.random();
    let (sx, sy, yaw): (f32, f32, f32) =
        (rng.random_range(0.1..0.3), rng.random_range(0.1..0.3), rng.random_range(0.0..6.283));
    if place {
        let near: Vec<&[f32; 3]> =
            floor.iter().filter(|p| (p[0] - camera[0]).hypot(p[1] - camera[1]) <= FALSE_BOX_RANGE).collect();
        if !near.is_empty() {
            let p = near[((pick * near.len() as f64) as usize).min(near.len() - 1)];
            out.push(DetectedBox {
                center: [p[0], p[1], 0.25],
                half: [sx, sy, 0.25],
                yaw,
                voxels: 0,
                false_positive: true,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sparse_and_far_clusters_are_missed_more_often() {
        let c = PerceptionConfig::default();
        let dense_near = miss_probability(&c, 400, 2.0);
        assert!((dense_near - c.miss_base).abs() < 1e-6);
        assert!(miss_probability(&c, 5, 2.0) > 0.3);
        assert!(miss_probability(&c, 400, 5.5) > dense_near + 0.1);
        assert!(miss_probability(&c, 0, 100.0) <= MAX_MISS);
    }
}
