//! `gmipc eval validity|confidence|nav`: the paper's evaluations on held-out scenes, the model
//! under test driving (closed loop). The metrics live in gmipc_eval::evaluate.

use std::path::PathBuf;

use gmipc_eval::datagen::EVALUATION_BASE;
use gmipc_eval::evaluate::{self, Spec};
use gmipc_eval::report::{ConfidenceReport, NavReport, ValidityReport};
use gmipc_eval::runner::Trial;
use gmipc_eval::write::write_json;
use gmipc_ipc::ProviderKind;
use gmipc_sim::Scenario;
use gmipc_sim::record::TrialResult;
use gpu_kernels::Compute;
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
    /// Navigation: success, steps, path length, efficiency, control time (nav.json), and one row
    /// per trial (nav_trials.csv).
    Nav(EvalArgs),
}

#[derive(clap::Args)]
pub struct EvalArgs {
    /// A GM-IPC model file (.safetensors), or em, or oracle.
    #[arg(long)]
    model: String,
    #[arg(long, help = crate::scene_cmd::SCENARIO_HELP)]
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
    crate::scene_cmd::serve_config(&mut config, &kind)?;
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
pub fn save(out: &std::path::Path, name: &str, doc: &impl serde::Serialize) -> Result<PathBuf, Failure> {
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
    let written = match which {
        "validity" => {
            let (v, c) = if a.with_confidence {
                let (v, c) = evaluate::validity_and_confidence(&spec, &mut compute()?, progress(a.trials))
                    .map_err(Failure::runtime)?;
                (v, Some(c))
            } else {
                (
                    evaluate::validity(&spec, &mut compute()?, progress(a.trials))
                        .map_err(Failure::runtime)?,
                    None,
                )
            };
            eprintln!();
            if let Some(c) = c {
                let path = save(&a.out, "confidence.json", &c)?;
                println!("{}", confidence_line(&c));
                println!("wrote {}", path.display());
            }
            write_area_steps(&a.out, &v.area_steps)?;
            println!("{}", validity_line(&v.report));
            save(&a.out, "validity.json", &v.report)?
        }
        "confidence" => {
            let c =
                evaluate::confidence(&spec, &mut compute()?, progress(a.trials)).map_err(Failure::runtime)?;
            eprintln!();
            println!("{}", confidence_line(&c));
            save(&a.out, "confidence.json", &c)?
        }
        _ => {
            let n = evaluate::nav(&spec, progress(a.trials)).map_err(Failure::runtime)?;
            eprintln!();
            write_nav_trials(&a.out, &n.rows)?;
            println!("{}", nav_line(&n.report));
            save(&a.out, "nav.json", &n.report)?
        }
    };
    println!("wrote {}", written.display());
    Ok(())
}

/// validity_steps.csv: the sampled steps of the all-steps area figures.
fn write_area_steps(out: &std::path::Path, rows: &[[f64; 7]]) -> Result<(), Failure> {
    let lines = rows.iter().map(|r| r.iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(","));
    write_csv(
        out,
        "validity_steps.csv",
        &evaluate::STEP_COLUMNS,
        lines,
        "the sampled steps of the all-steps area figures",
    )
}

/// nav_trials.csv: one row per trial, so that a low mean can be traced to its trials.
fn write_nav_trials(out: &std::path::Path, rows: &[TrialResult]) -> Result<(), Failure> {
    let lines = rows.iter().map(|r| {
        format!(
            "{},{},{},{},{},{}",
            r.seed,
            r.status,
            r.steps,
            r.path_length_m,
            r.path_efficiency.unwrap_or(f64::NAN),
            r.fallback_steps
        )
    });
    write_csv(out, "nav_trials.csv", &evaluate::NAV_COLUMNS, lines, "one row per trial")
}

fn write_csv(
    out: &std::path::Path,
    name: &str,
    columns: &[&str],
    lines: impl Iterator<Item = String>,
    what: &str,
) -> Result<(), Failure> {
    let path = out.join(name);
    let mut csv = columns.join(",") + "\n";
    for l in lines {
        csv.push_str(&(l + "\n"));
    }
    std::fs::create_dir_all(out)
        .map_err(|e| Failure::runtime(format!("cannot create {}: {e}", out.display())))?;
    gmipc_eval::write::atomic_write(&path, csv.as_bytes())
        .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", path.display())))?;
    println!("wrote {} ({what})", path.display());
    Ok(())
}

fn or_nan(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

/// One line of the figures that matter.
pub fn validity_line(d: &ValidityReport) -> String {
    format!(
        "{} on {} ({} trials): inclusion all {:.4}, final {:.4}; valid steps all {:.1} % (trials' 95 % interval {:.1}-{:.1}), final {:.1} %; area ratio all steps median {:.2} (p90 {:.2}), spurious {:.3}; compactness {:.3}/m^2, area ratio {:.2}, precision {:.3}; Lemma 1 bound {:.4} (measured miscoverage {:.4})",
        d.model,
        d.scenario,
        d.trials,
        d.inclusion_all,
        d.inclusion_final,
        d.valid_steps_all_pct,
        d.valid_steps_all_pct_trials95[0],
        d.valid_steps_all_pct_trials95[1],
        d.valid_steps_final_pct,
        or_nan(d.area_ratio_all_median),
        or_nan(d.area_ratio_all_p90),
        or_nan(d.spurious_area_fraction_all_mean),
        d.compactness_final_mean,
        d.area_ratio_final_mean,
        d.precision_final_mean,
        d.lemma1.bound,
        d.lemma1.measured_miscoverage,
    )
}

pub fn confidence_line(d: &ConfidenceReport) -> String {
    format!(
        "{} on {} ({} trials): solved confidence {:.3} over {} steps",
        d.model, d.scenario, d.trials, d.solved_confidence_mean, d.steps
    )
}

pub fn nav_line(d: &NavReport) -> String {
    format!(
        "{} on {} ({} trials): success {:.2}, {} collisions, {} timeouts, {:.0} steps, {:.2} m, efficiency {:.3}, control {:.2} ms",
        d.model,
        d.scenario,
        d.trials,
        d.success_rate,
        d.collisions,
        d.timeouts,
        or_nan(d.steps_mean),
        or_nan(d.path_length_mean_m),
        or_nan(d.efficiency_mean),
        d.ctrl_ms_mean
    )
}
