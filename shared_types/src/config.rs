//! The TOML configuration every stage reads. Every section and key is optional (defaults are the
//! conventions of DESIGN.md); unknown keys are errors, and every error names the file, the line
//! or the key, and the bad value, on one line.

use core::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::limits::{MAX_CAMERA_PIXELS, MAX_GRID_CELLS, MIN_GRID_CELLS};
use crate::messages::GridSpec;

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub run: RunConfig,
    pub robot: RobotConfig,
    pub camera: CameraConfig,
    pub grid: GridConfig,
    pub ipc: IpcConfig,
    pub truth: TruthConfig,
    pub perception: PerceptionConfig,
    pub planner: PlannerConfig,
    pub compute: ComputeConfig,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Control period (s).
    pub dt: f64,
    /// Steps before a trial counts as a timeout.
    pub max_steps: u32,
    /// How long a lockstep stage waits for its input before it reports the upstream stage dead (ms).
    pub stage_deadline_ms: u64,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self { dt: 0.1, max_steps: 500, stage_deadline_ms: 5_000 }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// Disk radius (m).
    pub radius: f64,
    /// Speed limit |u| (m/s).
    pub max_speed: f64,
    /// Distance to the goal that counts as arrived (m).
    pub goal_tolerance: f64,
    /// Fraction of the turn towards the direction of travel the camera makes per step.
    pub heading_smoothing: f64,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self { radius: 0.2, max_speed: 0.4, goal_tolerance: 0.2, heading_smoothing: 0.5 }
    }
}

/// How the ground truth V_t is made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TruthConfig {
    /// Lattice spacing of the footprint samples (m).
    pub sample_spacing: f64,
    /// Camera rays that must hit an obstacle for it to count as seen this step.
    pub min_visible_hits: u32,
}

impl Default for TruthConfig {
    fn default() -> Self {
        Self { sample_spacing: 0.025, min_visible_hits: 5 }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    pub width: u32,
    pub height: u32,
    pub hfov_deg: f64,
    pub vfov_deg: f64,
    /// Height of the optical centre above the floor (m).
    pub mount_height: f64,
    pub range_min: f64,
    pub range_max: f64,
    /// Depth noise standard deviation: `noise_base + noise_per_m2 * range^2` (m).
    pub noise_base: f64,
    pub noise_per_m2: f64,
    /// Probability that a pixel returns nothing.
    pub dropout: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            width: crate::limits::DEFAULT_CAMERA_WIDTH,
            height: crate::limits::DEFAULT_CAMERA_HEIGHT,
            hfov_deg: 90.0,
            vfov_deg: 60.0,
            mount_height: 0.4,
            range_min: 0.3,
            range_max: 6.0,
            noise_base: 0.005,
            noise_per_m2: 0.0025,
            dropout: 0.02,
        }
    }
}

