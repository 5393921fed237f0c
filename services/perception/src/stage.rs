//! The perception stage's core: cloud in, occupancy map out. No bus in here; the
//! `gmipc-perception` binary and the in-process trial runner both call [`Perception::step`].

use gpu_kernels::Compute;
use gpu_kernels::raster::{self, occupancy_from_counts, rasterize_cpu};
use rand::SeedableRng;
use shared_types::config::{Config, MapSource, PerceptionConfig};
use shared_types::heights::{FLOOR_ONLY, height_code};
use shared_types::{CloudHeader, GridSpec, OccupancyHeader, Point, Stamp, Validate};

use crate::boxfit::{DetectedBox, drop_unsupported, fit_box};
use crate::cluster::Clusterer;
use crate::errors::{Outcome, apply};

/// What one frame did, for logs, tests and evaluation.
#[derive(Debug, Clone, Default)]
pub struct FrameReport {
    pub input_points: usize,
    pub non_finite: usize,
    /// Points beyond the configured maximum, ignored.
    pub truncated: usize,
    pub floor: usize,
    pub voxels: usize,
    /// Boxes fitted to clusters, before the error model.
    pub fitted: Vec<DetectedBox>,
    /// The error model's decision for each fitted box.
    pub outcomes: Vec<Outcome>,
    /// Boxes after the error model and the support check: what y-hat is cut from.
    pub boxes: Vec<DetectedBox>,
    /// Boxes the support check dropped (`perception.min_box_returns`).
    pub unsupported: usize,
    pub yhat_points: usize,
    pub occupied_cells: usize,
    /// Why something was dropped or fell back, one line each.
    pub notes: Vec<String>,
    /// Where the frame's time went (ns): floor split, voxel downsampling, clustering, boxes and
    /// the error model, y-hat, rasterization, heights (CPU), map memory.
    pub phase_ns: [u64; 8],
}

/// Names of `FrameReport::phase_ns`, in order.
pub const PHASES: [&str; 8] = ["split", "voxels", "cluster", "boxes", "yhat", "raster", "heights", "memory"];

pub struct Perception {
    cfg: PerceptionConfig,
    grid: GridSpec,
    max_points: usize,
    compute: Compute,
    clusterer: Clusterer,
    obstacle_pts: Vec<[f32; 3]>,
    floor_pts: Vec<[f32; 3]>,
    members: Vec<[f32; 3]>,
    scratch: Vec<[f32; 2]>,
    yhat: Vec<[f32; 2]>,
    /// Height of each y-hat point, and this frame's tallest return per cell.
    yhat_z: Vec<f32>,
    tallest: Vec<f32>,
    touched: Vec<usize>,
    counts: Vec<u32>,
    /// Surfaces and evidence maps: the cells seen free this frame (`mark_bare`).
    seen_free: Vec<u8>,
    memory: MapMemory,
}

/// Per cell, the steps of its last two sightings in the current trial: O(cells) per frame
/// whatever the windows.
#[derive(Default)]
struct MapMemory {
    trial: Option<u64>,
    last_seq: u64,
    last: Vec<u64>,
    prev: Vec<u64>,
    /// The tallest height code each cell showed in this trial (0: none since it was cleared).
    code: Vec<u8>,
    any: u64,
    confirmed: u64,
    /// Evidence maps: each cell's log-odds of being occupied (0 unknown).
    odds: Vec<f32>,
}

const NEVER: u64 = u64::MAX;

/// Log-odds of a hit (p 0.7) and a miss (p 0.4), and their bounds: one hit is undone by three
/// frames of bare floor, a face seen four frames or more by nine (the bound keeps a long-seen
/// surface forgettable).
const HIT: f32 = 0.85;
const MISS: f32 = -0.4;
const ODDS_MIN: f32 = -2.0;
const ODDS_MAX: f32 = 3.5;

