//! Which components may cover each V_t sample in training (slot heads, `--own-obstacles` and
//! `--split-obstacles`). Plain CPU code over the drawn samples and the batch's clusters.
//!
//! Why the split: with the soft union, the component that first covers an L-sofa takes all of
//! it and the slot's second component never gets a sample (it stays a small ring), so one
//! ellipse round the L's bounding box is what calibration then inflates. Splitting each large
//! obstacle's samples in two (2-means: the two wings of an L) and giving each half to one
//! component of every slot that touches the obstacle teaches the pair to cover one wing each.

use crate::dataset::UNKNOWN_OBSTACLE;
use crate::slot_net::PER_SLOT;
use crate::slots::Slot;

/// A slot whose cluster has a V_t sample within this of a cell centre touches its obstacle (m).
pub const KEEP_MARGIN: f64 = 0.3;
/// Obstacles whose samples spread less than this along their principal axis (standard
/// deviation, m) are not split: a chair (at most 0.63 m long, 0.18 m) stays whole, an L-sofa's
/// 1.5-2.6 m wings (0.4 m and more) are split.
pub const SPLIT_MIN_SPREAD: f64 = 0.3;

/// The drawn samples of one batch: per step, the points and their obstacle labels.
pub struct Drawn<'a> {
    pub points: &'a [Vec<[f32; 2]>],
    pub labels: &'a [Vec<u8>],
}

/// Per step j and drawn sample i: `allowed[(j * p + i) * k + c]` is 1 when component c may
/// cover it, and `mask[j * p + i]` is 0 for samples of an obstacle no cluster touches (left out
/// of the inclusion loss). Unlabelled samples may be covered by any component. With `split`,
/// a large obstacle's samples are halved (`two_means`) and each half allowed only one
/// component of each touching slot: the first for the half nearer the slot's centroid.
pub fn allowed(
    slots: &[Vec<Slot>],
    drawn: &Drawn,
    mask: &mut [f32],
    p: usize,
    k: usize,
    split: bool,
) -> Vec<f32> {
    let mut allowed = vec![1f32; mask.len() * k];
    for (j, slots) in slots.iter().enumerate() {
        let (pts, labels) = (&drawn.points[j], &drawn.labels[j]);
        let mut obstacles: Vec<u8> = labels.iter().copied().filter(|&o| o != UNKNOWN_OBSTACLE).collect();
        obstacles.sort_unstable();
        obstacles.dedup();
        for o in obstacles {
            let own: Vec<usize> = (0..labels.len()).filter(|&i| labels[i] == o).collect();
            let touched: Vec<usize> = (0..slots.len())
                .filter(|&s| {
                    own.iter().any(|&i| slots[s].near([pts[i][0] as f64, pts[i][1] as f64], KEEP_MARGIN))
                })
                .collect();
            let halves =
                if split { two_means(&own.iter().map(|&i| pts[i]).collect::<Vec<_>>()) } else { None };
            for (n, &i) in own.iter().enumerate() {
                let row = &mut allowed[(j * p + i) * k..(j * p + i + 1) * k];
                if touched.is_empty() {
                    mask[j * p + i] = 0.0;
                    continue;
                }
                row.fill(0.0);
                for &s in &touched {
                    let base = s * PER_SLOT;
                    match &halves {
                        Some((half, centres)) => {
                            let c = slots[s].centroid;
                            let d = |h: usize| {
                                (centres[h][0] as f64 - c[0]).powi(2) + (centres[h][1] as f64 - c[1]).powi(2)
                            };
                            let near = usize::from(d(1) < d(0));
                            let comp = if half[n] as usize == near { 0 } else { 1 };
                            if base + comp < k {
                                row[base + comp] = 1.0;
                            }
                        }
                        None => row[base..(base + PER_SLOT).min(k)].fill(1.0),
                    }
                }
            }
        }
    }
    allowed
}

