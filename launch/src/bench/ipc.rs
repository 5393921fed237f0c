//! `gmipc bench ipc`: the mixture provider's time per map, on the maps of one closed-loop trial
//! (recorded in-process with the model driving, then replayed), so the maps and clusters are
//! those the pipeline's ipc stage sees.

use std::path::PathBuf;
use std::time::Instant;

use gmipc_eval::runner::run_trial_with;
use gmipc_ipc::{Provider, ProviderKind};
use gmipc_sim::{Scenario, Scene};
use gpu_kernels::Compute;
use shared_types::OccupancyHeader;
use shared_types::config::ComputePolicy;

use crate::Failure;
use crate::bench::{QUANTILES, percentiles, quantile_group, write_outputs};
use crate::scene_cmd::load_config;

#[derive(clap::Args)]
pub struct IpcArgs {
    /// The provider: a model file, em or oracle (the oracle needs the truth: not replayable).
    #[arg(long, default_value = "models/gm-ipc-mixed.safetensors")]
    model: String,
    #[arg(long, default_value = "mixed")]
    scenario: Scenario,
    #[arg(long, default_value_t = 9_000_000)]
    seed: u64,
    /// Replays of the recorded maps.
    #[arg(long, default_value_t = 5)]
    runs: usize,
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// One replay of 30 maps: a check that it works, not a measurement.
    #[arg(long)]
    quick: bool,
    /// Directory for ipc.json and ipc.png.
    #[arg(long, value_name = "DIR", default_value = "out/bench-ipc")]
    out: PathBuf,
}

pub fn ipc(a: IpcArgs) -> Result<(), Failure> {
    let mut config = load_config(&a.config)?;
    let kind: ProviderKind = a.model.parse().map_err(Failure::input)?;
    crate::scene_cmd::serve_config(&mut config, &kind)?;
    if kind.needs_truth() {
        return Err(Failure::input("the oracle needs each step's truth: bench a model file or em"));
    }
    if a.runs == 0 {
        return Err(Failure::input("--runs must be at least 1"));
    }
    let mut provider = Provider::new(kind, &config).map_err(Failure::input)?;
    let compute = Compute::new(ComputePolicy::Cpu).map_err(|e| Failure::runtime(e.to_string()))?;
    let mut maps: Vec<(OccupancyHeader, Vec<u8>)> = Vec::new();
    let scene = Scene::generate(a.scenario, a.seed);
    run_trial_with(
        scene,
        &config,
        &mut provider,
        compute,
        a.seed,
        |_, u| u,
        |_, s| maps.push((*s.map, s.cells.to_vec())),
    );
    let (runs, take) = if a.quick { (1, 30) } else { (a.runs, maps.len()) };
    let maps = &maps[..take.min(maps.len())];
    if maps.is_empty() {
        return Err(Failure::runtime("the recorded trial has no step"));
    }
    let (mut ms, mut served) = (Vec::with_capacity(runs * maps.len()), Vec::new());
    for _ in 0..runs {
        for (header, cells) in maps {
            let t0 = Instant::now();
            let m = provider.mixture(header, cells, None);
            ms.push(t0.elapsed().as_secs_f64() * 1e3);
            served.push(m.count as f64);
        }
    }
    let [p50, p90, p99, max] = percentiles(&mut ms);
    let mean_served = served.iter().sum::<f64>() / served.len() as f64;
    println!(
        "mixture provider {} on the {} maps of {} seed {} (recorded closed loop), {runs} replays",
        a.model,
        maps.len(),
        a.scenario,
        a.seed
    );
    println!(
        "  ms per map: p50 {p50:.3}  p90 {p90:.3}  p99 {p99:.3}  max {max:.3}; components served, mean {mean_served:.2}"
    );
    let doc = gmipc_eval::bench_report::IpcBench {
        bench: "ipc".into(),
        quick: a.quick,
        model: a.model.clone(),
        scenario: a.scenario.to_string(),
        seed: a.seed,
        maps: maps.len(),
        runs,
        mean_components: mean_served,
        ms_per_map: crate::bench::quantiles([p50, p90, p99, max]),
    };
    let chart = gmipc_eval::charts::grouped_bars(
        "MIXTURE PROVIDER MS PER MAP",
        &QUANTILES,
        &[quantile_group("map to mixture", [p50, p90, p99, max])],
        gmipc_eval::charts::Scale::Shared,
    );
    write_outputs(&a.out, "ipc", &doc, &chart)
}
