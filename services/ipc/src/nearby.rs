//! A floor under the learned sets: a perceived cluster beside the robot that no served
//! component covers gets an ellipse over its own cells.
//!
//! Why: the keep head learns "in V_t", and V_t holds only what the camera sees, while the
//! components of a cluster out of view get no inclusion gradient in training. So a chair the
//! robot passed with the camera turned away was served nothing once the planner's memory of its
//! ellipse ran out, and the robot turned into it (docs/RESULTS.md, session 10).

use crate::em::{Gaussian, cover, fit, mahalanobis2};
use crate::slots::{Pose, extract};

/// Adds to `served` one component (weight `weight`, its tau-ellipse over all the cluster's
/// cells) for every cluster of the `g` x `g` map `cells` with a cell centre within `reach`
/// metres of the robot that no served tau-ellipse holds; returns how many it added. `cell` is
/// the cell size (m).
pub fn guard(
    served: &mut Vec<Gaussian>,
    cells: &[u8],
    g: usize,
    cell: f64,
    pose: &Pose,
    reach: f64,
    tau: f64,
    weight: f64,
) -> usize {
    if reach <= 0.0 {
        return 0;
    }
    let before = served.len();
    let p = pose.position;
    for slot in extract(cells, g, pose, usize::MAX) {
        // A cell within reach that no served ellipse holds: what the planner would not see.
        let exposed = slot.members.iter().any(|&c| {
            (c[0] - p[0]).hypot(c[1] - p[1]) <= reach && served.iter().all(|s| mahalanobis2(s, c) > tau)
        });
        if !exposed {
            continue;
        }
        let Some(mut g) = fit(&slot.members, 1, cell * cell / 4.0, 20).into_iter().next() else { continue };
        // A cell centre stands for the whole cell: cover its corners too.
        let h = cell / 2.0;
        let corners: Vec<[f64; 2]> = slot
            .members
            .iter()
            .flat_map(|c| [(-h, -h), (h, -h), (-h, h), (h, h)].map(|(dx, dy)| [c[0] + dx, c[1] + dy]))
            .collect();
        cover(std::slice::from_mut(&mut g), &corners, tau);
        g.weight = weight;
        served.push(g);
    }
    served.len() - before
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::ARENA_HALF;

    #[test]
    fn an_uncovered_cluster_beside_the_robot_gets_an_ellipse_over_its_cells_and_others_do_not() {
        let g = 100;
        let cell = 2.0 * ARENA_HALF / g as f64;
        let mut cells = vec![0u8; g * g];
        // A 5 x 5 cell block (0.5 m) round (0.25, 0.25) and another round (-3.75, -3.75).
        for (i0, j0) in [(50, 50), (10, 10)] {
            for j in j0..j0 + 5 {
                for i in i0..i0 + 5 {
                    cells[j * g + i] = 1;
                }
            }
        }
        let pose = Pose { position: [0.25, -0.6], velocity: [0.0, 0.0], heading: -1.5 };
        let tau = shared_types::chi2_2(0.95);
        let mut served = Vec::new();
        assert_eq!(guard(&mut served, &cells, g, cell, &pose, 1.0, tau, 0.3), 1, "only the near block");
        let e = &served[0];
        assert!((e.mean[0] - 0.25).abs() < 1e-6 && (e.mean[1] - 0.25).abs() < 1e-6, "{:?}", e.mean);
        assert_eq!(e.weight, 0.3);
        // Every corner of the block is inside its tau-ellipse.
        for c in [[0.0, 0.0], [0.5, 0.0], [0.0, 0.5], [0.5, 0.5]] {
            assert!(mahalanobis2(e, c) <= tau * (1.0 + 1e-9), "{c:?}");
        }
        // Covered already: nothing added; off, or out of reach: nothing either.
        assert_eq!(guard(&mut served, &cells, g, cell, &pose, 1.0, tau, 0.3), 0);
        assert_eq!(guard(&mut Vec::new(), &cells, g, cell, &pose, 0.0, tau, 0.3), 0);
        assert_eq!(guard(&mut Vec::new(), &cells, g, cell, &pose, 0.5, tau, 0.3), 0);
    }
}
