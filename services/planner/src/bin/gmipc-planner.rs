//! The planner stage: mixture in, velocity command out. A mixture that fails validation gets a
//! hold command (the robot stands still), never a guess.

use std::process::ExitCode;

use clap::Parser;
use gmipc_bus::stage::{StageArgs, exit, serve_planner};
use gmipc_planner::Planner;

#[derive(Parser)]
#[command(name = "gmipc-planner", about = "gmipc planner stage (started by `gmipc run`)")]
struct Args {
    #[command(flatten)]
    stage: StageArgs,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let run = || serve_planner("planner", &args.stage, &mut Planner::new(&args.stage.config()?));
    exit("planner", run())
}
