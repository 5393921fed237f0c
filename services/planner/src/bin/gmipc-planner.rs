//! The planner stage: mixture in, velocity command out. A mixture that fails validation gets a
//! hold command (the robot stands still), never a guess.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use gmipc_bus::{Bus, BusError, Publisher, Subscriber};
use gmipc_planner::Planner;
use shared_types::config::Config;
use shared_types::services::Topic;
use shared_types::{Command, Mixture, PlanStatus, Stamp};

#[derive(Parser)]
#[command(name = "gmipc-planner", about = "gmipc planner stage (started by `gmipc run`)")]
struct Args {
    #[arg(long)]
    run_id: String,
    #[arg(long)]
    config: Option<PathBuf>,
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("[planner] error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<(), String> {
    let config = match &args.config {
        Some(p) => Config::load(p).map_err(|e| e.to_string())?,
        None => Config::default(),
    };
    let mut planner = Planner::new(&config);
    let bus = Bus::open(&args.run_id, "planner").map_err(|e| e.to_string())?;
    let mut mixtures =
        Subscriber::<Mixture>::new(&bus, Topic::Mixture.as_str()).map_err(|e| e.to_string())?;
    let commands = Publisher::<Command>::new(&bus, Topic::Command.as_str()).map_err(|e| e.to_string())?;
    println!("ready");
    loop {
        let (mixture, verdict) = match mixtures.recv_any(Duration::from_secs(3600)) {
            Ok(v) => v,
            Err(BusError::Timeout { .. }) => continue,
            Err(BusError::Terminated) => return Ok(()),
            Err(e) => return Err(e.to_string()),
        };
        let command = match verdict {
            Some(error) => {
                eprintln!("[planner] step {}: mixture rejected ({error}): holding", mixture.trace.seq);
                Planner::hold(&mixture.trace)
            }
            None => {
                let (command, plan) = planner.command(&mixture);
                if plan.status == PlanStatus::Fallback {
                    eprintln!(
                        "[planner] step {}: fallback, braking ({})",
                        mixture.trace.seq,
                        plan.reason.unwrap_or_default()
                    );
                }
                command
            }
        };
        commands
            .send_with(|c| {
                *c = command;
                c.trace.stamp(Stamp::PlannerPublish);
            })
            .map_err(|e| e.to_string())?;
    }
}
