//! Every `gmipc bench` has a `--quick` form that writes its JSON and its PNG into `--out`:
//! the commands docs/BENCHMARKS.md quotes keep working. The figures of a quick run are not
//! measurements and nothing here asserts a speed.

use std::process::Command;

mod common;
use common::gmipc;

fn quick(bench: &str, extra: &[&str]) -> serde_json::Value {
    let out = std::env::temp_dir().join(format!("gmipc-bench-{bench}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = Command::new(gmipc())
        .args(["bench", bench, "--quick", "--out", out.to_str().unwrap()])
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "bench {bench}: {}", String::from_utf8_lossy(&o.stderr));
    let png = std::fs::read(out.join(format!("{bench}.png"))).unwrap();
    assert_eq!(&png[1..4], b"PNG", "{bench}.png");
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join(format!("{bench}.json"))).unwrap()).unwrap();
    assert_eq!(doc["bench"], bench);
    assert_eq!(doc["quick"], true);
    let _ = std::fs::remove_dir_all(&out);
    doc
}

fn positive(v: &serde_json::Value) -> bool {
    v.as_f64().is_some_and(|x| x > 0.0 && x.is_finite())
}

#[test]
fn stage_benches_report_quantiles() {
    for b in ["camera", "perception"] {
        let d = quick(b, &[]);
        let q = &d["ms_per_frame"];
        assert!(positive(&q["p50"]) && q["p50"].as_f64() <= q["p99"].as_f64(), "{b}: {d}");
    }
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/gm-ipc-mixed.safetensors");
    // The provider on recorded maps: 30 of them in a quick run, components served.
    let d = quick("ipc", &["--model", model]);
    assert_eq!(d["maps"], 30, "{d}");
    let q = &d["ms_per_map"];
    assert!(positive(&q["p50"]) && q["p50"].as_f64() <= q["p99"].as_f64(), "{d}");
    assert!(positive(&d["mean_components"]), "{d}");
    let d = quick("planner", &["--replay", model]);
    let rows = d["rows"].as_array().unwrap();
    let ks: Vec<u64> = rows.iter().map(|r| r["ellipses"].as_u64().unwrap()).collect();
    assert_eq!(ks, [1, 2, 7, 12], "three synthetic rows and the replay row");
    assert!(rows.iter().all(|r| positive(&r["ms"]["p50"])));
    // The replay row plays back what the shipped model served: a whole trial, with barriers.
    let replay = &rows[3];
    assert!(replay["steps"].as_u64().unwrap() > 100, "{replay}");
    assert!(
        positive(&replay["barriers"]["max"]) && positive(&replay["solver_iterations"]["p50"]),
        "{replay}"
    );
    // The split: the guide, the linearisation and the QP solves each took some time, and the
    // solves no more than the whole step at the median.
    let part = |k: &str| replay["split_ms"][k]["p50"].as_f64().unwrap();
    assert!(part("guide") >= 0.0 && part("linearise") >= 0.0 && part("qp") > 0.0, "{replay}");
    assert!(part("qp") <= replay["ms"]["p50"].as_f64().unwrap(), "{replay}");
}

#[test]
fn kernel_and_train_benches_compare_what_they_say() {
    let d = quick("kernels", &[]);
    for k in ["adapter", "cpu_1_thread", "cpu_all_cores"] {
        assert!(positive(&d["union_area_ms"][k][0]), "{k}: {d}");
    }
    let d = quick("train", &[]);
    assert!(positive(&d["samples_per_s"]) && positive(&d["inference_ms"]["p50"]), "{d}");
}

#[test]
fn transport_and_pipeline_benches_run_their_processes() {
    let d = quick("transport", &[]);
    let rows = d["rows"].as_array().unwrap();
    // Three payloads over iceoryx2, the bare event (the floor) and a socket, each with write,
    // hop and read apart; the bare event carries no payload, so there is nothing to read.
    assert_eq!(rows.len(), 9);
    assert!(rows.iter().all(|r| positive(&r["hop_us"][0]) && r["read_us"][0].as_f64().is_some()));
    let floor: Vec<_> = rows.iter().filter(|r| r["transport"] == "event only").collect();
    assert_eq!(floor.len(), 3);
    assert!(floor.iter().all(|r| r["read_us"][0] == 0.0), "{floor:?}");
    assert_eq!(d["hop_above_event_only_us"].as_array().map(Vec::len), Some(3), "{d}");
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/gm-ipc-mixed.safetensors");
    let d = quick("pipeline", &["--model", model]);
    assert!(positive(&d["ms"]["end_to_end"]["p50"]), "{d}");
    assert_eq!(d["realtime"], false);
    // The same at 1/dt (40 steps: 4 s): the same keys; the sim's own time is not a span there.
    let d = quick("pipeline", &["--model", model, "--realtime"]);
    assert_eq!(d["realtime"], true);
    assert!(positive(&d["ms"]["end_to_end"]["p99"]) && positive(&d["ms"]["planner"]["p50"]), "{d}");
    assert!(d["ms"]["sim"]["p50"].is_null(), "{d}");
}
