//! The three message stages as roles: what a core does with one input message. The stock cores
//! (`Perception`, `Provider`, `Planner`) implement them; so can a replacement. `gmipc_bus::stage`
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
