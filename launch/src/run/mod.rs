//! `gmipc run`: the four stages as separate processes on one iceoryx2 bus.

mod children;
mod foxglove;
mod latency;
mod mcap_out;
mod pipeline;
mod recorder;
mod runinfo;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use gmipc_eval::canvas::Canvas;
use gmipc_eval::plots::{step_plot, trajectory_plot};
use gmipc_eval::report::{HopLatency, Quantiles, RunSummary, StageLatency};
use gmipc_eval::write::{atomic_write, write_json};
use gmipc_sim::record::{CsvStep, TrialResult, read_steps_csv};
use serde_json::json;

use crate::Failure;
use children::{Stage, stop_all};

#[derive(clap::Args)]
// A later --seed or --ipc replaces an earlier one, so launch/run.sh's defaults can be overridden.
#[command(args_override_self = true)]
pub struct Args {
    #[command(flatten)]
    which: crate::scene_cmd::SceneArgs,
    /// Mixture provider: em (EM over the map), oracle (ground truth: an upper bound), or a
    /// GM-IPC model file written by `gmipc train` (.safetensors with its .json sidecar).
    #[arg(long, default_value = "em", value_name = "em|oracle|MODEL_FILE")]
    ipc: String,
    /// Pipeline config (camera, robot, grid, planner, ...).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Which program runs each stage (default: launch/pipeline.toml, built in).
    #[arg(long, value_name = "FILE")]
    pipeline: Option<PathBuf>,
    /// Replace one stage's command, e.g. --stage perception=./my-perception.
    #[arg(long = "stage", value_name = "NAME=COMMAND")]
    stages: Vec<String>,
    /// Step at 1/dt wall clock; a late or missing command makes the robot hold still.
    #[arg(long)]
    realtime: bool,
    /// Steps before the trial counts as a timeout (default: run.max_steps, 500).
    #[arg(long)]
    steps: Option<u32>,
    /// Write run.mcap into --out: point clouds, occupancy maps, the 95 % ellipses and true
    /// footprints, robot and camera poses, commands and per-stage latency, under Foxglove's
    /// schema names (open it in Foxglove: File > Open local file).
    #[arg(long)]
    record: bool,
    /// With --record: keep every N-th point cloud (a cloud is about 140 kB of JSON; the other channels
    /// keep every step).
    #[arg(long, value_name = "N", default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..))]
    record_cloud_every: u64,
    /// The run id (the prefix of every service name, `gmipc/ID/...`): 1-64 characters of
    /// A-Z a-z 0-9 _ -. Default: a fresh one. run.json in --out names it before the first step.
    #[arg(long, value_name = "ID")]
    run_id: Option<String>,
    /// Output directory: run.json, summary.json, steps.csv, pids.json, trajectory.png,
    /// snapshots.png, logs/ (and run.mcap with --record).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    INTERRUPTED.store(true, Ordering::SeqCst);
}

fn catch_signals() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> Failure + '_ {
    move |e| Failure::runtime(format!("cannot write {}: {e}", path.display()))
}

