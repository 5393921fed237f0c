//! Training data: randomised trials driven by a fixed data-collection controller, the MPC-CBF
//! planner on oracle ellipses with Gaussian exploration noise on every command, recording what
//! training needs (gmipc_ipc::dataset documents the format).
//!
//! Seeds: a split's trials use consecutive scene seeds from its base; train from `seed`,
//! validation (early stopping) from `seed + 1_000_000`, calibration (the conformal covariance
//! scale, gmipc_ipc::calibrate) from `seed + 2_000_000`. Evaluation (issue
//! "Reproduce") uses seeds from 9_000_000 on, so evaluation never sees a training scene.

use std::ops::Range;

use gmipc_ipc::dataset::{Split, state_vector};
use gmipc_ipc::{Provider, ProviderKind};
use gmipc_sim::{Scenario, Scene};
use gpu_kernels::Compute;
use rand::Rng;
use shared_types::config::Config;

use crate::runner::run_trial_with;

pub const VALIDATION_OFFSET: u64 = 1_000_000;
pub const CALIBRATION_OFFSET: u64 = 2_000_000;
pub const EVALUATION_BASE: u64 = 9_000_000;
/// Default exploration noise: standard deviation of each command component (m/s).
pub const EXPLORATION_STD: f64 = 0.08;

/// The data-collection controller: the planner on `driver`'s mixtures (the oracle by default;
/// a trained model gives trials in the states that model drives into), plus Gaussian noise of
/// `noise` m/s on each command component.
#[derive(Debug, Clone, PartialEq)]
pub struct Collector {
    pub driver: ProviderKind,
    pub noise: f64,
    /// Record the floor seen free with every step (gmipc_ipc::seen; `train --slot-seen` reads
    /// it). Off, datagen casts no rays.
    pub seen: bool,
}

impl Default for Collector {
    fn default() -> Self {
        Self { driver: ProviderKind::Oracle, noise: EXPLORATION_STD, seen: false }
    }
}
/// Every this many steps is recorded (neighbouring steps are nearly the same sample).
pub const STRIDE: u64 = 2;
/// V_t is stored evenly thinned to at most this many samples per step (training draws a few
/// hundred; evaluation measures inclusion on the full V_t from the simulator).
pub const MAX_STORED_TRUTH: usize = 1024;

fn gauss(rng: &mut impl Rng) -> f64 {
    let (u1, u2): (f64, f64) = (rng.random(), rng.random());
    (-2.0 * (1.0 - u1).ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The trials of `seeds` in `scenario`, recorded into one split, on two threads (the machine
/// has two cores). `progress(done, steps)` is called after each trial. The split is the same
/// as a single thread would make: each half is recorded alone, then they are joined in order.
pub fn generate(
    scenario: Scenario,
    seeds: Range<u64>,
    config: &Config,
    collector: &Collector,
    progress: impl FnMut(usize, usize) + Send,
) -> Result<Split, String> {
    // Fail on a bad model file before any thread starts.
    Provider::new(collector.driver.clone(), config)?;
    let mid = seeds.start + (seeds.end - seeds.start) / 2;
    let progress = std::sync::Mutex::new((progress, 0usize, 0usize));
    let tick = |steps: usize| {
        let mut p = progress.lock().unwrap_or_else(|e| e.into_inner());
        p.1 += 1;
        p.2 += steps;
        let (done, total) = (p.1, p.2);
        (p.0)(done, total);
    };
    let (first, second) = std::thread::scope(|s| {
        let a = s.spawn(|| generate_serial(scenario, seeds.start..mid, config, collector, &tick));
        let b = generate_serial(scenario, mid..seeds.end, config, collector, &tick);
        (a.join().expect("datagen thread panicked"), b)
    });
    let mut first = first?;
    first.append(second?);
    Ok(first)
}

fn generate_serial(
    scenario: Scenario,
    seeds: Range<u64>,
    config: &Config,
    collector: &Collector,
    tick: &(impl Fn(usize) + Sync),
) -> Result<Split, String> {
    let grid = config.grid.spec();
    let mut split = Split::new(grid.cells_y as usize, grid.cells_x as usize);
    if collector.seen {
        split.record_seen();
    }
    let view = gmipc_ipc::seen::FloorView::of(&config.camera);
    let mut driver = Provider::new(collector.driver.clone(), config)?;
    for seed in seeds {
        let before = split.steps();
        let scene = Scene::generate(scenario, seed);
        let mut rng = gmipc_sim::rng_for(seed, 7, 0);
        let mut trial_index = None;
        // Every frame adds to the floor seen, also the frames not recorded.
        let mut seen = collector.seen.then(|| gmipc_ipc::seen::SeenFree::new(grid.cells_x as usize, view));
        let compute =
            Compute::new(shared_types::config::ComputePolicy::Cpu).expect("the CPU reference always exists");
        run_trial_with(
            scene,
            config,
            &mut driver,
            compute,
            seed,
            |_, u| [u[0] + collector.noise * gauss(&mut rng), u[1] + collector.noise * gauss(&mut rng)],
            |sim, step| {
                let t = *trial_index.get_or_insert_with(|| split.push_trial(seed, sim.truth().free_cells()));
                let pose = gmipc_ipc::slots::Pose::of(&step.map.robot);
                let seen_now = seen.as_mut().map(|s| s.observe(seed, step.seq, step.cells, &pose));
                if step.seq % STRIDE != 0 || step.truth_points.is_empty() {
                    return;
                }
                let state = state_vector(&step.map.robot);
                let stride = step.truth_points.len().div_ceil(MAX_STORED_TRUTH).max(1);
                // V_t is the visible obstacles' samples back to back: label each with its own.
                let labels: Vec<u8> = sim
                    .visible()
                    .iter()
                    .flat_map(|&o| std::iter::repeat_n(o.min(254) as u8, sim.truth().samples(o).len()))
                    .collect();
                let known = labels.len() == step.truth_points.len();
                split.push_labelled_step(
                    t,
                    step.cells,
                    state,
                    step.truth_points.iter().enumerate().step_by(stride).map(|(i, p)| {
                        ([p.x, p.y], if known { labels[i] } else { gmipc_ipc::dataset::UNKNOWN_OBSTACLE })
                    }),
                );
                if let Some(seen_now) = seen_now {
                    split.push_seen(seen_now);
                }
            },
        );
        tick(split.steps() - before);
    }
    Ok(split)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_floor_seen_is_recorded_only_when_asked() {
        let config = Config::default();
        let plain = generate(Scenario::Chair, 0..1, &config, &Collector::default(), |_, _| {}).unwrap();
        assert!(plain.steps() > 0 && !plain.has_seen());
        let with = Collector { seen: true, ..Collector::default() };
        let seen = generate(Scenario::Chair, 0..1, &config, &with, |_, _| {}).unwrap();
        assert!(seen.has_seen());
        // The same trial, the same steps; the camera has seen some floor by the last one.
        assert_eq!(seen.steps(), plain.steps());
        let mut cells = vec![0u8; seen.cells()];
        seen.seen_of(seen.steps() - 1, &mut cells);
        assert!(cells.iter().any(|&c| c != 0));
    }
}