impl CameraConfig {
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GridConfig {
    /// Cells per side of the square occupancy grid.
    pub cells: u32,
    /// The grid covers [-half_extent, half_extent]^2 in the world frame (m): the arena, the
    /// only value accepted (crate::ARENA_HALF); the key stays so configs say what they assume.
    pub half_extent: f64,
}

impl Default for GridConfig {
    fn default() -> Self {
        Self { cells: crate::limits::DEFAULT_GRID_CELLS, half_extent: crate::ARENA_HALF }
    }
}

impl GridConfig {
    pub fn spec(&self) -> GridSpec {
        GridSpec::square(self.cells, self.half_extent as f32)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IpcConfig {
    /// Confidence of each ellipse: tau = chi^2_{2,rho}.
    pub rho: f64,
    /// A learned mixture's components with weight below this are inactive: not published, so
    /// neither a barrier nor part of the union that inclusion and area are measured on (the
    /// paper's sets "activate only the components needed"; the planner's own
    /// weight_threshold applies on top).
    pub min_weight: f64,
    /// The guard under a learned mixture (services/ipc/src/nearby.rs): a perceived cluster
    /// with a cell within this of the robot (m) that the model served in the last 100 steps and
    /// that no served ellipse outside the robot holds now gets ellipses over its cells. The keep
    /// head learns "in view", and a chair beside the robot with the camera turned away is still
    /// in the way. 0 turns it off (docs/RESULTS.md, session 11, measures 1.0, the default).
    pub near_guard_m: f64,
    /// The guard also takes believed clusters with an uncovered cell inside the camera's view
    /// (its horizontal field of view, out to its range), at any distance: the keep head can
    /// drop an obstacle in view (docs/RESULTS.md, session 12). Off by default.
    pub near_guard_in_view: bool,
}

impl Default for IpcConfig {
    fn default() -> Self {
        Self { rho: 0.95, min_weight: 0.05, near_guard_m: 1.0, near_guard_in_view: false }
    }
}

/// The perception stage: clustering into boxes, then a seeded error model of a learned detector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionConfig {
    /// Returns below this height are floor (m).
    pub floor_height: f64,
    /// Voxel size of the downsampling before clustering (m).
    pub voxel: f64,
    /// Points closer than this join one cluster (m).
    pub cluster_radius: f64,
    /// Clusters with fewer voxels are noise.
    pub min_cluster_voxels: u32,
    /// The error model; `false` gives the clustering's boxes untouched.
    pub errors: bool,
    /// Seed of the error model (combined with the step).
    pub seed: u64,
    /// Miss probability: miss_base + miss_sparse * exp(-voxels / miss_sparse_voxels)
    /// + miss_far_per_m * max(0, distance - miss_far_from), capped at 0.95.
    pub miss_base: f64,
    pub miss_sparse: f64,
    pub miss_sparse_voxels: f64,
    pub miss_far_per_m: f64,
    pub miss_far_from: f64,
    /// Box jitter: centre (m, per axis), size (relative, per axis), yaw (degrees) standard deviations.
    pub jitter_center: f64,
    pub jitter_size: f64,
    pub jitter_yaw_deg: f64,
    /// Probability of one false box per frame, placed on the floor in view.
    pub false_box_rate: f64,
    /// The map is the union of the last this many frames' y-hat (world frame, so static
    /// obstacles line up): a detection missed for a few frames stays in the map. 1 gives the
    /// paper's per-frame map.
    pub memory_frames: u32,
    /// Beyond that, a cell in the y-hat of at least two of the last this many frames stays: an
    /// obstacle out of view for a while is still there when it comes back (and may be missed
    /// then), while a false box (one frame, a new place each time) leaves after
    /// `memory_frames`. At most `memory_frames` turns it off.
    pub confirmed_frames: u32,
    /// Which returns inside a box mark the map.
    pub map: MapSource,
    /// A detected box marks the map only when at least this many returns above `floor_height`
    /// lie inside it: depth shows a box over bare floor (the error model's false boxes) to be
    /// empty. 0 keeps every box (the maps of sessions 1-12; docs/RESULTS.md, session 13).
    pub min_box_returns: u32,
}

/// What the occupancy map is made of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MapSource {
    /// Every return inside a detected box, floor included (the paper): a box shows as a filled
    /// rectangle, an L-sofa's open corner included.
    #[default]
    Boxes,
    /// Only the returns above `floor_height` inside a box (the obstacle's visible surfaces),
    /// and a cell whose floor is seen this frame with nothing on it is forgotten by the map
    /// memory: free space seen clears what earlier frames left there.
    Surfaces,
    /// Boxes this frame; the memory keeps only what depth says is there, as occupancy mapping
    /// does with log-odds: a cell with a return above `floor_height` inside a box is a hit, a
    /// cell whose floor is seen with no return above it (box or not) a miss. A remembered cell
    /// needs positive odds and a hit within the windows, so the floor inside earlier frames'
    /// jittered boxes (the smear round furniture) is never remembered, and a surface seen
    /// through is forgotten.
    Evidence,
}

/// The perception settings that shape the occupancy map a network reads: a model is served on
/// the maps it was trained on (its sidecar carries these; files without them had the defaults).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapSettings {
    pub map: MapSource,
    pub memory_frames: u32,
    pub confirmed_frames: u32,
}

impl Default for MapSettings {
    fn default() -> Self {
        Self::of(&PerceptionConfig::default())
    }
}

