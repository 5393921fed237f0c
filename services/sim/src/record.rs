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

/// What the planner did at one step, as steps.csv's `status` column names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepStatus {
    Solved,
    Relaxed,
    Fallback,
    Hold,
    /// The command never came: the robot held.
    Missed,
    /// A status code this version does not know.
    Unknown,
}

impl StepStatus {
    pub const ALL: [StepStatus; 6] = [
        StepStatus::Solved,
        StepStatus::Relaxed,
        StepStatus::Fallback,
        StepStatus::Hold,
        StepStatus::Missed,
        StepStatus::Unknown,
    ];

    pub fn name(self) -> &'static str {
        match self {
            StepStatus::Solved => "solved",
            StepStatus::Relaxed => "relaxed",
            StepStatus::Fallback => "fallback",
            StepStatus::Hold => "hold",
            StepStatus::Missed => "missed",
            StepStatus::Unknown => "unknown",
        }
    }

    pub fn parse(name: &str) -> Option<StepStatus> {
        StepStatus::ALL.into_iter().find(|s| s.name() == name)
    }
}

impl std::fmt::Display for StepStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl StepRow {
    pub fn status(&self) -> StepStatus {
        if self.missed {
            return StepStatus::Missed;
        }
        match PlanStatus::from_u32(self.command.status) {
            Some(PlanStatus::Solved) => StepStatus::Solved,
            Some(PlanStatus::Relaxed) => StepStatus::Relaxed,
            Some(PlanStatus::Fallback) => StepStatus::Fallback,
            Some(PlanStatus::Hold) => StepStatus::Hold,
            None => StepStatus::Unknown,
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
        r.status(),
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

/// One row of steps.csv read back: the launcher and the tests read the file through this, never
/// by column position.
#[derive(Debug, Clone, PartialEq)]
pub struct CsvStep {
    pub seq: u64,
    pub position: [f64; 2],
    pub heading: f64,
    pub velocity: [f32; 2],
    pub components: u32,
    pub gamma: f32,
    pub status: StepStatus,
    pub qp_iterations: u32,
    pub solve_ns: u64,
    pub solver_iterations: u32,
    /// The trace stamps in `Stamp::ALL` order (0: not stamped).
    pub stamps_ns: [u64; Stamp::COUNT],
}

/// The rows of a steps.csv as `steps_csv` writes it; an error names the line and the column.
pub fn read_steps_csv(text: &str) -> Result<Vec<CsvStep>, String> {
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if format!("{h}\n") == csv_header() => {}
        Some((_, h)) => {
            return Err(format!("steps.csv: line 1 is not the header this version writes: {h:?}"));
        }
        None => return Err("steps.csv is empty".into()),
    }
    lines
        .map(|(n, line)| {
            let f: Vec<&str> = line.split(',').collect();
            let at = |i: usize, name: &str| {
                f.get(i).copied().ok_or(format!("steps.csv line {}: no {name}", n + 1))
            };
            macro_rules! num {
                ($i:expr, $name:expr) => {
                    at($i, $name)?.parse().map_err(|e| format!("steps.csv line {}: {}: {e}", n + 1, $name))?
                };
            }
            let mut stamps_ns = [0u64; Stamp::COUNT];
            for (k, s) in stamps_ns.iter_mut().enumerate() {
                *s = num!(12 + k, "a stamp");
            }
            Ok(CsvStep {
                seq: num!(0, "seq"),
                position: [num!(1, "x"), num!(2, "y")],
                heading: num!(3, "heading"),
                velocity: [num!(4, "ux"), num!(5, "uy")],
                components: num!(6, "components"),
                gamma: num!(7, "gamma"),
                status: {
                    let name = at(8, "status")?;
                    StepStatus::parse(name)
                        .ok_or(format!("steps.csv line {}: status: not a step status: {name:?}", n + 1))?
                },
                qp_iterations: num!(9, "qp_iterations"),
                solve_ns: num!(10, "solve_ns"),
                solver_iterations: num!(11, "solver_iterations"),
                stamps_ns,
            })
        })
        .collect()
}

/// How a trial ended, as sim.json, summary.json and validity.json write it ("reached",
/// "collided", "timedout", "interrupted"; "running" for a trial still going).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    Running,
    Reached,
    Collided,
    TimedOut,
    /// Stopped by the launcher before it ended (a stage died, or Ctrl-C).
    Interrupted,
}

impl From<TrialStatus> for Outcome {
    fn from(s: TrialStatus) -> Self {
        match s {
            TrialStatus::Running => Outcome::Running,
            TrialStatus::Reached => Outcome::Reached,
            TrialStatus::Collided => Outcome::Collided,
            TrialStatus::TimedOut => Outcome::TimedOut,
        }
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Outcome::Running => "running",
            Outcome::Reached => "reached",
            Outcome::Collided => "collided",
            Outcome::TimedOut => "timedout",
            Outcome::Interrupted => "interrupted",
        })
    }
}

