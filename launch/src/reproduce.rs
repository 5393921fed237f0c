//! `gmipc reproduce`: the paper's Experiments section end to end (data, every model, every
//! evaluation, Tables I-IV as Markdown and CSV, figures as PNG). Each piece of work is this
//! very program run as a child (`gmipc datagen|train|eval ...`) with its own log, two at a
//! time (the machine has two cores); a failed job stops the run and names its log.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Instant;

use gmipc_eval::datagen::EVALUATION_BASE;

use crate::Failure;
use crate::resume::Done;
use crate::tables;

#[derive(clap::Args)]
pub struct Args {
    /// A small version (a few trials and one epoch everywhere) that checks the whole chain.
    #[arg(long)]
    quick: bool,
    /// About the sizes the shipped models/ were made with: 150 oracle-driven and 150 DAgger
    /// trials per scenario, Ellip baselines 12 epochs, calibration 160 closed-loop trials x 4
    /// rounds at epsilon 0.015 (several hours on two cores, not timed). The default is the same
    /// recipe at 60 + 60 trials (mixed 100 + 100) and 160 x 3 calibration trials at 0.02.
    #[arg(long, conflicts_with_all = ["quick", "models"])]
    shipped_sizes: bool,
    /// Output directory: data/, models/, eval/, logs/, tables/, figures/.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Use the models in this directory (for example the shipped models/) instead of
    /// generating data and training.
    #[arg(long, value_name = "DIR")]
    models: Option<PathBuf>,
    /// Jobs run at once.
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    /// Closed-loop trials per round of each model's `gmipc calibrate` (default and
    /// `--shipped-sizes` 160, `--quick` 2).
    #[arg(long, value_name = "N")]
    calibration_trials: Option<usize>,
    /// Rounds at most of each `gmipc calibrate` (default 3; `--shipped-sizes` 4, `--quick` 1).
    #[arg(long, value_name = "N")]
    calibration_rounds: Option<usize>,
    /// Epsilon of each `gmipc calibrate`: a new step should be valid with probability at
    /// least 1 - EPSILON (default 0.02; `--shipped-sizes` 0.015, `--quick` 0.5; the mean missed
    /// fraction of V_t is also held at 0.008).
    #[arg(long, value_name = "EPSILON")]
    calibration_epsilon: Option<f64>,
    /// Go on with a run in --out that stopped (a failed job, a killed shell): the jobs it
    /// finished (logs/done.txt) are not run again. Refused when --out was made with other
    /// flags.
    #[arg(long)]
    resume: bool,
    /// Only these models (comma-separated file stems, e.g. gm-ipc-mixed,ellip-1-mixed) and
    /// what they need: their data, DAgger round, training, calibration, evaluations and run
    /// figure, with the oracle and em rows of their scenarios measured beside them. The
    /// tables show "-" for the rest.
    #[arg(long, value_name = "MODEL,...", value_delimiter = ',')]
    only: Vec<String>,
}

/// What a run's jobs depend on: `--resume` goes on only with the same.
fn signature(a: &Args) -> String {
    format!(
        "gmipc reproduce{}{}{}{}{}{}{}",
        if a.quick { " --quick" } else { "" },
        if a.shipped_sizes { " --shipped-sizes" } else { "" },
        a.models.as_ref().map(|m| format!(" --models {}", m.display())).unwrap_or_default(),
        a.calibration_trials.map(|n| format!(" --calibration-trials {n}")).unwrap_or_default(),
        a.calibration_rounds.map(|n| format!(" --calibration-rounds {n}")).unwrap_or_default(),
        a.calibration_epsilon.map(|e| format!(" --calibration-epsilon {e}")).unwrap_or_default(),
        if a.only.is_empty() { String::new() } else { format!(" --only {}", a.only.join(",")) },
    )
}

pub const SCENARIOS: [&str; 4] = ["chair", "sofa", "multi-sofa", "mixed"];