pub fn run(args: Args) -> Result<(), Failure> {
    let p = prepare(&args)?;
    catch_signals();
    let run_id = match &args.run_id {
        Some(id) => id.clone(),
        None => format!("run-{}-{}", std::process::id(), shared_types::monotonic_ns() % 1_000_000_000),
    };
    let mut s = spawn(&args, &p, &run_id)?;
    let pids: serde_json::Map<String, serde_json::Value> =
        s.running.iter().map(|s| (s.name.clone(), json!(s.pid()))).collect();
    let pids_path = args.out.join("pids.json");
    write_json(&pids_path, &pids).map_err(io(&pids_path))?;
    println!(
        "gmipc run {run_id}: {} seed {}, ipc {}, {} (compute: {})",
        p.scene.scenario,
        p.scene.seed,
        ipc_label(&args, &p),
        if args.realtime { "real time" } else { "lockstep" },
        s.adapter
    );
    let began = Instant::now();
    let outcome = supervise(&mut s.running);
    stop_all(&mut s.running, Duration::from_millis(1500));
    s.stop.store(true, Ordering::Relaxed);
    let recording = s.recorder.and_then(|r| r.join().ok()).unwrap_or_default();
    outcome?;
    let (result, steps, table) = summarise(&args, &p, &run_id, &s.adapter, began)?;
    draw(&args, &p, &result, &steps, &recording)?;
    if args.record {
        record(&args, &p, &steps, &recording)?;
    }
    println!(
        "{}: {} steps, path {:.2} m (efficiency {}), {} fallback steps, {} missed commands",
        result.status,
        result.steps,
        result.path_length_m,
        result.path_efficiency.map_or("-".to_owned(), |e| format!("{e:.3}")),
        result.fallback_steps,
        result.missed_commands
    );
    latency::print(&table);
    println!("wrote {}", args.out.display());
    Ok(())
}

/// What a run needs before any stage starts: everything that can fail on bad input fails here.
struct Prepared {
    config: shared_types::Config,
    scene: gmipc_sim::Scene,
    /// What the ipc stage gets as --provider (a model file made absolute).
    provider: String,
    stages: std::collections::BTreeMap<String, Vec<String>>,
    logs: PathBuf,
    config_path: PathBuf,
}

fn prepare(args: &Args) -> Result<Prepared, Failure> {
    let mut config = crate::scene_cmd::load_config(&args.config)?;
    if let Some(s) = args.steps {
        config.run.max_steps = s;
        config.validate().map_err(|e| Failure::input(format!("--steps: {e}")))?;
    }
    let scene = args.which.load()?;
    let provider = match args.ipc.as_str() {
        "em" | "oracle" => args.ipc.clone(),
        file => {
            // Load it once here, so a bad file fails before any stage starts.
            let kind: gmipc_ipc::ProviderKind =
                file.parse().map_err(|e| Failure::input(format!("--ipc: {e}")))?;
            crate::scene_cmd::serve_config(&mut config, &kind)?;
            gmipc_ipc::Provider::new(kind, &config).map_err(|e| Failure::input(format!("--ipc: {e}")))?;
            // The Ellip baselines (one or two components) drive with fixed gamma, as in the paper
            // and in `gmipc eval`, unless a config file says how.
            let k = gmipc_ipc::persist::load_info(std::path::Path::new(file))
                .map(|i| i.architecture.components)
                .ok();
            if args.config.is_none() && k.is_some_and(|k| k <= 2) {
                config.planner.gamma_mode = shared_types::config::GammaMode::Fixed;
                eprintln!(
                    "--ipc {file}: {} component(s), planner gamma fixed at {}",
                    k.unwrap_or(0),
                    config.planner.gamma_fixed
                );
            }
            std::fs::canonicalize(file).map(|p| p.display().to_string()).unwrap_or_else(|_| file.to_owned())
        }
    };
    let stages =
        pipeline::load(args.pipeline.as_deref(), &args.stages).map_err(|e| Failure::input(e.to_string()))?;
    let logs = args.out.join("logs");
    std::fs::create_dir_all(&logs)
        .map_err(|e| Failure::runtime(format!("cannot create {}: {e}", logs.display())))?;
    let config_path = args.out.join("config.toml");
    atomic_write(&config_path, config.to_toml().as_bytes()).map_err(io(&config_path))?;
    if let Some(id) = &args.run_id {
        shared_types::services::check_run_id(id).map_err(|e| Failure::input(format!("--run-id: {e}")))?;
        let live = gmipc_bus::Bus::live_nodes(id).map_err(|e| Failure::runtime(e.to_string()))?;
        if !live.is_empty() {
            return Err(Failure::input(format!(
                "--run-id {id}: a run with that id is going on (nodes {}); choose another",
                live.join(", ")
            )));
        }
    }
    for stale in [
        "run.json",
        "run.mcap",
        "summary.json",
        "steps.csv",
        "sim.json",
        "pids.json",
        "trajectory.png",
        "snapshots.png",
    ] {
        let _ = std::fs::remove_file(args.out.join(stale));
    }
    Ok(Prepared { config, scene, provider, stages, logs, config_path })
}

