//! The paper's four scenarios as pure functions of (scenario, seed).

use core::fmt;
use core::str::FromStr;
use std::f64::consts::{FRAC_PI_2, TAU};

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::furnishings::{BlockSize, StraightSofaSize, TableSize, solid_block, straight_sofa, table};
use crate::furniture::{ChairSize, FurnitureKind, Obstacle, SofaSize, chair, l_sofa};

/// Robot-sized clearances that make a scene usable.
pub const MIN_GAP: f64 = 0.5;
const START_CLEARANCE: f64 = 0.6;
use shared_types::ARENA_HALF;
/// Random streams (see `rng_for`).
pub(crate) const STREAM_SCENE: u64 = 1;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scenario {
    Chair,
    Sofa,
    MultiSofa,
    Mixed,
    /// Two or three pieces from a wider catalogue (chairs, L-sofas, straight sofas, blocks up to
    /// 5 m long, tables). Not one of the paper's four: it measures how far a file carries
    /// beyond them (docs/RESULTS.md, session 26), and can be trained on.
    Furnished,
}

impl Scenario {
    /// The paper's four, which its tables and the perception figures are about.
    pub const PAPER: [Scenario; 4] = [Scenario::Chair, Scenario::Sofa, Scenario::MultiSofa, Scenario::Mixed];
    pub const ALL: [Scenario; 5] =
        [Scenario::Chair, Scenario::Sofa, Scenario::MultiSofa, Scenario::Mixed, Scenario::Furnished];

    pub fn as_str(self) -> &'static str {
        match self {
            Scenario::Chair => "chair",
            Scenario::Sofa => "sofa",
            Scenario::MultiSofa => "multi-sofa",
            Scenario::Mixed => "mixed",
            Scenario::Furnished => "furnished",
        }
    }

    /// The pieces of one layout attempt. Only `furnished` draws them, so the paper's four
    /// scenarios keep the random streams (and scenes) they always had.
    fn furniture(self, rng: &mut impl Rng) -> Vec<FurnitureKind> {
        use FurnitureKind::*;
        match self {
            Scenario::Chair => vec![Chair],
            Scenario::Sofa => vec![LSofa],
            Scenario::MultiSofa => vec![LSofa, LSofa],
            Scenario::Mixed => vec![LSofa, Chair],
            Scenario::Furnished => {
                // Blocks twice: they stand for ottomans, benches, cabinets and shelves.
                let catalogue = [Chair, LSofa, StraightSofa, Block, Block, Table];
                let n = rng.random_range(2..=3);
                (0..n).map(|_| catalogue[rng.random_range(0..catalogue.len())]).collect()
            }
        }
    }
}

impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Scenario {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Scenario::ALL.into_iter().find(|sc| sc.as_str() == s).ok_or_else(|| {
            format!("unknown scenario {s:?}: expected chair, sofa, multi-sofa, mixed or furnished")
        })
    }
}

/// A trial's world: obstacles, where the robot starts and where it must go.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Scenario name, or "custom" for a scene file.
    pub scenario: String,
    pub seed: u64,
    pub obstacles: Vec<Obstacle>,
    pub start: [f64; 2],
    pub goal: [f64; 2],
}

impl Scene {
    /// The scene of `scenario` for `seed`: the same pair always gives the same scene.
    pub fn generate(scenario: Scenario, seed: u64) -> Scene {
        let mut rng = crate::rng_for(seed, STREAM_SCENE, 0);
        loop {
            if let Some(scene) = try_layout(scenario, seed, &mut rng) {
                return scene;
            }
        }
    }

    /// Distance from `p` to the nearest footprint.
    pub fn clearance(&self, p: [f64; 2]) -> f64 {
        self.obstacles.iter().map(|o| o.distance(p)).fold(f64::INFINITY, f64::min)
    }
}

fn random_model(kind: FurnitureKind, rng: &mut impl Rng) -> Obstacle {
    match kind {
        FurnitureKind::Chair => chair(&ChairSize::random(rng)),
        FurnitureKind::StraightSofa => straight_sofa(&StraightSofaSize::random(rng)),
        FurnitureKind::Block => solid_block(&BlockSize::random(rng)),
        FurnitureKind::Table => table(&TableSize::random(rng)),
        FurnitureKind::LSofa | FurnitureKind::Custom => l_sofa(&SofaSize::random(rng)),
    }
}

fn inside_arena(o: &Obstacle, margin: f64) -> bool {
    let (lo, hi) = o.bounds();
    lo.iter().chain(&hi).all(|v| v.abs() <= ARENA_HALF - margin)
}

/// Smallest distance from the footprints to the segment a-b (sampled every 2 cm).
fn segment_clearance(obstacles: &[Obstacle], a: [f64; 2], b: [f64; 2]) -> f64 {
    let n = ((b[0] - a[0]).hypot(b[1] - a[1]) / 0.02).ceil() as usize;
    (0..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
            obstacles.iter().map(|o| o.distance(p)).fold(f64::INFINITY, f64::min)
        })
        .fold(f64::INFINITY, f64::min)
}

