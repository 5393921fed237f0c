//! The floor the camera has seen in this trial: rays cast over the perceived map through the
//! camera's field of view, from where the lower edge of the view meets the floor to its range,
//! each stopping a cell short of the first occupied cell. A cell seen once stays seen for the
//! trial; the map a model reads marks the seen cells that are not occupied now.
//!
//! Why: one frame shows an L's visible face and never which way its hidden wing turns, and 0
//! in the map means both "seen empty" and "never seen". The floor seen from earlier poses
//! (past a wing's end, through the gap between two sofas) is where the hidden part is not.
//! Computed from the maps and poses alone, so the data recorder and the serving provider give
//! the same cells (docs/RESULTS.md, session 25).

use crate::slots::Pose;
use shared_types::ARENA_HALF;
use shared_types::config::CameraConfig;

/// The camera's floor wedge: half the horizontal field of view (rad), nearest and farthest
/// floor seen (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorView {
    pub half_fov: f64,
    pub near: f64,
    pub far: f64,
}

impl FloorView {
    pub fn of(camera: &CameraConfig) -> Self {
        let down = (camera.vfov_deg / 2.0).to_radians();
        let near = (camera.mount_height / down.tan().max(1e-6)).max(camera.range_min);
        Self { half_fov: camera.hfov_deg.to_radians() / 2.0, near, far: camera.range_max }
    }
}

/// Per trial, which cells of a `g` x `g` map the camera has seen free.
pub struct SeenFree {
    g: usize,
    view: FloorView,
    trial: Option<u64>,
    last_seq: u64,
    /// Whether each cell has been seen free in this trial.
    seen: Vec<bool>,
    /// 1 where seen in this trial and not occupied in the last map observed.
    now: Vec<u8>,
}

impl SeenFree {
    pub fn new(g: usize, view: FloorView) -> Self {
        Self { g, view, trial: None, last_seq: 0, seen: vec![false; g * g], now: vec![0; g * g] }
    }

    /// Adds what the camera at `pose` sees over `cells` (step `seq` of `trial`; another trial,
    /// or a step that goes back, forgets the old one) and returns the seen-free cells.
    pub fn observe(&mut self, trial: u64, seq: u64, cells: &[u8], pose: &Pose) -> &[u8] {
        let g = self.g;
        if cells.len() != g * g {
            self.now.fill(0);
            return &self.now;
        }
        if self.trial != Some(trial) || seq < self.last_seq {
            self.seen.fill(false);
        }
        (self.trial, self.last_seq) = (Some(trial), seq);
        let seen = &mut self.seen;
        cast(cells, g, pose, &self.view, |c| seen[c] = true);
        for ((n, &s), &c) in self.now.iter_mut().zip(&self.seen).zip(cells) {
            *n = u8::from(s && c == 0);
        }
        &self.now
    }
}

/// Calls `mark` for every cell the camera at `pose` sees the floor of.
pub fn cast(cells: &[u8], g: usize, pose: &Pose, view: &FloorView, mut mark: impl FnMut(usize)) {
    let cs = 2.0 * ARENA_HALF / g as f64;
    // Rays a third of a cell apart at the far end, steps half a cell long.
    let rays = ((2.0 * view.half_fov * view.far / (cs / 3.0)).ceil() as usize).max(2);
    let step = cs / 2.0;
    // Steps 0..=last lie within range, and from `first` on beyond the lower edge of the view.
    let (mut first, mut last) = (0usize, 0usize);
    while (last + 1) as f64 * step <= view.far {
        last += 1;
    }
    while (first as f64 * step) < view.near {
        first += 1;
    }
    // Positions in fixed point (cells, 40 fractional bits) from the arena's corner: a step is
    // one integer add per axis and a cell one shift, where floats needed a libm floor. Fixed
    // point rounds differently only within 1e-10 cells of a cell edge.
    const ONE: f64 = (1u64 << FRACTION) as f64;
    let fixed = |x: f64| (x * ONE).round() as i64;
    let cell = |u: i64, v: i64| -> usize {
        let (i, j) = ((u >> FRACTION) as u64, (v >> FRACTION) as u64);
        if i < g as u64 && j < g as u64 { j as usize * g + i as usize } else { OUTSIDE }
    };
    let (u0, v0) = ((pose.position[0] + ARENA_HALF) / cs, (pose.position[1] + ARENA_HALF) / cs);
    let (u0, v0) = (fixed(u0), fixed(v0));
    for r in 0..rays {
        let a = pose.heading - view.half_fov + 2.0 * view.half_fov * r as f64 / (rays - 1) as f64;
        let (du, dv) = (fixed(a.cos() * 0.5), fixed(a.sin() * 0.5));
        // The cell a whole cell ahead of step k is step k + 2's own: one new lookup a step.
        let (mut here, mut next) = (cell(u0, v0), cell(u0 + du, v0 + dv));
        let (mut ua, mut va) = (u0 + 2 * du, v0 + 2 * dv);
        for k in 0..=last {
            let ahead = cell(ua, va);
            if ahead != OUTSIDE && cells[ahead] != 0 {
                break;
            }
            if k >= first {
                if here == OUTSIDE || cells[here] != 0 {
                    break;
                }
                mark(here);
            }
            (here, next) = (next, ahead);
            (ua, va) = (ua + du, va + dv);
        }
    }
}