/// The stages' own arguments beyond their command: the run id and config for all, then each
/// stage's options.
fn stage_args(args: &Args, p: &Prepared, run_id: &str, name: &str) -> Vec<String> {
    let mut a = vec![
        "--run-id".to_owned(),
        run_id.to_owned(),
        "--config".to_owned(),
        p.config_path.display().to_string(),
    ];
    match name {
        "ipc" => a.extend(["--provider".to_owned(), p.provider.clone()]),
        "sim" => {
            match &args.which.scene {
                Some(f) => a.extend(["--scene".to_owned(), f.display().to_string()]),
                None => a.extend([
                    "--scenario".to_owned(),
                    p.scene.scenario.clone(),
                    "--seed".to_owned(),
                    args.which.seed.to_string(),
                ]),
            }
            a.extend([
                "--trial".to_owned(),
                p.scene.seed.to_string(),
                "--out".to_owned(),
                args.out.display().to_string(),
            ]);
            a.extend(["--steps".to_owned(), p.config.run.max_steps.to_string()]);
            if args.realtime {
                a.push("--realtime".to_owned());
            }
        }
        _ => {}
    }
    a
}

/// The running stages, the compute adapter perception reported and the bus recorder.
struct Spawned {
    running: Vec<Stage>,
    adapter: String,
    stop: Arc<AtomicBool>,
    recorder: Option<std::thread::JoinHandle<recorder::Recording>>,
}

/// Starts the stages downstream first, so every subscriber exists before the sim publishes
/// step 0, each waited for until it says `ready`; on a failure every started one is stopped.
fn spawn(args: &Args, p: &Prepared, run_id: &str) -> Result<Spawned, Failure> {
    let mut s = Spawned {
        running: Vec::new(),
        adapter: String::from("unknown"),
        stop: Arc::new(AtomicBool::new(false)),
        recorder: None,
    };
    let start_stage = |name: &str, running: &mut Vec<Stage>| -> Result<Vec<String>, Failure> {
        let cmd = &p.stages[name];
        let argv = [&cmd[1..], &stage_args(args, p, run_id, name)[..]].concat();
        running
            .push(Stage::spawn(name, &pipeline::resolve(&cmd[0]), &argv, &p.logs).map_err(Failure::runtime)?);
        let stage = running.last_mut().expect("just pushed");
        stage
            .wait_line("ready", Duration::from_secs(30))
            .map_err(|e| Failure::runtime(format!("{e}{}", format_tail(&stage.tail()))))
    };
    let started = (|| {
        for name in ["planner", "ipc", "perception"] {
            let lines = start_stage(name, &mut s.running)?;
            if let Some(l) = lines.iter().find_map(|l| l.strip_prefix("adapter ")) {
                s.adapter = l.to_owned();
            }
        }
        let (tx, rx) = std::sync::mpsc::channel();
        let clouds = args.record.then_some(args.record_cloud_every);
        s.recorder = Some(recorder::start(run_id.to_owned(), clouds, s.stop.clone(), tx));
        rx.recv().map_err(|_| Failure::runtime("recorder thread died"))?.map_err(Failure::runtime)?;
        // Where the run is, before its first step; again with the sim's pid once it runs.
        announce(args, p, run_id, &s.running)?;
        start_stage("sim", &mut s.running)?;
        announce(args, p, run_id, &s.running)?;
        Ok::<_, Failure>(())
    })();
    if let Err(f) = started {
        stop_all(&mut s.running, Duration::from_millis(1500));
        s.stop.store(true, Ordering::Relaxed);
        return Err(f);
    }
    Ok(s)
}

