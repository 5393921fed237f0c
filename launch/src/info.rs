//! `gmipc info`: what gmipc would run on and with.

use std::path::PathBuf;

use gpu_kernels::{Compute, policy_from_env};
use shared_types::Config;

use crate::Failure;

#[derive(clap::Args)]
pub struct Args {
    /// Pipeline config (TOML) to validate and show; without it, the built-in defaults.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<(), Failure> {
    let config = match &args.config {
        Some(path) => Config::load(path).map_err(|e| Failure::input(e.to_string()))?,
        None => Config::default(),
    };
    let from_env = std::env::var("GMIPC_COMPUTE").ok().filter(|v| !v.trim().is_empty());
    let policy = policy_from_env(config.compute.adapter).map_err(|e| Failure::input(e.to_string()))?;
    let compute = Compute::new(policy).map_err(|e| Failure::runtime(e.to_string()))?;
    let report = compute.report();

    println!("gmipc {}", env!("CARGO_PKG_VERSION"));
    let source = if from_env.is_some() { "GMIPC_COMPUTE" } else { "config compute.adapter" };
    println!("compute policy:  {} (from {source})", policy.as_str());
    println!("compute adapter: {}", report.name);
    println!("  kind:          {}", report.kind.as_str());
    println!("  backend:       {}", report.backend);
    println!("  driver:        {}", report.driver);
    if let Some(w) = &report.warning {
        println!("  warning:       {w}");
    }
    match &args.config {
        Some(p) => println!("config:          {} (valid)", p.display()),
        None => println!("config:          built-in defaults"),
    }
    println!();
    print!("{}", config.to_toml());
    Ok(())
}
