//! `gmipc run --record` writes run.mcap that a robotics viewer opens: every channel under its
//! Foxglove schema name, one message per step on each, and values that are steps.csv's. And
//! run.json names the run before its first step.

use std::collections::BTreeMap;
use std::process::Command;

use gmipc_sim::record::read_steps_csv;
use serde_json::Value;

mod common;
use common::gmipc;

#[test]
fn a_recorded_run_holds_every_channel_once_per_step_with_the_values_of_steps_csv() {
    // Removed when it goes out of scope, pass or fail.
    let out = shared_types::files::ScratchDir::new("gmipc-record").unwrap();
    let id = format!("rec-test-{}", std::process::id());
    // Real time: 100 ms a step, so the recorder never falls behind the stages.
    let o = Command::new(gmipc())
        .args(["run", "--scenario", "mixed", "--seed", "9000000", "--ipc", "em", "--steps", "25"])
        .args(["--realtime", "--record", "--record-cloud-every", "1", "--run-id", &id, "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("Foxglove"), "{stdout}");

    // run.json: the chosen id, every service with its types, every stage with its pid.
    let info: Value = serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(info["run_id"], id.as_str());
    let services = info["services"].as_array().unwrap();
    let mixture = services.iter().find(|s| s["topic"] == "mixture").unwrap();
    assert_eq!(mixture["service"], format!("gmipc/{id}/mixture"));
    assert_eq!(mixture["event"], format!("gmipc/{id}/mixture/wake"));
    assert_eq!(mixture["payload"]["type_name"], "gmipc::Mixture");
    assert_eq!(mixture["payload"]["size"], std::mem::size_of::<shared_types::Mixture>());
    let cloud = services.iter().find(|s| s["topic"] == "point_cloud").unwrap();
    assert_eq!(
        (&cloud["slice"], &cloud["user_header"]["type_name"]),
        (&Value::Bool(true), &"gmipc::CloudHeader".into())
    );
    let stages = info["stages"].as_array().unwrap();
    assert_eq!(stages.len(), 4);
    assert!(stages.iter().all(|s| s["pid"].as_u64().is_some_and(|p| p > 0)), "{info}");

    let csv = read_steps_csv(&std::fs::read_to_string(out.join("steps.csv")).unwrap()).unwrap();
    assert_eq!(csv.len(), 25);
    let bytes = std::fs::read(out.join("run.mcap")).unwrap();
    let mut per_topic: BTreeMap<String, Vec<(String, u64, Value)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
        assert_eq!(m.channel.message_encoding, "json");
        let v: Value = serde_json::from_slice(&m.data).unwrap();
        per_topic.entry(m.channel.topic.clone()).or_default().push((schema, m.log_time, v));
    }
    let want = [
        ("/camera/points", "foxglove.PointCloud"),
        ("/map", "foxglove.Grid"),
        ("/ipc/ellipses", "foxglove.SceneUpdate"),
        ("/tf", "foxglove.FrameTransforms"),
        ("/planner/command", "gmipc.Command"),
        ("/latency", "gmipc.Latency"),
    ];
    for (topic, schema) in want {
        let msgs = per_topic.get(topic).unwrap_or_else(|| panic!("no {topic} in {:?}", per_topic.keys()));
        assert_eq!(msgs.len(), csv.len(), "{topic}: one message per step");
        assert!(msgs.iter().all(|(s, _, _)| s == schema), "{topic}: schema {}", msgs[0].0);
        // Simulated time: step k at k x 0.1 s.
        for ((_, t, _), row) in msgs.iter().zip(&csv) {
            assert_eq!(*t, row.seq * 100_000_000, "{topic}");
        }
    }
    // The values are steps.csv's.
    for ((_, _, tf), row) in per_topic["/tf"].iter().zip(&csv) {
        let base = &tf["transforms"][0];
        assert_eq!(
            (&base["parent_frame_id"], &base["child_frame_id"]),
            (&"world".into(), &"base_link".into())
        );
        assert_eq!(base["translation"]["x"].as_f64().unwrap(), row.position[0]);
        assert_eq!(base["translation"]["y"].as_f64().unwrap(), row.position[1]);
    }
    for ((_, _, c), row) in per_topic["/planner/command"].iter().zip(&csv) {
        assert_eq!(c["vx"].as_f64().unwrap(), row.velocity[0] as f64);
        assert_eq!(c["status"], row.status.name());
        assert_eq!(c["components"].as_u64().unwrap(), row.components as u64);
    }
    // A cloud is x, y, z float32 in the camera frame, with points; a map one byte a cell; each
    // step's ellipses beside the scene's two footprints.
    let (_, _, cloud) = &per_topic["/camera/points"][10];
    assert_eq!((&cloud["frame_id"], &cloud["point_stride"]), (&"camera".into(), &Value::from(12)));
    assert!(cloud["data"].as_str().unwrap().len() > 1000);
    let (_, _, grid) = &per_topic["/map"][10];
    assert_eq!(grid["column_count"], 128);
    let drawn: Vec<usize> = per_topic["/ipc/ellipses"]
        .iter()
        .map(|(_, _, scene)| {
            assert!(scene["entities"][0]["lines"].as_array().unwrap().len() >= 2, "the footprints");
            let entities = scene["entities"].as_array().unwrap();
            entities
                .iter()
                .filter(|e| e["id"].as_str().unwrap().starts_with("ellipse/") && e["lines"][0].is_object())
                .count()
        })
        .collect();
    assert!(drawn.iter().all(|&n| n <= shared_types::limits::K_MAX), "{drawn:?}");
    assert!(drawn.iter().any(|&n| n > 0), "no step served an ellipse: {drawn:?}");
}

#[test]
fn a_bad_run_id_is_named_before_any_stage_starts() {
    let out = shared_types::files::ScratchDir::new("gmipc-record-badid").unwrap();
    let o = Command::new(gmipc())
        .args(["run", "--scenario", "chair", "--run-id", "my/run", "--steps", "5", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--run-id") && err.contains("'/'"), "{err}");
    assert!(!out.join("run.json").exists());
}