/// What serves the mixtures: the provider, or the replacement stage's command.
fn ipc_label(args: &Args, p: &Prepared) -> String {
    match args.stages.iter().any(|s| s.starts_with("ipc=")) {
        true => format!("stage {}", p.stages["ipc"].join(" ")),
        false => p.provider.clone(),
    }
}

/// Writes run.json: the run id, every service with its types, the limits, the stages.
fn announce(args: &Args, p: &Prepared, run_id: &str, running: &[Stage]) -> Result<(), Failure> {
    let mut info = runinfo::RunInfo::new(run_id, args.realtime, &p.scene.scenario, p.scene.seed);
    for name in ["sim", "perception", "ipc", "planner"] {
        let pid = running.iter().find(|s| s.name == name).map(|s| s.pid());
        let mut command = p.stages[name].clone();
        command.extend(stage_args(args, p, run_id, name));
        info.stages.push(runinfo::StageInfo { name: name.to_owned(), pid, command });
    }
    let path = args.out.join("run.json");
    write_json(&path, &info).map_err(io(&path))
}

/// run.mcap, and what it holds.
fn record(args: &Args, p: &Prepared, steps: &[CsvStep], rec: &recorder::Recording) -> Result<(), Failure> {
    let path = args.out.join("run.mcap");
    let w = mcap_out::write(&path, &p.scene, steps, rec, &p.config).map_err(Failure::runtime)?;
    let counts: Vec<String> = w.messages.iter().map(|(t, n)| format!("{t} {n}")).collect();
    println!(
        "recorded {} ({:.1} MB, lz4): {}{}",
        path.display(),
        w.bytes as f64 / 1e6,
        counts.join(", "),
        if rec.lost > 0 {
            format!("; {} maps or mixtures lost (the recorder fell behind)", rec.lost)
        } else {
            String::new()
        }
    );
    println!("  open it in Foxglove (https://app.foxglove.dev or the desktop app): File > Open local file");
    Ok(())
}

