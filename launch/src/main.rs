//! `gmipc`: the command-line front of the project. Each subcommand lives in a module of its own.

mod bench;
mod calibrate_cmd;
mod eval_cmd;
mod info;
mod learn;
mod reproduce;
mod resume;
mod run;
mod scene_cmd;
mod tables;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// GM-IPC: learned, certified uncertainty sets around a perception module, and a planner that
/// drives safely around them.
#[derive(Parser)]
#[command(
    name = "gmipc",
    version,
    about = "GM-IPC: learned, certified uncertainty sets around a perception module, and an MPC-CBF planner that drives safely around them",
    long_about = None,
    propagate_version = true,
    after_help = "Compute adapter: GMIPC_COMPUTE=auto|gpu|software|cpu. Start with `gmipc scene --scenario mixed --out out/scene` and `gmipc run --scenario mixed --out out/run`."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Show the compute adapter gmipc would use and the configuration it would load.
    ///
    /// The adapter follows GMIPC_COMPUTE=auto|gpu|software|cpu (default: the config's
    /// compute.adapter, itself "auto"). The config is validated first; a bad one is reported
    /// on one line with the line or key at fault.
    Info(info::Args),
    /// Generate a scenario (or load a scene file) and write scene.json and scene.png.
    ///
    /// The picture is a top view of the 10 m x 10 m arena: footprints yellow, start green, goal
    /// red, and the camera's first frame (obstacle returns blue, floor returns grey).
    Scene(scene_cmd::Args),
    /// Run one trial as four processes (sim, perception, ipc, planner) on an iceoryx2 bus.
    ///
    /// Lockstep by default (deterministic); --realtime steps at 1/dt. Writes run.json (the run
    /// id and every service, before the first step), summary.json, steps.csv, pids.json,
    /// trajectory.png, snapshots.png (six steps: that step's map and ellipses), logs/ and, with
    /// --record, run.mcap (Foxglove) into --out, and prints the latency table.
    /// If a stage dies, names it, shows the end of its stderr and exits 1.
    Run(run::Args),
    /// Record training data: randomised trials of a scenario driven by the data-collection
    /// controller (planner on oracle ellipses with exploration noise), split into train,
    /// validation and calibration by disjoint seed ranges.
    Datagen(learn::DatagenArgs),
    /// Train a GM-IPC network (K components) on a datagen directory; shows each epoch and
    /// writes the weights (safetensors), a JSON sidecar and a CSV log.
    Train(learn::TrainArgs),
    /// Re-choose a model's covariance scale on closed-loop trials the model drives itself
    /// (split conformal, in rounds until the scale settles) and write it into its sidecar.
    Calibrate(calibrate_cmd::Args),
    /// Evaluate a mixture provider (a model file, em or oracle) on held-out scenes.
    #[command(subcommand)]
    Eval(eval_cmd::Eval),
    /// The paper's experiments end to end: data, every model, every evaluation, Tables I-IV
    /// (Markdown and CSV) and figures (PNG), two jobs at a time, progress on stdout.
    ///
    /// `--quick` is a minutes-long version of the same chain (used by the tests); `--models DIR`
    /// evaluates existing models (such as the shipped models/) instead of training.
    Reproduce(reproduce::Args),
    /// Measure a part of the pipeline and print its figures (median, p90, p99).
    #[command(subcommand)]
    Bench(bench::Bench),
    /// Write the wire types for another language: Python ctypes classes or a C header, from
    /// the Rust definitions (the committed clients/python/gmipc_types.py and
    /// clients/c/gmipc_types.h are this output; a test fails when they drift).
    Schema(SchemaArgs),
}

#[derive(clap::Args)]
struct SchemaArgs {
    #[arg(long, value_parser = ["python", "c"])]
    lang: String,
    /// Write here (atomically) instead of to stdout.
    #[arg(long, value_name = "FILE")]
    out: Option<std::path::PathBuf>,
}

fn schema(a: SchemaArgs) -> Result<(), Failure> {
    let text = if a.lang == "python" { shared_types::mirrors::python() } else { shared_types::mirrors::c() };
    match a.out {
        None => print!("{text}"),
        Some(p) => {
            shared_types::files::atomic_write(&p, text.as_bytes())
                .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", p.display())))?;
            println!("wrote {}", p.display());
        }
    }
    Ok(())
}

/// A failure to report: one line on stderr, and the exit code.
pub struct Failure {
    pub message: String,
    pub code: u8,
}

impl Failure {
    /// Bad input from the user (config, arguments): exit code 2.
    pub fn input(message: impl Into<String>) -> Self {
        Self { message: message.into(), code: 2 }
    }

    /// The environment cannot do what was asked (no such adapter, a stage died): exit code 1.
    pub fn runtime(message: impl Into<String>) -> Self {
        Self { message: message.into(), code: 1 }
    }
}

fn main() -> ExitCode {
    quiet_mesa_wsi();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Info(args) => info::run(args),
        Command::Scene(args) => scene_cmd::run(args),
        Command::Run(args) => run::run(args),
        Command::Datagen(args) => learn::datagen(args),
        Command::Eval(e) => eval_cmd::run(e),
        Command::Train(args) => learn::train_cmd(args),
        Command::Calibrate(a) => calibrate_cmd::run(a),
        Command::Bench(b) => bench::run(b),
        Command::Reproduce(a) => reproduce::run(a),
        Command::Schema(a) => schema(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("gmipc: error: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}

/// Mesa's Vulkan WSI complains on stderr when XDG_RUNTIME_DIR is unset (as under CI or sudo),
/// although compute never presents; point it at a private directory instead.
fn quiet_mesa_wsi() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_some() {
        return;
    }
    // SAFETY: getuid has no preconditions.
    let dir = std::env::temp_dir().join(format!("gmipc-xdg-{}", unsafe { libc::getuid() }));
    if std::fs::create_dir_all(&dir).is_ok() {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
        // SAFETY: called first thing in main, before any thread exists.
        unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
    }
}
