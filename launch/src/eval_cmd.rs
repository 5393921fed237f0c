//! `gmipc eval validity`: closed-loop trials with the model under test driving, measuring how
//! much of the true footprint V_t its 95 % ellipses contain (paper Sec. IV-C).

use std::path::PathBuf;

use gmipc_eval::datagen::EVALUATION_BASE;
use gmipc_eval::metrics::{inclusion_rate, wilson};
use gmipc_eval::runner::run_trial_with;
use gmipc_eval::write::write_json;
use gmipc_ipc::{Provider, ProviderKind};
use gmipc_sim::{Scenario, Scene};
use gpu_kernels::Compute;
use serde_json::json;

use crate::Failure;
use crate::scene_cmd::load_config;

#[derive(clap::Subcommand)]
pub enum Eval {
    /// Inclusion rate and stepwise validity of a mixture provider in closed loop.
    Validity(ValidityArgs),
}

#[derive(clap::Args)]
pub struct ValidityArgs {
    /// A GM-IPC model file (.safetensors), or em, or oracle.
    #[arg(long)]
    model: String,
    #[arg(long)]
    scenario: Scenario,
    #[arg(long, default_value_t = 20)]
    trials: usize,
    /// First scene seed (default: the evaluation range, disjoint from all training seeds).
    #[arg(long, default_value_t = EVALUATION_BASE)]
    seed: u64,
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Who drives: the model under test (closed loop, the paper's protocol) or the oracle
    /// (the data-collection controller, without noise), which measures the model on the states
    /// the training data came from.
    #[arg(long, default_value = "model", value_parser = ["model", "oracle"])]
    driver: String,
    /// Directory for validity.json.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

pub fn run(e: Eval) -> Result<(), Failure> {
    match e {
        Eval::Validity(a) => validity(a),
    }
}

fn validity(args: ValidityArgs) -> Result<(), Failure> {
    let config = load_config(&args.config)?;
    let kind: ProviderKind = args.model.parse().map_err(Failure::input)?;
    let tau = gmipc_planner::chi2_2(config.ipc.rho);
    let (mut all, mut finals) = (Vec::new(), Vec::new());
    let mut outcomes = Vec::new();
    for k in 0..args.trials {
        let seed = args.seed + k as u64;
        let mut tested = Provider::new(kind.clone(), &config).map_err(Failure::input)?;
        let open_loop = args.driver == "oracle";
        let driver = if open_loop { ProviderKind::Oracle } else { kind.clone() };
        let driver = Provider::new(driver, &config).map_err(Failure::input)?;
        let compute = Compute::new(shared_types::config::ComputePolicy::Cpu)
            .map_err(|e| Failure::runtime(e.to_string()))?;
        let mut trial_rates = Vec::new();
        let t = run_trial_with(
            Scene::generate(args.scenario, seed),
            &config,
            driver,
            compute,
            seed,
            |_, u| u,
            |_, s| {
                if s.truth_points.is_empty() {
                    return;
                }
                let rate = if open_loop {
                    let m = tested.mixture(s.map, s.cells, Some((s.truth, s.truth_points)));
                    inclusion_rate(m.active(), s.truth_points, tau)
                } else {
                    inclusion_rate(s.mixture.active(), s.truth_points, tau)
                };
                trial_rates.push(rate);
            },
        );
        eprint!("\rtrial {}/{}: {} ({} steps)      ", k + 1, args.trials, t.result.status, t.result.steps);
        if let Some(&last) = trial_rates.last() {
            finals.push(last);
        }
        all.extend(trial_rates);
        outcomes.push(t.result.status.clone());
    }
    eprintln!();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let valid = |v: &[f64]| v.iter().filter(|&&r| r >= 0.95).count();
    let (va, vf) = (valid(&all), valid(&finals));
    let doc = json!({
        "model": args.model, "scenario": args.scenario.as_str(), "seed": args.seed, "driver": args.driver,
        "inclusion_final": mean(&finals),
        "inclusion_all": mean(&all),
        "valid_steps_final_pct": 100.0 * vf as f64 / finals.len().max(1) as f64,
        "valid_steps_final_pct_wilson95": wilson(vf, finals.len()).map(|v| 100.0 * v),
        "valid_steps_all_pct": 100.0 * va as f64 / all.len().max(1) as f64,
        "valid_steps_all_pct_wilson95": wilson(va, all.len()).map(|v| 100.0 * v),
        "trials": args.trials,
        "steps": all.len(),
        "outcomes": outcomes,
    });
    std::fs::create_dir_all(&args.out)
        .map_err(|e| Failure::runtime(format!("cannot create {}: {e}", args.out.display())))?;
    let path = args.out.join("validity.json");
    write_json(&path, &doc).map_err(|e| Failure::runtime(format!("cannot write {}: {e}", path.display())))?;
    println!(
        "{} on {} ({} trials, {} steps with V_t): inclusion all {:.4}, final {:.4}; valid steps all {:.1} %, final {:.1} %",
        args.model,
        args.scenario,
        args.trials,
        all.len(),
        mean(&all),
        mean(&finals),
        doc["valid_steps_all_pct"].as_f64().unwrap_or(0.0),
        doc["valid_steps_final_pct"].as_f64().unwrap_or(0.0)
    );
    println!("wrote {}", path.display());
    Ok(())
}
