//! A stand-in perception stage for the stage-swapping test: a different program speaking the
//! same services and types. It skips boxes altogether and marks every cell that holds a
//! non-floor return. On SIGTERM it says on stderr how many maps it served: a marker that only
//! this program writes, so a test can tell that the swap really happened.

use std::time::Duration;

use gmipc_bus::{Bus, BusError, SlicePublisher, SliceSubscriber};
use gpu_kernels::raster::{occupancy_from_counts, rasterize_cpu};
use shared_types::config::Config;
use shared_types::services::Topic;
use shared_types::{CloudHeader, OccupancyHeader, Point, Stamp, Validate};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1)).cloned();
    let run_id = value("--run-id").expect("--run-id");
    let config = value("--config").map(|p| Config::load(p.as_ref()).expect("config")).unwrap_or_default();
    let grid = config.grid.spec();
    let bus = Bus::open(&run_id, "alt-perception").expect("bus");
    let mut clouds =
        SliceSubscriber::<CloudHeader, Point>::new(&bus, Topic::PointCloud.as_str(), |h, _| h.validate())
            .expect("sub");
    let maps =
        SlicePublisher::<OccupancyHeader, u8>::new(&bus, Topic::Occupancy.as_str(), grid.len()).expect("pub");
    println!("ready");
    let mut counts = vec![0u32; grid.len()];
    let mut served = 0u64;
    loop {
        let cloud = match clouds.recv(Duration::from_secs(3600)) {
            Ok(c) => c,
            Err(BusError::Terminated) => {
                eprintln!("[alt-perception] served {served} maps");
                return;
            }
            Err(e) => {
                eprintln!("[alt-perception] {e}");
                continue;
            }
        };
        let h = cloud.header();
        let xy: Vec<[f32; 2]> = h
            .points(cloud.items())
            .iter()
            .filter(|p| p.is_finite())
            .map(|p| h.camera.to_world(p))
            .filter(|w| w[2] > 0.05)
            .map(|w| [w[0], w[1]])
            .collect();
        rasterize_cpu(&grid, &xy, &mut counts);
        maps.send_zeroed(grid.len(), |out, cells| {
            let mut trace = h.trace;
            trace.stamp(Stamp::PerceptionReceive);
            occupancy_from_counts(&counts, 1, cells);
            *out = OccupancyHeader { trace, robot: h.robot, grid, boxes: 0, _reserved: 0 };
            out.trace.stamp(Stamp::PerceptionPublish);
        })
        .expect("send");
        served += 1;
    }
}
