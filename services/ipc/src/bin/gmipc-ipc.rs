//! The IPC stage: occupancy map (and, for the oracle, ground truth) in, mixture out.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use gmipc_bus::{Bus, BusError, Publisher, ReceivedSlice, SliceSubscriber};
use gmipc_ipc::{Provider, ProviderKind};
use shared_types::config::Config;
use shared_types::services::Topic;
use shared_types::{Mixture, OccupancyHeader, Point2, Stamp, TruthHeader};

#[derive(Parser)]
#[command(name = "gmipc-ipc", about = "gmipc IPC stage (started by `gmipc run`)")]
struct Args {
    #[arg(long)]
    run_id: String,
    #[arg(long)]
    config: Option<PathBuf>,
    /// em, oracle (uses ground truth: an upper bound), or a GM-IPC model file (.safetensors).
    #[arg(long, default_value = "em")]
    provider: ProviderKind,
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("[ipc] error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<(), String> {
    let config = match &args.config {
        Some(p) => Config::load(p).map_err(|e| e.to_string())?,
        None => Config::default(),
    };
    let needs_truth = args.provider.needs_truth();
    eprintln!("[ipc] mixture provider: {}", args.provider.label());
    let mut provider = Provider::new(args.provider, &config)?;
    let bus = Bus::open(&args.run_id, "ipc").map_err(|e| e.to_string())?;
    let mut maps = SliceSubscriber::<OccupancyHeader, u8>::new(
        &bus,
        Topic::Occupancy.as_str(),
        OccupancyHeader::validate_map,
    )
    .map_err(|e| e.to_string())?;
    let mut truths = if needs_truth {
        Some(
            SliceSubscriber::<TruthHeader, Point2>::new(
                &bus,
                Topic::Truth.as_str(),
                TruthHeader::validate_truth,
            )
            .map_err(|e| e.to_string())?,
        )
    } else {
        None
    };
    let mixtures = Publisher::<Mixture>::new(&bus, Topic::Mixture.as_str()).map_err(|e| e.to_string())?;
    println!("ready");
    let mut truth: Option<ReceivedSlice<TruthHeader, Point2>> = None;
    loop {
        let map = match maps.recv(Duration::from_secs(3600)) {
            Ok(m) => m,
            Err(BusError::Timeout { .. }) => continue,
            Err(BusError::Rejected { error, .. }) => {
                eprintln!("[ipc] map rejected: {error}");
                continue;
            }
            Err(BusError::Terminated) => return Ok(()),
            Err(e) => return Err(e.to_string()),
        };
        let seq = map.header().trace.seq;
        if let Some(sub) = truths.as_mut() {
            // The sim publishes a step's truth with its cloud: it is here by now, or about to be.
            while truth.as_ref().is_none_or(|t| t.header().trace.seq < seq) {
                match sub.recv(Duration::from_secs(5)) {
                    Ok(t) => truth = Some(t),
                    Err(BusError::Terminated) => return Ok(()),
                    Err(e) => {
                        eprintln!("[ipc] no truth for step {seq}: {e}");
                        break;
                    }
                }
            }
        }
        let t = truth.as_ref().filter(|t| t.header().trace.seq == seq).map(|t| (t.header(), t.items()));
        mixtures
            .send_with(|m| {
                *m = provider.mixture(map.header(), map.items(), t);
                m.trace.stamp(Stamp::IpcPublish);
            })
            .map_err(|e| e.to_string())?;
    }
}
