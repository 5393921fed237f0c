//! `gmipc bench …`: measured figures, printed as a table and written as JSON.

mod ipc;
mod kernels;
mod pipeline;
mod replay;
mod transport;

use std::path::{Path, PathBuf};
use std::time::Instant;

use gmipc_eval::Canvas;
use gmipc_eval::bench_report::{
    CameraBench, Median, PerceptionBench, PlannerBench, PlannerRow, ReplayFigures, ReplaySplit, Tail,
    TrainBench,
};
use gmipc_eval::charts::{Scale, grouped_bars};
use gmipc_eval::report::Quantiles;
use gmipc_eval::write::write_json;
use gmipc_sim::{DepthCamera, Frame, Scenario, Scene, rng_for};
use serde::Serialize;

use crate::Failure;
use crate::scene_cmd::load_config;

#[derive(clap::Subcommand)]
pub enum Bench {
    /// Depth camera: time to ray cast one frame (default 160 x 120) on one core.
    Camera(CameraArgs),
    /// Planner: solve time per control step (all sequential-QP iterations), N = 15, for 1, 2
    /// and 7 ellipses, in closed loop past the ellipses.
    Planner(PlannerArgs),
    /// Perception: time per frame from camera cloud to occupancy map (clustering, boxes, error
    /// model, rasterization on the compute adapter in use), on simulator frames.
    Perception(PerceptionArgs),
    /// Compute kernels: Monte Carlo union area (4M samples, 7 ellipses) and rasterization on
    /// the adapter in use against the CPU reference on one thread and on all cores.
    Kernels(kernels::KernelArgs),
    /// Transport: one hop between two processes over iceoryx2 (write in place, event wake-up,
    /// read in place) and over a Unix domain socket, for 1 KiB, 300 KiB and 4 MiB payloads.
    Transport(transport::TransportArgs),
    /// Pipeline: the four-process lockstep run with the learned model, per stage, per hop and
    /// end to end, over several runs.
    Pipeline(pipeline::PipelineArgs),
    /// Mixture provider: time per map of a model (or em) on the maps of one recorded
    /// closed-loop trial.
    Ipc(ipc::IpcArgs),
    /// The receiving end of `bench transport` (started by it).
    #[command(hide = true)]
    TransportPeer(transport::PeerArgs),
    /// Training step throughput (forward + backward + Adam, batch 16, 128 x 128 maps) and
    /// single-map inference time of the GM-IPC network on burn-flex.
    Train(TrainBenchArgs),
}

#[derive(clap::Args)]
pub struct TrainBenchArgs {
    /// Training steps to time (after 3 warm-up steps).
    #[arg(long, default_value_t = 30)]
    steps: usize,
    #[arg(long, default_value_t = 7)]
    components: usize,
    /// burn backend: flex (default), ndarray or wgpu (the last two need the cargo feature).
    #[arg(long, default_value = "flex")]
    backend: String,
    /// 3 steps and 30 inferences: a check that it works, not a measurement.
    #[arg(long)]
    quick: bool,
    /// Directory for train.json and train.png.
    #[arg(long, value_name = "DIR", default_value = "out/bench-train")]
    out: PathBuf,
}

#[derive(clap::Args)]
pub struct PerceptionArgs {
    /// Frames to time (after 10 warm-up frames).
    #[arg(long, default_value_t = 200)]
    frames: usize,
    #[arg(long, default_value = "mixed")]
    scenario: Scenario,
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// 20 frames: a check that it works, not a measurement.
    #[arg(long)]
    quick: bool,
    /// Directory for perception.json and perception.png.
    #[arg(long, value_name = "DIR", default_value = "out/bench-perception")]
    out: PathBuf,
}