impl MapMemory {
    /// A cell seen in the last `any` frames stays, and one seen twice in the last `confirmed`.
    fn new(any: u32, confirmed: u32, cells: usize) -> Self {
        Self {
            trial: None,
            last_seq: 0,
            last: vec![NEVER; cells],
            prev: vec![NEVER; cells],
            code: vec![0; cells],
            any: any as u64,
            confirmed: confirmed as u64,
            odds: vec![0.0; cells],
        }
    }

    fn start(&mut self, trial: u64, seq: u64) {
        if self.trial != Some(trial) || seq < self.last_seq {
            self.last.fill(NEVER);
            self.prev.fill(NEVER);
            self.code.fill(0);
            self.odds.fill(0.0);
        }
        self.trial = Some(trial);
        self.last_seq = seq;
    }

    /// The evidence map's memory (MapSource::Evidence): a cell of `cells` holding a return above
    /// the floor is a hit, one marked in `bare` (floor seen, nothing above it) a miss. A cell
    /// not in this frame's map is shown while its odds are positive and its last hit is within
    /// `any` frames, or its last two within `confirmed`. Floor-only cells of this frame's map
    /// are shown this frame only.
    fn merge_evidence(&mut self, trial: u64, seq: u64, cells: &mut [u8], bare: &[u8]) {
        if self.last.len() != cells.len() || bare.len() != cells.len() {
            return;
        }
        self.start(trial, seq);
        let within = |stamp: u64, window: u64| stamp != NEVER && seq - stamp < window;
        for (i, c) in cells.iter_mut().enumerate() {
            let hit = *c > FLOOR_ONLY;
            if hit {
                self.odds[i] = (self.odds[i] + HIT).min(ODDS_MAX);
                if self.last[i] != seq {
                    self.prev[i] = self.last[i];
                    self.last[i] = seq;
                }
                self.code[i] = self.code[i].max(*c);
            } else if bare[i] != 0 {
                self.odds[i] = (self.odds[i] + MISS).max(ODDS_MIN);
                if self.odds[i] <= 0.0 {
                    (self.last[i], self.prev[i], self.code[i]) = (NEVER, NEVER, 0);
                }
            }
            let remembered = self.odds[i] > 0.0
                && (within(self.last[i], self.any) || within(self.prev[i], self.confirmed));
            if remembered {
                *c = (*c).max(self.code[i]);
            }
        }
    }

    /// Adds to `cells` (this frame's map, of step `seq` of `trial`) the remembered cells of the
    /// same trial, and remembers this frame's own map. Another trial, or a step that goes back
    /// (a restart), forgets everything.
    /// Cells marked in `seen_free` (floor seen, nothing on it) are forgotten first.
    fn merge(&mut self, trial: u64, seq: u64, cells: &mut [u8], seen_free: Option<&[u8]>) {
        if self.last.len() != cells.len() {
            return;
        }
        self.start(trial, seq);
        if let Some(free) = seen_free.filter(|f| f.len() == cells.len()) {
            for (((f, last), prev), code) in
                free.iter().zip(&mut self.last).zip(&mut self.prev).zip(&mut self.code)
            {
                if *f != 0 {
                    (*last, *prev, *code) = (NEVER, NEVER, 0);
                }
            }
        }
        let within = |stamp: u64, window: u64| stamp != NEVER && seq - stamp < window;
        for (((c, last), prev), code) in
            cells.iter_mut().zip(&mut self.last).zip(&mut self.prev).zip(&mut self.code)
        {
            if *c != 0 {
                if *last != seq {
                    *prev = *last;
                    *last = seq;
                }
                *code = (*code).max(*c);
                *c = *code;
            } else if within(*last, self.any) || within(*prev, self.confirmed) {
                *c = (*code).max(1);
            }
        }
    }
}

