//! Mixture providers. `em`: EM over the occupied cells of the map (what perception saw),
//! each component scaled to cover its cells. `oracle`: the same over the visible true
//! footprint V_t; it uses ground truth, so it is an upper bound, never a method.

use core::fmt;
use core::str::FromStr;

use shared_types::config::Config;
use shared_types::limits::K_MAX;
use shared_types::{Component, Mixture, OccupancyHeader, Point2, Stamp, TruthHeader, chi2_2};

use crate::em::{Gaussian, cover, fit};
use crate::model::{GmIpc, state_features};

/// A loaded network, run on the CPU (burn-flex) one map at a time.
struct Learned {
    model: GmIpc,
    device: burn::prelude::Device,
    grid: usize,
    cov_scale: f64,
    /// Components below this weight are not served (ModelInfo::serve_threshold).
    least: f64,
    /// The model reads the cells' height codes (slot_heights or slot_above_floor).
    reads_heights: bool,
    /// The floor seen free in this trial, for a model that reads it (slot_seen).
    seen: Option<crate::seen::SeenFree>,
}

/// Maps with at least this many occupied cells, all of them code 1, before a model that reads
/// heights says its input has none (one such map can be a frame of floor only).
const FLAT_MAPS_TO_WARN: usize = 3;
const FLAT_MIN_CELLS: usize = 20;

impl Learned {
    fn load(path: &std::path::Path, config: &Config) -> Result<Self, String> {
        let device = burn::prelude::Device::flex();
        let (model, info) = crate::persist::load(path, &device)?;
        let maps = shared_types::config::MapSettings::of(&config.perception);
        if info.maps != maps {
            return Err(format!(
                "{} was trained on maps with {}, but the config has {}: set those in [perception]",
                path.display(),
                info.maps.describe(),
                maps.describe()
            ));
        }
        let min_weight = config.ipc.min_weight;
        let grid = info.architecture.grid;
        let a = &info.architecture;
        Ok(Self {
            device,
            grid,
            cov_scale: info.cov_scale,
            least: info.serve_threshold(min_weight),
            reads_heights: a.slot_heights || a.slot_above_floor,
            seen: model
                .reads_seen()
                .then(|| crate::seen::SeenFree::new(grid, crate::seen::FloorView::of(&config.camera))),
            model,
        })
    }

    fn infer(&mut self, header: &OccupancyHeader, cells: &[u8]) -> Vec<Gaussian> {
        if cells.len() != self.grid * self.grid {
            return Vec::new();
        }
        // Every map adds to the floor seen, also one with nothing perceived.
        let seen: &[u8] = match &mut self.seen {
            Some(s) => {
                s.observe(header.trace.trial, header.trace.seq, cells, &crate::slots::Pose::of(&header.robot))
            }
            None => &[],
        };
        // Nothing perceived: no obstacle to bound (the network was trained on steps with one).
        if !shared_types::heights::any_occupied(cells) {
            return Vec::new();
        }
        let s = state_features(&crate::dataset::state_vector(&header.robot));
        let m = self.model.infer(cells, seen, self.grid, &s, &self.device);
        let values = |t: burn::prelude::Tensor<3>| t.into_data().try_into_vec_as::<f64>().ok();
        let (Some(means), Some(covs), Ok(weights)) =
            (values(m.means), values(m.covs), m.weights.into_data().try_into_vec_as::<f64>())
        else {
            return Vec::new();
        };
        if means.len() != 2 * weights.len() || covs.len() != 3 * weights.len() {
            return Vec::new();
        }
        weights
            .iter()
            .zip(means.chunks_exact(2).zip(covs.chunks_exact(3)))
            .map(|(&weight, (mean, cov))| Gaussian {
                mean: [mean[0], mean[1]],
                cov: [cov[0], cov[1], cov[2]].map(|v| v * self.cov_scale),
                weight,
                support: 0,
            })
            .filter(|g| g.mean.iter().chain(&g.cov).all(|v| v.is_finite()) && g.weight.is_finite())
            .collect()
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ProviderKind {
    Em,
    /// Uses ground truth: an upper bound.
    Oracle,
    /// A trained GM-IPC network (weights file; its sidecar beside it).
    Model(std::path::PathBuf),
}

impl ProviderKind {
    pub fn needs_truth(&self) -> bool {
        matches!(self, ProviderKind::Oracle)
    }

    pub fn label(&self) -> &'static str {
        match self {
            ProviderKind::Em => "em",
            ProviderKind::Oracle => "oracle (ground truth: upper bound)",
            ProviderKind::Model(_) => "learned GM-IPC",
        }
    }
}

impl fmt::Display for ProviderKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ProviderKind::Em => f.write_str("em"),
            ProviderKind::Oracle => f.write_str("oracle"),
            ProviderKind::Model(p) => write!(f, "{}", p.display()),
        }
    }
}

