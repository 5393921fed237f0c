//! Diagnostic: where perception's time goes, step by step, in one closed-loop trial driven by a
//! model (the trial `gmipc bench pipeline` runs), with the compute policy of the environment
//! (`GMIPC_COMPUTE`, default auto).
//!
//! `cargo run --release -p gmipc-eval --example perception_phases -- MODEL [SCENARIO SEED] > phases.csv`
//!
//! Columns: step, input points, obstacle voxels, boxes, y-hat points, occupied cells, total us,
//! then one column per phase (gmipc_perception::PHASES), us.

use gmipc_ipc::{Provider, ProviderKind};
use gmipc_perception::{PHASES, Perception};
use gmipc_planner::Planner;
use gmipc_sim::{Scenario, Scene, Simulator, TrialStatus};
use shared_types::config::Config;
use shared_types::{OccupancyHeader, Stamp};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(model), scenario, seed) = (args.first(), args.get(1), args.get(2)) else {
        eprintln!("usage: perception_phases MODEL [SCENARIO SEED]");
        std::process::exit(2)
    };
    let scenario: Scenario = scenario.map_or(Ok(Scenario::Mixed), |s| s.parse()).unwrap_or_else(|e| {
        eprintln!("perception_phases: {e}");
        std::process::exit(2)
    });
    let seed: u64 = seed.map_or(Ok(9_000_000), |s| s.parse()).unwrap_or_else(|e| {
        eprintln!("perception_phases: bad seed: {e}");
        std::process::exit(2)
    });
    let config = Config::default();
    let compute = gpu_kernels::Compute::from_env(config.compute.adapter).unwrap_or_else(|e| {
        eprintln!("perception_phases: {e}");
        std::process::exit(1)
    });
    let mut provider = Provider::new(ProviderKind::Model(model.into()), &config).unwrap_or_else(|e| {
        eprintln!("perception_phases: {e}");
        std::process::exit(1)
    });
    let scene = Scene::generate(scenario, seed);
    let mut sim = Simulator::new(scene, &config, seed);
    let mut perception = Perception::new(&config, compute);
    let mut planner = Planner::new(&config);
    let mut cells = vec![0u8; perception.grid().len()];
    let mut header = OccupancyHeader::default();
    println!(
        "step,points,voxels,boxes,yhat,occupied,total_us,{}",
        PHASES.map(|p| format!("{p}_us")).join(",")
    );
    while sim.status() == TrialStatus::Running {
        sim.observe();
        let mut cloud = sim.cloud_header();
        cloud.trace.stamp(Stamp::SimPublish);
        let t0 = std::time::Instant::now();
        let r = perception.process(&cloud, sim.cloud(), &mut header, &mut cells);
        let total = t0.elapsed().as_secs_f64() * 1e6;
        let phases: Vec<String> = r.phase_ns.iter().map(|n| format!("{:.1}", *n as f64 / 1e3)).collect();
        println!(
            "{},{},{},{},{},{},{total:.1},{}",
            sim.step(),
            r.input_points,
            r.voxels,
            r.boxes.len(),
            r.yhat_points,
            r.occupied_cells,
            phases.join(",")
        );
        let mixture = provider.mixture(&header, &cells, None);
        let (command, _) = planner.command(&mixture);
        sim.apply([command.velocity[0] as f64, command.velocity[1] as f64]);
    }
}
