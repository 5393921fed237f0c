//! `gmipc eval validity|confidence|nav`: the paper's evaluations on held-out scenes, the model
//! under test driving (closed loop). The metrics live in gmipc_eval::evaluate.

use std::path::PathBuf;

use gmipc_eval::datagen::EVALUATION_BASE;
use gmipc_eval::evaluate::{self, Spec};
use gmipc_eval::runner::Trial;
use gmipc_eval::write::write_json;
use gmipc_ipc::ProviderKind;
use gmipc_sim::Scenario;
use gpu_kernels::Compute;
use serde_json::Value;
use shared_types::config::GammaMode;

use crate::Failure;
use crate::scene_cmd::load_config;

#[derive(clap::Subcommand)]
pub enum Eval {
    /// Inclusion rate, stepwise validity, compactness, area ratio, precision and the Lemma 1
    /// bound (validity.json).
    Validity(EvalArgs),
    /// Solved confidence at equal union area, Table IV (confidence.json).
    Confidence(EvalArgs),
    /// Navigation: success, steps, path length, efficiency, control time (nav.json).
    Nav(EvalArgs),
}

#[derive(clap::Args)]
pub struct EvalArgs {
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
    /// The planner's gamma: fixed (the paper's Ellip baselines), adaptive (GM-IPC) or auto =
    /// fixed for models with one or two components, else adaptive.
    #[arg(long, default_value = "auto", value_parser = ["auto", "adaptive", "fixed"])]
    gamma: String,
    /// validity only: also write confidence.json from the same trials (what `gmipc reproduce`
    /// does, so Tables I and IV share their trials).
    #[arg(long)]
    with_confidence: bool,
    /// Directory for the JSON file.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

/// The evaluation spec of the arguments (also used by `gmipc reproduce`).
pub fn spec(
    model: &str,
    scenario: Scenario,
    trials: usize,
    seed: u64,
    config: &Option<PathBuf>,
    gamma: &str,
    open_loop: bool,
) -> Result<Spec, Failure> {
    let mut config = load_config(config)?;
    let kind: ProviderKind = model.parse().map_err(Failure::input)?;
    let components = match &kind {
        ProviderKind::Model(p) => {
            Some(gmipc_ipc::persist::load_info(p).map_err(Failure::input)?.architecture.components)
        }
        _ => None,
    };
    config.planner.gamma_mode = match gamma {
        "fixed" => GammaMode::Fixed,
        "adaptive" => GammaMode::Adaptive,
        _ if components.is_some_and(|k| k <= 2) => GammaMode::Fixed,
        _ => config.planner.gamma_mode,
    };
    if trials == 0 {
        return Err(Failure::input("--trials must be at least 1"));
    }
    Ok(Spec { kind, scenario, trials, seed, config, open_loop })
}

fn progress(trials: usize) -> impl FnMut(usize, &Trial) {
    move |k, t| eprint!("\rtrial {}/{trials}: {} ({} steps)      ", k + 1, t.result.status, t.result.steps)
}

/// Writes `doc` as DIR/NAME.
pub fn save(out: &std::path::Path, name: &str, doc: &Value) -> Result<PathBuf, Failure> {
    std::fs::create_dir_all(out)
        .map_err(|e| Failure::runtime(format!("cannot create {}: {e}", out.display())))?;
    let path = out.join(name);
    write_json(&path, doc).map_err(|e| Failure::runtime(format!("cannot write {}: {e}", path.display())))?;
    Ok(path)
}

pub fn compute() -> Result<Compute, Failure> {
    let c = Compute::from_env(shared_types::config::ComputePolicy::Auto)
        .map_err(|e| Failure::runtime(e.to_string()))?;
    if let Some(w) = &c.report().warning {
        eprintln!("warning: {w}");
    }
    Ok(c)
}

pub fn run(e: Eval) -> Result<(), Failure> {
    let (a, which) = match e {
        Eval::Validity(a) => (a, "validity"),
        Eval::Confidence(a) => (a, "confidence"),
        Eval::Nav(a) => (a, "nav"),
    };
    let spec = spec(&a.model, a.scenario, a.trials, a.seed, &a.config, &a.gamma, a.driver == "oracle")?;
    let doc = match which {
        "validity" if a.with_confidence => {
            evaluate::validity_and_confidence(&spec, &mut compute()?, progress(a.trials)).and_then(
                |(v, c)| {
                    let path = save(&a.out, "confidence.json", &c).map_err(|f| f.message)?;
                    println!("{}", summary("confidence", &c));
                    println!("wrote {}", path.display());
                    Ok(v)
                },
            )
        }
        "validity" => evaluate::validity(&spec, &mut compute()?, progress(a.trials)),
        "confidence" => evaluate::confidence(&spec, &mut compute()?, progress(a.trials)),
        _ => evaluate::nav(&spec, progress(a.trials)),
    }
    .map_err(Failure::runtime)?;
    eprintln!();
    let mut doc = doc;
    if let Some(rows) = doc.as_object_mut().and_then(|o| o.remove("area_steps")) {
        let path = a.out.join("validity_steps.csv");
        let mut csv = evaluate::STEP_COLUMNS.join(",") + "\n";
        for r in rows.as_array().into_iter().flatten() {
            let cells: Vec<String> = r
                .as_array()
                .into_iter()
                .flatten()
                .map(|v| v.as_f64().map_or("".into(), |x| format!("{x}")))
                .collect();
            csv.push_str(&(cells.join(",") + "\n"));
        }
        std::fs::create_dir_all(&a.out)
            .map_err(|e| Failure::runtime(format!("cannot create {}: {e}", a.out.display())))?;
        gmipc_eval::write::atomic_write(&path, csv.as_bytes())
            .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", path.display())))?;
        println!("wrote {} (the sampled steps of the all-steps area figures)", path.display());
    }
    let path = save(&a.out, &format!("{which}.json"), &doc)?;
    println!("{}", summary(which, &doc));
    println!("wrote {}", path.display());
    Ok(())
}

/// One line of the figures that matter.
pub fn summary(which: &str, d: &Value) -> String {
    let f = |k: &str| d[k].as_f64().unwrap_or(f64::NAN);
    let head = format!(
        "{} on {} ({} trials)",
        d["model"].as_str().unwrap_or("?"),
        d["scenario"].as_str().unwrap_or("?"),
        d["trials"]
    );
    match which {
        "validity" => format!(
            "{head}: inclusion all {:.4}, final {:.4}; valid steps all {:.1} %, final {:.1} %; area ratio all steps median {:.2} (p90 {:.2}), spurious {:.3}; compactness {:.3}/m^2, area ratio {:.2}, precision {:.3}; Lemma 1 bound {:.4} (measured miscoverage {:.4})",
            f("inclusion_all"),
            f("inclusion_final"),
            f("valid_steps_all_pct"),
            f("valid_steps_final_pct"),
            f("area_ratio_all_median"),
            f("area_ratio_all_p90"),
            f("spurious_area_fraction_all_mean"),
            f("compactness_final_mean"),
            f("area_ratio_final_mean"),
            f("precision_final_mean"),
            d["lemma1"]["bound"].as_f64().unwrap_or(f64::NAN),
            d["lemma1"]["measured_miscoverage"].as_f64().unwrap_or(f64::NAN),
        ),
        "confidence" => {
            format!("{head}: solved confidence {:.3} over {} steps", f("solved_confidence_mean"), d["steps"])
        }
        _ => format!(
            "{head}: success {:.2}, {} collisions, {} timeouts, {:.0} steps, {:.2} m, efficiency {:.3}, control {:.2} ms",
            f("success_rate"),
            d["collisions"],
            d["timeouts"],
            f("steps_mean"),
            f("path_length_mean_m"),
            f("efficiency_mean"),
            f("ctrl_ms_mean")
        ),
    }
}
