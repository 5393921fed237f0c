//! `gmipc calibrate`: choose a model's covariance scale on closed-loop trials it drives itself
//! (gmipc_eval::recalibrate) and write it into the sidecar. The weights are not touched; the
//! previous calibration is kept in the sidecar beside the new one.

use std::path::PathBuf;

use gmipc_eval::recalibrate::{CLOSED_LOOP_BASE, Request, recalibrate};
use gmipc_ipc::persist;
use gmipc_sim::Scenario;
use serde_json::json;

use crate::Failure;

#[derive(clap::Args)]
pub struct Args {
    /// The model (.safetensors) whose sidecar gets the new scale.
    #[arg(long, value_name = "MODEL.safetensors")]
    model: PathBuf,
    #[arg(long, help = crate::scene_cmd::SCENARIO_HELP)]
    scenario: Scenario,
    /// Closed-loop trials per round (two threads).
    #[arg(long, default_value_t = 40)]
    trials: usize,
    /// First scene seed: its own range, apart from training data and evaluation seeds.
    #[arg(long, default_value_t = CLOSED_LOOP_BASE)]
    seed: u64,
    /// A new step should be valid (>= QUANTILE of its V_t covered) with probability at least
    /// 1 - EPSILON.
    #[arg(long, default_value_t = 0.02)]
    epsilon: f64,
    #[arg(long, default_value_t = 0.95, value_name = "QUANTILE")]
    quantile: f64,
    /// Also bound the mean missed fraction of V_t over served steps at MISS (conformal risk
    /// control: inclusion >= 1 - MISS in expectation); 0 turns it off. Steps with an empty map
    /// (nothing served) are counted apart and set neither scale.
    #[arg(long, default_value_t = 0.005, value_name = "MISS")]
    miss: f64,
    /// Rounds at most (each drives at the previous round's scale).
    #[arg(long, default_value_t = 3)]
    rounds: usize,
    /// Stop when a round's factor is within this of 1.
    #[arg(long, default_value_t = 0.05)]
    tolerance: f64,
    /// The planner's gamma while driving: as `gmipc eval` (auto = fixed for K <= 2).
    #[arg(long, default_value = "auto", value_parser = ["auto", "adaptive", "fixed"])]
    gamma: String,
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Slot heads: serve a cluster's components from this keep weight on (the sidecar's
    /// `serve_weight`), calibrated and written together with the scale.
    #[arg(long, value_name = "W")]
    serve_weight: Option<f64>,
    /// Print the scale, write nothing.
    #[arg(long)]
    dry_run: bool,
}

pub fn run(a: Args) -> Result<(), Failure> {
    let info = persist::load_info(&a.model).map_err(Failure::input)?;
    if !(a.tolerance >= 0.0) || a.rounds == 0 {
        return Err(Failure::input("--rounds must be at least 1 and --tolerance at least 0"));
    }
    if !(a.miss >= 0.0 && a.miss < 1.0) {
        return Err(Failure::input(format!("--miss must be in [0, 1), got {}", a.miss)));
    }
    if !(a.epsilon > 0.0 && a.epsilon < 1.0) || !(0.0..=1.0).contains(&a.quantile) {
        return Err(Failure::input(format!(
            "--epsilon must be in (0, 1) and --quantile in [0, 1], got {} and {}",
            a.epsilon, a.quantile
        )));
    }
    if a.serve_weight.is_some_and(|w| !(0.0..1.0).contains(&w)) {
        return Err(Failure::input(format!("--serve-weight must be in [0, 1), got {:?}", a.serve_weight)));
    }
    // A new serve weight is tried on a copy, so a failed calibration leaves the model as it was.
    shared_types::files::sweep_stale_scratch("gmipc-calibrate-serve");
    let scratch = std::env::temp_dir().join(format!("gmipc-calibrate-serve-{}", std::process::id()));
    let driven = match a.serve_weight {
        Some(w) => {
            let copy = scratch.join("model.safetensors");
            std::fs::create_dir_all(&scratch)
                .and_then(|_| std::fs::copy(&a.model, &copy).map(|_| ()))
                .map_err(|e| Failure::runtime(format!("cannot copy {}: {e}", a.model.display())))?;
            let trial = persist::ModelInfo { serve_weight: Some(w), ..info.clone() };
            persist::save_info(&trial, &copy).map_err(Failure::runtime)?;
            copy
        }
        None => a.model.clone(),
    };
    let info = persist::ModelInfo { serve_weight: a.serve_weight.or(info.serve_weight), ..info };
    let result = calibrate(&a, &driven, info);
    let _ = std::fs::remove_dir_all(&scratch);
    result
}

