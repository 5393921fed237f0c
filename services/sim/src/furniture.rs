//! Furniture models as unions of upright boxes, sizes drawn per trial.
//!
//! Every model's box footprints tile its footprint without overlap (legs excepted: they stand
//! under the seat), so the footprint area follows from the dimensions in closed form.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::geometry::{Box3, Rect2};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FurnitureKind {
    Chair,
    LSofa,
    /// The `furnished` scenario's wider catalogue (crate::furnishings).
    StraightSofa,
    Block,
    Table,
    /// Loaded from a scene file.
    Custom,
}

/// One obstacle: its boxes in the world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Obstacle {
    pub name: String,
    pub kind: FurnitureKind,
    pub boxes: Vec<Box3>,
}

impl Obstacle {
    pub fn footprint(&self) -> Vec<Rect2> {
        self.boxes.iter().map(Box3::footprint).collect()
    }

    /// Distance from a point to the obstacle's footprint (0 inside).
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        self.boxes.iter().map(|b| b.footprint().distance(p)).fold(f64::INFINITY, f64::min)
    }

    pub fn distance_to(&self, other: &Obstacle) -> f64 {
        let theirs = other.footprint();
        self.footprint()
            .iter()
            .flat_map(|a| theirs.iter().map(move |b| a.distance_to(b)))
            .fold(f64::INFINITY, f64::min)
    }

    /// Axis-aligned bounds of the footprint: (min, max).
    pub fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for p in self.footprint().iter().flat_map(|r| r.corners()) {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        (lo, hi)
    }

    pub fn placed(mut self, xy: [f64; 2], yaw: f64) -> Obstacle {
        for b in &mut self.boxes {
            *b = b.transformed(xy, yaw);
        }
        self
    }
}

/// A box from its extents along x, y and z in the model frame.
pub(crate) fn block(x: [f64; 2], y: [f64; 2], z: [f64; 2]) -> Box3 {
    Box3 {
        center: [(x[0] + x[1]) / 2.0, (y[0] + y[1]) / 2.0, (z[0] + z[1]) / 2.0],
        half: [(x[1] - x[0]) / 2.0, (y[1] - y[0]) / 2.0, (z[1] - z[0]) / 2.0],
        yaw: 0.0,
    }
}

/// Four square legs of side `leg` in the inside corners of the rectangle `x` by `y`.
pub(crate) fn legs(x: [f64; 2], y: [f64; 2], leg: f64, height: f64) -> [Box3; 4] {
    [(x[0], y[0]), (x[1] - leg, y[0]), (x[0], y[1] - leg), (x[1] - leg, y[1] - leg)]
        .map(|(lx, ly)| block([lx, lx + leg], [ly, ly + leg], [0.0, height]))
}

/// Chair dimensions (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChairSize {
    pub width: f64,
    pub depth: f64,
    pub seat_height: f64,
    pub back_height: f64,
    pub back_thickness: f64,
    pub leg: f64,
}

impl ChairSize {
    pub fn random(rng: &mut impl Rng) -> Self {
        Self {
            width: rng.random_range(0.42..0.56),
            depth: rng.random_range(0.42..0.56),
            seat_height: rng.random_range(0.42..0.50),
            back_height: rng.random_range(0.80..1.00),
            back_thickness: rng.random_range(0.04..0.07),
            leg: rng.random_range(0.03..0.05),
        }
    }

    /// The footprint: seat plus the back behind it.
    pub fn footprint_area(&self) -> f64 {
        self.width * (self.depth + self.back_thickness)
    }
}

/// Seat, back and four legs, centred on the footprint's bounding box.
pub fn chair(size: &ChairSize) -> Obstacle {
    let ChairSize { width: w, depth: d, seat_height: h, back_height, back_thickness: t, leg } = *size;
    let seat_t = 0.05;
    let (x0, x1) = (-w / 2.0, w / 2.0);
    let y0 = -(d + t) / 2.0;
    let (ys, ye) = (y0 + t, y0 + t + d);
    let mut boxes = vec![
        block([x0, x1], [ys, ye], [h - seat_t, h]),
        block([x0, x1], [y0, ys], [h - seat_t, back_height]),
    ];
    boxes.extend(legs([x0, x1], [ys, ye], leg, h - seat_t));
    Obstacle { name: "chair".into(), kind: FurnitureKind::Chair, boxes }
}

