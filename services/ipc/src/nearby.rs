//! A floor under the learned sets: a perceived cluster beside the robot that the network
//! served recently, and that no barrier holds now, gets ellipses over its own cells.
//!
//! Why: the keep head learns "in V_t", and V_t holds only what the camera sees, while the
//! components of a cluster out of view get no inclusion gradient in training. So a chair the
//! robot passed with the camera turned away was served nothing once the planner's memory of its
//! ellipse ran out, and the robot turned into it (docs/RESULTS.md, session 10). Only clusters
//! the network believed in within `RECALL_STEPS` are guarded, so remembered false boxes and
//! smeared cells it always dropped stay dropped; a served ellipse the robot is inside counts
//! as no barrier (the planner only keeps the robot from going deeper into it).

use crate::em::{Gaussian, cover, fit, mahalanobis2};
use crate::slots::{Pose, View, cell_centre, extract};
use shared_types::ARENA_HALF;

/// How long (control steps) a cluster counts as believed after a served ellipse last held one
/// of its cells: a chair the robot turned away from is still guarded while it passes.
pub const RECALL_STEPS: u64 = 100;
const NEVER: u64 = u64::MAX;
/// At most this many ellipses per guarded cluster.
const MAX_PIECES: usize = 3;

/// Ellipses (tau) over `cells` (centres of squares `cs` wide, covered to their corners): the
/// fewest of up to `MAX_PIECES` none of which holds the robot at `p`, without any that still
/// does.
fn pieces(cells: &[[f64; 2]], cs: f64, tau: f64, p: [f64; 2]) -> Vec<Gaussian> {
    let h = cs / 2.0;
    let corners: Vec<[f64; 2]> = cells
        .iter()
        .flat_map(|c| [(-h, -h), (h, -h), (-h, h), (h, h)].map(|(dx, dy)| [c[0] + dx, c[1] + dy]))
        .collect();
    let mut out = Vec::new();
    for k in 1..=MAX_PIECES {
        out = fit(cells, k, cs * cs / 4.0, 20);
        if out.is_empty() {
            return out;
        }
        cover(&mut out, &corners, tau);
        if out.iter().all(|e| mahalanobis2(e, p) > tau) {
            return out;
        }
    }
    out.retain(|e| mahalanobis2(e, p) > tau);
    out
}

/// The guard of one provider: which map cells a served ellipse held recently, per trial.
pub struct Guard {
    reach: f64,
    tau: f64,
    weight: f64,
    g: usize,
    cell: f64,
    trial: Option<u64>,
    last_seq: u64,
    /// Per cell of the map: the last step it was occupied and inside a served ellipse.
    held_at: Vec<u64>,
    /// Half the camera's horizontal field of view (rad) and its range (m): cells in that wedge
    /// count as exposed at any distance (`ipc.near_guard_in_view`).
    view: Option<(f64, f64)>,
}

impl Guard {
    /// A guard for `g` x `g` maps over the arena; components it adds get `weight`, their
    /// tau-ellipses hold every cell's corners.
    pub fn new(reach: f64, tau: f64, weight: f64, g: usize) -> Self {
        let cell = 2.0 * ARENA_HALF / g as f64;
        Self {
            reach,
            tau,
            weight,
            g,
            cell,
            trial: None,
            last_seq: 0,
            held_at: vec![NEVER; g * g],
            view: None,
        }
    }

    /// Also guards believed clusters with an uncovered cell in the camera's view wedge.
    pub fn with_view(mut self, half_fov: f64, range: f64) -> Self {
        self.view = Some((half_fov, range));
        self
    }