#[derive(clap::Args)]
pub struct PlannerArgs {
    /// Closed-loop runs per ellipse count (each up to 400 steps).
    #[arg(long, default_value_t = 5)]
    runs: usize,
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// One run per ellipse count: a check that it works, not a measurement.
    #[arg(long)]
    quick: bool,
    /// Directory for planner.json and planner.png.
    #[arg(long, value_name = "DIR", default_value = "out/bench-planner")]
    out: PathBuf,
    /// The replay row: the mixtures this provider (a model file, em or oracle) served in one
    /// closed-loop trial of --replay-scenario, played back through the planner with memory on.
    /// Skipped, with a note, when the default model file is not there.
    #[arg(long, value_name = "MODEL|em|oracle", default_value = "models/gm-ipc-mixed.safetensors")]
    replay: String,
    #[arg(long, default_value = "mixed")]
    replay_scenario: Scenario,
    #[arg(long, default_value_t = 9_000_000)]
    replay_seed: u64,
}

#[derive(clap::Args)]
pub struct CameraArgs {
    /// Frames to time (after 10 warm-up frames).
    #[arg(long, default_value_t = 300)]
    frames: usize,
    #[arg(long, default_value = "mixed")]
    scenario: Scenario,
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// 20 frames: a check that it works, not a measurement.
    #[arg(long)]
    quick: bool,
    /// Directory for camera.json and camera.png.
    #[arg(long, value_name = "DIR", default_value = "out/bench-camera")]
    out: PathBuf,
}

/// (p50, p90, p99, max) of `samples` (gmipc_eval::report::Quantiles); NaN for none.
pub fn percentiles(samples: &mut [f64]) -> [f64; 4] {
    Quantiles::of(samples).map_or([f64::NAN; 4], |q| q.array())
}

/// The JSON of (p50, p90, p99, max) as written by `percentiles`.
pub fn quantiles(q: [f64; 4]) -> Quantiles {
    let [p50, p90, p99, max] = q;
    Quantiles { p50, p90, p99, max }
}

/// Writes DIR/NAME.json and DIR/NAME.png (both atomically) and says so.
pub fn write_outputs(dir: &Path, name: &str, doc: &impl Serialize, chart: &Canvas) -> Result<(), Failure> {
    std::fs::create_dir_all(dir)
        .map_err(|e| Failure::runtime(format!("cannot create {}: {e}", dir.display())))?;
    let (json, png) = (dir.join(format!("{name}.json")), dir.join(format!("{name}.png")));
    write_json(&json, doc).map_err(|e| Failure::runtime(format!("cannot write {}: {e}", json.display())))?;
    chart.save(&png).map_err(Failure::runtime)?;
    println!("wrote {} and {}", json.display(), png.display());
    Ok(())
}

/// One bar group of p50 / p90 / p99 / max.
pub fn quantile_group(name: &str, q: [f64; 4]) -> (String, Vec<Option<f64>>) {
    (name.to_owned(), q.iter().map(|&v| Some(v)).collect())
}

pub const QUANTILES: [&str; 4] = ["p50", "p90", "p99", "max"];

pub fn run(bench: Bench) -> Result<(), Failure> {
    match bench {
        Bench::Camera(a) => camera(a),
        Bench::Planner(a) => planner(a),
        Bench::Perception(a) => perception(a),
        Bench::Train(a) => train_bench(a),
        Bench::Kernels(a) => kernels::kernels(a),
        Bench::Transport(a) => transport::transport(a),
        Bench::Pipeline(a) => pipeline::pipeline(a),
        Bench::TransportPeer(a) => transport::peer(a),
        Bench::Ipc(a) => ipc::ipc(a),
    }
}