impl Perception {
    pub fn new(config: &Config, compute: Compute) -> Self {
        let grid = config.grid.spec();
        Self {
            cfg: config.perception.clone(),
            grid,
            max_points: config.camera.pixels(),
            compute,
            clusterer: Clusterer::default(),
            obstacle_pts: Vec::new(),
            floor_pts: Vec::new(),
            members: Vec::new(),
            scratch: Vec::new(),
            yhat: Vec::new(),
            yhat_z: Vec::new(),
            tallest: vec![f32::NEG_INFINITY; grid.len()],
            touched: Vec::new(),
            counts: vec![0; grid.len()],
            seen_free: Vec::new(),
            memory: MapMemory::new(
                config.perception.memory_frames,
                config.perception.confirmed_frames,
                grid.len(),
            ),
        }
    }

    pub fn grid(&self) -> GridSpec {
        self.grid
    }

    /// One message step: the occupancy header (trace and robot carried over from the cloud) and
    /// the map, from one cloud.
    pub fn process(
        &mut self,
        cloud: &CloudHeader,
        points: &[Point],
        header: &mut OccupancyHeader,
        cells: &mut [u8],
    ) -> FrameReport {
        let mut trace = cloud.trace;
        trace.stamp(Stamp::PerceptionReceive);
        let report = self.step(cloud, points, cells);
        *header = OccupancyHeader {
            trace,
            robot: cloud.robot,
            grid: self.grid,
            boxes: report.boxes.len() as u32,
            _reserved: 0,
        };
        report
    }

    /// Turns one cloud into the occupancy map `cells` (one byte per cell of `grid()`). Bad input
    /// (bad header, non-finite points, too many points) never fails: it is dropped, noted in the
    /// report, and the map is whatever the rest supports (possibly empty).
    pub fn step(&mut self, header: &CloudHeader, points: &[Point], cells: &mut [u8]) -> FrameReport {
        let mut r = FrameReport { input_points: points.len(), ..Default::default() };
        cells.fill(0);
        self.yhat.clear();
        self.yhat_z.clear();
        if cells.len() != self.grid.len() {
            r.notes.push(format!("map has {} cells, the grid {}: left empty", cells.len(), self.grid.len()));
            return r;
        }
        if let Err(e) = header.validate() {
            r.notes.push(format!("cloud header rejected ({e}): empty map"));
            return r;
        }
        let points = if points.len() > self.max_points {
            r.truncated = points.len() - self.max_points;
            r.notes.push(format!("{} points beyond the camera's {} ignored", r.truncated, self.max_points));
            &points[..self.max_points]
        } else {
            points
        };
        let mut clock = PhaseClock::start();
        let frame = header.camera.world_frame();
        self.obstacle_pts.clear();
        self.floor_pts.clear();
        for p in points {
            if !p.is_finite() {
                r.non_finite += 1;
                continue;
            }
            let w = frame.to_world(p);
            if w[2] < self.cfg.floor_height as f32 {
                self.floor_pts.push(w);
            } else {
                self.obstacle_pts.push(w);
            }
        }
        if r.non_finite > 0 {
            r.notes.push(format!("{} non-finite points dropped", r.non_finite));
        }
        r.floor = self.floor_pts.len();
        clock.lap(&mut r.phase_ns[0]);

        let voxels = self.clusterer.downsample(&self.obstacle_pts, self.cfg.voxel as f32).len();
        r.voxels = voxels;
        clock.lap(&mut r.phase_ns[1]);
        let clusters =
            self.clusterer.clusters(self.cfg.cluster_radius as f32, self.cfg.min_cluster_voxels as usize);
        clock.lap(&mut r.phase_ns[2]);
        for c in &clusters {
            self.members.clear();
            self.members.extend(c.iter().map(|&i| self.clusterer.voxels()[i]));
            r.fitted.push(fit_box(&self.members, c.len() as u32, &mut self.scratch));
        }

        let camera = [header.camera.position[0], header.camera.position[1]];
        if self.cfg.errors {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.cfg.seed ^ 0x5EED_0F_E77E);
            rng.set_stream(header.trace.trial);
            rng.set_word_pos((header.trace.seq as u128) << 16);
            apply(&self.cfg, &r.fitted, camera, &self.floor_pts, &mut rng, &mut r.boxes, &mut r.outcomes);
        } else {
            r.boxes = r.fitted.clone();
        }