    /// Adds to `served` up to `MAX_PIECES` components for every cluster of the map `cells`
    /// (step `seq` of `trial`) with a cell centre within reach of the robot that no served
    /// tau-ellipse outside the robot holds, and a cell that a served ellipse held in the last
    /// `RECALL_STEPS` steps; returns how many it added. Call it once per step, in order.
    pub fn apply(
        &mut self,
        served: &mut Vec<Gaussian>,
        cells: &[u8],
        pose: &Pose,
        trial: u64,
        seq: u64,
    ) -> usize {
        let g = self.g;
        if self.reach <= 0.0 || cells.len() != g * g {
            return 0;
        }
        if self.trial != Some(trial) || seq < self.last_seq {
            self.held_at.fill(NEVER);
            self.trial = Some(trial);
        }
        self.last_seq = seq;
        let cs = self.cell;
        let tau = self.tau;
        let held = |c: [f64; 2], by: &[Gaussian]| by.iter().any(|s| mahalanobis2(s, c) <= tau);
        for (idx, _) in cells.iter().enumerate().filter(|(_, c)| **c != 0) {
            if held(cell_centre(idx, g), served) {
                self.held_at[idx] = seq;
            }
        }
        let index = |c: [f64; 2]| {
            let i = ((c[0] + ARENA_HALF) / cs).floor().clamp(0.0, (g - 1) as f64) as usize;
            let j = ((c[1] + ARENA_HALF) / cs).floor().clamp(0.0, (g - 1) as f64) as usize;
            j * g + i
        };
        let before = served.len();
        let p = pose.position;
        // An ellipse the robot is inside is no barrier to what else is in it.
        let mut protecting: Vec<Gaussian> =
            served.iter().filter(|s| mahalanobis2(s, p) > tau).cloned().collect();
        let view = self.view.map(|(half, range)| View::new(pose, half, range));
        let near = |c: &[f64; 2]| {
            (c[0] - p[0]).hypot(c[1] - p[1]) <= self.reach || view.as_ref().is_some_and(|v| v.sees(*c))
        };
        for slot in extract(cells, g, pose, usize::MAX) {
            // A cell within reach that no barrier holds: what the planner would not see.
            let exposed = slot.members.iter().any(|c| near(c) && !held(*c, &protecting));
            let believed = slot.members.iter().any(|&c| {
                let at = self.held_at[index(c)];
                at != NEVER && seq - at <= RECALL_STEPS
            });
            if !exposed || !believed {
                continue;
            }
            for mut e in pieces(&slot.members, cs, tau, p) {
                e.weight = self.weight;
                protecting.push(e.clone());
                served.push(e);
            }
        }
        served.len() - before
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 5 x 5 cell block (0.5 m) round (0.25, 0.25) and another round (-3.75, -3.75).
    fn two_blocks(g: usize) -> Vec<u8> {
        let mut cells = vec![0u8; g * g];
        for (i0, j0) in [(50, 50), (10, 10)] {
            for j in j0..j0 + 5 {
                for i in i0..i0 + 5 {
                    cells[j * g + i] = 1;
                }
            }
        }
        cells
    }

    const POSE: Pose = Pose { position: [0.25, -0.6], velocity: [0.0, 0.0], heading: -1.5 };

    fn served_on(mean: [f64; 2], var: f64) -> Gaussian {
        Gaussian { mean, cov: [var, 0.0, var], weight: 0.9, support: 0 }
    }

    #[test]
    fn a_cluster_served_then_dropped_beside_the_robot_gets_an_ellipse_over_its_cells() {
        let g = 100;
        let cells = two_blocks(g);
        let tau = shared_types::chi2_2(0.95);
        let mut guard = Guard::new(1.0, tau, 0.3, g);
        // Served at step 0 (both blocks held): nothing to add.
        let mut both = vec![served_on([0.25, 0.25], 0.1), served_on([-3.75, -3.75], 0.1)];
        assert_eq!(guard.apply(&mut both, &cells, &POSE, 1, 0), 0);
        // Dropped at step 1: only the near block is guarded.
        let mut served = Vec::new();
        assert_eq!(guard.apply(&mut served, &cells, &POSE, 1, 1), 1, "only the near block");
        let e = &served[0];
        assert!((e.mean[0] - 0.25).abs() < 1e-6 && (e.mean[1] - 0.25).abs() < 1e-6, "{:?}", e.mean);
        assert_eq!(e.weight, 0.3);
        // Every corner of the block is inside its tau-ellipse, the robot is not.
        for c in [[0.0, 0.0], [0.5, 0.0], [0.0, 0.5], [0.5, 0.5]] {
            assert!(mahalanobis2(e, c) <= tau * (1.0 + 1e-9), "{c:?}");
        }
        assert!(mahalanobis2(e, POSE.position) > tau);
        // Held by what is served: nothing added; out of reach: nothing either.
        assert_eq!(guard.apply(&mut served, &cells, &POSE, 1, 2), 0);
        let mut short = Guard::new(0.5, tau, 0.3, g);
        short.apply(&mut both.clone(), &cells, &POSE, 1, 0);
        assert_eq!(short.apply(&mut Vec::new(), &cells, &POSE, 1, 1), 0);
    }

    #[test]
    fn only_a_cluster_served_within_the_recall_of_this_trial_is_guarded() {
        let g = 100;
        let cells = two_blocks(g);
        let tau = shared_types::chi2_2(0.95);
        let mut guard = Guard::new(1.0, tau, 0.3, g);
        // Never served: a cluster the network never believed in is left to it.
        assert_eq!(guard.apply(&mut Vec::new(), &cells, &POSE, 1, 0), 0);
        let mut served = vec![served_on([0.25, 0.25], 0.1)];
        assert_eq!(guard.apply(&mut served, &cells, &POSE, 1, 1), 0, "held: nothing to add");
        assert_eq!(guard.apply(&mut Vec::new(), &cells, &POSE, 1, 1 + RECALL_STEPS), 1);
        // Past the recall, or in another trial, it is no longer believed.
        assert_eq!(guard.apply(&mut Vec::new(), &cells, &POSE, 1, 2 + RECALL_STEPS), 0);
        assert_eq!(guard.apply(&mut served, &cells, &POSE, 1, 3 + RECALL_STEPS), 0);
        assert_eq!(guard.apply(&mut Vec::new(), &cells, &POSE, 2, 4 + RECALL_STEPS), 0);
    }

    #[test]
    fn with_the_view_a_believed_cluster_in_view_is_guarded_at_any_distance() {
        let g = 100;
        let cells = two_blocks(g);
        let tau = shared_types::chi2_2(0.95);
        // The far block (-3.75, -3.75) lies 5.1 m from the robot, 0.5 rad off its heading.
        let pose = Pose { heading: -1.975, ..POSE };
        let served = || vec![served_on([0.25, 0.25], 0.1), served_on([-3.75, -3.75], 0.1)];
        let mut plain = Guard::new(1.0, tau, 0.3, g);
        let mut viewing = Guard::new(1.0, tau, 0.3, g).with_view(0.8, 6.0);
        for guard in [&mut plain, &mut viewing] {
            assert_eq!(guard.apply(&mut served(), &cells, &pose, 1, 0), 0);
        }
        // Both dropped: the near block is guarded either way, the far one only in view.
        let mut out = Vec::new();
        assert_eq!(plain.apply(&mut out, &cells, &pose, 1, 1), 1);
        let mut out = Vec::new();
        assert_eq!(viewing.apply(&mut out, &cells, &pose, 1, 1), 2);
        assert!(out.iter().any(|e| (e.mean[0] + 3.75).abs() < 1e-6), "{out:?}");
        // Turned away from it, or with it out of range, the far block is not guarded.
        let away = Pose { heading: 0.8, ..pose };
        let mut short = Guard::new(1.0, tau, 0.3, g).with_view(0.8, 4.0);
        for (guard, pose) in [(&mut viewing, &away), (&mut short, &pose)] {
            guard.apply(&mut served(), &cells, pose, 2, 0);
            assert_eq!(guard.apply(&mut Vec::new(), &cells, pose, 2, 1), 1, "only the near block");
        }
    }

    #[test]
    fn an_ellipse_the_robot_is_inside_is_no_barrier_and_no_guard_ellipse_holds_the_robot() {
        let g = 100;
        let tau = shared_types::chi2_2(0.95);
        // An L of cells round the robot's corner: one ellipse over it would hold the robot.
        let mut cells = vec![0u8; g * g];
        for k in 0..15 {
            for w in 0..3 {
                cells[(50 + w) * g + 50 + k] = 1;
                cells[(50 + k) * g + 50 + w] = 1;
            }
        }
        let pose = Pose { position: [0.9, 0.9], velocity: [0.0, 0.0], heading: 0.0 };
        let mut guard = Guard::new(1.0, tau, 0.3, g);
        // A large served ellipse holds the L and the robot.
        let mut big = vec![served_on([0.7, 0.7], 4.0)];
        let added = guard.apply(&mut big, &cells, &pose, 1, 0);
        assert!(added >= 2, "the L needs pieces that leave the robot out: {added}");
        for e in &big[1..] {
            assert!(mahalanobis2(e, pose.position) > tau, "{e:?}");
        }
        let h = 0.05;
        for (idx, _) in cells.iter().enumerate().filter(|(_, c)| **c != 0) {
            let c = cell_centre(idx, g);
            let corner = [c[0] + h, c[1] + h];
            assert!(big[1..].iter().any(|e| mahalanobis2(e, corner) <= tau * (1.0 + 1e-9)), "{corner:?}");
        }
    }
}