/// The protocol's sizes (issue "Reproduce the paper"; docs/BENCHMARKS.md has the measured
/// times of earlier recipes).
struct Sizes {
    data_trials: usize,
    /// Mixed's own: its 60 + 60-trial file fell under the validity bar (docs/RESULTS.md,
    /// session 23: 95.3 % valid steps; 100 + 100 trials 97.2-97.5 %).
    mixed_data_trials: usize,
    /// Epochs of the slot-head (GM-IPC) and attention-head (Ellip) models.
    epochs: usize,
    attention_epochs: usize,
    validity_trials: usize,
    nav_trials: usize,
    /// `gmipc calibrate`: closed-loop trials per round, rounds at most, epsilon, miss target
    /// (0: none; a few trials are too few for one).
    calibration: (usize, usize, f64, f64),
}

impl Sizes {
    /// Oracle-driven (and as many DAgger) trials of scenario `s`'s data.
    fn trials_of(&self, s: &str) -> usize {
        if s == "mixed" { self.mixed_data_trials } else { self.data_trials }
    }
}

const FULL: Sizes = Sizes {
    data_trials: 60,
    mixed_data_trials: 100,
    epochs: 30,
    attention_epochs: 6,
    validity_trials: 20,
    nav_trials: 50,
    // 160 trials: on 40 a few hard trials set the scale, 17-29 % above the 160-trial one
    // (docs/RESULTS.md, sessions 21-23).
    calibration: (160, 3, 0.02, 0.008),
};
const SHIPPED: Sizes = Sizes {
    data_trials: 150,
    mixed_data_trials: 150,
    epochs: 30,
    attention_epochs: 12,
    validity_trials: 20,
    nav_trials: 50,
    calibration: (160, 4, 0.015, 0.008),
};
// Two trials of a one-epoch model: epsilon 0.5 so that the chain runs, not a calibration.
const QUICK: Sizes = Sizes {
    data_trials: 2,
    mixed_data_trials: 2,
    epochs: 1,
    attention_epochs: 1,
    validity_trials: 1,
    nav_trials: 1,
    calibration: (2, 1, 0.5, 0.0),
};
/// First seed of the DAgger round's data: apart from the oracle data's train, validation and
/// calibration seeds (datagen's offsets from seed 0).
const DAGGER_SEED: &str = "200";

/// A model of the paper and the recipe that trains it.
pub struct Recipe {
    /// File stem under models/.
    pub name: String,
    /// The scenario it is calibrated and evaluated on.
    pub scenario: &'static str,
    pub k: usize,
    /// Scenarios whose data (oracle-driven and DAgger) it is trained on.
    pub data: Vec<&'static str>,
    /// Extra `gmipc train` flags.
    pub flags: Vec<&'static str>,
    /// `gmipc calibrate --serve-weight` (slot heads).
    pub serve_weight: Option<&'static str>,
}

/// The GM-IPC recipe of each scenario, as the shipped files were trained (docs/RESULTS.md:
/// per-obstacle inclusion and the calibrated area from session 15, the cluster's shape for
/// chair and sofa from session 16, multi-sofa on the sofa's data too from session 17 and on
/// heights without the floor-only cells from session 18; mixed measured best without them).
fn gm_ipc_flags(scenario: &str) -> (Vec<&'static str>, Vec<&'static str>, &'static str) {
    let base = vec!["--own-obstacles", "--calibrated-area", "0.4"];
    match scenario {
        "chair" => ([base, vec!["--slot-shape"]].concat(), vec!["chair"], "0.25"),
        "sofa" => ([base, vec!["--slot-shape"]].concat(), vec!["sofa"], "0.25"),
        "multi-sofa" => (
            [base, vec!["--slot-shape", "--slot-heights", "--slot-above-floor"]].concat(),
            vec!["multi-sofa", "sofa"],
            "0.05",
        ),
        _ => (base, vec!["mixed"], "0.05"),
    }
}