        r.unsupported = drop_unsupported(&mut r.boxes, &self.obstacle_pts, self.cfg.min_box_returns as usize);
        clock.lap(&mut r.phase_ns[3]);
        let surfaces = self.cfg.map == MapSource::Surfaces;
        let floor_in_map: &[[f32; 3]] = if surfaces { &[] } else { &self.floor_pts };
        let tests: Vec<_> = r.boxes.iter().map(DetectedBox::tester).collect();
        for p in self.obstacle_pts.iter().chain(floor_in_map) {
            if tests.iter().any(|b| b.contains(*p)) {
                self.yhat.push([p[0], p[1]]);
                self.yhat_z.push(p[2]);
            }
        }
        r.yhat_points = self.yhat.len();
        clock.lap(&mut r.phase_ns[4]);
        if let Err(e) = self.compute.rasterize(&self.grid, &self.yhat, &mut self.counts) {
            r.notes.push(format!(
                "rasterize on {} failed ({e}): CPU reference used",
                self.compute.report().name
            ));
            rasterize_cpu(&self.grid, &self.yhat, &mut self.counts);
        }
        occupancy_from_counts(&self.counts, 1, cells);
        clock.lap(&mut r.phase_ns[5]);
        self.mark_heights(cells);
        clock.lap(&mut r.phase_ns[6]);
        if self.cfg.map == MapSource::Evidence {
            self.mark_bare(true);
            self.memory.merge_evidence(header.trace.trial, header.trace.seq, cells, &self.seen_free);
        } else {
            let seen_free = if surfaces {
                self.mark_bare(false);
                for (f, &c) in self.seen_free.iter_mut().zip(cells.iter()) {
                    *f &= u8::from(c == 0);
                }
                Some(&self.seen_free[..])
            } else {
                None
            };
            self.memory.merge(header.trace.trial, header.trace.seq, cells, seen_free);
        }
        r.occupied_cells = cells.iter().filter(|&&c| c != 0).count();
        clock.lap(&mut r.phase_ns[7]);
        r
    }
}

impl Perception {
    /// `seen_free`: the cells with a floor return this frame and, when `alone`, no return above
    /// the floor (a box or not).
    fn mark_bare(&mut self, alone: bool) {
        let (grid, free) = (&self.grid, &mut self.seen_free);
        free.clear();
        free.resize(grid.len(), 0);
        let inv = raster::inv_cell(grid);
        let cell = |p: &[f32; 3]| raster::cell_of(grid, inv, [p[0], p[1]]);
        for c in self.floor_pts.iter().filter_map(cell) {
            free[c] = 1;
        }
        if alone {
            for c in self.obstacle_pts.iter().filter_map(cell) {
                free[c] = 0;
            }
        }
    }

    /// Writes into each occupied cell of `cells` the height code of its tallest y-hat return
    /// (shared_types::heights). CPU work over the y-hat points only: `tallest` stays all
    /// -inf between frames, and only the cells written are reset.
    fn mark_heights(&mut self, cells: &mut [u8]) {
        if self.tallest.len() != cells.len() {
            self.tallest = vec![f32::NEG_INFINITY; cells.len()];
        }
        self.touched.clear();
        for (p, &z) in self.yhat.iter().zip(&self.yhat_z) {
            if let Some(c) = self.grid.cell_of(p[0], p[1]).filter(|&c| c < cells.len()) {
                if self.tallest[c] == f32::NEG_INFINITY {
                    self.touched.push(c);
                }
                self.tallest[c] = self.tallest[c].max(z);
            }
        }
        for &c in &self.touched {
            if cells[c] != 0 {
                cells[c] = height_code(self.tallest[c]);
            }
            self.tallest[c] = f32::NEG_INFINITY;
        }
    }
}

