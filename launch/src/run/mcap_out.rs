//! run.mcap: a run as a robotics viewer opens it (Foxglove: File > Open local file). Written
//! after the run from what the recorder took off the bus and from steps.csv, so the file's
//! commands, poses and latencies are steps.csv's values; timestamps are simulated time
//! (step x dt). Chunks are lz4-compressed.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use gmipc_sim::Scene;
use gmipc_sim::record::CsvStep;
use serde_json::{Value, json};
use shared_types::{Mixture, Stamp};

use super::foxglove;
use super::recorder::Recording;

/// Topic, schema name: every channel of the file, in the order written.
pub const CHANNELS: [(&str, &str); 6] = [
    ("/camera/points", "foxglove.PointCloud"),
    ("/map", "foxglove.Grid"),
    ("/ipc/ellipses", "foxglove.SceneUpdate"),
    ("/tf", "foxglove.FrameTransforms"),
    ("/planner/command", "gmipc.Command"),
    ("/latency", "gmipc.Latency"),
];

/// What went into the file.
#[derive(Debug, Default)]
pub struct Written {
    pub bytes: u64,
    /// Messages per topic.
    pub messages: BTreeMap<&'static str, u64>,
}

fn plot_schema(name: &str) -> Value {
    let n = json!({ "type": "number" });
    let props: Value = match name {
        "gmipc.Command" => json!({
            "seq": n, "vx": n, "vy": n, "speed": n, "gamma": n, "status": { "type": "string" },
            "components": n, "qp_iterations": n, "solver_iterations": n, "solve_ms": n,
        }),
        _ => json!({
            "seq": n, "perception_ms": n, "ipc_ms": n, "planner_ms": n, "end_to_end_ms": n,
            "hop_sim_to_perception_ms": n, "hop_perception_to_ipc_ms": n, "hop_ipc_to_planner_ms": n,
        }),
    };
    json!({ "title": name, "type": "object", "properties": props })
}

/// The stamps' span in ms, null where a stamp is missing.
fn span(s: &CsvStep, from: Stamp, to: Stamp) -> Value {
    let (a, b) = (s.stamps_ns[from as usize], s.stamps_ns[to as usize]);
    if a == 0 || b < a { Value::Null } else { json!((b - a) as f64 / 1e6) }
}

fn command(s: &CsvStep) -> Value {
    let [vx, vy] = s.velocity;
    json!({
        "seq": s.seq, "vx": vx, "vy": vy, "speed": vx.hypot(vy), "gamma": s.gamma,
        "status": s.status.name(), "components": s.components, "qp_iterations": s.qp_iterations,
        "solver_iterations": s.solver_iterations, "solve_ms": s.solve_ns as f64 / 1e6,
    })
}

fn latency(s: &CsvStep) -> Value {
    use Stamp::*;
    json!({
        "seq": s.seq,
        "perception_ms": span(s, PerceptionReceive, PerceptionPublish),
        "ipc_ms": span(s, IpcReceive, IpcPublish),
        "planner_ms": span(s, PlannerReceive, PlannerPublish),
        "end_to_end_ms": span(s, SimPublish, SimReceive),
        "hop_sim_to_perception_ms": span(s, SimPublish, PerceptionReceive),
        "hop_perception_to_ipc_ms": span(s, PerceptionPublish, IpcReceive),
        "hop_ipc_to_planner_ms": span(s, IpcPublish, PlannerReceive),
    })
}

fn ellipses(m: &Mixture, tau: f64) -> Vec<Vec<[f64; 2]>> {
    m.components[..(m.count as usize).min(m.components.len())]
        .iter()
        .map(|c| {
            let cov = c.cov.map(f64::from);
            foxglove::ellipse_points([c.mean[0] as f64, c.mean[1] as f64], cov, tau, 48)
        })
        .collect()
}

/// Writes `path` (atomically: a reader never sees half a file).
pub fn write(
    path: &Path,
    scene: &Scene,
    steps: &[CsvStep],
    rec: &Recording,
    config: &shared_types::Config,
) -> Result<Written, String> {
    let err = |e: mcap::McapError| format!("{}: {e}", path.display());
    let opts = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Lz4))
        .profile("")
        .library(concat!("gmipc ", env!("CARGO_PKG_VERSION")));
    let mut w = opts.create(Cursor::new(Vec::new())).map_err(err)?;
    let mut ids = BTreeMap::new();
    for (topic, schema) in CHANNELS {
        let body = foxglove::schema(schema).unwrap_or_else(|| plot_schema(schema));
        let sid = w.add_schema(schema, "jsonschema", body.to_string().as_bytes()).map_err(err)?;
        let cid = w.add_channel(sid, topic, "json", &BTreeMap::new()).map_err(err)?;
        ids.insert(topic, cid);
    }
    let dt = config.run.dt;
    let tau = shared_types::chi2_2(config.ipc.rho);
    let footprints: Vec<[[f64; 2]; 4]> =
        scene.obstacles.iter().flat_map(|o| o.footprint()).map(|r| r.corners()).collect();
    let mut out = Written::default();
    let mut put = |w: &mut mcap::Writer<Cursor<Vec<u8>>>, topic: &'static str, seq: u64, msg: &Value| {
        let ns = (seq as f64 * dt * 1e9).round() as u64;
        let header = mcap::records::MessageHeader {
            channel_id: ids[topic],
            sequence: seq as u32,
            log_time: ns,
            publish_time: ns,
        };
        *out.messages.entry(topic).or_default() += 1;
        w.write_to_known_channel(&header, msg.to_string().as_bytes()).map_err(err)
    };
    let clouds: BTreeMap<u64, &Vec<[f32; 3]>> = rec.clouds.iter().map(|(s, c)| (*s, c)).collect();
    let maps: BTreeMap<u64, &Vec<u8>> = rec.maps.iter().map(|(s, c)| (*s, c)).collect();
    let mixtures: BTreeMap<u64, &Mixture> = rec.mixtures.iter().map(|m| (m.trace.seq, m)).collect();
    let most = rec.mixtures.iter().map(|m| m.count as usize).max().unwrap_or(0);
    for s in steps {
        let t = foxglove::stamp(s.seq, dt);
        if let Some(c) = clouds.get(&s.seq) {
            put(&mut w, "/camera/points", s.seq, &foxglove::point_cloud(&t, c))?;
        }
        if let (Some(cells), Some(grid)) = (maps.get(&s.seq), rec.grid.as_ref()) {
            put(&mut w, "/map", s.seq, &foxglove::grid(&t, grid, cells))?;
        }
        if let Some(m) = mixtures.get(&s.seq) {
            put(
                &mut w,
                "/ipc/ellipses",
                s.seq,
                &foxglove::scene_update(&t, &ellipses(m, tau), &footprints, most),
            )?;
        }
        let tf = foxglove::transforms(&t, s.position, s.heading, config.camera.mount_height);
        put(&mut w, "/tf", s.seq, &tf)?;
        put(&mut w, "/planner/command", s.seq, &command(s))?;
        put(&mut w, "/latency", s.seq, &latency(s))?;
    }
    w.finish().map_err(err)?;
    let bytes = w.into_inner().into_inner();
    out.bytes = bytes.len() as u64;
    shared_types::files::atomic_write(path, &bytes)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok(out)
}
