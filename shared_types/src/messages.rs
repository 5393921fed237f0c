//! The wire messages of one control loop (DESIGN.md, "Data flow"). Slice payloads (point cloud,
//! occupancy cells, truth points) travel as iceoryx2 slices with one of these headers as the
//! user header; fixed messages (mixture, command) are plain payloads.

use bytemuck::{Pod, Zeroable};
use iceoryx2::prelude::ZeroCopySend;

use crate::limits::K_MAX;
use crate::trace::Trace;
use crate::validate::{Validate, ValidationError, finite, max_len};

/// One depth return in the camera frame (x right, y down, z forward, metres) and the pixel it
/// came from (row * width + column).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable, ZeroCopySend)]
#[type_name("gmipc::Point")]
pub struct Point {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub pixel: u32,
}

impl Point {
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }
}

/// A point in the world plane (metres).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable, ZeroCopySend)]
#[type_name("gmipc::Point2")]
pub struct Point2 {
    pub x: f32,
    pub y: f32,
}

/// The robot as the IPC and the planner need it: where it is, how it moves, where it goes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable, ZeroCopySend)]
#[type_name("gmipc::RobotState")]
pub struct RobotState {
    pub position: [f32; 2],
    pub velocity: [f32; 2],
    pub goal: [f32; 2],
    /// Direction of travel the camera faces (rad, world frame).
    pub heading: f32,
    pub radius: f32,
}

impl Validate for RobotState {
    fn validate(&self) -> Result<(), ValidationError> {
        finite("robot.position", &self.position)?;
        finite("robot.velocity", &self.velocity)?;
        finite("robot.goal", &self.goal)?;
        finite("robot.heading", &[self.heading])?;
        finite("robot.radius", &[self.radius])?;
        if self.radius < 0.0 {
            return Err(ValidationError::new("robot.radius", format!("is {}, must be >= 0", self.radius)));
        }
        Ok(())
    }
}

/// Camera pose in the world: optical centre and yaw of the optical axis (rad).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable, ZeroCopySend)]
#[type_name("gmipc::CameraPose")]
pub struct CameraPose {
    pub position: [f32; 3],
    pub yaw: f32,
}

impl CameraPose {
    /// A camera-frame point (x right, y down, z forward) in the world frame (z up). The camera
    /// looks horizontally along `yaw`.
    pub fn to_world(&self, p: &Point) -> [f32; 3] {
        self.world_frame().to_world(p)
    }

    /// `to_world` with the yaw's sine and cosine taken once, for a whole cloud.
    pub fn world_frame(&self) -> WorldFrame {
        let (sin, cos) = self.yaw.sin_cos();
        WorldFrame { position: self.position, sin, cos }
    }
}

#[derive(Debug, Clone, Copy)]
pub struct WorldFrame {
    position: [f32; 3],
    sin: f32,
    cos: f32,
}

impl WorldFrame {
    pub fn to_world(&self, p: &Point) -> [f32; 3] {
        let (s, c, o) = (self.sin, self.cos, self.position);
        // Columns: right = (s, -c, 0), down = (0, 0, -1), forward = (c, s, 0).
        [o[0] + s * p.x + c * p.z, o[1] - c * p.x + s * p.z, o[2] - p.y]
    }
}

/// Pinhole intrinsics and the valid depth range.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable, ZeroCopySend)]
#[type_name("gmipc::Intrinsics")]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub range_min: f32,
    pub range_max: f32,
}

/// User header of the point-cloud slice `[Point]`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable, ZeroCopySend)]
#[type_name("gmipc::CloudHeader")]
pub struct CloudHeader {
    pub trace: Trace,
    pub robot: RobotState,
    pub camera: CameraPose,
    pub intrinsics: Intrinsics,
    /// Slots at the end of the slice that hold no point: the sim loans a slice of the camera's
    /// pixel count and ray-casts straight into it, so it knows the count only afterwards.
    /// 0 = every item is a point (what a producer that sends a copy leaves).
    pub unused: u32,
    pub reserved: u32,
}

