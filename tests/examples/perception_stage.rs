//! A perception stage written against `gmipc_bus::stage`: it skips boxes altogether and marks
//! every cell that holds a return above the floor. Swap it in with
//! `gmipc run --stage perception=target/release/examples/perception_stage ...`.
//! On SIGTERM it says on stderr how many maps it served (the swap test looks for that line).

use clap::Parser;
use gmipc_bus::stage::{StageArgs, exit, serve_perception};
use shared_types::stage::PerceptionRole;
use shared_types::{CloudHeader, GridSpec, OccupancyHeader, Point, Stamp};

struct AboveFloor {
    grid: GridSpec,
    served: u64,
}

impl PerceptionRole for AboveFloor {
    fn grid(&self) -> GridSpec {
        self.grid
    }

    fn perceive(
        &mut self,
        cloud: &CloudHeader,
        points: &[Point],
        map: &mut OccupancyHeader,
        cells: &mut [u8],
    ) -> Vec<String> {
        let mut trace = cloud.trace;
        trace.stamp(Stamp::PerceptionReceive);
        *map = OccupancyHeader { trace, robot: cloud.robot, grid: self.grid, boxes: 0, _reserved: 0 };
        let world = cloud.camera.world_frame();
        for w in points.iter().filter(|p| p.is_finite()).map(|p| world.to_world(p)).filter(|w| w[2] > 0.05) {
            if let Some(c) = self.grid.cell_of(w[0], w[1]) {
                cells[c] = 1;
            }
        }
        self.served += 1;
        Vec::new()
    }
}

#[derive(Parser)]
struct Args {
    #[command(flatten)]
    stage: StageArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let run = || {
        let mut core = AboveFloor { grid: args.stage.config()?.grid.spec(), served: 0 };
        serve_perception("perception-example", &args.stage, &mut core, &[])?;
        eprintln!("[perception-example] served {} maps", core.served);
        Ok(())
    };
    exit("perception-example", run())
}