impl FromStr for ProviderKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "em" => Ok(ProviderKind::Em),
            "oracle" => Ok(ProviderKind::Oracle),
            path if path.ends_with(".safetensors") || std::path::Path::new(path).is_file() => {
                Ok(ProviderKind::Model(path.into()))
            }
            other => Err(format!(
                "unknown mixture provider {other:?}: expected em, oracle or a .safetensors model file"
            )),
        }
    }
}

/// Components of the EM baseline over the map.
const EM_COMPONENTS: usize = 4;
/// Oracle components per visible obstacle (an L-sofa is two wings).
const ORACLE_PER_OBSTACLE: usize = 2;
/// Oracle fits at most this many footprint samples (evenly strided).
const ORACLE_MAX_POINTS: usize = 3000;
const EM_ITERATIONS: usize = 40;

pub struct Provider {
    kind: ProviderKind,
    learned: Option<Learned>,
    tau: f64,
    cell: f64,
    spacing: f64,
    points: Vec<[f64; 2]>,
    /// A learned model's guard (`ipc.near_guard_m` > 0).
    guard: Option<crate::nearby::Guard>,
    /// Maps seen without heights by a model that reads them; None once the warning was given or
    /// a map came with heights.
    flat_maps: Option<usize>,
    warning: Option<String>,
}

impl Provider {
    /// A provider; loading a model file can fail (the error names the file).
    pub fn new(kind: ProviderKind, config: &Config) -> Result<Self, String> {
        let learned = match &kind {
            ProviderKind::Model(path) => Some(Learned::load(path, config)?),
            _ => None,
        };
        let tau = chi2_2(config.ipc.rho);
        let guard = learned.as_ref().filter(|_| config.ipc.near_guard_m > 0.0).map(|l| {
            let guard = crate::nearby::Guard::new(config.ipc.near_guard_m, tau, l.least, l.grid);
            let cam = &config.camera;
            match config.ipc.near_guard_in_view {
                true => guard.with_view(cam.hfov_deg.to_radians() / 2.0, cam.range_max),
                false => guard,
            }
        });
        Ok(Self {
            kind,
            learned,
            tau,
            cell: config.grid.spec().cell_size as f64,
            spacing: config.truth.sample_spacing,
            points: Vec::new(),
            guard,
            flat_maps: Some(0),
            warning: None,
        })
    }

    /// Serve a learned model's covariances at `scale` instead of its sidecar's cov_scale (the
    /// closed-loop calibration tries scales before writing one); other providers ignore it.
    pub fn with_cov_scale(mut self, scale: f64) -> Self {
        if let Some(l) = &mut self.learned {
            l.cov_scale = scale;
        }
        self
    }

    pub fn kind(&self) -> &ProviderKind {
        &self.kind
    }

