//! The in-process trial runner: the four stage cores called step for step exactly as the four
//! processes call them, without a bus. Data generation and evaluation use it for speed; a test
//! checks that the processes produce the same trajectory.

use gmipc_ipc::Provider;
use gmipc_perception::Perception;
use gmipc_planner::Planner;
use gmipc_sim::record::{StepRow, TrialResult};
use gmipc_sim::{Scene, Simulator, TrialStatus};
use gpu_kernels::Compute;
use shared_types::config::Config;
use shared_types::stage::{IpcRole, PerceptionRole, PlannerRole};
use shared_types::{Mixture, OccupancyHeader, Point2, Stamp, TruthHeader};

/// One trial's record.
pub struct Trial {
    pub rows: Vec<StepRow>,
    pub result: TrialResult,
    /// The mixture of every step.
    pub mixtures: Vec<Mixture>,
    /// Cells occupied in any step's map.
    pub seen: Vec<u8>,
    /// Wall time of each step's control computation (mixture provider + MPC), ms.
    pub ctrl_ms: Vec<f64>,
}

/// What one step saw, for callers that record training data or metrics.
pub struct StepView<'a> {
    pub seq: u64,
    pub map: &'a OccupancyHeader,
    pub cells: &'a [u8],
    pub truth: &'a TruthHeader,
    pub truth_points: &'a [Point2],
    pub mixture: &'a Mixture,
}

pub fn run_trial(
    scene: Scene,
    config: &Config,
    mut provider: Provider,
    compute: Compute,
    trial: u64,
) -> Trial {
    run_trial_with(scene, config, &mut provider, compute, trial, |_, u| u, |_, _| {})
}

/// `run_trial` with hooks: `perturb(seq, command)` gives the velocity actually applied (the
/// data-collection controller adds exploration noise there), `on_step` sees each step. The
/// provider keeps nothing from one trial to the next, so callers load it once for many.
pub fn run_trial_with(
    scene: Scene,
    config: &Config,
    provider: &mut Provider,
    compute: Compute,
    trial: u64,
    perturb: impl FnMut(u64, [f64; 2]) -> [f64; 2],
    on_step: impl FnMut(&Simulator, StepView<'_>),
) -> Trial {
    let mut perception = Perception::new(config, compute);
    let mut planner = Planner::new(config);
    run_trial_stages(scene, config, &mut perception, provider, &mut planner, trial, perturb, on_step)
}

/// The trial with any three message stages (the roles of shared_types::stage), called step
/// for step as their processes would be: a replacement Rust stage is evaluated in-process the
/// same way as the stock one.
#[allow(clippy::too_many_arguments)]
pub fn run_trial_stages(
    scene: Scene,
    config: &Config,
    perception: &mut impl PerceptionRole,
    provider: &mut impl IpcRole,
    planner: &mut impl PlannerRole,
    trial: u64,
    mut perturb: impl FnMut(u64, [f64; 2]) -> [f64; 2],
    mut on_step: impl FnMut(&Simulator, StepView<'_>),
) -> Trial {
    let mut sim = Simulator::new(scene.clone(), config, trial);
    let grid = perception.grid();
    let mut cells = vec![0u8; grid.len()];
    let mut seen = vec![0u8; grid.len()];
    let mut header = OccupancyHeader::default();
    let (mut rows, mut mixtures, mut ctrl_ms) = (Vec::new(), Vec::new(), Vec::new());
    while sim.status() == TrialStatus::Running {
        sim.observe();
        let mut cloud = sim.cloud_header();
        cloud.trace.stamp(Stamp::SimPublish);
        cells.fill(0);
        perception.perceive(&cloud, sim.cloud(), &mut header, &mut cells);
        let truth_header = sim.truth_header();
        let truth = provider.needs_truth().then_some((&truth_header, sim.truth_points()));
        let started = std::time::Instant::now();
        let mixture = provider.provide(&header, &cells, truth);
        let (command, _) = planner.plan(&mixture);
        ctrl_ms.push(started.elapsed().as_secs_f64() * 1e3);
        on_step(
            &sim,
            StepView {
                seq: sim.step(),
                map: &header,
                cells: &cells,
                truth: &truth_header,
                truth_points: sim.truth_points(),
                mixture: &mixture,
            },
        );
        for (s, &c) in seen.iter_mut().zip(&cells) {
            *s |= c;
        }
        rows.push(StepRow {
            seq: sim.step(),
            position: sim.robot().position,
            heading: sim.robot().heading,
            command,
            missed: false,
        });
        mixtures.push(mixture);
        let u = perturb(sim.step(), [command.velocity[0] as f64, command.velocity[1] as f64]);
        sim.apply(u);
    }
    let result = TrialResult::new(&scene, sim.status(), &rows, sim.path_length(), sim.robot().position);
    Trial { rows, result, mixtures, seen, ctrl_ms }
}
