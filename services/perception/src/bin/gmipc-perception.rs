//! The perception stage: point cloud in, occupancy map out, written straight into the loaned
//! shared-memory sample.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use gmipc_bus::{Bus, BusError, SlicePublisher, SliceSubscriber};
use gmipc_perception::Perception;
use gpu_kernels::Compute;
use shared_types::config::Config;
use shared_types::services::Topic;
use shared_types::{CloudHeader, OccupancyHeader, Point, Stamp, Validate, ValidationError};

#[derive(Parser)]
#[command(name = "gmipc-perception", about = "gmipc perception stage (started by `gmipc run`)")]
struct Args {
    #[arg(long)]
    run_id: String,
    #[arg(long)]
    config: Option<PathBuf>,
}

/// Only the header must be sound: bad points are dropped by the stage itself, with a reason.
/// The header and its `unused` count; the points themselves are checked (and bad ones dropped
/// with a note) by the stage core.
fn header_only(h: &CloudHeader, items: &[Point]) -> Result<(), ValidationError> {
    h.validate()?;
    if h.unused as usize > items.len() {
        return Err(ValidationError::new(
            "unused",
            format!("{} unused slots in a slice of {}", h.unused, items.len()),
        ));
    }
    Ok(())
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("[perception] error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<(), String> {
    let config = match &args.config {
        Some(p) => Config::load(p).map_err(|e| e.to_string())?,
        None => Config::default(),
    };
    let compute = Compute::from_env(config.compute.adapter).map_err(|e| e.to_string())?;
    let report = compute.report().clone();
    if let Some(w) = &report.warning {
        eprintln!("[perception] warning: {w}");
    }
    let mut perception = Perception::new(&config, compute);
    let cells = perception.grid().len();
    let bus = Bus::open(&args.run_id, "perception").map_err(|e| e.to_string())?;
    let mut clouds =
        SliceSubscriber::<CloudHeader, Point>::new(&bus, Topic::PointCloud.as_str(), header_only)
            .map_err(|e| e.to_string())?;
    let maps = SlicePublisher::<OccupancyHeader, u8>::new(&bus, Topic::Occupancy.as_str(), cells)
        .map_err(|e| e.to_string())?;
    println!("adapter {} ({})", report.name, report.kind.as_str());
    println!("ready");
    loop {
        match clouds.recv(Duration::from_secs(3600)) {
            Ok(cloud) => {
                let mut notes = Vec::new();
                maps.send_zeroed(cells, |h, map| {
                    let points = cloud.header().points(cloud.items());
                    notes = perception.process(cloud.header(), points, h, map).notes;
                    h.trace.stamp(Stamp::PerceptionPublish);
                })
                .map_err(|e| e.to_string())?;
                for n in notes {
                    eprintln!("[perception] step {}: {n}", cloud.header().trace.seq);
                }
            }
            Err(BusError::Timeout { .. }) => continue,
            Err(BusError::Rejected { error, .. }) => eprintln!("[perception] cloud rejected: {error}"),
            Err(BusError::Terminated) => return Ok(()),
            Err(e) => return Err(e.to_string()),
        }
    }
}
