//! What one trial leaves behind: a row per control step (steps.csv) and the outcome. Both the
//! sim stage and the in-process trial runner write them with this code, so their files can be
//! compared byte for byte.

use serde::{Deserialize, Serialize};
use shared_types::{CloudHeader, Command, PlanStatus, Point, Point2, Stamp, Trace, TruthHeader};

use crate::scene::Scene;
use crate::simulator::{Simulator, TrialStatus};

#[derive(Debug, Clone, PartialEq)]
pub struct StepRow {
    pub seq: u64,
    /// Where the robot was when the step was observed.
    pub position: [f64; 2],
    pub heading: f64,
    pub command: Command,
    /// The command never came (lockstep deadline or real-time watchdog): the robot held.
    pub missed: bool,
}

impl StepRow {
    pub fn status_name(&self) -> &'static str {
        if self.missed {
            return "missed";
        }
        match PlanStatus::from_u32(self.command.status) {
            Some(PlanStatus::Solved) => "solved",
            Some(PlanStatus::Relaxed) => "relaxed",
            Some(PlanStatus::Fallback) => "fallback",
            Some(PlanStatus::Hold) => "hold",
            None => "unknown",
        }
    }
}

/// The columns that depend only on the computation (no timestamps): identical between a
/// multi-process and an in-process run of the same seed.
pub const TRAJECTORY_COLUMNS: usize = 10;

pub fn csv_header() -> String {
    let stamps: Vec<String> = Stamp::ALL.iter().map(|s| format!("t_{}_ns", s.name())).collect();
    format!(
        "seq,x,y,heading,ux,uy,components,gamma,status,qp_iterations,solve_ns,solver_iterations,{}\n",
        stamps.join(",")
    )
}

/// One row; floats print in Rust's shortest round-trip form, so the text is the bits.
pub fn csv_row(r: &StepRow) -> String {
    let c = &r.command;
    let stamps: Vec<String> = c.trace.stamps_ns.iter().map(|t| t.to_string()).collect();
    format!(
        "{},{:?},{:?},{:?},{:?},{:?},{},{:?},{},{},{},{},{}\n",
        r.seq,
        r.position[0],
        r.position[1],
        r.heading,
        c.velocity[0],
        c.velocity[1],
        c.active_components,
        c.gamma,
        r.status_name(),
        c.qp_iterations,
        c.solve_ns,
        c.solver_iterations,
        stamps.join(",")
    )
}

pub fn steps_csv(rows: &[StepRow]) -> String {
    let mut s = csv_header();
    for r in rows {
        s.push_str(&csv_row(r));
    }
    s
}

/// The trial's outcome, as the sim stage writes it to `sim.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialResult {
    pub scenario: String,
    pub seed: u64,
    pub status: String,
    pub success: bool,
    pub collided: bool,
    pub steps: u64,
    pub path_length_m: f64,
    /// Straight-line start-goal distance over the path length; only for a trial that reached
    /// the goal (null otherwise).
    pub path_efficiency: Option<f64>,
    pub fallback_steps: u64,
    pub missed_commands: u64,
    pub final_position: [f64; 2],
}

impl TrialResult {
    pub fn new(
        scene: &crate::Scene,
        status: TrialStatus,
        rows: &[StepRow],
        path: f64,
        final_position: [f64; 2],
    ) -> Self {
        let straight = (scene.goal[0] - scene.start[0]).hypot(scene.goal[1] - scene.start[1]);
        Self {
            scenario: scene.scenario.clone(),
            seed: scene.seed,
            status: format!("{status:?}").to_lowercase(),
            success: status == TrialStatus::Reached,
            collided: status == TrialStatus::Collided,
            steps: rows.len() as u64,
            path_length_m: path,
            path_efficiency: (status == TrialStatus::Reached && path > 0.0).then(|| straight / path),
            fallback_steps: rows.iter().filter(|r| r.command.status == PlanStatus::Fallback as u32).count()
                as u64,
            missed_commands: rows.iter().filter(|r| r.missed).count() as u64,
            final_position,
        }
    }
}

/// A command for a step whose real one never came: hold still.
pub fn missed_command(seq: u64, trial: u64) -> Command {
    Command { trace: Trace::new(seq, trial), status: PlanStatus::Hold as u32, ..Default::default() }
}

/// A simulator that records every step as the sim stage writes it (steps.csv, sim.json): the
/// sim's core in its role (shared_types::stage::SimRole).
pub struct RecordedSim {
    pub sim: Simulator,
    pub rows: Vec<StepRow>,
    trial: u64,
}

impl RecordedSim {
    pub fn new(sim: Simulator, trial: u64) -> Self {
        Self { sim, rows: Vec::new(), trial }
    }

    /// The trial's outcome so far, `interrupted` when the launcher stopped it.
    pub fn result(&self, scene: &Scene, interrupted: bool) -> TrialResult {
        let s = &self.sim;
        let mut r = TrialResult::new(scene, s.status(), &self.rows, s.path_length(), s.robot().position);
        if interrupted {
            r.status = "interrupted".into();
        }
        r
    }

    /// Writes steps.csv and sim.json (the outcome) into `dir`, each whole or not at all.
    pub fn write(&self, dir: &std::path::Path, result: &TrialResult) -> Result<(), String> {
        let json = serde_json::to_string_pretty(result).map_err(|e| e.to_string())?;
        std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        for (name, bytes) in
            [("steps.csv", steps_csv(&self.rows).into_bytes()), ("sim.json", json.into_bytes())]
        {
            let path = dir.join(name);
            shared_types::files::atomic_write(&path, &bytes)
                .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        }
        Ok(())
    }
}

impl shared_types::stage::SimRole for RecordedSim {
    fn running(&self) -> bool {
        self.sim.status() == TrialStatus::Running
    }

    fn seq(&self) -> u64 {
        self.sim.step()
    }

    fn observe(&mut self, push: &mut dyn FnMut(Point) -> bool) -> CloudHeader {
        self.sim.observe_with(|p| {
            push(p);
        });
        self.sim.cloud_header()
    }

    fn truth(&self) -> (TruthHeader, &[Point2]) {
        (self.sim.truth_header(), self.sim.truth_points())
    }

    fn apply(&mut self, command: Option<Command>) {
        let seq = self.sim.step();
        let robot = self.sim.robot();
        let (position, heading) = (robot.position, robot.heading);
        let missed = command.is_none();
        let command = command.unwrap_or_else(|| missed_command(seq, self.trial));
        self.rows.push(StepRow { seq, position, heading, command, missed });
        self.sim.apply([command.velocity[0] as f64, command.velocity[1] as f64]);
    }
}
