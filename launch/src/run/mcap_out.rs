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
use shared_types::Mixture;

use super::recorder::Recording;
use super::{foxglove, latency};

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

/// The JSON key of a latency span ("hop sim->perception" -> "hop_sim_to_perception_ms").
fn latency_key(span: &str) -> String {
    format!("{}_ms", span.replace("->", "_to_").replace(' ', "_"))
}

fn plot_schema(name: &str) -> Value {
    let n = json!({ "type": "number" });
    let props: Value = match name {
        "gmipc.Command" => json!({
            "seq": n, "vx": n, "vy": n, "speed": n, "gamma": n, "status": { "type": "string" },
            "components": n, "qp_iterations": n, "solver_iterations": n, "solve_ms": n,
        }),
        _ => {
            let mut p = serde_json::Map::new();
            p.insert("seq".into(), n.clone());
            for (span, _, _) in latency::SPANS {
                p.insert(latency_key(span), json!({ "type": ["number", "null"] }));
            }
            Value::Object(p)
        }
    };
    json!({ "title": name, "type": "object", "properties": props })
}

fn command(s: &CsvStep) -> Value {
    let [vx, vy] = s.velocity;
    json!({
        "seq": s.seq, "vx": vx, "vy": vy, "speed": vx.hypot(vy), "gamma": s.gamma,
        "status": s.status.name(), "components": s.components, "qp_iterations": s.qp_iterations,
        "solver_iterations": s.solver_iterations, "solve_ms": s.solve_ns as f64 / 1e6,
    })
}

/// Each span of the step in ms (null where a stamp is missing).
fn latency(s: &CsvStep) -> Value {
    let mut v = serde_json::Map::new();
    v.insert("seq".into(), json!(s.seq));
    for (span, a, b) in latency::SPANS {
        v.insert(latency_key(span), json!(latency::span(&s.stamps_ns, a, b)));
    }
    Value::Object(v)
}

fn ellipses(m: &Mixture, tau: f64) -> Vec<Vec<[f64; 2]>> {
    m.active().iter().map(|c| gmipc_planner::Ellipse::from_component(c, tau, 0.0).boundary(48)).collect()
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
    let mut put =
        |w: &mut mcap::Writer<Cursor<Vec<u8>>>, topic: &'static str, seq: u64, ns: u64, msg: &Value| {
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
        // Simulated time: the step times dt.
        let ns = (s.seq as f64 * dt * 1e9).round() as u64;
        let t = foxglove::stamp(ns);
        if let Some(c) = clouds.get(&s.seq) {
            put(&mut w, "/camera/points", s.seq, ns, &foxglove::point_cloud(&t, c))?;
        }
        if let (Some(cells), Some(grid)) = (maps.get(&s.seq), rec.grid.as_ref()) {
            put(&mut w, "/map", s.seq, ns, &foxglove::grid(&t, grid, cells))?;
        }
        if let Some(m) = mixtures.get(&s.seq) {
            put(
                &mut w,
                "/ipc/ellipses",
                s.seq,
                ns,
                &foxglove::scene_update(&t, &ellipses(m, tau), &footprints, most),
            )?;
        }
        let tf = foxglove::transforms(&t, s.position, s.heading, config.camera.mount_height);
        put(&mut w, "/tf", s.seq, ns, &tf)?;
        put(&mut w, "/planner/command", s.seq, ns, &command(s))?;
        put(&mut w, "/latency", s.seq, ns, &latency(s))?;
    }
    w.finish().map_err(err)?;
    let bytes = w.into_inner().into_inner();
    out.bytes = bytes.len() as u64;
    shared_types::files::atomic_write(path, &bytes)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok(out)
}