fn try_layout(scenario: Scenario, seed: u64, rng: &mut impl Rng) -> Option<Scene> {
    let kinds = scenario.furniture(rng);
    // Several pieces share a wider band, so gaps range from comfortable to barely passable.
    let (bx, by) = if kinds.len() > 1 { (2.4, 1.6) } else { (1.5, 0.8) };
    let mut obstacles: Vec<Obstacle> = Vec::new();
    for (i, &kind) in kinds.iter().enumerate() {
        let model = random_model(kind, rng);
        let placed = (0..200).find_map(|_| {
            let xy = [rng.random_range(-bx..bx), rng.random_range(-by..by)];
            let o = model.clone().placed(xy, rng.random_range(0.0..TAU));
            let fits = inside_arena(&o, 1.0) && obstacles.iter().all(|other| o.distance_to(other) >= MIN_GAP);
            fits.then_some(o)
        })?;
        obstacles.push(Obstacle { name: format!("{}-{}", placed.name, i + 1), ..placed });
    }
    let start = [rng.random_range(-3.0..3.0), -(ARENA_HALF - 0.7)];
    let goal = [rng.random_range(-3.0..3.0), ARENA_HALF - 0.7];
    let clear = |p: [f64; 2]| obstacles.iter().all(|o| o.distance(p) >= START_CLEARANCE);
    // The obstacles must stand in the way of the straight line, or there is nothing to avoid.
    if !clear(start) || !clear(goal) || segment_clearance(&obstacles, start, goal) > 0.5 {
        return None;
    }
    // Any of the four directions across the arena.
    let turn = rng.random_range(0..4) as f64 * FRAC_PI_2;
    let rot = |p: [f64; 2]| {
        let (s, c) = turn.sin_cos();
        [c * p[0] - s * p[1], s * p[0] + c * p[1]]
    };
    let obstacles = obstacles.into_iter().map(|o| o.placed([0.0, 0.0], turn)).collect();
    Some(Scene { scenario: scenario.as_str().into(), seed, obstacles, start: rot(start), goal: rot(goal) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn scenes_are_pure_functions_of_scenario_and_seed() {
        for sc in Scenario::ALL {
            assert_eq!(Scene::generate(sc, 11), Scene::generate(sc, 11));
            assert_ne!(Scene::generate(sc, 11), Scene::generate(sc, 12));
        }
    }

    #[test]
    fn scenes_respect_gaps_clearances_and_the_arena() {
        for sc in Scenario::ALL {
            for seed in 0..40 {
                let s = Scene::generate(sc, seed);
                let n = s.obstacles.len();
                assert!(
                    if sc == Scenario::Furnished {
                        (2..=3).contains(&n)
                    } else {
                        n == sc.furniture(&mut rand_chacha::ChaCha8Rng::seed_from_u64(0)).len()
                    },
                    "{sc} {seed}: {n}"
                );
                for (i, a) in s.obstacles.iter().enumerate() {
                    assert!(inside_arena(a, 1.0 - 1e-9), "{sc} {seed}");
                    for b in &s.obstacles[i + 1..] {
                        assert!(a.distance_to(b) >= MIN_GAP - 1e-9, "{sc} {seed}");
                    }
                }
                assert!(s.clearance(s.start) >= START_CLEARANCE - 1e-9);
                assert!(s.clearance(s.goal) >= START_CLEARANCE - 1e-9);
                let d = (s.goal[0] - s.start[0]).hypot(s.goal[1] - s.start[1]);
                assert!(d > 8.0, "start and goal on opposite sides: {d}");
                assert!(segment_clearance(&s.obstacles, s.start, s.goal) <= 0.5 + 1e-9);
            }
        }
    }

    #[test]
    fn multi_object_scenes_sometimes_leave_a_narrow_passage() {
        let narrow = (0..100)
            .filter(|&seed| {
                let s = Scene::generate(Scenario::MultiSofa, seed);
                s.obstacles[0].distance_to(&s.obstacles[1]) < 1.0
            })
            .count();
        assert!(narrow > 5 && narrow < 95, "{narrow} of 100 scenes have a gap under 1 m");
    }

    #[test]
    fn the_papers_scenes_are_the_ones_every_recorded_figure_was_measured_on() {
        // Seed 7's start and first box centre, as the build before the furnished scenario made
        // them: a new scenario must not shift the paper's random streams.
        let want = [
            (Scenario::Chair, [-4.3, -1.367293530057796], [0.32417597712097695, -0.06503730402355985]),
            (Scenario::Sofa, [-4.3, 1.0860905163279275], [0.33974785005047975, 0.0662953112250218]),
            (Scenario::MultiSofa, [1.3880774292894742, -4.3], [2.924248502154197, 0.44249311146442505]),
            (Scenario::Mixed, [-4.3, 0.03440163575863621], [0.4424931114644245, -2.924248502154197]),
        ];
        for (sc, start, centre) in want {
            let s = Scene::generate(sc, 7);
            let c = s.obstacles[0].boxes[0].center;
            assert!((s.start[0] - start[0]).abs() < 1e-12 && (s.start[1] - start[1]).abs() < 1e-12, "{sc}");
            assert!((c[0] - centre[0]).abs() < 1e-12 && (c[1] - centre[1]).abs() < 1e-12, "{sc}: {c:?}");
        }
    }

    #[test]
    fn furnished_rooms_draw_every_piece_of_the_catalogue() {
        use FurnitureKind::*;
        let kinds: Vec<FurnitureKind> = (0..40)
            .flat_map(|seed| Scene::generate(Scenario::Furnished, seed).obstacles)
            .map(|o| o.kind)
            .collect();
        for k in [Chair, LSofa, StraightSofa, Block, Table] {
            assert!(kinds.contains(&k), "no {k:?} in 40 furnished rooms");
        }
        let long = (0..40)
            .flat_map(|seed| Scene::generate(Scenario::Furnished, seed).obstacles)
            .filter(|o| o.kind == Block && o.boxes[0].half[0] > 1.5)
            .count();
        assert!(long > 0, "no block over 3 m long in 40 furnished rooms");
    }

    #[test]
    fn scenario_names_parse() {
        for sc in Scenario::ALL {
            assert_eq!(sc.as_str().parse::<Scenario>().unwrap(), sc);
        }
        assert!("kitchen".parse::<Scenario>().unwrap_err().contains("kitchen"));
    }
}