impl Validate for CloudHeader {
    fn validate(&self) -> Result<(), ValidationError> {
        self.robot.validate()?;
        finite("camera.position", &self.camera.position)?;
        finite("camera.yaw", &[self.camera.yaw])?;
        let k = &self.intrinsics;
        finite("intrinsics", &[k.fx, k.fy, k.cx, k.cy, k.range_min, k.range_max])?;
        if k.width == 0 || k.height == 0 {
            return Err(ValidationError::new(
                "intrinsics",
                format!("image is {} x {} pixels", k.width, k.height),
            ));
        }
        Ok(())
    }
}

impl CloudHeader {
    /// The points of a received slice: all but the `unused` slots at its end.
    pub fn points<'a>(&self, items: &'a [Point]) -> &'a [Point] {
        &items[..items.len().saturating_sub(self.unused as usize)]
    }

    /// The header, the length against the camera's pixel count, `unused` against the length,
    /// and every point finite.
    pub fn validate_cloud(&self, items: &[Point]) -> Result<(), ValidationError> {
        self.validate()?;
        max_len("points", items.len(), (self.intrinsics.width * self.intrinsics.height) as usize)?;
        if self.unused as usize > items.len() {
            return Err(ValidationError::new(
                "unused",
                format!("{} unused slots in a slice of {}", self.unused, items.len()),
            ));
        }
        let points = self.points(items);
        match points.iter().position(|p| !p.is_finite()) {
            None => Ok(()),
            Some(i) => {
                Err(ValidationError::new(format!("points[{i}]"), format!("is not finite: {:?}", points[i])))
            }
        }
    }
}

/// A world-frame grid: `cells_x * cells_y` cells of `cell_size` metres from `origin` (the corner
/// with the smallest coordinates). Cell (i, j) covers [origin + i*size, origin + (i+1)*size).
/// Cells are stored row-major with x fastest: index = j * cells_x + i.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable, ZeroCopySend)]
#[type_name("gmipc::GridSpec")]
pub struct GridSpec {
    pub cells_x: u32,
    pub cells_y: u32,
    pub origin: [f32; 2],
    pub cell_size: f32,
    pub _reserved: u32,
}

