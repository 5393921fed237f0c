//! The sim stage: publishes each step's point cloud and ground truth, waits for the planner's
//! command for that step, applies it. Lockstep by default (deterministic); with --realtime it
//! steps at 1/dt wall clock and a missing command makes the robot hold still for that step.
//! At the end it writes steps.csv and sim.json into --out.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use gmipc_bus::{Bus, BusError, SlicePublisher, Subscriber};
use gmipc_sim::record::{StepRow, TrialResult, missed_command, steps_csv};
use gmipc_sim::{Scenario, Scene, Simulator, TrialStatus};
use shared_types::config::Config;
use shared_types::limits::MAX_TRUTH_POINTS;
use shared_types::services::Topic;
use shared_types::{CloudHeader, Command, Point, Point2, Stamp, TruthHeader};

#[derive(Parser)]
#[command(name = "gmipc-sim", about = "gmipc sim stage (started by `gmipc run`)")]
struct Args {
    #[arg(long)]
    run_id: String,
    #[arg(long)]
    config: Option<PathBuf>,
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
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("[sim] error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn write(path: PathBuf, bytes: &[u8]) -> Result<(), String> {
    shared_types::files::atomic_write(&path, bytes)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}

fn run(args: Args) -> Result<(), String> {
    let mut config = match &args.config {
        Some(p) => Config::load(p).map_err(|e| e.to_string())?,
        None => Config::default(),
    };
    if let Some(s) = args.steps {
        config.run.max_steps = s;
        config.validate().map_err(|e| e.to_string())?;
    }
    let scene = match (&args.scene, args.scenario) {
        (Some(f), _) => Scene::load(f).map_err(|e| e.to_string())?,
        (None, Some(s)) => Scene::generate(s, args.seed),
        (None, None) => return Err("give --scenario or --scene".into()),
    };
    let trial = args.trial.unwrap_or(scene.seed);
    let bus = Bus::open(&args.run_id, "sim").map_err(|e| e.to_string())?;
    let clouds =
        SlicePublisher::<CloudHeader, Point>::new(&bus, Topic::PointCloud.as_str(), config.camera.pixels())
            .map_err(|e| e.to_string())?;
    let truths = SlicePublisher::<TruthHeader, Point2>::new(&bus, Topic::Truth.as_str(), MAX_TRUTH_POINTS)
        .map_err(|e| e.to_string())?;
    let mut commands =
        Subscriber::<Command>::new(&bus, Topic::Command.as_str()).map_err(|e| e.to_string())?;
    println!("ready");

    let dt = Duration::from_secs_f64(config.run.dt);
    let deadline = Duration::from_millis(config.run.stage_deadline_ms);
    let mut sim = Simulator::new(scene.clone(), &config, trial);
    let mut rows = Vec::new();
    let mut tick = Instant::now();
    let mut watchdog = 0u64;
    let mut interrupted = false;
    while sim.status() == TrialStatus::Running && !interrupted {
        let seq = sim.step();
        // Ray casting writes each return straight into the loaned slice (no copy); the slots
        // past the last return are marked unused in the header.
        let slots = clouds.max_len();
        clouds
            .send_in_place(slots, |h, points| {
                sim.observe_with(|p| {
                    points.push(p);
                });
                *h = sim.cloud_header();
                h.unused = (slots - points.written()) as u32;
                h.trace.stamp(Stamp::SimPublish);
            })
            .map_err(|e| e.to_string())?;
        let truth = sim.truth_header();
        truths.send_from_slice(|h| *h = truth, sim.truth_points()).map_err(|e| e.to_string())?;

        // Wait for this step's command; older ones (late answers to held steps) are dropped.
        let until = if args.realtime { tick + dt } else { Instant::now() + deadline };
        let command = loop {
            let left = until.saturating_duration_since(Instant::now());
            match commands.recv(left) {
                Ok(c) if c.trace.seq == seq => {
                    let mut c = *c;
                    c.trace.stamp(Stamp::SimReceive);
                    break Some(c);
                }
                Ok(c) if c.trace.seq < seq => continue,
                Ok(c) => eprintln!("[sim] command for step {} while at step {seq}: ignored", c.trace.seq),
                Err(BusError::Timeout { .. }) => break None,
                Err(BusError::Rejected { error, .. }) => eprintln!("[sim] command rejected: {error}"),
                // Stopped by the launcher (a stage died, or Ctrl-C): this step got no command,
                // so the robot held; record it and write everything out below.
                Err(BusError::Terminated) => {
                    interrupted = true;
                    break None;
                }
                Err(e) => return Err(e.to_string()),
            }
            if Instant::now() >= until {
                break None;
            }
        };
        let missed = command.is_none();
        if missed && !interrupted {
            watchdog += 1;
            eprintln!(
                "[sim] no command for step {seq} within {} ms: holding still",
                (if args.realtime { dt } else { deadline }).as_millis()
            );
        }
        let command = command.unwrap_or_else(|| missed_command(seq, trial));
        rows.push(StepRow {
            seq,
            position: sim.robot().position,
            heading: sim.robot().heading,
            command,
            missed,
        });
        sim.apply([command.velocity[0] as f64, command.velocity[1] as f64]);
        if args.realtime {
            tick += dt;
            std::thread::sleep(tick.saturating_duration_since(Instant::now()));
        }
    }
    let mut result = TrialResult::new(&scene, sim.status(), &rows, sim.path_length(), sim.robot().position);
    if interrupted {
        result.status = "interrupted".into();
    }
    std::fs::create_dir_all(&args.out).map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    write(args.out.join("steps.csv"), steps_csv(&rows).as_bytes())?;
    let json = serde_json::to_string_pretty(&result).map_err(|e| e.to_string())?;
    write(args.out.join("sim.json"), json.as_bytes())?;
    eprintln!("[sim] {} after {} steps ({watchdog} without a command)", result.status, result.steps);
    Ok(())
}