impl MapSettings {
    pub fn of(p: &PerceptionConfig) -> Self {
        Self { map: p.map, memory_frames: p.memory_frames, confirmed_frames: p.confirmed_frames }
    }

    pub fn apply(&self, p: &mut PerceptionConfig) {
        (p.map, p.memory_frames, p.confirmed_frames) = (self.map, self.memory_frames, self.confirmed_frames);
    }

    /// `[perception]` lines that give these settings.
    pub fn describe(&self) -> String {
        format!(
            "map = \"{}\", memory_frames = {}, confirmed_frames = {}",
            self.map.name(),
            self.memory_frames,
            self.confirmed_frames
        )
    }
}

impl MapSource {
    /// The name a config file uses.
    pub fn name(self) -> &'static str {
        match self {
            MapSource::Boxes => "boxes",
            MapSource::Surfaces => "surfaces",
            MapSource::Evidence => "evidence",
        }
    }
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        Self {
            floor_height: 0.05,
            voxel: 0.05,
            cluster_radius: 0.15,
            min_cluster_voxels: 8,
            errors: true,
            seed: 0,
            miss_base: 0.03,
            miss_sparse: 0.5,
            miss_sparse_voxels: 25.0,
            miss_far_per_m: 0.1,
            miss_far_from: 4.0,
            jitter_center: 0.05,
            jitter_size: 0.08,
            jitter_yaw_deg: 4.0,
            false_box_rate: 0.05,
            memory_frames: 5,
            confirmed_frames: 50,
            map: MapSource::Boxes,
            min_box_returns: 5,
        }
    }
}

/// How gamma, the DCBF relaxation, is chosen each step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GammaMode {
    /// Paper eqs. (19)-(20), corrected: inverse-distance-weighted confidence mapped onto
    /// [gamma_min, gamma_max].
    #[default]
    Adaptive,
    /// `gamma_fixed` every step (the Ellip baselines).
    Fixed,
}

/// The MPC-CBF planner (paper eq. 18).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// Prediction horizon N (steps of run.dt).
    pub horizon: u32,
    /// Sequential-QP iterations per control step (each re-linearises the barriers). 1 is the
    /// real-time iteration: one QP linearised at the shifted previous plan; a second gave the
    /// same navigation results at twice the time (docs/BENCHMARKS.md, session 6).
    pub sqp_iterations: u32,
    /// Stage cost weight on the squared distance to the goal.
    pub goal_weight: f64,
    /// Terminal cost weight on the squared distance to the goal.
    pub terminal_weight: f64,
    /// Cost weight on the squared input.
    pub input_weight: f64,
    /// Linear and quadratic penalties on the barrier slacks.
    pub slack_linear: f64,
    pub slack_quadratic: f64,
    /// A slack above this (in units of h) makes the step a fallback: brake.
    pub slack_bound: f64,
    /// Components with weight below this are not turned into barriers.
    pub weight_threshold: f64,
    pub gamma_mode: GammaMode,
    pub gamma_fixed: f64,
    pub gamma_min: f64,
    pub gamma_max: f64,
    /// Confidence range mapped onto [gamma_min, gamma_max].
    pub rho_min: f64,
    pub rho_max: f64,
    /// epsilon of the inverse-distance weights (m).
    pub distance_epsilon: f64,
    /// The MPC tracks the point this far (m) along an A* path round the ellipses, instead of
    /// the goal itself, so it does not stall in front of concave obstacle sets; 0 turns the
    /// guide off (pure goal tracking, as printed in the paper).
    pub guide_lookahead: f64,
    /// When the guide's carrot would turn more than 90 degrees from one step to the next (the
    /// route flips side), its A* runs again charging this fraction of a step's length on or
    /// next to the previous step's path, so the route only flips for one more than (1 - this)
    /// shorter: the robot turns its camera with its motion, the sets change with the view, and
    /// without hysteresis the shortest route can flip every step and the robot dither in place.
    /// 1 turns it off.
    pub guide_kept_route_cost: f64,
    /// The carrot goes on along the A* path beyond `guide_lookahead`, up to this far (m),
    /// while the straight line to it crosses no ellipse the robot is outside; at most
    /// `guide_lookahead` turns it off.
    pub guide_sight_m: f64,
    /// Ellipses of the last this many steps stay barriers (in the world frame) after they left
    /// the camera's view, unless a current ellipse covers their centre; 0 = memoryless, as in
    /// the paper.
    pub memory_steps: u32,
    /// An ellipse older than `memory_steps` stays a barrier while the robot is within this
    /// distance (m) of it, and is forgotten once the robot is farther: a robot driving past a
    /// chair it no longer sees keeps its barrier beside it (the oracle's furnished collision,
    /// docs/RESULTS.md, session 27). 0 turns it off.
    pub memory_near_m: f64,
    /// Barrier slots in the QP: the nearest ellipses, current and remembered, up to this many.
    pub max_barriers: u32,
    /// Ellipses are grown by the robot radius plus this (m): the discrete barrier lets the
    /// robot ride an ellipse's edge, and with none the oracle's sets, which touch the
    /// furniture's corners, collided in 3 of 50 mixed trials at zero clearance.
    pub clearance_m: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            horizon: 15,
            sqp_iterations: 1,
            goal_weight: 1.0,
            terminal_weight: 10.0,
            input_weight: 0.1,
            slack_linear: 1e4,
            slack_quadratic: 1e3,
            slack_bound: 0.05,
            weight_threshold: 0.05,
            gamma_mode: GammaMode::Adaptive,
            gamma_fixed: 0.25,
            gamma_min: 0.1,
            gamma_max: 0.4,
            rho_min: 0.5,
            rho_max: 1.0,
            distance_epsilon: 0.1,
            guide_lookahead: 1.2,
            guide_kept_route_cost: 0.8,
            guide_sight_m: 0.0,
            memory_steps: 15,
            memory_near_m: 1.0,
            max_barriers: 12,
            clearance_m: 0.02,
        }
    }
}

