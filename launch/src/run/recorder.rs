//! A passive observer of a run: it subscribes to the maps and mixtures, for the trajectory
//! picture. It never publishes, so it cannot change the run; if it falls behind it loses
//! samples (the services overwrite the oldest), never blocks a stage.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::thread::JoinHandle;
use std::time::Duration;

use gmipc_bus::{Bus, SliceSubscriber, Subscriber};
use shared_types::services::Topic;
use shared_types::{Mixture, OccupancyHeader};

#[derive(Default)]
pub struct Recording {
    pub mixtures: Vec<Mixture>,
    /// Union of the occupied cells of every map received.
    pub seen: Vec<u8>,
    pub grid: Option<shared_types::GridSpec>,
    /// Each map received, by its step (for the step pictures).
    pub maps: Vec<(u64, Vec<u8>)>,
}

pub fn start(
    run_id: String,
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
            Ok::<_, gmipc_bus::BusError>((bus, maps, mixes))
        })();
        let (_bus, mut maps, mut mixes) = match setup {
            Ok(v) => {
                let _ = ready.send(Ok(()));
                v
            }
            Err(e) => {
                let _ = ready.send(Err(e.to_string()));
                return rec;
            }
        };
        while !stop.load(Ordering::Relaxed) {
            let mut idle = true;
            while let Ok(Some(m)) = maps.try_recv() {
                idle = false;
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
                rec.mixtures.push(*m);
            }
            if idle {
                // Sleeps on the mixture wake-up event; wakes at least every 100 ms for `stop`.
                if let Ok(m) = mixes.recv(Duration::from_millis(100)) {
                    rec.mixtures.push(*m);
                }
            }
        }
        rec
    })
}