impl shared_types::stage::PerceptionRole for Perception {
    fn grid(&self) -> GridSpec {
        self.grid
    }

    fn perceive(
        &mut self,
        cloud: &CloudHeader,
        points: &[Point],
        header: &mut OccupancyHeader,
        cells: &mut [u8],
    ) -> Vec<String> {
        self.process(cloud, points, header, cells).notes
    }
}

struct PhaseClock(std::time::Instant);

impl PhaseClock {
    fn start() -> Self {
        Self(std::time::Instant::now())
    }

    /// Adds the time since the last lap to `into`.
    fn lap(&mut self, into: &mut u64) {
        let now = std::time::Instant::now();
        *into += (now - self.0).as_nanos() as u64;
        self.0 = now;
    }
}

#[cfg(test)]
mod tests {
    use super::MapMemory;

    /// This frame's map after `merge`.
    fn merged<const N: usize>(m: &mut MapMemory, trial: u64, seq: u64, mut cells: [u8; N]) -> [u8; N] {
        m.merge(trial, seq, &mut cells, None);
        cells
    }

    #[test]
    fn a_missed_frame_keeps_the_cells_of_the_window_of_its_trial_only() {
        let mut m = MapMemory::new(3, 0, 4);
        assert_eq!(merged(&mut m, 7, 10, [1, 0, 0, 0]), [1, 0, 0, 0]);
        assert_eq!(merged(&mut m, 7, 11, [0, 1, 0, 0]), [1, 1, 0, 0]);
        // A frame with nothing detected still shows both of the last two frames.
        assert_eq!(merged(&mut m, 7, 12, [0; 4]), [1, 1, 0, 0]);
        // Step 10 is now three frames old: outside the window of 3 frames.
        assert_eq!(merged(&mut m, 7, 13, [0, 0, 0, 1]), [0, 1, 0, 1]);
        // Another trial (or a restart of this one) sees nothing of the old maps.
        assert_eq!(merged(&mut m, 8, 14, [0; 4]), [0; 4]);
        assert_eq!(merged(&mut m, 8, 3, [0; 4]), [0; 4]);
    }

    #[test]
    fn one_frame_of_memory_is_the_per_frame_map() {
        let mut m = MapMemory::new(1, 0, 2);
        merged(&mut m, 0, 0, [1, 0]);
        assert_eq!(merged(&mut m, 0, 1, [0, 0]), [0, 0]);
    }

    #[test]
    fn a_cell_seen_twice_stays_for_the_long_window_one_seen_once_for_the_short() {
        // Any cell stays 2 frames, one of two frames 4.
        let mut m = MapMemory::new(2, 4, 3);
        // Cell 0: an obstacle seen twice; cell 2: a false box of one frame.
        assert_eq!(merged(&mut m, 1, 0, [1, 0, 1]), [1, 0, 1]);
        assert_eq!(merged(&mut m, 1, 1, [1, 0, 0]), [1, 0, 1]);
        // Cell 2 is now 2 frames old and leaves; cell 0 stays, confirmed.
        assert_eq!(merged(&mut m, 1, 2, [0, 1, 0]), [1, 1, 0]);
        assert_eq!(merged(&mut m, 1, 3, [0; 3]), [1, 1, 0]);
        // Step 0 has left the window of 4: cell 0 has one frame (step 1) left and goes; cell 1
        // (step 2) is 2 frames old.
        assert_eq!(merged(&mut m, 1, 4, [0; 3]), [0; 3]);
        // Another trial sees nothing of this one.
        assert_eq!(merged(&mut m, 2, 5, [0; 3]), [0; 3]);
    }