/// Which compute device the kernels use; the `GMIPC_COMPUTE` environment variable overrides it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ComputePolicy {
    /// A hardware GPU, else a software Vulkan adapter, else the CPU reference (with a warning).
    #[default]
    Auto,
    /// A hardware GPU or an error.
    Gpu,
    /// A software Vulkan adapter (Mesa lavapipe) or an error.
    Software,
    /// The CPU reference implementations.
    Cpu,
}

impl ComputePolicy {
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s.trim().to_ascii_lowercase().as_str() {
            "auto" => Self::Auto,
            "gpu" => Self::Gpu,
            "software" => Self::Software,
            "cpu" => Self::Cpu,
            _ => return None,
        })
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Gpu => "gpu",
            Self::Software => "software",
            Self::Cpu => "cpu",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ComputeConfig {
    pub adapter: ComputePolicy,
}

/// A TOML file (config or scene) that could not be read, parsed or validated.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// What kind of file: "config", "scene".
    pub what: &'static str,
    pub path: Option<PathBuf>,
    /// 1-based line of the fault, when it comes from the TOML text.
    pub line: Option<usize>,
    /// Dotted key at fault, when validation found it.
    pub key: Option<String>,
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.path {
            Some(p) => write!(f, "{} {}", self.what, p.display())?,
            None => write!(f, "{}", self.what)?,
        }
        if let Some(line) = self.line {
            write!(f, ", line {line}")?;
        }
        if let Some(key) = &self.key {
            write!(f, ", key {key}")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for ConfigError {}

impl Config {
    /// Reads, parses and validates a config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = read_text("config", path)?;
        Self::parse(&text).map_err(|e| ConfigError { path: Some(path.to_owned()), ..e })
    }

    /// Parses and validates TOML text.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let config: Config = parse_toml("config", text)?;
        config.validate()?;
        Ok(config)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_else(|e| format!("# cannot render config: {e}\n"))
    }

    /// Checks every value against its allowed range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.run.validate()?;
        self.robot.validate()?;
        self.truth.validate()?;
        self.camera.validate()?;
        self.perception.validate()?;
        self.planner.validate()?;
        self.grid.validate()?;
        self.ipc.validate()
    }
}

