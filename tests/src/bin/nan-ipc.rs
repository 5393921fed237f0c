//! A faulty IPC stage for the fault tests: the EM provider, except that every fifth step's
//! mixture carries a NaN mean. The planner must reject those and hold the robot.

use gmipc_bus::stage::{StageArgs, exit, serve_ipc};
use gmipc_ipc::{Provider, ProviderKind};
use shared_types::stage::IpcRole;
use shared_types::{Mixture, OccupancyHeader, Point2, TruthHeader};

struct EveryFifthNan(Provider);

impl IpcRole for EveryFifthNan {
    fn provide(
        &mut self,
        map: &OccupancyHeader,
        cells: &[u8],
        truth: Option<(&TruthHeader, &[Point2])>,
    ) -> Mixture {
        let mut m = self.0.provide(map, cells, truth);
        if map.trace.seq % 5 == 4 {
            m.count = m.count.max(1);
            m.components[0].mean[0] = f32::NAN;
        }
        m
    }
}

#[derive(clap::Parser)]
struct Args {
    #[command(flatten)]
    stage: StageArgs,
    /// What `gmipc run` asks for; this stage always serves EM (with its NaNs).
    #[arg(long)]
    provider: Option<String>,
}

fn main() -> std::process::ExitCode {
    let args = <Args as clap::Parser>::parse();
    let run = || {
        let provider = Provider::new(ProviderKind::Em, &args.stage.config()?)?;
        serve_ipc("nan-ipc", &args.stage, &mut EveryFifthNan(provider))
    };
    exit("nan-ipc", run())
}