/// Every model of the tables. GM-IPC has the slot head (four clusters of two components); the
/// Ellip baselines are the attention network with one or two components over everything seen,
/// on their own scenario's data (multi-sofa's GM-IPC also learns from the sofa's).
pub fn models() -> Vec<Recipe> {
    let mut v = Vec::new();
    for s in SCENARIOS {
        let (flags, data, serve) = gm_ipc_flags(s);
        let gm = |name: String, extra: &[&'static str]| Recipe {
            name,
            scenario: s,
            k: GM_IPC_K,
            data: data.clone(),
            flags: [flags.clone(), extra.to_vec()].concat(),
            serve_weight: Some(serve),
        };
        v.push(gm(format!("gm-ipc-{s}"), &[]));
        if s == "sofa" {
            v.push(gm("gm-ipc-sofa-no-nll".into(), &["--no-nll"]));
            v.push(gm("gm-ipc-sofa-no-empty".into(), &["--no-empty"]));
        }
        let ellips: &[usize] = if s == "multi-sofa" || s == "mixed" { &[1, 2] } else { &[1] };
        for &k in ellips {
            v.push(Recipe {
                name: format!("ellip-{k}-{s}"),
                scenario: s,
                k,
                data: vec![s],
                flags: vec!["--head", "attention"],
                serve_weight: None,
            });
        }
    }
    v
}

/// Components of the GM-IPC models: K_MAX, two for each of four clusters.
const GM_IPC_K: usize = 8;
/// Epochs without a better validation loss before a slot-head training stops.
const SLOT_PATIENCE: &str = "8";

struct Job {
    name: String,
    args: Vec<String>,
    after: Vec<String>,
}

fn job(name: impl Into<String>, args: &[&str], after: Vec<String>) -> Job {
    Job { name: name.into(), args: args.iter().map(|s| s.to_string()).collect(), after }
}

fn plan(a: &Args, sizes: &Sizes, models_dir: &Path) -> Vec<Job> {
    let out = a.out.display().to_string();
    let md = models_dir.display().to_string();
    let mut jobs = Vec::new();
    if a.models.is_none() {
        jobs.extend(data_jobs(a, sizes, &out));
        jobs.extend(train_jobs(a, sizes, &out, &md));
    }
    jobs.extend(eval_jobs(a, sizes, &out, &md));
    if a.only.is_empty() { jobs } else { only(jobs, &a.only) }
}

/// The jobs of `names` (models() stems) and of the references on their scenarios, with every
/// job they wait for.
fn only(jobs: Vec<Job>, names: &[String]) -> Vec<Job> {
    let recipes = models();
    let mut wanted = std::collections::BTreeSet::new();
    for r in recipes.iter().filter(|r| names.contains(&r.name)) {
        for kind in ["train", "calibrate", "validity", "nav", "figure"] {
            wanted.insert(format!("{kind} {}", r.name));
        }
        for reference in tables::REFERENCES {
            wanted.extend(["validity", "nav"].map(|kind| format!("{kind} {reference}-{}", r.scenario)));
        }
    }
    let mut open: Vec<String> = wanted.iter().cloned().collect();
    while let Some(name) = open.pop() {
        for d in jobs.iter().filter(|j| j.name == name).flat_map(|j| &j.after) {
            if wanted.insert(d.clone()) {
                open.push(d.clone());
            }
        }
    }
    jobs.into_iter().filter(|j| wanted.contains(&j.name)).collect()
}

/// `--only`'s names that are not a model of the tables, named with the ones that are.
fn check_only(names: &[String]) -> Result<(), Failure> {
    let known: Vec<String> = models().into_iter().map(|r| r.name).collect();
    match names.iter().find(|n| !known.contains(n)) {
        Some(bad) => Err(Failure::input(format!(
            "--only: no model {bad:?} in the tables; the models are {}",
            known.join(", ")
        ))),
        None => Ok(()),
    }
}