impl RunConfig {
    /// Each key's range, named as in the TOML file.
    fn validate(&self) -> Result<(), ConfigError> {
        in_range("run.dt", self.dt, 1e-3, 1.0)?;
        in_range_u("run.max_steps", self.max_steps as u64, 1, 1_000_000)?;
        in_range_u("run.stage_deadline_ms", self.stage_deadline_ms, 1, 600_000)?;
        Ok(())
    }
}

impl RobotConfig {
    /// Each key's range, named as in the TOML file.
    fn validate(&self) -> Result<(), ConfigError> {
        in_range("robot.radius", self.radius, 0.0, 2.0)?;
        in_range("robot.max_speed", self.max_speed, 1e-3, 10.0)?;
        in_range("robot.goal_tolerance", self.goal_tolerance, 1e-3, 5.0)?;
        in_range("robot.heading_smoothing", self.heading_smoothing, 0.01, 1.0)?;
        Ok(())
    }
}

impl TruthConfig {
    /// Each key's range, named as in the TOML file.
    fn validate(&self) -> Result<(), ConfigError> {
        in_range("truth.sample_spacing", self.sample_spacing, 0.005, 0.5)?;
        in_range_u("truth.min_visible_hits", self.min_visible_hits as u64, 1, 100_000)?;
        Ok(())
    }
}

impl CameraConfig {
    /// Each key's range, named as in the TOML file.
    fn validate(&self) -> Result<(), ConfigError> {
        in_range_u("camera.width", self.width as u64, 4, 4096)?;
        in_range_u("camera.height", self.height as u64, 4, 4096)?;
        if self.width as u64 * self.height as u64 > MAX_CAMERA_PIXELS as u64 {
            return Err(bad_key(
                "camera.width",
                format!("{} x {} is more than {MAX_CAMERA_PIXELS} pixels", self.width, self.height),
            ));
        }
        in_range("camera.hfov_deg", self.hfov_deg, 1.0, 170.0)?;
        in_range("camera.vfov_deg", self.vfov_deg, 1.0, 170.0)?;
        in_range("camera.mount_height", self.mount_height, 0.0, 5.0)?;
        in_range("camera.range_min", self.range_min, 0.0, 100.0)?;
        in_range("camera.range_max", self.range_max, 0.01, 100.0)?;
        if self.range_min >= self.range_max {
            return Err(bad_key(
                "camera.range_min",
                format!("= {} is not below camera.range_max = {}", self.range_min, self.range_max),
            ));
        }
        in_range("camera.noise_base", self.noise_base, 0.0, 1.0)?;
        in_range("camera.noise_per_m2", self.noise_per_m2, 0.0, 1.0)?;
        in_range("camera.dropout", self.dropout, 0.0, 1.0)?;
        Ok(())
    }
}

impl PerceptionConfig {
    /// Each key's range, named as in the TOML file.
    fn validate(&self) -> Result<(), ConfigError> {
        in_range("perception.floor_height", self.floor_height, 0.0, 1.0)?;
        in_range("perception.voxel", self.voxel, 0.005, 1.0)?;
        in_range("perception.cluster_radius", self.cluster_radius, 0.01, 2.0)?;
        in_range_u("perception.min_cluster_voxels", self.min_cluster_voxels as u64, 1, 100_000)?;
        for (key, v) in [
            ("perception.miss_base", self.miss_base),
            ("perception.miss_sparse", self.miss_sparse),
            ("perception.miss_far_per_m", self.miss_far_per_m),
            ("perception.false_box_rate", self.false_box_rate),
        ] {
            in_range(key, v, 0.0, 1.0)?;
        }
        in_range("perception.miss_sparse_voxels", self.miss_sparse_voxels, 1e-3, 1e6)?;
        in_range("perception.miss_far_from", self.miss_far_from, 0.0, 100.0)?;
        in_range("perception.jitter_center", self.jitter_center, 0.0, 5.0)?;
        in_range("perception.jitter_size", self.jitter_size, 0.0, 1.0)?;
        in_range("perception.jitter_yaw_deg", self.jitter_yaw_deg, 0.0, 180.0)?;
        in_range_u("perception.memory_frames", self.memory_frames as u64, 1, 50)?;
        in_range_u("perception.confirmed_frames", self.confirmed_frames as u64, 0, 100_000)?;
        in_range_u("perception.min_box_returns", self.min_box_returns as u64, 0, 100_000)?;
        Ok(())
    }
}

