//! The stages as roles: what a core does with one input message (and the sim's side of the
//! loop). The stock cores (`Perception`, `Provider`, `Planner`, `gmipc_sim::RecordedSim`)
//! implement them; so can a replacement. `gmipc_bus::stage`
//! serves any of them on the bus, and the in-process trial runner (gmipc_eval::runner) drives
//! any of them without one, so a swapped Rust stage runs the same either way.

use crate::{
    CloudHeader, Command, GridSpec, Mixture, OccupancyHeader, PlanStatus, Point, Point2, Stamp, Trace,
    TruthHeader,
};

/// Point cloud in, occupancy map out.
pub trait PerceptionRole {
    /// The grid of the maps it writes (their length is `grid().len()`).
    fn grid(&self) -> GridSpec;
    /// Writes one cloud's map into `header` and `cells` (all zero on entry); returns lines worth
    /// logging (what was dropped and why). The header carries the cloud's trace and robot state.
    fn perceive(
        &mut self,
        cloud: &CloudHeader,
        points: &[Point],
        header: &mut OccupancyHeader,
        cells: &mut [u8],
    ) -> Vec<String>;
}

/// Occupancy map in, Gaussian mixture out.
pub trait IpcRole {
    /// Whether `provide` wants the step's ground truth (only an oracle does).
    fn needs_truth(&self) -> bool {
        false
    }
    /// The mixture for one map, trace and robot state carried over from it.
    fn provide(
        &mut self,
        map: &OccupancyHeader,
        cells: &[u8],
        truth: Option<(&TruthHeader, &[Point2])>,
    ) -> Mixture;
    /// Something wrong with the input worth saying once (the stage logs it): taken, so the
    /// next call returns None.
    fn warning(&mut self) -> Option<String> {
        None
    }
}

/// Mixture in, velocity command out.
pub trait PlannerRole {
    /// The command for a valid mixture, and a line worth logging (a braking fallback) if any.
    fn plan(&mut self, mixture: &Mixture) -> (Command, Option<String>);
    /// The answer to a mixture that failed validation: stand still, never a guess.
    fn hold(&mut self, trace: &Trace) -> Command {
        let mut trace = *trace;
        trace.stamp(Stamp::PlannerReceive);
        Command { trace, status: PlanStatus::Hold as u32, ..Default::default() }
    }
}

/// The simulator's side of the loop. `gmipc_bus::stage::serve_sim` owns the bus, the clock and
/// the wait for each step's command; the core owns the world and its record.
pub trait SimRole {
    /// Whether the trial goes on.
    fn running(&self) -> bool;
    /// The step about to be observed.
    fn seq(&self) -> u64;
    /// Ray-casts this step's cloud, each return into `push` (false: the slice is full), and
    /// returns the cloud's header (trace, robot state, camera; `unused` is the loop's to set).
    fn observe(&mut self, push: &mut dyn FnMut(Point) -> bool) -> CloudHeader;
    /// This step's ground truth (V_t of the obstacles in view).
    fn truth(&self) -> (TruthHeader, &[Point2]);
    /// Applies this step's command, or holds still when none came in time (`None`).
    fn apply(&mut self, command: Option<Command>);
}
