//! A passive observer of a run: it subscribes to the maps and mixtures (for the pictures) and,
//! when the run is recorded, to the point clouds. It never publishes, so it cannot change the
//! run; if it falls behind it loses samples (the services overwrite the oldest) and counts
//! them, never blocks a stage.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::thread::JoinHandle;
use std::time::Duration;

use gmipc_bus::{Bus, SliceSubscriber, Subscriber};
use shared_types::services::Topic;
use shared_types::{CloudHeader, Mixture, OccupancyHeader, Point};

#[derive(Default)]
pub struct Recording {
    pub mixtures: Vec<Mixture>,
    /// Union of the occupied cells of every map received.
    pub seen: Vec<u8>,
    pub grid: Option<shared_types::GridSpec>,
    /// Each map received, by its step (for the step pictures).
    pub maps: Vec<(u64, Vec<u8>)>,
    /// Every `cloud_every`-th point cloud, by its step: x, y, z in the camera frame.
    pub clouds: Vec<(u64, Vec<[f32; 3]>)>,
    /// Steps missing between consecutive maps or mixtures received (the recorder fell behind).
    pub lost: u64,
}

fn gap(prev: Option<u64>, seq: u64) -> u64 {
    prev.map_or(0, |p| seq.saturating_sub(p + 1))
}

/// Starts the recorder thread; `cloud_every` = Some(n) also keeps every n-th point cloud.
pub fn start(
    run_id: String,
    cloud_every: Option<u64>,
    stop: Arc<AtomicBool>,
    ready: Sender<Result<(), String>>,
) -> JoinHandle<Recording> {
    std::thread::spawn(move || {
        let mut rec = Recording::default();
        let setup = (|| {
            let bus = Bus::open(&run_id, "recorder")?;
            let maps = SliceSubscriber::<OccupancyHeader, u8>::new(
                &bus,
                Topic::Occupancy.as_str(),
                OccupancyHeader::validate_map,
            )?;
            let mixes = Subscriber::<Mixture>::new(&bus, Topic::Mixture.as_str())?;
            let clouds = match cloud_every {
                Some(_) => Some(SliceSubscriber::<CloudHeader, Point>::new(
                    &bus,
                    Topic::PointCloud.as_str(),
                    CloudHeader::validate_cloud,
                )?),
                None => None,
            };
            Ok::<_, gmipc_bus::BusError>((bus, maps, mixes, clouds))
        })();
        let (_bus, mut maps, mut mixes, mut clouds) = match setup {
            Ok(v) => {
                let _ = ready.send(Ok(()));
                v
            }
            Err(e) => {
                let _ = ready.send(Err(e.to_string()));
                return rec;
            }
        };
        let every = cloud_every.unwrap_or(1).max(1);
        let (mut last_map, mut last_mix) = (None, None);
        while !stop.load(Ordering::Relaxed) {
            let mut idle = true;
            while let Some(Ok(Some(c))) = clouds.as_mut().map(|c| c.try_recv()) {
                let seq = c.header().trace.seq;
                if seq % every == 0 {
                    let points = c.header().points(c.items());
                    rec.clouds.push((seq, points.iter().map(|p| [p.x, p.y, p.z]).collect()));
                }
            }
            while let Ok(Some(m)) = maps.try_recv() {
                idle = false;
                let seq = m.header().trace.seq;
                rec.lost += gap(last_map.replace(seq), seq);
                let cells = m.items();
                if rec.seen.len() != cells.len() {
                    rec.seen = vec![0; cells.len()];
                    rec.grid = Some(m.header().grid);
                }
                for (s, &c) in rec.seen.iter_mut().zip(cells) {
                    *s |= c;
                }
                rec.maps.push((m.header().trace.seq, cells.to_vec()));
            }
            while let Ok(Some(m)) = mixes.try_recv() {
                idle = false;
                rec.lost += gap(last_mix.replace(m.trace.seq), m.trace.seq);
                rec.mixtures.push(*m);
            }
            if idle {
                // Sleeps on the mixture wake-up event; wakes at least every 100 ms for `stop`.
                if let Ok(m) = mixes.recv(Duration::from_millis(100)) {
                    rec.lost += gap(last_mix.replace(m.trace.seq), m.trace.seq);
                    rec.mixtures.push(*m);
                }
            }
        }
        rec
    })
}
