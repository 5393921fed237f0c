//! What every stage binary shares, the serve loops of the three message stages, and the sim's. A stage
//! binary is its arguments, its core and one call:
//!
//! ```ignore
//! #[derive(clap::Parser)]
//! struct Args { #[command(flatten)] stage: StageArgs }
//! fn main() -> ExitCode {
//!     let args = Args::parse();
//!     exit("planner", args.stage.config().and_then(|c| serve_planner("planner", &args.stage, &mut Planner::new(&c))))
//! }
//! ```
//!
//! The contract `gmipc run` holds a stage to (launch/pipeline.toml): it gets `--run-id ID
//! --config FILE`, opens its ports on the bus of that run, prints `ready` once they exist, stamps
//! the trace on receive (the core does) and on publish (the loop does), and exits cleanly on
//! SIGTERM.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use shared_types::config::Config;
use shared_types::limits::MAX_TRUTH_POINTS;
use shared_types::services::Topic;
use shared_types::stage::{IpcRole, PerceptionRole, PlannerRole, SimRole};
use shared_types::{
    CloudHeader, Command, Mixture, OccupancyHeader, Point, Point2, Stamp, TruthHeader, Validate,
};

use crate::{Bus, BusError, Publisher, ReceivedSlice, SlicePublisher, SliceSubscriber, Subscriber};

/// How long a receive waits before it looks again (a stage sleeps between messages; SIGTERM
/// is seen within the bus's own check interval).
const IDLE: Duration = Duration::from_secs(3600);

/// The arguments `gmipc run` gives every stage; flatten them into the binary's clap struct.
#[derive(clap::Args, Debug, Clone)]
pub struct StageArgs {
    /// The run's id: the stage's ports live on the bus of that run.
    #[arg(long)]
    pub run_id: String,
    /// The run's config (TOML); the defaults without it.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

impl StageArgs {
    pub fn config(&self) -> Result<Config, String> {
        match &self.config {
            Some(p) => Config::load(p).map_err(|e| e.to_string()),
            None => Ok(Config::default()),
        }
    }

