//! A stand-alone process for the bus tests. It prints one line per thing it does, so the test
//! that started it can follow along.
//!
//!   bus-peer recv-cloud RUN SEED          receive clouds until a valid one arrives, check it
//!   bus-peer send-cloud RUN SEED [--bad]  send a cloud (after a NaN cloud and an overlong one)
//!   bus-peer send-cloud RUN SEED --in-place  write 18,000 points in place into 19,200 slots
//!   bus-peer publish-mixtures RUN TRIAL   publish a mixture every 20 ms until SIGTERM

use std::process::ExitCode;
use std::time::Duration;

use gmipc_bus::{Bus, BusError, Publisher, SlicePublisher, SliceSubscriber, Subscriber};
use gmipc_tests::{test_cloud_header, test_point};
use shared_types::{CloudHeader, Command, Mixture, Point};

const N: usize = 160 * 120;
const WAIT: Duration = Duration::from_secs(10);

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize| args.get(i).map(String::as_str).unwrap_or("");
    let result = match arg(0) {
        "recv-cloud" => recv_cloud(arg(1), arg(2).parse().unwrap_or(0)),
        "send-cloud" if arg(3) == "--in-place" => send_cloud_in_place(arg(1), arg(2).parse().unwrap_or(0)),
        "send-cloud" => send_cloud(arg(1), arg(2).parse().unwrap_or(0), arg(3) == "--bad"),
        "publish-mixtures" => publish_mixtures(arg(1), arg(2).parse().unwrap_or(0)),
        other => {
            eprintln!("bus-peer: unknown mode {other:?}");
            return ExitCode::from(2);
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            println!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn ack(publisher: &Publisher<Command>, seq: u64) -> Result<(), BusError> {
    publisher.send_with(|c| c.trace.seq = seq)
}

fn recv_cloud(run: &str, seed: u64) -> Result<(), BusError> {
    let bus = Bus::open(run, "recv-cloud")?;
    let mut clouds =
        SliceSubscriber::<CloudHeader, Point>::new(&bus, "point_cloud", CloudHeader::validate_cloud)?;
    let acks = Publisher::<Command>::new(&bus, "ack")?;
    println!("ready");
    let mut handled = 0;
    loop {
        match clouds.recv(WAIT) {
            Ok(cloud) => {
                let points = cloud.header().points(cloud.items());
                let bad = (0..points.len().max(1)).find(|&i| {
                    points.get(i).map(|p| bytemuck::bytes_of(p) != bytemuck::bytes_of(&test_point(seed, i)))
                        != Some(false)
                });
                match bad {
                    None => println!("received {} points, all equal", points.len()),
                    _ => println!("mismatch: {} points, first difference at {bad:?}", points.len()),
                }
                handled += 1;
                return ack(&acks, handled);
            }
            Err(BusError::Rejected { error, .. }) => {
                println!("rejected: {error}");
                handled += 1;
                ack(&acks, handled)?;
            }
            Err(e) => return Err(e),
        }
    }
}

fn send_cloud(run: &str, seed: u64, bad_first: bool) -> Result<(), BusError> {
    let bus = Bus::open(run, "send-cloud")?;
    // One more than the camera allows, so the overlong cloud can be sent and rejected.
    let clouds = SlicePublisher::<CloudHeader, Point>::new(&bus, "point_cloud", N + 1)?;
    let mut acks = Subscriber::<Command>::new(&bus, "ack")?;
    let mut seq = 0;
    let mut send = |len: usize, nan_at: Option<usize>| -> Result<(), BusError> {
        seq += 1;
        clouds.send_from_fn(
            len,
            |h| *h = test_cloud_header(seq),
            |i| {
                let p = test_point(seed, i);
                if Some(i) == nan_at { Point { z: f32::NAN, ..p } } else { p }
            },
        )?;
        let a = acks.recv(WAIT)?;
        println!("acknowledged {}", a.trace.seq);
        Ok(())
    };
    if bad_first {
        send(N, Some(7))?;
        send(N + 1, None)?;
    }
    send(N, None)
}

/// As the sim stage sends: a slice of the camera's pixel count, written in place, the end unused.
fn send_cloud_in_place(run: &str, seed: u64) -> Result<(), BusError> {
    let bus = Bus::open(run, "send-cloud")?;
    let clouds = SlicePublisher::<CloudHeader, Point>::new(&bus, "point_cloud", N)?;
    let mut acks = Subscriber::<Command>::new(&bus, "ack")?;
    let written = clouds.send_in_place(N, |h, slots| {
        *h = test_cloud_header(1);
        for i in 0..18_000 {
            slots.push(test_point(seed, i));
        }
        h.unused = (slots.capacity() - slots.written()) as u32;
    })?;
    println!("wrote {written} in place");
    let a = acks.recv(WAIT)?;
    println!("acknowledged {}", a.trace.seq);
    Ok(())
}

fn publish_mixtures(run: &str, trial: u64) -> Result<(), BusError> {
    let bus = Bus::open(run, "publish-mixtures")?;
    let mixtures = Publisher::<Mixture>::new(&bus, "mixture")?;
    println!("ready cleaned={}", bus.cleanup().removed);
    let mut seq = 0;
    while !bus.termination_requested() {
        seq += 1;
        mixtures.send_with(|m| m.trace = shared_types::Trace::new(seq, trial))?;
        std::thread::sleep(Duration::from_millis(20));
    }
    println!("terminated after {seq}");
    Ok(())
}
