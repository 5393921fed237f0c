//! `bench planner`'s replay row: the mixtures a model served in one closed-loop trial, played
//! back through a fresh planner with its memory on, so the QPs are the ones the pipeline solves
//! (barrier counts and ellipse sizes as served), not synthetic ones.

use gmipc_eval::runner::run_trial;
use gmipc_ipc::{Provider, ProviderKind};
use gmipc_planner::Planner;
use gmipc_sim::{Scenario, Scene};
use gpu_kernels::Compute;
use shared_types::Mixture;
use shared_types::config::{ComputePolicy, Config};

use crate::Failure;

/// What one replay measured.
pub struct Replay {
    pub ms: Vec<f64>,
    /// Barriers in the QP per step.
    pub barriers: Vec<usize>,
    /// clarabel iterations per step (all SQP iterations together).
    pub solver_iterations: Vec<u32>,
    /// Per step, ms: the guide, linearising, the QP solves.
    pub parts: [Vec<f64>; 3],
    pub fallbacks: u64,
}

/// The mixtures `provider` served in the closed-loop trial of `scenario` and `seed`.
pub fn recorded(
    provider: &ProviderKind,
    scenario: Scenario,
    seed: u64,
    config: &Config,
) -> Result<Vec<Mixture>, Failure> {
    let p = Provider::new(provider.clone(), config).map_err(Failure::input)?;
    let compute = Compute::new(ComputePolicy::Cpu).map_err(|e| Failure::runtime(e.to_string()))?;
    Ok(run_trial(Scene::generate(scenario, seed), config, p, compute, seed).mixtures)
}

/// Every mixture through one planner, step after step, as the planner stage would see them.
pub fn replay(mixtures: &[Mixture], config: &Config) -> Replay {
    let mut planner = Planner::new(config);
    let mut r = Replay {
        ms: Vec::new(),
        barriers: Vec::new(),
        solver_iterations: Vec::new(),
        parts: [Vec::new(), Vec::new(), Vec::new()],
        fallbacks: 0,
    };
    for m in mixtures {
        let plan = planner.plan(&m.robot, m.active());
        r.ms.push(plan.solve_ns as f64 / 1e6);
        r.barriers.push(plan.ellipses);
        r.solver_iterations.push(plan.solver_iterations);
        for (v, ns) in r.parts.iter_mut().zip([plan.guide_ns, plan.linearise_ns, plan.qp_ns]) {
            v.push(ns as f64 / 1e6);
        }
    }
    r.fallbacks = planner.fallbacks();
    r
}