impl PlannerConfig {
    /// Each key's range, named as in the TOML file.
    fn validate(&self) -> Result<(), ConfigError> {
        in_range_u("planner.horizon", self.horizon as u64, 1, 200)?;
        in_range_u("planner.sqp_iterations", self.sqp_iterations as u64, 1, 20)?;
        for (key, v) in [
            ("planner.goal_weight", self.goal_weight),
            ("planner.terminal_weight", self.terminal_weight),
            ("planner.input_weight", self.input_weight),
            ("planner.slack_linear", self.slack_linear),
            ("planner.slack_quadratic", self.slack_quadratic),
        ] {
            in_range(key, v, 0.0, 1e9)?;
        }
        in_range("planner.slack_bound", self.slack_bound, 0.0, 1e6)?;
        in_range("planner.weight_threshold", self.weight_threshold, 0.0, 1.0)?;
        for (key, v) in [
            ("planner.gamma_fixed", self.gamma_fixed),
            ("planner.gamma_min", self.gamma_min),
            ("planner.gamma_max", self.gamma_max),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 1.0) {
                return Err(bad_key(key, format!("= {v} must be in (0, 1]")));
            }
        }
        if self.gamma_min > self.gamma_max {
            return Err(bad_key(
                "planner.gamma_min",
                format!("= {} is above planner.gamma_max = {}", self.gamma_min, self.gamma_max),
            ));
        }
        in_range("planner.rho_min", self.rho_min, 0.0, 1.0)?;
        in_range("planner.rho_max", self.rho_max, 0.0, 1.0)?;
        if self.rho_min >= self.rho_max {
            return Err(bad_key(
                "planner.rho_min",
                format!("= {} is not below planner.rho_max = {}", self.rho_min, self.rho_max),
            ));
        }
        in_range("planner.distance_epsilon", self.distance_epsilon, 1e-6, 10.0)?;
        in_range("planner.guide_lookahead", self.guide_lookahead, 0.0, 20.0)?;
        in_range("planner.guide_kept_route_cost", self.guide_kept_route_cost, 0.1, 1.0)?;
        in_range("planner.guide_sight_m", self.guide_sight_m, 0.0, 20.0)?;
        in_range_u("planner.memory_steps", self.memory_steps as u64, 0, 1000)?;
        in_range("planner.memory_near_m", self.memory_near_m, 0.0, 10.0)?;
        in_range_u("planner.max_barriers", self.max_barriers as u64, 1, 64)?;
        in_range("planner.clearance_m", self.clearance_m, 0.0, 1.0)?;
        Ok(())
    }
}

impl GridConfig {
    /// Each key's range, named as in the TOML file.
    fn validate(&self) -> Result<(), ConfigError> {
        in_range_u("grid.cells", self.cells as u64, MIN_GRID_CELLS as u64, MAX_GRID_CELLS as u64)?;
        // The scenes, the planner's bounds and the trained networks all assume the arena.
        if self.half_extent != crate::ARENA_HALF {
            return Err(bad_key(
                "grid.half_extent",
                format!(
                    "= {} but the grid must cover the arena, [-{a}, {a}]^2 m (shared_types::ARENA_HALF): set it to {a} or leave it out",
                    self.half_extent,
                    a = crate::ARENA_HALF
                ),
            ));
        }
        Ok(())
    }
}

impl IpcConfig {
    /// Each key's range, named as in the TOML file.
    fn validate(&self) -> Result<(), ConfigError> {
        in_range("ipc.min_weight", self.min_weight, 0.0, 1.0)?;
        in_range("ipc.near_guard_m", self.near_guard_m, 0.0, 5.0)?;
        if !(self.rho.is_finite() && self.rho > 0.0 && self.rho < 1.0) {
            return Err(bad_key("ipc.rho", format!("= {} must be strictly between 0 and 1", self.rho)));
        }
        Ok(())
    }
}

/// Reads a TOML file as text, naming it in the error.
pub fn read_text(what: &'static str, path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|e| ConfigError {
        what,
        path: Some(path.to_owned()),
        line: None,
        key: None,
        message: format!("cannot read: {e}"),
    })
}