    /// This stage's node on the run's bus.
    pub fn bus(&self, stage: &str) -> Result<Bus, String> {
        Bus::open(&self.run_id, stage).map_err(|e| e.to_string())
    }
}

/// A stage binary's exit: success, or one line `[name] error: ...` on stderr and status 1.
pub fn exit(name: &str, result: Result<(), String>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("[{name}] error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Tells `gmipc run` that this stage's ports exist (after any `extra` lines it should read,
/// such as `adapter NAME (KIND)`).
pub fn ready(extra: &[String]) -> Result<(), String> {
    let mut out = std::io::stdout().lock();
    for line in extra {
        writeln!(out, "{line}").map_err(|e| e.to_string())?;
    }
    writeln!(out, "ready").and_then(|_| out.flush()).map_err(|e| e.to_string())
}

/// Receives with `recv` and hands each message to `on` until SIGTERM: a timeout waits again, a
/// rejected message is logged and skipped, any other bus error ends the stage.
pub fn serve_loop<M>(
    name: &str,
    mut recv: impl FnMut(Duration) -> Result<M, BusError>,
    mut on: impl FnMut(M) -> Result<(), String>,
) -> Result<(), String> {
    loop {
        match recv(IDLE) {
            Ok(m) => on(m)?,
            Err(BusError::Timeout { .. }) => continue,
            Err(BusError::Rejected { topic, error }) => {
                eprintln!("[{name}] {topic}: message rejected: {error}")
            }
            Err(BusError::Terminated) => return Ok(()),
            Err(e) => return Err(e.to_string()),
        }
    }
}

/// Clouds whose header is sound; the points themselves are the core's to check (bad ones are
/// dropped there, with a note).
fn header_only(h: &CloudHeader, items: &[Point]) -> Result<(), shared_types::ValidationError> {
    h.validate()?;
    if h.unused as usize > items.len() {
        return Err(shared_types::ValidationError::new(
            "unused",
            format!("{} unused slots in a slice of {}", h.unused, items.len()),
        ));
    }
    Ok(())
}

/// Serves a perception core: each cloud into the loaned map sample, written in place.
pub fn serve_perception(
    name: &str,
    args: &StageArgs,
    core: &mut impl PerceptionRole,
    extra: &[String],
) -> Result<(), String> {
    let bus = args.bus(name)?;
    let cells = core.grid().len();
    let err = |e: BusError| e.to_string();
    let mut clouds =
        SliceSubscriber::<CloudHeader, Point>::new(&bus, Topic::PointCloud.as_str(), header_only)
            .map_err(err)?;
    let maps =
        SlicePublisher::<OccupancyHeader, u8>::new(&bus, Topic::Occupancy.as_str(), cells).map_err(err)?;
    ready(extra)?;
    serve_loop(
        name,
        |t| clouds.recv(t),
        |cloud| {
            let mut notes = Vec::new();
            maps.send_zeroed(cells, |h, map| {
                notes = core.perceive(cloud.header(), cloud.header().points(cloud.items()), h, map);
                h.trace.stamp(Stamp::PerceptionPublish);
            })
            .map_err(err)?;
            for n in notes {
                eprintln!("[{name}] step {}: {n}", cloud.header().trace.seq);
            }
            Ok(())
        },
    )
}

/// Serves a mixture provider: each map (with its step's truth, for a provider that wants it)
/// into one mixture.
pub fn serve_ipc(name: &str, args: &StageArgs, core: &mut impl IpcRole) -> Result<(), String> {
    let bus = args.bus(name)?;
    let err = |e: BusError| e.to_string();
    let mut maps = SliceSubscriber::<OccupancyHeader, u8>::new(
        &bus,
        Topic::Occupancy.as_str(),
        OccupancyHeader::validate_map,
    )
    .map_err(err)?;
    let mut truths = match core.needs_truth() {
        true => Some(
            SliceSubscriber::<TruthHeader, Point2>::new(
                &bus,
                Topic::Truth.as_str(),
                TruthHeader::validate_truth,
            )
            .map_err(err)?,
        ),
        false => None,
    };
    let mixtures = Publisher::<Mixture>::new(&bus, Topic::Mixture.as_str()).map_err(err)?;
    ready(&[])?;
    let mut truth: Option<ReceivedSlice<TruthHeader, Point2>> = None;
    serve_loop(
        name,
        |t| maps.recv(t),
        |map| {
            let seq = map.header().trace.seq;
            if let Some(sub) = truths.as_mut() {
                // The sim publishes a step's truth with its cloud: it is here by now, or about to be.
                while truth.as_ref().is_none_or(|t| t.header().trace.seq < seq) {
                    match sub.recv(Duration::from_secs(5)) {
                        Ok(t) => truth = Some(t),
                        Err(BusError::Terminated) => return Ok(()),
                        Err(e) => {
                            eprintln!("[{name}] no truth for step {seq}: {e}");
                            break;
                        }
                    }
                }
            }
            let t = truth.as_ref().filter(|t| t.header().trace.seq == seq).map(|t| (t.header(), t.items()));
            mixtures
                .send_with(|m| {
                    *m = core.provide(map.header(), map.items(), t);
                    m.trace.stamp(Stamp::IpcPublish);
                })
                .map_err(err)?;
            if let Some(w) = core.warning() {
                eprintln!("[{name}] warning: {w}");
            }
            Ok(())
        },
    )
}

/// Serves a planner: each mixture into one command; a mixture that fails validation gets the
/// core's hold command (the robot stands still), never a guess.
pub fn serve_planner(name: &str, args: &StageArgs, core: &mut impl PlannerRole) -> Result<(), String> {
    let bus = args.bus(name)?;
    let err = |e: BusError| e.to_string();
    let mut mixtures = Subscriber::<Mixture>::new(&bus, Topic::Mixture.as_str()).map_err(err)?;
    let commands = Publisher::<Command>::new(&bus, Topic::Command.as_str()).map_err(err)?;
    ready(&[])?;
    serve_loop(
        name,
        |t| mixtures.recv_any(t),
        |(mixture, verdict)| {
            let command = match verdict {
                Some(error) => {
                    eprintln!("[{name}] step {}: mixture rejected ({error}): holding", mixture.trace.seq);
                    core.hold(&mixture.trace)
                }
                None => {
                    let (command, note) = core.plan(&mixture);
                    if let Some(n) = note {
                        eprintln!("[{name}] {n}");
                    }
                    command
                }
            };
            commands
                .send_with(|c| {
                    *c = command;
                    c.trace.stamp(Stamp::PlannerPublish);
                })
                .map_err(err)
        },
    )
}

/// How the sim steps: in lockstep (each step waits up to `deadline` for its command) or in real
/// time (each step lasts `dt` of wall clock; a command that is not back by then is missed).
#[derive(Debug, Clone, Copy)]
pub struct Clock {
    pub realtime: bool,
    pub dt: Duration,
    pub deadline: Duration,
}

impl Clock {
    /// The run config's step (`run.dt`) and lockstep deadline (`run.stage_deadline_ms`).
    pub fn of(run: &shared_types::config::RunConfig, realtime: bool) -> Self {
        Self {
            realtime,
            dt: Duration::from_secs_f64(run.dt),
            deadline: Duration::from_millis(run.stage_deadline_ms),
        }
    }
}

/// How a trial served by `serve_sim` ended.
#[derive(Debug, Clone, Copy, Default)]
pub struct SimEnd {
    /// SIGTERM (or SIGINT) came before the trial ended: the last step got no command.
    pub interrupted: bool,
    /// Steps without a command in time (the robot held still).
    pub missed: u64,
}

/// Serves a simulator: each step's cloud (ray-cast straight into the loaned slice, the slots
/// past the last return marked unused) and truth out, that step's command back in; older
/// commands (late answers to held steps) are dropped.
pub fn serve_sim(
    name: &str,
    args: &StageArgs,
    core: &mut impl SimRole,
    cloud_slots: usize,
    clock: Clock,
) -> Result<SimEnd, String> {
    let bus = args.bus(name)?;
    let err = |e: BusError| e.to_string();
    let clouds = SlicePublisher::<CloudHeader, Point>::new(&bus, Topic::PointCloud.as_str(), cloud_slots)
        .map_err(err)?;
    let truths = SlicePublisher::<TruthHeader, Point2>::new(&bus, Topic::Truth.as_str(), MAX_TRUTH_POINTS)
        .map_err(err)?;
    let mut commands = Subscriber::<Command>::new(&bus, Topic::Command.as_str()).map_err(err)?;
    ready(&[])?;
    let mut end = SimEnd::default();
    let mut tick = Instant::now();
    while core.running() && !end.interrupted {
        let seq = core.seq();
        let slots = clouds.max_len();
        clouds
            .send_in_place(slots, |h, points| {
                *h = core.observe(&mut |p| points.push(p));
                h.unused = (slots - points.written()) as u32;
                h.trace.stamp(Stamp::SimPublish);
            })
            .map_err(err)?;
        let (truth, points) = core.truth();
        truths.send_from_slice(|h| *h = truth, points).map_err(err)?;
        let until = if clock.realtime { tick + clock.dt } else { Instant::now() + clock.deadline };
        let command = loop {
            match commands.recv(until.saturating_duration_since(Instant::now())) {
                Ok(c) if c.trace.seq == seq => {
                    let mut c = *c;
                    c.trace.stamp(Stamp::SimReceive);
                    break Some(c);
                }
                Ok(c) if c.trace.seq < seq => continue,
                Ok(c) => eprintln!("[{name}] command for step {} while at step {seq}: ignored", c.trace.seq),
                Err(BusError::Timeout { .. }) => break None,
                Err(BusError::Rejected { error, .. }) => eprintln!("[{name}] command rejected: {error}"),
                // Stopped by the launcher (a stage died, or Ctrl-C): this step got no command.
                Err(BusError::Terminated) => {
                    end.interrupted = true;
                    break None;
                }
                Err(e) => return Err(e.to_string()),
            }
            if Instant::now() >= until {
                break None;
            }
        };
        if command.is_none() && !end.interrupted {
            end.missed += 1;
            let waited = if clock.realtime { clock.dt } else { clock.deadline };
            eprintln!("[{name}] no command for step {seq} within {} ms: holding still", waited.as_millis());
        }
        core.apply(command);
        if clock.realtime {
            tick += clock.dt;
            std::thread::sleep(tick.saturating_duration_since(Instant::now()));
        }
    }
    Ok(end)
}
