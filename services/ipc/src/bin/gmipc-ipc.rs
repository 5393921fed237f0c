//! The IPC stage: occupancy map (and, for the oracle, ground truth) in, mixture out.

use std::process::ExitCode;

use clap::Parser;
use gmipc_bus::stage::{StageArgs, exit, serve_ipc};
use gmipc_ipc::{Provider, ProviderKind};

#[derive(Parser)]
#[command(name = "gmipc-ipc", about = "gmipc IPC stage (started by `gmipc run`)")]
struct Args {
    #[command(flatten)]
    stage: StageArgs,
    /// em, oracle (uses ground truth: an upper bound), or a GM-IPC model file (.safetensors).
    #[arg(long, default_value = "em")]
    provider: ProviderKind,
}

fn main() -> ExitCode {
    let args = Args::parse();
    eprintln!("[ipc] mixture provider: {}", args.provider.label());
    let run =
        || serve_ipc("ipc", &args.stage, &mut Provider::new(args.provider.clone(), &args.stage.config()?)?);
    exit("ipc", run())
}