/// Deserializes TOML text; a syntax or type error names its line, on one line.
pub fn parse_toml<T: serde::de::DeserializeOwned>(what: &'static str, text: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| {
        let line = e.span().map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
        ConfigError { what, path: None, line, key: None, message: one_line(e.message()) }
    })
}

/// An error about the value of `key`.
pub fn bad_value(what: &'static str, key: &str, message: String) -> ConfigError {
    ConfigError { what, path: None, line: None, key: Some(key.to_owned()), message }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn bad_key(key: &str, message: String) -> ConfigError {
    bad_value("config", key, message)
}

fn in_range(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(bad_key(key, format!("= {v} is outside [{lo}, {hi}]")))
    }
}

fn in_range_u(key: &str, v: u64, lo: u64, hi: u64) -> Result<(), ConfigError> {
    if (lo..=hi).contains(&v) { Ok(()) } else { Err(bad_key(key, format!("= {v} is outside [{lo}, {hi}]"))) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_text_gives_the_defaults() {
        let c = Config::parse("").unwrap();
        assert_eq!(c, Config::default());
        assert_eq!(c.camera.pixels(), 19_200);
        assert_eq!(c.grid.spec().cell_size, 10.0 / 128.0);
    }

    #[test]
    fn defaults_round_trip_through_toml() {
        let c = Config::default();
        assert_eq!(Config::parse(&c.to_toml()).unwrap(), c);
    }

    #[test]
    fn syntax_errors_name_the_line() {
        let e = Config::parse("[camera]\nwidth = 160\nheight = = 3\n").unwrap_err();
        assert_eq!(e.line, Some(3), "{e}");
        assert!(!e.to_string().contains('\n'), "one line: {e}");
    }

    #[test]
    fn unknown_keys_and_wrong_types_are_errors() {
        let e = Config::parse("[camera]\nwidht = 160\n").unwrap_err();
        assert_eq!(e.line, Some(2));
        assert!(e.message.contains("widht"), "{e}");
        let e = Config::parse("[robot]\nradius = \"big\"\n").unwrap_err();
        assert_eq!(e.line, Some(2));
        let e = Config::parse("[nonsense]\n").unwrap_err();
        assert!(e.message.contains("nonsense"), "{e}");
    }

    #[test]
    fn out_of_range_values_name_key_and_value() {
        let e = Config::parse("[camera]\nwidth = 0\n").unwrap_err();
        assert_eq!(e.key.as_deref(), Some("camera.width"));
        assert!(e.to_string().contains("= 0"), "{e}");
        let e = Config::parse("[camera]\nrange_min = 7.0\n").unwrap_err();
        assert_eq!(e.key.as_deref(), Some("camera.range_min"));
        let e = Config::parse("[ipc]\nrho = 1.0\n").unwrap_err();
        assert_eq!(e.key.as_deref(), Some("ipc.rho"));
        let e = Config::parse("[robot]\nmax_speed = nan\n").unwrap_err();
        assert_eq!(e.key.as_deref(), Some("robot.max_speed"));
    }

    #[test]
    fn a_grid_that_does_not_cover_the_arena_is_refused() {
        // The planner's bounds, the scenes and the networks assume the arena: a grid of another
        // size would have been accepted and silently shifted every map.
        for half in ["4.0", "6.0"] {
            let e = Config::parse(&format!("[grid]\nhalf_extent = {half}\n")).unwrap_err();
            assert_eq!(e.key.as_deref(), Some("grid.half_extent"), "{e}");
            assert!(e.to_string().contains("arena"), "{e}");
        }
        assert!(Config::parse("[grid]\nhalf_extent = 5.0\n").is_ok());
    }

    #[test]
    fn compute_policy_parses() {
        assert_eq!(
            Config::parse("[compute]\nadapter = \"software\"\n").unwrap().compute.adapter,
            ComputePolicy::Software
        );
        assert!(Config::parse("[compute]\nadapter = \"tpu\"\n").is_err());
        assert_eq!(ComputePolicy::parse(" GPU "), Some(ComputePolicy::Gpu));
    }
}