/// Each scenario's oracle-driven data, its round-0 model and the DAgger data that model drives.
fn data_jobs(a: &Args, sizes: &Sizes, out: &str) -> Vec<Job> {
    let mut jobs = Vec::new();
    for s in SCENARIOS {
        let data = format!("{out}/data/{s}");
        let n = sizes.trials_of(s).to_string();
        jobs.push(job(
            format!("datagen {s}"),
            &["datagen", "--scenario", s, "--trials", &n, "--out", &data, "--force"],
            vec![],
        ));
    }
    // One DAgger round per scenario: a first GM-IPC network trained on the oracle's data
    // drives the second data set, so every model also learns the states a learned set
    // drives into (closed loop they differ from the oracle's: docs/RESULTS.md, session 5).
    for s in SCENARIOS {
        let (data, n, e) =
            (format!("{out}/data/{s}"), sizes.trials_of(s).to_string(), sizes.epochs.to_string());
        let driver = format!("{out}/dagger/gm-ipc-{s}-round0.safetensors");
        let k = GM_IPC_K.to_string();
        let mut args = vec!["train", "--data", &data, "--components", &k, "--epochs", &e, "--out", &driver];
        args.extend(["--patience", SLOT_PATIENCE]);
        args.extend(gm_ipc_flags(s).0);
        if a.quick {
            args.push("--no-calibration");
        }
        jobs.push(job(format!("train round-0 {s}"), &args, vec![format!("datagen {s}")]));
        let dagger = format!("{out}/data/{s}-dagger");
        jobs.push(job(
            format!("datagen {s} dagger"),
            &[
                "datagen",
                "--scenario",
                s,
                "--trials",
                &n,
                "--seed",
                DAGGER_SEED,
                "--driver",
                &driver,
                "--out",
                &dagger,
                "--force",
            ],
            vec![format!("train round-0 {s}")],
        ));
    }
    jobs
}

/// Every model of the tables: trained on both data sets, then calibrated closed loop.
fn train_jobs(a: &Args, sizes: &Sizes, out: &str, md: &str) -> Vec<Job> {
    let mut jobs = Vec::new();
    for m in models() {
        let attention = m.flags.windows(2).any(|f| f == ["--head", "attention"]);
        let e = if attention { sizes.attention_epochs } else { sizes.epochs }.to_string();
        let k = m.k.to_string();
        let file = format!("{md}/{}.safetensors", m.name);
        let data: Vec<String> = m
            .data
            .iter()
            .flat_map(|d| [format!("{out}/data/{d}"), format!("{out}/data/{d}-dagger")])
            .collect();
        let mut args = vec!["train"];
        for d in &data {
            args.extend(["--data", d.as_str()]);
        }
        args.extend(["--components", &k, "--epochs", &e, "--out", &file]);
        if !attention {
            args.extend(["--patience", SLOT_PATIENCE]);
        }
        if a.quick {
            // Two calibration trials are too few for epsilon 0.02.
            args.push("--no-calibration");
        }
        args.extend(m.flags.iter().copied());
        let after = m.data.iter().map(|d| format!("datagen {d} dagger")).collect();
        jobs.push(job(format!("train {}", m.name), &args, after));
        let (trials, rounds, epsilon, miss) = sizes.calibration;
        let miss = miss.to_string();
        let (trials, rounds, epsilon) = (
            a.calibration_trials.unwrap_or(trials).to_string(),
            a.calibration_rounds.unwrap_or(rounds).to_string(),
            a.calibration_epsilon.unwrap_or(epsilon).to_string(),
        );
        let mut args = vec![
            "calibrate",
            "--model",
            &file,
            "--scenario",
            m.scenario,
            "--trials",
            &trials,
            "--rounds",
            &rounds,
            "--epsilon",
            &epsilon,
            "--miss",
            &miss,
        ];
        if let Some(w) = m.serve_weight {
            args.extend(["--serve-weight", w]);
        }
        jobs.push(job(format!("calibrate {}", m.name), &args, vec![format!("train {}", m.name)]));
    }
    jobs
}