    /// The mixture for one map (and, for the oracle, the truth of the same step). The trace and
    /// robot state are carried over from the map; the caller stamps the publish time.
    pub fn mixture(
        &mut self,
        header: &OccupancyHeader,
        cells: &[u8],
        truth: Option<(&TruthHeader, &[Point2])>,
    ) -> Mixture {
        let mut m = Mixture { trace: header.trace, robot: header.robot, ..Default::default() };
        m.trace.stamp(Stamp::IpcReceive);
        self.points.clear();
        let (comps, weight_of): (Vec<Gaussian>, fn(&Gaussian) -> f64) = match (&self.kind, truth) {
            (ProviderKind::Em, _) => {
                let g = &header.grid;
                let cs = g.cell_size as f64;
                for (idx, _) in cells.iter().enumerate().filter(|(_, c)| **c != 0) {
                    let (i, j) = (idx % g.cells_x as usize, idx / g.cells_x as usize);
                    self.points.push([
                        g.origin[0] as f64 + (i as f64 + 0.5) * cs,
                        g.origin[1] as f64 + (j as f64 + 0.5) * cs,
                    ]);
                }
                let mut comps = fit(&self.points, EM_COMPONENTS, self.cell * self.cell / 4.0, EM_ITERATIONS);
                // A cell's centre stands for the whole cell: cover its corners too.
                add_corners(&mut self.points, self.cell);
                cover(&mut comps, &self.points, self.tau);
                // Confidence grows with the cells that support a component.
                (comps, |g| (g.support as f64 / 20.0).clamp(0.3, 1.0))
            }
            (ProviderKind::Oracle, Some((t, pts))) => {
                let stride = pts.len().div_ceil(ORACLE_MAX_POINTS).max(1);
                self.points.extend(pts.iter().step_by(stride).map(|p| [p.x as f64, p.y as f64]));
                let k = (t.visible_obstacles as usize * ORACLE_PER_OBSTACLE).clamp(1, K_MAX);
                let mut comps = fit(&self.points, k, self.spacing * self.spacing, EM_ITERATIONS);
                // Samples stand for lattice cells; with a stride, for the gaps between them.
                add_corners(&mut self.points, self.spacing * stride as f64);
                cover(&mut comps, &self.points, self.tau);
                (comps, |_| 1.0)
            }
            (ProviderKind::Oracle, None) => (Vec::new(), |_| 1.0),
            (ProviderKind::Model(_), _) => {
                let learned = self.learned.as_mut().expect("loaded in new");
                if let Some(n) = self.flat_maps.as_mut().filter(|_| learned.reads_heights) {
                    // One pass; the first map with a height code disarms the check for good.
                    let (mut occupied, mut coded) = (0usize, false);
                    for &c in cells {
                        occupied += usize::from(c != 0);
                        coded |= c > 1;
                    }
                    if coded {
                        self.flat_maps = None;
                    } else if occupied >= FLAT_MIN_CELLS {
                        *n += 1;
                    }
                    if self.flat_maps.is_some_and(|n| n >= FLAT_MAPS_TO_WARN) {
                        self.flat_maps = None;
                        self.warning = Some(format!(
                            "{} reads the cells' heights, but {FLAT_MAPS_TO_WARN} maps came with every occupied cell \
                             1 (floor only, or occupancy without heights): its clusters are empty and only the \
                             guard serves; use a perception stage that writes height codes (README, occupancy map)",
                            self.kind
                        ));
                    }
                }
                let mut comps = learned.infer(header, cells);
                comps.retain(|g| g.weight >= learned.least);
                if let Some(guard) = &mut self.guard {
                    let pose = crate::slots::Pose::of(&header.robot);
                    guard.apply(&mut comps, cells, &pose, header.trace.trial, header.trace.seq);
                }
                (comps, |g| g.weight)
            }
        };
        for (slot, g) in m.components.iter_mut().zip(&comps) {
            *slot = Component {
                mean: g.mean.map(|v| v as f32),
                cov: g.cov.map(|v| v as f32),
                weight: weight_of(g) as f32,
            };
        }
        m.count = comps.len().min(K_MAX) as u32;
        m
    }
}

impl shared_types::stage::IpcRole for Provider {
    fn needs_truth(&self) -> bool {
        self.kind.needs_truth()
    }

    fn provide(
        &mut self,
        map: &OccupancyHeader,
        cells: &[u8],
        truth: Option<(&TruthHeader, &[Point2])>,
    ) -> Mixture {
        self.mixture(map, cells, truth)
    }

    fn warning(&mut self) -> Option<String> {
        self.warning.take()
    }
}

/// Adds the corners of each point's `cell`-sized square, so covering them covers the squares.
fn add_corners(points: &mut Vec<[f64; 2]>, cell: f64) {
    let h = cell / 2.0;
    for i in 0..points.len() {
        let p = points[i];
        for (dx, dy) in [(-h, -h), (h, -h), (-h, h), (h, h)] {
            points.push([p[0] + dx, p[1] + dy]);
        }
    }
}