/// Two clusters of `points` by Lloyd's 2-means from the two ends of the principal axis, with
/// each point's cluster (0/1) and the two centres; None when the points spread less than
/// `SPLIT_MIN_SPREAD` along that axis or fewer than 4 are given.
pub fn two_means(points: &[[f32; 2]]) -> Option<(Vec<u8>, [[f32; 2]; 2])> {
    if points.len() < 4 {
        return None;
    }
    let n = points.len() as f64;
    let mean = points.iter().fold([0.0f64; 2], |a, p| [a[0] + p[0] as f64 / n, a[1] + p[1] as f64 / n]);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in points {
        let (dx, dy) = (p[0] as f64 - mean[0], p[1] as f64 - mean[1]);
        sxx += dx * dx / n;
        sxy += dx * dy / n;
        syy += dy * dy / n;
    }
    let half_tr = (sxx + syy) / 2.0;
    let top = half_tr + (half_tr * half_tr - (sxx * syy - sxy * sxy)).max(0.0).sqrt();
    if top.sqrt() < SPLIT_MIN_SPREAD {
        return None;
    }
    // Principal axis: eigenvector of the largest eigenvalue.
    let axis = if sxy.abs() > 1e-12 {
        [top - syy, sxy]
    } else if sxx >= syy {
        [1.0, 0.0]
    } else {
        [0.0, 1.0]
    };
    let len = (axis[0] * axis[0] + axis[1] * axis[1]).sqrt();
    let (ux, uy) = (axis[0] / len, axis[1] / len);
    let spread = top.sqrt();
    let mut centres = [
        [(mean[0] - ux * spread) as f32, (mean[1] - uy * spread) as f32],
        [(mean[0] + ux * spread) as f32, (mean[1] + uy * spread) as f32],
    ];
    let mut half = vec![0u8; points.len()];
    for _ in 0..10 {
        let d = |p: &[f32; 2], c: &[f32; 2]| (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2);
        let mut changed = false;
        for (h, p) in half.iter_mut().zip(points) {
            let new = u8::from(d(p, &centres[1]) < d(p, &centres[0]));
            changed |= new != *h;
            *h = new;
        }
        let mut sum = [[0.0f64; 2]; 2];
        let mut count = [0usize; 2];
        for (&h, p) in half.iter().zip(points) {
            sum[h as usize][0] += p[0] as f64;
            sum[h as usize][1] += p[1] as f64;
            count[h as usize] += 1;
        }
        if count.contains(&0) {
            return None;
        }
        for h in 0..2 {
            centres[h] = [(sum[h][0] / count[h] as f64) as f32, (sum[h][1] / count[h] as f64) as f32];
        }
        if !changed {
            break;
        }
    }
    Some((half, centres))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Samples on a 0.025 m lattice over the union of axis-aligned rectangles.
    fn lattice(rects: &[([f32; 2], [f32; 2])]) -> Vec<[f32; 2]> {
        let mut out = Vec::new();
        for i in -200..200 {
            for j in -200..200 {
                let p = [i as f32 * 0.025 + 0.0125, j as f32 * 0.025 + 0.0125];
                if rects.iter().any(|(lo, hi)| p[0] >= lo[0] && p[0] < hi[0] && p[1] >= lo[1] && p[1] < hi[1])
                {
                    out.push(p);
                }
            }
        }
        out
    }

    #[test]
    fn an_l_splits_into_its_wings_and_a_chair_stays_whole() {
        // An L: a 2.3 x 0.85 wing along x and a 0.85 x 1.8 wing along y, meeting at the origin.
        let l = lattice(&[([0.0, 0.0], [2.3, 0.85]), ([0.0, 0.85], [0.85, 1.8])]);
        let (half, centres) = two_means(&l).expect("an L-sofa is split");
        // Each wing's far end lies in a different half, and most of each wing in its own.
        let end_x = l.iter().position(|p| p[0] > 2.2 && p[1] < 0.1).unwrap();
        let end_y = l.iter().position(|p| p[1] > 1.7 && p[0] < 0.1).unwrap();
        assert_ne!(half[end_x], half[end_y]);
        let wing_x: Vec<_> = (0..l.len()).filter(|&i| l[i][0] > 0.85).collect();
        let same = wing_x.iter().filter(|&&i| half[i] == half[end_x]).count();
        assert!(same as f64 > 0.9 * wing_x.len() as f64, "{same} of {}", wing_x.len());
        assert!(centres[0] != centres[1]);
        let chair = lattice(&[([0.0, 0.0], [0.56, 0.62])]);
        assert!(two_means(&chair).is_none());
        assert!(two_means(&l[..3]).is_none());
    }

    fn slot_at(c: [f64; 2]) -> Slot {
        Slot {
            centroid: c,
            axis: [1.0, 0.0],
            moment: [0.01; 3],
            extent: [0.0; 4],
            cells: 1,
            in_view: 1.0,
            bounds: (c, c),
            neighbour: 5.0,
            members: vec![c],
            shape: [1.0; crate::slots::SHAPE_FEATURES],
            heights: [0.0; crate::slots::SHAPE_FEATURES],
        }
    }

    #[test]
    fn each_half_goes_to_one_component_of_each_touching_slot_and_misses_are_masked() {
        // A long bar from x = 0 to 3 (obstacle 0), touched by one cluster at its left end; a
        // second obstacle (1) that no cluster touches; an unlabelled sample.
        let mut pts: Vec<[f32; 2]> = (0..30).map(|i| [i as f32 * 0.1, 0.0]).collect();
        let mut labels = vec![0u8; 30];
        pts.push([-4.0, -4.0]);
        labels.push(1);
        pts.push([4.0, 4.0]);
        labels.push(UNKNOWN_OBSTACLE);
        let p = pts.len();
        let k = 4;
        let slots = vec![vec![slot_at([0.1, 0.0]), slot_at([-3.0, 3.0])]];
        let (points, labs) = (vec![pts.clone()], vec![labels.clone()]);
        let drawn = Drawn { points: &points, labels: &labs };
        let mut mask = vec![1f32; p];
        let a = allowed(&slots, &drawn, &mut mask, p, k, true);
        let row = |i: usize| a[i * k..(i + 1) * k].to_vec();
        // The half nearer the cluster gets component 0, the far half component 1, of slot 0.
        assert_eq!(row(0), vec![1.0, 0.0, 0.0, 0.0]);
        assert_eq!(row(29), vec![0.0, 1.0, 0.0, 0.0]);
        assert_eq!(mask[30], 0.0, "an obstacle no cluster touches is left out");
        assert_eq!(row(31), vec![1.0; 4], "an unlabelled sample may be covered by any");
        assert_eq!(mask[31], 1.0);
        // Without the split both components of the touching slot may cover every sample.
        let mut mask = vec![1f32; p];
        let a = allowed(&slots, &drawn, &mut mask, p, k, false);
        assert_eq!(a[29 * k..30 * k].to_vec(), vec![1.0, 1.0, 0.0, 0.0]);
    }
}