/// The trial's outcome, as the sim stage writes it to `sim.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialResult {
    pub scenario: String,
    pub seed: u64,
    pub status: Outcome,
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
            status: status.into(),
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
            r.status = Outcome::Interrupted;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outcomes_are_written_as_before_and_read_back() {
        for (o, text) in [
            (Outcome::Reached, "reached"),
            (Outcome::Collided, "collided"),
            (Outcome::TimedOut, "timedout"),
            (Outcome::Interrupted, "interrupted"),
        ] {
            assert_eq!(serde_json::to_string(&o).unwrap(), format!("\"{text}\""));
            assert_eq!(o.to_string(), text);
            assert_eq!(serde_json::from_str::<Outcome>(&format!("\"{text}\"")).unwrap(), o);
        }
        assert_eq!(Outcome::from(TrialStatus::TimedOut), Outcome::TimedOut);
    }

    #[test]
    fn steps_csv_reads_back_row_for_row() {
        let mut trace = Trace::new(7, 3);
        trace.stamp(Stamp::SimPublish);
        let command = Command {
            trace,
            velocity: [0.25, -0.125],
            gamma: 0.4,
            status: PlanStatus::Relaxed as u32,
            active_components: 2,
            qp_iterations: 1,
            solve_ns: 812_000,
            solver_iterations: 13,
            ..Default::default()
        };
        let rows = [
            StepRow { seq: 7, position: [1.5, -2.0], heading: 0.1, command, missed: false },
            StepRow {
                seq: 8,
                position: [1.6, -1.9],
                heading: 0.2,
                command: missed_command(8, 3),
                missed: true,
            },
        ];
        let back = read_steps_csv(&steps_csv(&rows)).unwrap();
        assert_eq!(back.len(), 2);
        let (a, b) = (&back[0], &back[1]);
        assert_eq!((a.seq, a.position, a.heading, a.velocity), (7, [1.5, -2.0], 0.1, [0.25, -0.125]));
        assert_eq!((a.components, a.gamma, a.status), (2, 0.4, StepStatus::Relaxed));
        assert_eq!((a.qp_iterations, a.solve_ns, a.solver_iterations), (1, 812_000, 13));
        assert_eq!(a.stamps_ns, command.trace.stamps_ns);
        assert_eq!((b.status, b.velocity), (StepStatus::Missed, [0.0, 0.0]));
        for st in StepStatus::ALL {
            assert_eq!(StepStatus::parse(st.name()), Some(st));
        }
        let bad = steps_csv(&rows).replace(",relaxed,", ",solvedish,");
        assert!(read_steps_csv(&bad).unwrap_err().contains("status"), "{:?}", read_steps_csv(&bad));
        // A cut line or a foreign header is an error naming where.
        let mut text = steps_csv(&rows);
        text.truncate(text.len() - 30);
        assert!(read_steps_csv(&text).unwrap_err().contains("line 3"), "{:?}", read_steps_csv(&text));
        assert!(read_steps_csv("seq,x\n1,2\n").unwrap_err().contains("header"));
    }
}