    /// This frame's evidence map after `merge_evidence`, `bare` marking the cells whose floor
    /// was seen with nothing above it.
    fn evidence<const N: usize>(m: &mut MapMemory, seq: u64, mut cells: [u8; N], bare: [u8; N]) -> [u8; N] {
        m.merge_evidence(1, seq, &mut cells, &bare);
        cells
    }

    #[test]
    fn an_evidence_map_remembers_surfaces_and_never_the_floor_inside_a_box() {
        // Any cell 2 frames, one seen twice 6.
        let mut m = MapMemory::new(2, 6, 3);
        // Cell 0 a surface (40 cm), cell 1 floor inside a box (code 3), cell 2 nothing.
        assert_eq!(evidence(&mut m, 0, [41, 3, 0], [0; 3]), [41, 3, 0]);
        // The floor cell is this frame's only; the surface stays through a missed frame.
        assert_eq!(evidence(&mut m, 1, [0; 3], [0; 3]), [41, 0, 0]);
        assert_eq!(evidence(&mut m, 2, [0; 3], [0; 3]), [0; 3]);
        // Seen twice, it stays for the long window, out of view.
        evidence(&mut m, 3, [41, 3, 0], [0; 3]);
        evidence(&mut m, 4, [41, 0, 0], [0; 3]);
        assert_eq!(evidence(&mut m, 8, [0; 3], [0; 3]), [41, 0, 0]);
        // The first of the two (step 3) is now 6 frames old.
        assert_eq!(evidence(&mut m, 9, [0; 3], [0; 3]), [0; 3]);
        // Another trial starts from nothing.
        let mut cells = [0u8; 3];
        m.merge_evidence(2, 11, &mut cells, &[0; 3]);
        assert_eq!(cells, [0; 3]);
    }

    #[test]
    fn a_surface_whose_floor_is_seen_bare_is_forgotten_sooner_the_fewer_times_it_was_hit() {
        let mut m = MapMemory::new(100, 100, 2);
        // Cell 0 hit once, cell 1 three times.
        evidence(&mut m, 0, [41, 41], [0; 2]);
        evidence(&mut m, 1, [0, 41], [0; 2]);
        evidence(&mut m, 2, [0, 41], [0; 2]);
        let mut gone = [None; 2];
        for seq in 3..20 {
            let map = evidence(&mut m, seq, [0; 2], [1; 2]);
            for (g, &c) in gone.iter_mut().zip(&map) {
                if c == 0 && g.is_none() {
                    *g = Some(seq - 2);
                }
            }
        }
        // Bare frames until forgotten: 0.85 - 3 x 0.4 < 0 and 2.55 - 7 x 0.4 < 0.
        assert_eq!(gone, [Some(3), Some(7)]);
        // Forgotten means forgotten: a later hit starts from no odds and the height of now.
        assert_eq!(evidence(&mut m, 20, [20, 0], [0; 2]), [20, 0]);
    }

    #[test]
    fn a_remembered_cell_keeps_the_tallest_height_of_its_trial() {
        let mut m = MapMemory::new(3, 0, 3);
        assert_eq!(merged(&mut m, 1, 0, [40, 0, 90]), [40, 0, 90]);
        // Seen lower (its top out of view): the taller sighting stands; out of view: kept.
        assert_eq!(merged(&mut m, 1, 1, [20, 5, 0]), [40, 5, 90]);
        assert_eq!(merged(&mut m, 1, 2, [0; 3]), [40, 5, 90]);
        // A cell seen again after it left the window starts from its trial's tallest too.
        assert_eq!(merged(&mut m, 1, 5, [0; 3]), [0; 3]);
        assert_eq!(merged(&mut m, 1, 6, [30, 0, 0]), [40, 0, 0]);
        // Another trial forgets the heights.
        assert_eq!(merged(&mut m, 2, 7, [30, 0, 0]), [30, 0, 0]);
    }
}