/// The evaluations (every model and the references) and the run figures.
fn eval_jobs(a: &Args, sizes: &Sizes, out: &str, md: &str) -> Vec<Job> {
    let mut jobs = Vec::new();
    let seed = EVALUATION_BASE.to_string();
    // `gmipc eval KIND [EXTRA]` of one model on its scenario's held-out seeds.
    let eval = |kind: &str, extra: &[&str], name: &str, scenario: &str, trials: usize| {
        let (file, dir, n) =
            (format!("{md}/{name}.safetensors"), format!("{out}/eval/{name}"), trials.to_string());
        let after = if a.models.is_none() { vec![format!("calibrate {name}")] } else { vec![] };
        let mut args = vec!["eval", kind];
        args.extend_from_slice(extra);
        args.extend([
            "--model",
            &file,
            "--scenario",
            scenario,
            "--trials",
            &n,
            "--seed",
            &seed,
            "--out",
            &dir,
        ]);
        job(format!("{kind} {name}"), &args, after)
    };
    // The references, measured by the same protocol: `--model oracle|em`.
    for s in SCENARIOS {
        for r in tables::REFERENCES {
            let (dir, n) = (format!("{out}/eval/{r}-{s}"), sizes.validity_trials.to_string());
            let common = ["--model", r, "--scenario", s, "--seed", &seed, "--out", &dir];
            let mut args = vec!["eval", "validity", "--with-confidence", "--trials", &n];
            args.extend(common);
            jobs.push(job(format!("validity {r}-{s}"), &args, vec![]));
            if s == "multi-sofa" || s == "mixed" {
                let n = sizes.nav_trials.to_string();
                let mut args = vec!["eval", "nav", "--trials", &n];
                args.extend(common);
                jobs.push(job(format!("nav {r}-{s}"), &args, vec![]));
            }
        }
    }
    for m in models() {
        let (name, s) = (&m.name, m.scenario);
        jobs.push(eval("validity", &["--with-confidence"], name, s, sizes.validity_trials));
        if (s == "multi-sofa" || s == "mixed") && !name.contains("no-") {
            jobs.push(eval("nav", &[], name, s, sizes.nav_trials));
        }
    }
    // Figs. 3-5: one evaluation scene per multi-object scenario, GM-IPC against the baselines,
    // as the four processes run it (trajectory.png: footprints, perceived cells, ellipses, path).
    for s in ["multi-sofa", "mixed"] {
        for m in ["gm-ipc", "ellip-1", "ellip-2"] {
            let name = format!("{m}-{s}");
            let file = format!("{md}/{name}.safetensors");
            let dir = format!("{out}/figures/run-{name}");
            let after = if a.models.is_none() { vec![format!("calibrate {name}")] } else { vec![] };
            jobs.push(job(
                format!("figure {name}"),
                &["run", "--scenario", s, "--seed", &seed, "--ipc", &file, "--out", &dir],
                after,
            ));
        }
    }
    jobs
}

fn spawn(exe: &Path, j: &Job, logs: &Path) -> Result<Child, Failure> {
    let log_path = logs.join(format!("{}.log", j.name.replace(' ', "-")));
    let log = std::fs::File::create(&log_path)
        .map_err(|e| Failure::runtime(format!("cannot create {}: {e}", log_path.display())))?;
    let err = log.try_clone().map_err(|e| Failure::runtime(e.to_string()))?;
    Command::new(exe)
        .args(&j.args)
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(err)
        .spawn()
        .map_err(|e| Failure::runtime(format!("cannot start {}: {e}", j.name)))
}

