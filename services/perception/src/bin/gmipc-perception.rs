//! The perception stage: point cloud in, occupancy map out, written straight into the loaned
//! shared-memory sample. The compute adapter it rasterizes on is reported to `gmipc run`.

use std::process::ExitCode;

use clap::Parser;
use gmipc_bus::stage::{StageArgs, exit, serve_perception};
use gmipc_perception::Perception;
use gpu_kernels::Compute;

#[derive(Parser)]
#[command(name = "gmipc-perception", about = "gmipc perception stage (started by `gmipc run`)")]
struct Args {
    #[command(flatten)]
    stage: StageArgs,
}

fn main() -> ExitCode {
    let args = Args::parse();
    exit("perception", run(&args.stage))
}

fn run(stage: &StageArgs) -> Result<(), String> {
    let config = stage.config()?;
    let compute = Compute::from_env(config.compute.adapter).map_err(|e| e.to_string())?;
    let report = compute.report().clone();
    if let Some(w) = &report.warning {
        eprintln!("[perception] warning: {w}");
    }
    let adapter = format!("adapter {} ({})", report.name, report.kind.as_str());
    serve_perception("perception", stage, &mut Perception::new(&config, compute), &[adapter])
}