impl GridSpec {
    /// A square grid of `cells` per side over [-half_extent, half_extent]^2.
    pub fn square(cells: u32, half_extent: f32) -> Self {
        Self {
            cells_x: cells,
            cells_y: cells,
            origin: [-half_extent, -half_extent],
            cell_size: 2.0 * half_extent / cells as f32,
            _reserved: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.cells_x as usize * self.cells_y as usize
    }

    /// The row-major index of the cell holding world point (x, y), if the grid covers it.
    pub fn cell_of(&self, x: f32, y: f32) -> Option<usize> {
        let (i, j) = ((x - self.origin[0]) / self.cell_size, (y - self.origin[1]) / self.cell_size);
        let inside = i >= 0.0 && j >= 0.0 && i < self.cells_x as f32 && j < self.cells_y as f32;
        inside.then(|| j as usize * self.cells_x as usize + i as usize)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl Validate for GridSpec {
    fn validate(&self) -> Result<(), ValidationError> {
        use crate::limits::{MAX_GRID_CELLS, MIN_GRID_CELLS};
        for (name, n) in [("grid.cells_x", self.cells_x), ("grid.cells_y", self.cells_y)] {
            if !(MIN_GRID_CELLS..=MAX_GRID_CELLS).contains(&n) {
                return Err(ValidationError::new(
                    name,
                    format!("is {n}, must be {MIN_GRID_CELLS}..={MAX_GRID_CELLS}"),
                ));
            }
        }
        finite("grid.origin", &self.origin)?;
        if !(self.cell_size.is_finite() && self.cell_size > 0.0) {
            return Err(ValidationError::new(
                "grid.cell_size",
                format!("is {}, must be > 0", self.cell_size),
            ));
        }
        Ok(())
    }
}

/// User header of the occupancy slice `[u8]` (one byte per cell, 0 free, 1 occupied).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable, ZeroCopySend)]
#[type_name("gmipc::OccupancyHeader")]
pub struct OccupancyHeader {
    pub trace: Trace,
    pub robot: RobotState,
    pub grid: GridSpec,
    /// Obstacle boxes the perception stage detected for this map.
    pub boxes: u32,
    pub _reserved: u32,
}

impl OccupancyHeader {
    pub fn validate_map(&self, cells: &[u8]) -> Result<(), ValidationError> {
        self.robot.validate()?;
        self.grid.validate()?;
        if cells.len() != self.grid.len() {
            return Err(ValidationError::new(
                "cells",
                format!(
                    "has {} cells, the grid is {} x {}",
                    cells.len(),
                    self.grid.cells_x,
                    self.grid.cells_y
                ),
            ));
        }
        // Every byte is a valid cell: 0 free, any other a height code (crate::heights).
        Ok(())
    }
}

/// One Gaussian component: mean, covariance (xx, xy, yy) and weight in (0, 1].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable, ZeroCopySend)]
#[type_name("gmipc::Component")]
pub struct Component {
    pub mean: [f32; 2],
    pub cov: [f32; 3],
    pub weight: f32,
}

impl Component {
    fn validate_at(&self, i: usize) -> Result<(), ValidationError> {
        let f = |name: &str| format!("components[{i}].{name}");
        finite(&f("mean"), &self.mean)?;
        finite(&f("cov"), &self.cov)?;
        finite(&f("weight"), &[self.weight])?;
        let [xx, xy, yy] = self.cov;
        if !(xx > 0.0 && yy > 0.0 && xx * yy - xy * xy > 0.0) {
            return Err(ValidationError::new(f("cov"), format!("{:?} is not positive definite", self.cov)));
        }
        if !(self.weight > 0.0 && self.weight <= 1.0) {
            return Err(ValidationError::new(f("weight"), format!("is {}, must be in (0, 1]", self.weight)));
        }
        Ok(())
    }
}

/// The IPC's uncertainty set for one step: up to K_MAX components, the first `count` valid.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable, ZeroCopySend)]
#[type_name("gmipc::Mixture")]
pub struct Mixture {
    pub trace: Trace,
    pub robot: RobotState,
    pub count: u32,
    pub _reserved: u32,
    pub components: [Component; K_MAX],
}

impl Mixture {
    pub fn active(&self) -> &[Component] {
        &self.components[..(self.count as usize).min(K_MAX)]
    }
}

impl Validate for Mixture {
    fn validate(&self) -> Result<(), ValidationError> {
        self.robot.validate()?;
        if self.count as usize > K_MAX {
            return Err(ValidationError::new("count", format!("is {}, at most {K_MAX}", self.count)));
        }
        for (i, c) in self.active().iter().enumerate() {
            c.validate_at(i)?;
        }
        Ok(())
    }
}

/// How the planner arrived at a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum PlanStatus {
    /// The QP solved with every barrier slack inactive.
    Solved = 0,
    /// The QP solved, some barrier slack was active but under its bound.
    Relaxed = 1,
    /// No usable solution: braking command.
    Fallback = 2,
    /// No fresh input (watchdog or rejected message): hold still.
    Hold = 3,
}

impl PlanStatus {
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            0 => Self::Solved,
            1 => Self::Relaxed,
            2 => Self::Fallback,
            3 => Self::Hold,
            _ => return None,
        })
    }
}

/// The planner's velocity command for step `trace.seq`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable, ZeroCopySend)]
#[type_name("gmipc::Command")]
pub struct Command {
    pub trace: Trace,
    pub velocity: [f32; 2],
    pub gamma: f32,
    /// A [`PlanStatus`] as u32.
    pub status: u32,
    pub active_components: u32,
    /// Sequential-QP iterations of the step.
    pub qp_iterations: u32,
    pub solve_ns: u64,
    /// clarabel's interior-point iterations, over every QP of the step.
    pub solver_iterations: u32,
    pub reserved: u32,
}

impl Validate for Command {
    fn validate(&self) -> Result<(), ValidationError> {
        finite("velocity", &self.velocity)?;
        finite("gamma", &[self.gamma])?;
        if PlanStatus::from_u32(self.status).is_none() {
            return Err(ValidationError::new("status", format!("{} is not a plan status", self.status)));
        }
        Ok(())
    }
}

/// User header of the ground-truth slice `[Point2]` (V_t: footprint samples of what the camera
/// sees this step).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable, ZeroCopySend)]
#[type_name("gmipc::TruthHeader")]
pub struct TruthHeader {
    pub trace: Trace,
    pub robot: RobotState,
    pub collided: u32,
    pub visible_obstacles: u32,
    pub visible_footprint_area: f32,
    pub _reserved: u32,
}