pub fn run(a: Args) -> Result<(), Failure> {
    let sizes = if a.quick {
        &QUICK
    } else if a.shipped_sizes {
        &SHIPPED
    } else {
        &FULL
    };
    if a.calibration_trials == Some(0) || a.calibration_rounds == Some(0) {
        return Err(Failure::input("--calibration-trials and --calibration-rounds must be at least 1"));
    }
    if let Some(e) = a.calibration_epsilon.filter(|e| !(*e > 0.0 && *e < 1.0)) {
        return Err(Failure::input(format!("--calibration-epsilon must lie in (0, 1), got {e}")));
    }
    if a.models.is_some()
        && (a.calibration_trials.or(a.calibration_rounds).is_some() || a.calibration_epsilon.is_some())
    {
        return Err(Failure::input("--calibration-* apply to models reproduce trains, not to --models"));
    }
    check_only(&a.only)?;
    let models_dir = a.models.clone().unwrap_or_else(|| a.out.join("models"));
    if let Some(m) = &a.models {
        for r in models().into_iter().filter(|r| a.only.is_empty() || a.only.contains(&r.name)) {
            let f = m.join(format!("{}.safetensors", r.name));
            gmipc_ipc::persist::load_info(&f).map_err(|e| Failure::input(format!("--models: {e}")))?;
        }
    }
    let logs = a.out.join("logs");
    // Refused before anything is created or rewritten.
    let resumed = if a.resume { Some(Done::open(&logs, &signature(&a), true)?) } else { None };
    for d in [&logs, &models_dir] {
        std::fs::create_dir_all(d)
            .map_err(|e| Failure::runtime(format!("cannot create {}: {e}", d.display())))?;
    }
    let (record, finished) = match resumed {
        Some(r) => r,
        None => Done::open(&logs, &signature(&a), false)?,
    };
    let exe =
        std::env::current_exe().map_err(|e| Failure::runtime(format!("cannot find this program: {e}")))?;
    let mut pending = plan(&a, sizes, &models_dir);
    let total = pending.len();
    let (mut done, mut running): (Vec<String>, Vec<(String, Child, Instant)>) = (Vec::new(), Vec::new());
    pending.retain(|j| {
        let skip = finished.contains(&j.name);
        if skip {
            done.push(j.name.clone());
        }
        !skip
    });
    let start = Instant::now();
    println!("reproduce: {total} jobs, {} at a time; logs in {}", a.jobs.max(1), logs.display());
    if a.resume {
        println!("reproduce: --resume: {} of them finished before, {} to run", done.len(), pending.len());
    }
    while !pending.is_empty() || !running.is_empty() {
        while running.len() < a.jobs.max(1) {
            let Some(i) = pending.iter().position(|j| j.after.iter().all(|d| done.contains(d))) else {
                break;
            };
            let j = pending.remove(i);
            let child = spawn(&exe, &j, &logs)?;
            running.push((j.name, child, Instant::now()));
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
        let mut k = 0;
        while k < running.len() {
            match running[k].1.try_wait() {
                Ok(None) => k += 1,
                Ok(Some(status)) => {
                    let (name, _, began) = running.remove(k);
                    if !status.success() {
                        for (_, c, _) in &mut running {
                            let _ = c.kill();
                        }
                        return Err(Failure::runtime(format!(
                            "job {name:?} failed ({status}); see {}/{}.log",
                            logs.display(),
                            name.replace(' ', "-")
                        )));
                    }
                    if let Err(e) = record.add(&name) {
                        eprintln!("warning: {e}; --resume would run {name:?} again");
                    }
                    done.push(name.clone());
                    println!(
                        "[{:>2}/{total}] {name} ({:.0} s; {:.1} min so far)",
                        done.len(),
                        began.elapsed().as_secs_f64(),
                        start.elapsed().as_secs_f64() / 60.0
                    );
                }
                Err(e) => return Err(Failure::runtime(format!("lost job {}: {e}", running[k].0))),
            }
        }
    }
    let written = tables::write_all(&a.out, &tables::Evaluations::new(&a.out.join("eval")))
        .map_err(Failure::runtime)?;
    for p in written {
        println!("wrote {}", p.display());
    }
    println!("reproduce finished in {:.1} min", start.elapsed().as_secs_f64() / 60.0);
    Ok(())
}
