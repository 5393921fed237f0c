//! The sim stage: publishes each step's point cloud and ground truth, waits for the planner's
//! command for that step, applies it. Lockstep by default (deterministic); with --realtime it
//! steps at 1/dt wall clock and a missing command makes the robot hold still for that step.
//! At the end it writes steps.csv and sim.json into --out.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use gmipc_bus::stage::{Clock, StageArgs, exit, serve_sim};
use gmipc_sim::{RecordedSim, Scenario, Scene, Simulator};

#[derive(Parser)]
#[command(name = "gmipc-sim", about = "gmipc sim stage (started by `gmipc run`)")]
struct Args {
    #[command(flatten)]
    stage: StageArgs,
    #[arg(long, required_unless_present = "scene")]
    scenario: Option<Scenario>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Trial id carried in every trace (seeds the perception error model with the step).
    #[arg(long)]
    trial: Option<u64>,
    /// Overrides run.max_steps.
    #[arg(long)]
    steps: Option<u32>,
    #[arg(long)]
    realtime: bool,
    #[arg(long)]
    out: PathBuf,
}

fn main() -> ExitCode {
    let args = Args::parse();
    exit("sim", run(&args))
}

fn run(args: &Args) -> Result<(), String> {
    let mut config = args.stage.config()?;
    if let Some(s) = args.steps {
        config.run.max_steps = s;
        config.validate().map_err(|e| e.to_string())?;
    }
    let scene = match (&args.scene, args.scenario) {
        (Some(f), _) => Scene::load(f).map_err(|e| e.to_string())?,
        (None, s) => Scene::generate(s.ok_or("give --scenario or --scene")?, args.seed),
    };
    let trial = args.trial.unwrap_or(scene.seed);
    let mut core = RecordedSim::new(Simulator::new(scene.clone(), &config, trial), trial);
    let clock = Clock::of(&config.run, args.realtime);
    let end = serve_sim("sim", &args.stage, &mut core, config.camera.pixels(), clock)?;
    let result = core.result(&scene, end.interrupted);
    core.write(&args.out, &result)?;
    eprintln!("[sim] {} after {} steps ({} without a command)", result.status, result.steps, end.missed);
    Ok(())
}