/// Watches the stages until the sim ends the run; any other exit, or SIGINT, is a failure.
fn supervise(running: &mut [Stage]) -> Result<(), Failure> {
    loop {
        if INTERRUPTED.load(Ordering::SeqCst) {
            return Err(Failure { message: "interrupted: every stage was stopped".into(), code: 130 });
        }
        for s in running.iter_mut() {
            if let Some(status) = s.poll() {
                if s.name == "sim" && status.success() {
                    return Ok(());
                }
                return Err(Failure::runtime(format!(
                    "stage {} died ({status}){}",
                    s.name,
                    format_tail(&s.tail())
                )));
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Reads what the sim wrote and writes summary.json: the outcome, steps.csv and the latency table.
fn summarise(
    args: &Args,
    p: &Prepared,
    run_id: &str,
    adapter: &str,
    began: Instant,
) -> Result<(TrialResult, Vec<CsvStep>, Vec<latency::Row>), Failure> {
    let steps_path = args.out.join("steps.csv");
    let csv = std::fs::read_to_string(&steps_path)
        .map_err(|e| Failure::runtime(format!("the sim wrote no {}: {e}", steps_path.display())))?;
    let sim_path = args.out.join("sim.json");
    let result: TrialResult = std::fs::read(&sim_path)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .ok_or_else(|| Failure::runtime(format!("the sim wrote no readable {}", sim_path.display())))?;
    let steps = read_steps_csv(&csv).map_err(Failure::runtime)?;
    let table = latency::table(&steps, !args.realtime);
    let stat = |name: &str| table.iter().find(|r| r.name == name).and_then(|r| Quantiles::of(&r.values));
    let provider = &ipc_label(args, p);
    let summary = RunSummary {
        scenario: p.scene.scenario.clone(),
        seed: p.scene.seed,
        ipc: if provider == "oracle" {
            "oracle (ground truth: upper bound)".to_owned()
        } else {
            provider.clone()
        },
        success: result.success,
        collided: result.collided,
        status: result.status,
        steps: result.steps,
        path_length_m: result.path_length_m,
        path_efficiency: result.path_efficiency,
        fallback_steps: result.fallback_steps,
        missed_commands: result.missed_commands,
        compute_adapter: adapter.to_owned(),
        mode: if args.realtime { "realtime" } else { "lockstep" }.into(),
        run_id: run_id.to_owned(),
        wall_s: began.elapsed().as_secs_f64(),
        latency_ms: StageLatency {
            sim: stat("sim"),
            perception: stat("perception"),
            ipc: stat("ipc"),
            planner: stat("planner"),
            end_to_end: stat("end_to_end"),
        },
        hop_latency_ms: HopLatency {
            sim_to_perception: stat("hop sim->perception"),
            perception_to_ipc: stat("hop perception->ipc"),
            ipc_to_planner: stat("hop ipc->planner"),
            planner_to_sim: stat("hop planner->sim"),
        },
    };
    let summary_path = args.out.join("summary.json");
    write_json(&summary_path, &summary).map_err(io(&summary_path))?;
    Ok((result, steps, table))
}

/// trajectory.png and snapshots.png.
fn draw(
    args: &Args,
    p: &Prepared,
    result: &TrialResult,
    steps: &[CsvStep],
    recording: &recorder::Recording,
) -> Result<(), Failure> {
    let mut path: Vec<[f64; 2]> = steps.iter().map(|s| s.position).collect();
    path.push(result.final_position);
    let scene = &p.scene;
    let title = format!(
        "{} SEED {} IPC {} {}",
        scene.scenario.to_uppercase(),
        scene.seed,
        p.provider.to_uppercase(),
        result.status.to_string().to_uppercase()
    );
    let png = args.out.join("trajectory.png");
    trajectory_plot(
        scene,
        &path,
        &recording.seen,
        recording.grid.as_ref(),
        &recording.mixtures,
        p.config.ipc.rho,
        15,
        &title,
    )
    .save(&png)
    .map_err(Failure::runtime)?;
    if let Some(grid) = recording.grid.as_ref() {
        let shots = snapshot_steps(recording, SNAPSHOTS);
        let parts: Vec<_> = shots
            .iter()
            .map(|&(mix, map)| {
                let m = &recording.mixtures[mix];
                let (seq, cells) = &recording.maps[map];
                let upto = (*seq as usize + 1).min(path.len());
                step_plot(scene, &path[..upto], cells, grid, m, p.config.ipc.rho, &format!("STEP {seq}"))
            })
            .collect();
        if !parts.is_empty() {
            Canvas::tile(&parts, 3).save(&args.out.join("snapshots.png")).map_err(Failure::runtime)?;
        }
    }
    Ok(())
}

fn format_tail(lines: &[String]) -> String {
    if lines.is_empty() {
        return String::new();
    }
    format!("; last lines of its stderr:\n  {}", lines.join("\n  "))
}

/// Steps shown in snapshots.png.
const SNAPSHOTS: usize = 6;

/// Up to `n` steps spread over the run that have both a served mixture and a map recorded:
/// (index into mixtures, index into maps).
fn snapshot_steps(rec: &recorder::Recording, n: usize) -> Vec<(usize, usize)> {
    let both: Vec<(usize, usize)> = rec
        .mixtures
        .iter()
        .enumerate()
        .filter(|(_, m)| m.count > 0)
        .filter_map(|(i, m)| rec.maps.iter().position(|(s, _)| *s == m.trace.seq).map(|j| (i, j)))
        .collect();
    if both.len() <= n {
        return both;
    }
    (0..n).map(|k| both[k * (both.len() - 1) / (n - 1)]).collect()
}
