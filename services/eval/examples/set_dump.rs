//! Diagnostic: every served component, the robot position and a subsample of V_t of each step
//! of closed-loop trials, so that other ways to enlarge the served sets than one covariance
//! scale can be scored offline (`set_family.py` beside it).
//!
//! `cargo run --release -p gmipc-eval --example set_dump -- MODEL SCENARIO FIRST_SEED TRIALS > sets.csv`
//!
//! Rows: `C,trial,step,rx,ry,mx,my,xx,xy,yy` per served component (covariance as served),
//! `P,trial,step,x,y,obstacle` per kept V_t sample (about 256 per step), `F,trial,step,area` with the
//! footprint area of V_t (m^2).

use gmipc_ipc::{Provider, ProviderKind};
use gmipc_sim::{Scenario, Scene};
use gpu_kernels::Compute;
use shared_types::config::{ComputePolicy, Config};
use std::io::Write;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some([model, scenario, seed, trials]) = args.get(..4) else {
        eprintln!("usage: set_dump MODEL SCENARIO FIRST_SEED TRIALS");
        std::process::exit(2);
    };
    let parsed = (scenario.parse::<Scenario>(), seed.parse::<u64>(), trials.parse::<u64>());
    let (Ok(scenario), Ok(seed), Ok(trials)) = parsed else {
        eprintln!("set_dump: bad scenario {scenario:?}, seed {seed:?} or trial count {trials:?}");
        std::process::exit(2);
    };
    let config = Config::default();
    let mut provider = match Provider::new(ProviderKind::Model(model.into()), &config) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("set_dump: {e}");
            std::process::exit(1);
        }
    };
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let mut emit = |line: std::fmt::Arguments<'_>| {
        if writeln!(out, "{line}").is_err() {
            std::process::exit(0);
        }
    };
    for t in seed..seed + trials {
        let Ok(compute) = Compute::new(ComputePolicy::Cpu) else { return };
        let scene = Scene::generate(scenario, t);
        gmipc_eval::runner::run_trial_with(
            scene,
            &config,
            &mut provider,
            compute,
            t,
            |_, u| u,
            |sim, s| {
                if s.truth_points.is_empty() || !s.cells.contains(&1) {
                    return;
                }
                let r = s.map.robot.position;
                for c in s.mixture.active() {
                    let [xx, xy, yy] = c.cov;
                    emit(format_args!(
                        "C,{t},{},{},{},{},{},{xx},{xy},{yy}",
                        s.seq, r[0], r[1], c.mean[0], c.mean[1]
                    ));
                }
                let stride = s.truth_points.len().div_ceil(256).max(1);
                for &o in sim.visible() {
                    for p in sim.truth().samples(o).iter().step_by(stride) {
                        emit(format_args!("P,{t},{},{},{},{o}", s.seq, p.x, p.y));
                    }
                }
                emit(format_args!("F,{t},{},{}", s.seq, sim.truth().area(sim.visible())));
            },
        );
    }
}
