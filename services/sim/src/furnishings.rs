//! The wider catalogue of the `furnished` scenario: straight sofas, blocks (shelves, benches,
//! cabinets, ottomans) and four-legged tables, sizes drawn per trial.
//!
//! They exist so a file can be measured on, or trained on, furniture that is neither a chair
//! nor an L: long faces, tops the camera sees only from afar, legs with nothing between them.
//! Shapes kept out of every scenario (U sectionals, desks with a return, T and round tables)
//! stay unseen, so the scene files in launch/scenes test what no network trained on.

use rand::Rng;

use crate::furniture::{FurnitureKind, Obstacle, block, legs};

/// A three-seat sofa: a back along one long edge, a seat block between two arms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StraightSofaSize {
    pub length: f64,
    pub seat_depth: f64,
    pub back_thickness: f64,
    pub arm_width: f64,
    pub seat_height: f64,
    pub back_height: f64,
    pub arm_height: f64,
}

impl StraightSofaSize {
    pub fn random(rng: &mut impl Rng) -> Self {
        Self {
            length: rng.random_range(1.4..2.6),
            seat_depth: rng.random_range(0.55..0.75),
            back_thickness: rng.random_range(0.15..0.22),
            arm_width: rng.random_range(0.15..0.22),
            seat_height: rng.random_range(0.38..0.46),
            back_height: rng.random_range(0.75..0.90),
            arm_height: rng.random_range(0.55..0.65),
        }
    }

    pub fn footprint_area(&self) -> f64 {
        self.length * (self.back_thickness + self.seat_depth)
    }
}

pub fn straight_sofa(size: &StraightSofaSize) -> Obstacle {
    let StraightSofaSize { length: l, seat_depth: d, back_thickness: tb, arm_width: ta, .. } = *size;
    let w = tb + d;
    let boxes = vec![
        block([0.0, l], [0.0, tb], [0.0, size.back_height]),
        block([ta, l - ta], [tb, w], [0.0, size.seat_height]),
        block([0.0, ta], [tb, w], [0.0, size.arm_height]),
        block([l - ta, l], [tb, w], [0.0, size.arm_height]),
    ];
    Obstacle { name: "sofa".into(), kind: FurnitureKind::StraightSofa, boxes }
        .placed([-l / 2.0, -w / 2.0], 0.0)
}

/// One solid box standing on the floor: an ottoman when short, a bench when low, a shelf or a
/// cabinet when tall, up to 5 m long.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockSize {
    pub length: f64,
    pub depth: f64,
    pub height: f64,
}

impl BlockSize {
    pub fn random(rng: &mut impl Rng) -> Self {
        Self {
            length: rng.random_range(0.4..5.0),
            depth: rng.random_range(0.3..0.6),
            height: rng.random_range(0.4..2.0),
        }
    }

    pub fn footprint_area(&self) -> f64 {
        self.length * self.depth
    }
}

pub fn solid_block(size: &BlockSize) -> Obstacle {
    let BlockSize { length: l, depth: d, height: h } = *size;
    let boxes = vec![block([-l / 2.0, l / 2.0], [-d / 2.0, d / 2.0], [0.0, h])];
    Obstacle { name: "block".into(), kind: FurnitureKind::Block, boxes }
}

/// A table: a top above the camera's height on four legs at its corners.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableSize {
    pub length: f64,
    pub width: f64,
    pub height: f64,
    pub top_thickness: f64,
    pub leg: f64,
}

impl TableSize {
    pub fn random(rng: &mut impl Rng) -> Self {
        Self {
            length: rng.random_range(0.8..2.2),
            width: rng.random_range(0.6..1.1),
            height: rng.random_range(0.70..0.78),
            top_thickness: rng.random_range(0.03..0.05),
            leg: rng.random_range(0.04..0.07),
        }
    }

    /// The top: the legs stand under it.
    pub fn footprint_area(&self) -> f64 {
        self.length * self.width
    }
}

pub fn table(size: &TableSize) -> Obstacle {
    let TableSize { length: l, width: w, height: h, top_thickness: t, leg } = *size;
    let (x0, x1, y0, y1) = (-l / 2.0, l / 2.0, -w / 2.0, w / 2.0);
    let inset = 0.03;
    let mut boxes = vec![block([x0, x1], [y0, y1], [h - t, h])];
    boxes.extend(legs([x0 + inset, x1 - inset], [y0 + inset, y1 - inset], leg, h - t));
    Obstacle { name: "table".into(), kind: FurnitureKind::Table, boxes }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::furniture::lattice_area;
    use rand::SeedableRng;

    #[test]
    fn each_piece_covers_the_area_its_dimensions_give() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        for _ in 0..4 {
            let yaw = rng.random_range(0.0..6.3);
            let s = StraightSofaSize::random(&mut rng);
            let b = BlockSize::random(&mut rng);
            let t = TableSize::random(&mut rng);
            for (o, want) in [
                (straight_sofa(&s), s.footprint_area()),
                (solid_block(&b), b.footprint_area()),
                (table(&t), t.footprint_area()),
            ] {
                let o = o.placed([0.7, -1.3], yaw);
                let area = lattice_area(&o, 0.005);
                assert!((area - want).abs() < 0.015 * want, "{}: {area} vs {want}", o.name);
            }
        }
    }

    #[test]
    fn a_tables_legs_stand_under_its_top_and_below_it() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let size = TableSize::random(&mut rng);
        let t = table(&size);
        let top = t.boxes[0].footprint();
        for leg in &t.boxes[1..] {
            assert!(leg.footprint().corners().iter().all(|&c| top.contains(c)));
            assert!(leg.center[2] + leg.half[2] <= t.boxes[0].center[2] - t.boxes[0].half[2] + 1e-9);
        }
    }
}