fn camera(mut args: CameraArgs) -> Result<(), Failure> {
    if args.quick {
        args.frames = 20;
    }
    if args.frames == 0 {
        return Err(Failure::input("--frames must be at least 1"));
    }
    let config = load_config(&args.config)?;
    let scene = Scene::generate(args.scenario, 1);
    let camera = DepthCamera::new(&config.camera, &scene);
    let mut frame = Frame::default();
    let mut ms = Vec::with_capacity(args.frames);
    let mut points = 0usize;
    // Walk the robot along the start-goal line so frames see more or less furniture.
    for k in 0..args.frames + 10 {
        let t = (k % 100) as f64 / 100.0;
        let p = [
            scene.start[0] + t * (scene.goal[0] - scene.start[0]),
            scene.start[1] + t * (scene.goal[1] - scene.start[1]),
        ];
        let heading = (scene.goal[1] - scene.start[1]).atan2(scene.goal[0] - scene.start[0]);
        let mut rng = rng_for(1, 2, k as u64);
        let t0 = Instant::now();
        camera.capture(p, heading, &mut rng, &mut frame);
        let dt = t0.elapsed().as_secs_f64() * 1e3;
        if k >= 10 {
            ms.push(dt);
            points += frame.points.len();
        }
    }
    let [p50, p90, p99, max] = percentiles(&mut ms);
    let (w, h) = (config.camera.width, config.camera.height);
    println!("depth camera, {w} x {h} rays, scenario {}, {} frames, one core", args.scenario, args.frames);
    println!("  ms per frame: p50 {p50:.3}  p90 {p90:.3}  p99 {p99:.3}  max {max:.3}");
    println!("  mean returns per frame: {:.0}", points as f64 / args.frames as f64);
    println!("  real-time budget at 10 Hz: 100 ms; p99 uses {:.1} % of it", p99);
    let doc = CameraBench {
        bench: "camera".into(),
        quick: args.quick,
        width: w,
        height: h,
        scenario: args.scenario.as_str().into(),
        frames: args.frames,
        ms_per_frame: quantiles([p50, p90, p99, max]),
        mean_returns: points as f64 / args.frames as f64,
    };
    let chart = grouped_bars(
        &format!("DEPTH CAMERA {w} X {h}, MS PER FRAME"),
        &QUANTILES,
        &[quantile_group("ray casting", [p50, p90, p99, max])],
        Scale::Shared,
    );
    write_outputs(&args.out, "camera", &doc, &chart)
}

/// `count` ellipses strewn across the straight path from (0, -4) to (0, 4).
fn bench_ellipses(count: usize, run: usize) -> Vec<gmipc_planner::Ellipse> {
    let mut rng = rng_for(run as u64, 9, count as u64);
    use rand::Rng;
    (0..count)
        .map(|i| {
            let y = -2.5 + 5.0 * (i as f64 + 0.5) / count as f64;
            gmipc_planner::Ellipse {
                center: [rng.random_range(-1.2..1.2), y + rng.random_range(-0.3..0.3)],
                a: rng.random_range(0.4..0.9),
                b: rng.random_range(0.3..0.5),
                theta: rng.random_range(0.0..3.14),
                weight: rng.random_range(0.5..1.0),
            }
        })
        .collect()
}

fn planner(mut args: PlannerArgs) -> Result<(), Failure> {
    if args.quick {
        args.runs = 1;
    }
    if args.runs == 0 {
        return Err(Failure::input("--runs must be at least 1"));
    }
    let config = load_config(&args.config)?;
    let n = config.planner.horizon;
    println!(
        "planner: solve time per control step, N = {n}, {} SQP iterations, {} runs each",
        config.planner.sqp_iterations, args.runs
    );
    println!(
        "  {:>8} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9} {:>8}",
        "ellipses", "steps", "p50 ms", "p90 ms", "p99 ms", "max ms", "fallback", "reached"
    );
    let (mut rows, mut groups) = (Vec::new(), Vec::new());
    for count in [1usize, 2, 7] {
        let mut ms = Vec::new();
        let (mut fallbacks, mut reached) = (0u64, 0usize);
        for run in 0..args.runs {
            let ellipses = bench_ellipses(count, run);
            let mut planner = gmipc_planner::Planner::new(&config);
            let (mut x, goal) = ([0.05, -4.2], [0.0, 4.2]);
            for _ in 0..400 {
                let plan = planner.plan_with(x, goal, &ellipses, config.planner.gamma_fixed);
                ms.push(plan.solve_ns as f64 / 1e6);
                x = [x[0] + plan.velocity[0] * config.run.dt, x[1] + plan.velocity[1] * config.run.dt];
                if (x[0] - goal[0]).hypot(x[1] - goal[1]) <= config.robot.goal_tolerance {
                    reached += 1;
                    break;
                }
            }
            fallbacks += planner.fallbacks();
        }
        let steps = ms.len();
        let [p50, p90, p99, max] = percentiles(&mut ms);
        println!(
            "  {count:>8} {steps:>7} {p50:>9.3} {p90:>9.3} {p99:>9.3} {max:>9.3} {fallbacks:>9} {reached:>5}/{}",
            args.runs
        );
        rows.push(PlannerRow {
            ellipses: count,
            steps,
            ms: quantiles([p50, p90, p99, max]),
            fallback_steps: fallbacks,
            runs: args.runs,
            reached: Some(reached),
            replay: None,
        });
        groups.push(quantile_group(&format!("K = {count}"), [p50, p90, p99, max]));
    }
    if let Some(row) = replay_row(&args, &config, &mut groups)? {
        rows.push(row);
    }
    let doc = PlannerBench {
        bench: "planner".into(),
        quick: args.quick,
        horizon: n as usize,
        sqp_iterations: config.planner.sqp_iterations as usize,
        rows,
    };
    let chart =
        grouped_bars(&format!("PLANNER SOLVE MS PER STEP, N = {n}"), &QUANTILES, &groups, Scale::Shared);
    write_outputs(&args.out, "planner", &doc, &chart)
}