fn calibrate(a: &Args, driven: &std::path::Path, info: persist::ModelInfo) -> Result<(), Failure> {
    let spec = crate::eval_cmd::spec(
        &a.model.to_string_lossy(),
        a.scenario,
        a.trials,
        a.seed,
        &a.config,
        &a.gamma,
        false,
    )?;
    let req = Request {
        model: driven,
        scenario: a.scenario,
        seeds: a.seed..a.seed + a.trials as u64,
        config: &spec.config,
        point_quantile: a.quantile,
        epsilon: a.epsilon,
        max_rounds: a.rounds,
        tolerance: a.tolerance,
        miss: (a.miss > 0.0).then_some(a.miss),
    };
    println!(
        "closed-loop calibration of {} on {} ({} trials per round, seeds {}..{}), scale now {:.3}",
        a.model.display(),
        a.scenario.as_str(),
        a.trials,
        a.seed,
        a.seed + a.trials as u64,
        info.cov_scale
    );
    let trials = a.trials;
    let (scale, rounds) = recalibrate(&req, |r, done| eprint!("\rround {r}: trial {done}/{trials}      "))
        .map_err(Failure::runtime)?;
    eprintln!();
    println!(
        "{:>5} {:>8} {:>8} {:>8} {:>6} {:>7} {:>7} {:>9} {:>17} {:>9}",
        "round",
        "scale",
        "factor",
        "next",
        "goals",
        "steps",
        "uncov",
        "valid_in",
        "(trials' 95 %)",
        "incl_in"
    );
    for (i, r) in rounds.iter().enumerate() {
        let c = &r.calibration;
        println!(
            "{:>5} {:>8.3} {:>8.3} {:>8.3} {:>6} {:>7} {:>7} {:>8.1}% {:>17} {:>9.4}",
            i + 1,
            r.scale_in,
            r.factor,
            r.scale_out,
            format!("{}/{}", r.goals, r.trials),
            c.samples,
            c.uncoverable,
            100.0 * c.valid_before,
            format!("{:.1}-{:.1} %", 100.0 * r.valid_before_trials95[0], 100.0 * r.valid_before_trials95[1]),
            c.inclusion_before
        );
    }
    let settled = rounds.last().is_some_and(|r| (r.factor - 1.0).abs() <= a.tolerance);
    if !settled {
        println!("note: the factor did not settle within {} in {} rounds", a.tolerance, a.rounds);
    }
    if a.dry_run {
        println!(
            "covariance scale {scale:.3} (dry run: {} unchanged)",
            persist::sidecar_path(&a.model).display()
        );
        return Ok(());
    }
    let calibration = json!({
        "method": "split conformal on closed-loop trials driven by the model",
        "scenario": a.scenario.as_str(),
        "seeds": [a.seed, a.seed + a.trials as u64],
        "point_quantile": a.quantile,
        "epsilon": a.epsilon,
        "settled": settled,
        // The guard adds ellipses under the learned sets, so a scale holds for the reach it was found with.
        "near_guard_m": spec.config.ipc.near_guard_m,
        "rounds": rounds,
        "before": { "cov_scale": info.cov_scale, "calibration": info.calibration },
    });
    let out = persist::ModelInfo { cov_scale: scale, calibration: Some(calibration), ..info };
    persist::save_info(&out, &a.model).map_err(Failure::runtime)?;
    println!("covariance scale {scale:.3}; wrote {}", persist::sidecar_path(&a.model).display());
    Ok(())
}