/// L-shaped sofa dimensions (m): two wings meeting at a corner, backs along the outer edges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SofaSize {
    /// Outer length of the long wing (along x).
    pub long: f64,
    /// Outer length of the short wing (along y).
    pub short: f64,
    pub seat_depth: f64,
    pub back_thickness: f64,
    pub arm_width: f64,
    pub seat_height: f64,
    pub back_height: f64,
    pub arm_height: f64,
}

impl SofaSize {
    pub fn random(rng: &mut impl Rng) -> Self {
        Self {
            long: rng.random_range(2.0..2.6),
            short: rng.random_range(1.5..2.1),
            seat_depth: rng.random_range(0.6..0.75),
            back_thickness: rng.random_range(0.15..0.22),
            arm_width: rng.random_range(0.15..0.22),
            seat_height: rng.random_range(0.38..0.46),
            back_height: rng.random_range(0.75..0.90),
            arm_height: rng.random_range(0.55..0.65),
        }
    }

    /// Wing width w = back + seat: the L covers w * (long + short - w).
    pub fn footprint_area(&self) -> f64 {
        let w = self.back_thickness + self.seat_depth;
        w * (self.long + self.short - w)
    }
}

/// Two backs along the outer edges, two seat blocks, an arm at the end of each wing.
pub fn l_sofa(size: &SofaSize) -> Obstacle {
    let SofaSize {
        long,
        short,
        seat_depth: d,
        back_thickness: tb,
        arm_width: ta,
        seat_height,
        back_height,
        arm_height,
    } = *size;
    let w = tb + d;
    let boxes = vec![
        block([0.0, long], [0.0, tb], [0.0, back_height]),
        block([0.0, tb], [tb, short], [0.0, back_height]),
        block([tb, long - ta], [tb, w], [0.0, seat_height]),
        block([long - ta, long], [tb, w], [0.0, arm_height]),
        block([tb, w], [w, short - ta], [0.0, seat_height]),
        block([tb, w], [short - ta, short], [0.0, arm_height]),
    ];
    let sofa = Obstacle { name: "l-sofa".into(), kind: FurnitureKind::LSofa, boxes };
    // Centre the bounding box on the model origin so poses place the middle of the sofa.
    sofa.placed([-long / 2.0, -short / 2.0], 0.0)
}

/// Area of the footprint union by a fine lattice (independent of the closed forms).
#[cfg(test)]
pub(crate) fn lattice_area(o: &Obstacle, h: f64) -> f64 {
    let (lo, hi) = o.bounds();
    let mut n = 0usize;
    let mut y = lo[1] + h / 2.0;
    while y < hi[1] {
        let mut x = lo[0] + h / 2.0;
        while x < hi[0] {
            n += usize::from(o.footprint().iter().any(|r| r.contains([x, y])));
            x += h;
        }
        y += h;
    }
    n as f64 * h * h
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn chair_footprint_matches_its_boxes() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for _ in 0..5 {
            let size = ChairSize::random(&mut rng);
            let c = chair(&size).placed([1.0, -2.0], rng.random_range(0.0..6.3));
            assert_eq!(c.boxes.len(), 6);
            let area = lattice_area(&c, 0.004);
            assert!(
                (area - size.footprint_area()).abs() < 0.01 * size.footprint_area(),
                "{area} vs {size:?}"
            );
        }
    }

    #[test]
    fn sofa_footprint_matches_its_boxes() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        for _ in 0..3 {
            let size = SofaSize::random(&mut rng);
            let s = l_sofa(&size).placed([-1.0, 0.5], rng.random_range(0.0..6.3));
            // The blocks tile the L without overlap, so the sum of their areas is the union.
            let sum: f64 = s.footprint().iter().map(Rect2::area).sum();
            assert!((sum - size.footprint_area()).abs() < 1e-9);
            let area = lattice_area(&s, 0.008);
            assert!(
                (area - size.footprint_area()).abs() < 0.01 * size.footprint_area(),
                "{area} vs {size:?}"
            );
        }
    }
}
