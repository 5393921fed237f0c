//! A faulty IPC stage for the fault tests: the EM provider, except that every fifth step's
//! mixture carries a NaN mean. The planner must reject those and hold the robot.

use std::time::Duration;

use gmipc_bus::{Bus, BusError, Publisher, SliceSubscriber};
use gmipc_ipc::{Provider, ProviderKind};
use shared_types::config::Config;
use shared_types::services::Topic;
use shared_types::{Mixture, OccupancyHeader, Stamp};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1)).cloned();
    let run_id = value("--run-id").expect("--run-id");
    let config = value("--config").map(|p| Config::load(p.as_ref()).expect("config")).unwrap_or_default();
    let mut provider = Provider::new(ProviderKind::Em, &config).expect("em needs no file");
    let bus = Bus::open(&run_id, "nan-ipc").expect("bus");
    let mut maps = SliceSubscriber::<OccupancyHeader, u8>::new(
        &bus,
        Topic::Occupancy.as_str(),
        OccupancyHeader::validate_map,
    )
    .expect("sub");
    let mixtures = Publisher::<Mixture>::new(&bus, Topic::Mixture.as_str()).expect("pub");
    println!("ready");
    loop {
        let map = match maps.recv(Duration::from_secs(3600)) {
            Ok(m) => m,
            Err(BusError::Terminated) => return,
            Err(e) => {
                eprintln!("[nan-ipc] {e}");
                continue;
            }
        };
        let seq = map.header().trace.seq;
        mixtures
            .send_with(|m| {
                *m = provider.mixture(map.header(), map.items(), None);
                if seq % 5 == 4 {
                    m.count = m.count.max(1);
                    m.components[0].mean[0] = f32::NAN;
                }
                m.trace.stamp(Stamp::IpcPublish);
            })
            .expect("send");
    }
}