impl TruthHeader {
    pub fn validate_truth(&self, points: &[Point2]) -> Result<(), ValidationError> {
        self.robot.validate()?;
        max_len("points", points.len(), crate::limits::MAX_TRUTH_POINTS)?;
        finite("visible_footprint_area", &[self.visible_footprint_area])?;
        match points.iter().position(|p| !(p.x.is_finite() && p.y.is_finite())) {
            None => Ok(()),
            Some(i) => Err(ValidationError::new(format!("points[{i}]"), "is not finite")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mixture() -> Mixture {
        let mut m = Mixture { count: 1, ..Default::default() };
        m.components[0] = Component { mean: [1.0, 2.0], cov: [0.5, 0.1, 0.3], weight: 0.9 };
        m
    }

    #[test]
    fn wire_sizes_are_stable() {
        // Other programs that speak these services rely on the layout.
        assert_eq!(size_of::<Point>(), 16);
        assert_eq!(size_of::<Trace>(), 80);
        assert_eq!(size_of::<CloudHeader>(), 168);
        assert_eq!(size_of::<OccupancyHeader>(), 144);
        assert_eq!(size_of::<Mixture>(), 120 + 24 * K_MAX);
        assert_eq!(size_of::<Command>(), 120);
    }

    #[test]
    fn mixture_validation_names_the_bad_field() {
        assert!(mixture().validate().is_ok());
        let mut m = mixture();
        m.components[0].mean[1] = f32::NAN;
        assert_eq!(m.validate().unwrap_err().field, "components[0].mean[1]");
        let mut m = mixture();
        m.components[0].cov = [1.0, 2.0, 1.0];
        assert!(m.validate().unwrap_err().reason.contains("positive definite"));
        let mut m = mixture();
        m.count = K_MAX as u32 + 1;
        assert_eq!(m.validate().unwrap_err().field, "count");
        // Components past `count` are not looked at.
        let mut m = mixture();
        m.components[3].weight = f32::INFINITY;
        assert!(m.validate().is_ok());
    }

    #[test]
    fn cloud_validation_checks_points_and_length() {
        let h = CloudHeader {
            intrinsics: Intrinsics {
                width: 2,
                height: 2,
                fx: 1.0,
                fy: 1.0,
                range_max: 6.0,
                ..Default::default()
            },
            ..Default::default()
        };
        let p = Point { x: 1.0, y: 0.0, z: 2.0, pixel: 0 };
        assert!(h.validate_cloud(&[p; 4]).is_ok());
        assert_eq!(h.validate_cloud(&[p; 5]).unwrap_err().field, "points");
        let bad = Point { z: f32::NEG_INFINITY, ..p };
        assert_eq!(h.validate_cloud(&[p, bad]).unwrap_err().field, "points[1]");
        // Unused slots at the end are not points: not validated, not returned.
        let tail = CloudHeader { unused: 1, ..h };
        assert!(tail.validate_cloud(&[p, bad]).is_ok());
        assert_eq!(tail.points(&[p, bad]), &[p]);
        assert_eq!(CloudHeader { unused: 3, ..h }.validate_cloud(&[p, p]).unwrap_err().field, "unused");
    }

    #[test]
    fn occupancy_validation_checks_the_shape_and_takes_every_height_code() {
        let h = OccupancyHeader { grid: GridSpec::square(8, 5.0), ..Default::default() };
        assert!(h.validate_map(&[0u8; 64]).is_ok());
        assert!(h.validate_map(&[0u8; 63]).unwrap_err().reason.contains("8 x 8"));
        let mut cells = [0u8; 64];
        (cells[9], cells[10], cells[11]) = (1, 87, 255);
        assert!(h.validate_map(&cells).is_ok());
        let bad_robot = OccupancyHeader { robot: RobotState { heading: f32::NAN, ..h.robot }, ..h };
        assert!(bad_robot.validate_map(&cells).is_err());
    }

    #[test]
    fn command_validation_rejects_unknown_status_and_nan() {
        let c = Command { status: PlanStatus::Solved as u32, ..Default::default() };
        assert!(c.validate().is_ok());
        assert!(Command { status: 9, ..c }.validate().is_err());
        assert!(Command { velocity: [f32::NAN, 0.0], ..c }.validate().is_err());
    }
}