/// The replay row (None when the default model is missing): `--runs` replays of one recorded
/// trial, each through a fresh planner.
fn replay_row(
    args: &PlannerArgs,
    config: &shared_types::config::Config,
    groups: &mut Vec<(String, Vec<Option<f64>>)>,
) -> Result<Option<PlannerRow>, Failure> {
    let default = args.replay == "models/gm-ipc-mixed.safetensors";
    if default && !Path::new(&args.replay).is_file() {
        println!("  (no replay row: {} not found from here; pass --replay MODEL)", args.replay);
        return Ok(None);
    }
    let provider: gmipc_ipc::ProviderKind = args.replay.parse().map_err(Failure::input)?;
    let mut served = config.clone();
    crate::scene_cmd::serve_config(&mut served, &provider)?;
    let mixtures = replay::recorded(&provider, args.replay_scenario, args.replay_seed, &served)?;
    if mixtures.is_empty() {
        return Err(Failure::runtime("the replayed trial recorded no step"));
    }
    let (mut ms, mut barriers, mut iters, mut fallbacks) = (Vec::new(), Vec::new(), Vec::new(), 0);
    let mut parts: [Vec<f64>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    for _ in 0..args.runs {
        let r = replay::replay(&mixtures, config);
        for (all, run) in parts.iter_mut().zip(r.parts) {
            all.extend(run);
        }
        ms.extend(r.ms);
        barriers.extend(r.barriers.iter().map(|&b| b as f64));
        iters.extend(r.solver_iterations.iter().map(|&i| i as f64));
        fallbacks += r.fallbacks;
    }
    let steps = ms.len();
    let [p50, p90, p99, max] = percentiles(&mut ms);
    let [b50, _, _, bmax] = percentiles(&mut barriers);
    let [i50, _, i99, _] = percentiles(&mut iters);
    let m = config.planner.max_barriers;
    println!(
        "  {m:>8} {steps:>7} {p50:>9.3} {p90:>9.3} {p99:>9.3} {max:>9.3} {fallbacks:>9}   replay: {} on {} seed {}, memory {} steps, barriers median {b50} max {bmax}, clarabel iterations median {i50} p99 {i99}",
        args.replay, args.replay_scenario, args.replay_seed, config.planner.memory_steps
    );
    let split: Vec<[f64; 4]> = parts.iter_mut().map(|v| percentiles(v)).collect();
    println!(
        "  {:>8} replay split, ms p50 / p99: guide {:.3} / {:.3}, linearise {:.3} / {:.3}, QP solves {:.3} / {:.3}",
        "", split[0][0], split[0][2], split[1][0], split[1][2], split[2][0], split[2][2]
    );
    groups.push(quantile_group(&format!("replay, M = {m}"), [p50, p90, p99, max]));
    let tail = |q: [f64; 4]| Tail { p50: q[0], p99: q[2] };
    Ok(Some(PlannerRow {
        ellipses: m as usize,
        steps,
        ms: quantiles([p50, p90, p99, max]),
        fallback_steps: fallbacks,
        runs: args.runs,
        reached: None,
        replay: Some(ReplayFigures {
            replay: args.replay.clone(),
            scenario: args.replay_scenario.to_string(),
            seed: args.replay_seed,
            memory_steps: config.planner.memory_steps as usize,
            barriers: Median { p50: b50, max: bmax },
            solver_iterations: Tail { p50: i50, p99: i99 },
            split_ms: ReplaySplit { guide: tail(split[0]), linearise: tail(split[1]), qp: tail(split[2]) },
        }),
    }))
}

fn perception(mut args: PerceptionArgs) -> Result<(), Failure> {
    if args.quick {
        args.frames = 20;
    }
    if args.frames == 0 {
        return Err(Failure::input("--frames must be at least 1"));
    }
    let config = load_config(&args.config)?;
    let compute = gpu_kernels::Compute::from_env(config.compute.adapter)
        .map_err(|e| Failure::runtime(e.to_string()))?;
    let adapter = compute.report().clone();
    let mut perception = gmipc_perception::Perception::new(&config, compute);
    let scene = Scene::generate(args.scenario, 1);
    let mut sim = gmipc_sim::Simulator::new(scene.clone(), &config, 0);
    // Frames along the start-goal line, captured first so only perception is timed.
    let total = args.frames + 10;
    let mut clouds = Vec::with_capacity(100);
    let dir = [scene.goal[0] - scene.start[0], scene.goal[1] - scene.start[1]];
    let d = dir[0].hypot(dir[1]);
    for _ in 0..100 {
        sim.observe();
        clouds.push((sim.cloud_header(), sim.cloud().to_vec()));
        sim.apply([dir[0] / d * 0.4, dir[1] / d * 0.4]);
    }
    let mut cells = vec![0u8; perception.grid().len()];
    let mut ms = Vec::with_capacity(args.frames);
    for k in 0..total {
        let (h, pts) = &clouds[k % clouds.len()];
        let t0 = Instant::now();
        perception.step(h, pts, &mut cells);
        if k >= 10 {
            ms.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    let [p50, p90, p99, max] = percentiles(&mut ms);
    println!("perception, scenario {}, {} frames, rasterization on {adapter}", args.scenario, args.frames);
    println!("  ms per frame: p50 {p50:.3}  p90 {p90:.3}  p99 {p99:.3}  max {max:.3}");
    let doc = PerceptionBench {
        bench: "perception".into(),
        quick: args.quick,
        scenario: args.scenario.as_str().into(),
        frames: args.frames,
        adapter: adapter.name.clone(),
        adapter_kind: adapter.kind.as_str().into(),
        ms_per_frame: quantiles([p50, p90, p99, max]),
    };
    let chart = grouped_bars(
        "PERCEPTION MS PER FRAME",
        &QUANTILES,
        &[quantile_group(&format!("cloud to map ({})", adapter.kind.as_str()), [p50, p90, p99, max])],
        Scale::Shared,
    );
    write_outputs(&args.out, "perception", &doc, &chart)
}

/// A synthetic split: one random box obstacle per sample, its cells set and its lattice as V_t.
fn synthetic_split(n: usize, grid: usize) -> gmipc_ipc::dataset::Split {
    use rand::Rng;
    let mut rng = rng_for(5, 11, 0);
    let mut s = gmipc_ipc::dataset::Split::new(grid, grid);
    let half = shared_types::ARENA_HALF as f32;
    let cs = 2.0 * half / grid as f32;
    for _ in 0..n {
        let (cx, cy, hx, hy) = (
            rng.random_range(-3.0..3.0f32),
            rng.random_range(-3.0..3.0f32),
            rng.random_range(0.2..1.0f32),
            rng.random_range(0.2..1.0f32),
        );
        let mut map = vec![0u8; grid * grid];
        let mut free = vec![1u8; grid * grid];
        let mut truth = Vec::new();
        for j in 0..grid {
            for i in 0..grid {
                let (x, y) = (-half + (i as f32 + 0.5) * cs, -half + (j as f32 + 0.5) * cs);
                if (x - cx).abs() < hx && (y - cy).abs() < hy {
                    map[j * grid + i] = u8::from(rng.random_bool(0.7));
                    truth.push([x, y]);
                    free[j * grid + i] = 0;
                }
            }
        }
        let t = s.push_trial(0, &free);
        s.push_step(t, &map, [cx, cy - 3.0, 0.0, 0.4, cx, 4.5, 1.57], truth);
    }
    s
}

fn train_bench(mut args: TrainBenchArgs) -> Result<(), Failure> {
    use burn::optim::{AdamConfig, GradientsParams};
    use burn::prelude::*;
    use gmipc_ipc::model::{Architecture, GmIpc};
    use gmipc_ipc::train::{TrainOptions, batch_with, losses};
    if args.quick {
        args.steps = 3;
    }
    if args.steps == 0 || args.components == 0 || args.components > shared_types::limits::K_MAX {
        return Err(Failure::input("--steps must be at least 1 and --components 1..=8"));
    }
    let opts = TrainOptions { components: args.components, ..TrainOptions::default() };
    let arch = Architecture {
        components: args.components,
        grid: 128,
        fusion: 256,
        max_trace: gmipc_ipc::model::DEFAULT_MAX_TRACE,
        head: Default::default(),
        slot_shape: false,
        slot_heights: false,
        slot_above_floor: false,
        slot_seen: false,
    };
    let split = synthetic_split(64, 128);
    let plain = gmipc_ipc::backend_device(&args.backend).map_err(Failure::input)?;
    let device = plain.clone().autodiff();
    device.seed(1);
    let mut model = GmIpc::new(&arch, &device);
    let mut optim = AdamConfig::new().init();
    let mut rng = rng_for(1, 12, 0);
    let mut ms = Vec::new();
    for k in 0..args.steps + 3 {
        let idx: Vec<usize> = (0..opts.batch).map(|i| (k * opts.batch + i) % split.steps()).collect();
        let t0 = Instant::now();
        let b = batch_with(&split, &idx, &opts, &mut rng, &device, true);
        let (total, _) = losses(&model, &b, &opts);
        let grads = GradientsParams::from_grads(total.backward(), &model);
        model = optim.step(1e-3, model, grads);
        if k >= 3 {
            ms.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    let [p50, p90, p99, pmax] = percentiles(&mut ms);
    let samples = opts.batch as f64 / (p50 / 1e3);
    // Inference as the ipc stage runs it: one map, plain device, no autodiff.
    let infer_model = model.valid();
    let mut inf = Vec::new();
    let inferences = if args.quick { 30 } else { 200 };
    for k in 0..inferences + 10 {
        let b = batch_with(&split, &[k % split.steps()], &opts, &mut rng, &plain, false);
        let t0 = Instant::now();
        let m = infer_model.forward(b.maps, b.states);
        let _ = m.weights.into_data();
        if k >= 10 {
            inf.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    let [i50, i90, i99, imax] = percentiles(&mut inf);
    println!("GM-IPC network, K = {}, 128 x 128 maps, burn backend {}", args.components, args.backend);
    println!(
        "  training step (batch {}, forward + backward + Adam, incl. batch assembly): p50 {p50:.1} ms, p90 {p90:.1} ms, p99 {p99:.1} ms",
        opts.batch
    );
    println!("  throughput at p50: {samples:.0} samples/s");
    println!("  inference, one map: p50 {i50:.3} ms, p90 {i90:.3} ms, p99 {i99:.3} ms");
    let doc = TrainBench {
        bench: "train".into(),
        quick: args.quick,
        backend: args.backend.clone(),
        components: args.components,
        batch: opts.batch,
        steps: args.steps,
        train_step_ms: quantiles([p50, p90, p99, pmax]),
        samples_per_s: samples,
        inference_ms: quantiles([i50, i90, i99, imax]),
    };
    let chart = grouped_bars(
        &format!("GM-IPC NETWORK ON {}, MS", args.backend.to_uppercase()),
        &QUANTILES,
        &[
            quantile_group(&format!("train step, batch {}", opts.batch), [p50, p90, p99, pmax]),
            quantile_group("inference, one map", [i50, i90, i99, imax]),
        ],
        Scale::PerGroup,
    );
    write_outputs(&args.out, "train", &doc, &chart)
}