/// Fractional bits of `cast`'s fixed-point positions, and its index for a cell off the map.
const FRACTION: u32 = 40;
const OUTSIDE: usize = usize::MAX;

#[cfg(test)]
mod tests {
    use super::*;

    const G: usize = 64;
    const VIEW: FloorView = FloorView { half_fov: std::f64::consts::FRAC_PI_4, near: 0.5, far: 6.0 };

    fn cell(x: f64, y: f64) -> usize {
        let cs = 2.0 * ARENA_HALF / G as f64;
        (((y + ARENA_HALF) / cs) as usize) * G + ((x + ARENA_HALF) / cs) as usize
    }

    fn looking_up(x: f64, y: f64) -> Pose {
        Pose { position: [x, y], velocity: [0.0; 2], heading: std::f64::consts::FRAC_PI_2 }
    }

    #[test]
    fn a_wall_hides_the_floor_behind_it_and_the_floor_seen_stays_for_the_trial() {
        let mut map = vec![0u8; G * G];
        // A wall 2 m ahead of a robot at (0, -3) looking along +y, 1.5 m wide.
        for i in 0..10 {
            map[cell(-0.7 + i as f64 * 0.156, -1.0)] = 40;
        }
        let mut s = SeenFree::new(G, VIEW);
        let seen = s.observe(1, 0, &map, &looking_up(0.0, -3.0)).to_vec();
        assert_eq!(seen[cell(0.0, -2.0)], 1, "in front of the wall");
        assert_eq!(seen[cell(0.0, 0.0)], 0, "behind it");
        assert_eq!(seen[cell(0.0, -1.0)], 0, "the wall itself");
        assert_eq!(seen[cell(0.0, -2.8)], 0, "under the camera's lower edge");
        assert_eq!(seen[cell(0.0, -3.5)], 0, "behind the camera");
        assert_eq!(seen[cell(2.0, 0.0)], 1, "past the wall's end, in view");
        // From the side, later in the trial, the floor behind the wall shows; the front stays.
        let seen = s.observe(1, 5, &map, &Pose { heading: 0.0, ..looking_up(-3.0, 0.0) }).to_vec();
        assert_eq!(seen[cell(0.0, 0.0)], 1);
        assert_eq!(seen[cell(0.0, -2.0)], 1);
        // A box put on seen floor is not free; another trial has seen nothing.
        map[cell(0.0, -2.0)] = 30;
        assert_eq!(s.observe(1, 6, &map, &looking_up(-3.0, 0.0))[cell(0.0, -2.0)], 0);
        assert_eq!(s.observe(2, 0, &map, &looking_up(0.0, -3.0))[cell(0.0, 0.0)], 0);
    }

    #[test]
    fn one_lookup_a_step_marks_the_cells_two_lookups_a_step_mark() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let cs = 2.0 * ARENA_HALF / G as f64;
        let cell_of = |x: f64, y: f64| -> Option<usize> {
            let (i, j) = (((x + ARENA_HALF) / cs).floor(), ((y + ARENA_HALF) / cs).floor());
            (i >= 0.0 && j >= 0.0 && (i as usize) < G && (j as usize) < G)
                .then(|| j as usize * G + i as usize)
        };
        for _ in 0..20 {
            let map: Vec<u8> = (0..G * G).map(|_| if rng.random::<f64>() < 0.03 { 40 } else { 0 }).collect();
            let pose = Pose {
                position: [rng.random_range(-4.0..4.0), rng.random_range(-4.0..4.0)],
                velocity: [0.0; 2],
                heading: rng.random_range(-3.2..3.2),
            };
            let mut fast = vec![0u32; G * G];
            cast(&map, G, &pose, &VIEW, |c| fast[c] += 1);
            // Each half-cell step looks up the cell a whole cell ahead and its own.
            let mut slow = vec![0u32; G * G];
            let rays = ((2.0 * VIEW.half_fov * VIEW.far / (cs / 3.0)).ceil() as usize).max(2);
            for r in 0..rays {
                let a = pose.heading - VIEW.half_fov + 2.0 * VIEW.half_fov * r as f64 / (rays - 1) as f64;
                let (mut k, [px, py]) = (0, pose.position);
                while k as f64 * cs / 2.0 <= VIEW.far {
                    let (d, p) = (k as f64 * cs / 2.0, |d: f64| cell_of(px + a.cos() * d, py + a.sin() * d));
                    if p(d + cs).is_some_and(|c| map[c] != 0) {
                        break;
                    }
                    if d >= VIEW.near {
                        match p(d) {
                            Some(c) if map[c] == 0 => slow[c] += 1,
                            _ => break,
                        }
                    }
                    k += 1;
                }
            }
            let differ = fast.iter().zip(&slow).filter(|(f, s)| (**f > 0) != (**s > 0)).count();
            assert!(differ == 0 && fast.iter().any(|&f| f > 0), "{differ} cells differ at {pose:?}");
        }
    }

    #[test]
    fn the_camera_config_gives_the_floor_wedge() {
        let v = FloorView::of(&CameraConfig::default());
        // 0.4 m up, 30 degrees down: the floor shows from 0.69 m.
        assert!((v.near - 0.4 / 30f64.to_radians().tan()).abs() < 1e-9, "{v:?}");
        assert_eq!((v.half_fov, v.far), (std::f64::consts::FRAC_PI_4, 6.0));
    }
}
