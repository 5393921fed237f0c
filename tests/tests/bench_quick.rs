//! Every `gmipc bench` has a `--quick` form that writes its JSON and its PNG into `--out`:
//! the commands docs/BENCHMARKS.md quotes keep working. The figures of a quick run are not
//! measurements and nothing here asserts a speed.

use std::process::Command;

use gmipc_eval::bench_report::*;
use gmipc_eval::report::{Quantiles, read};
use serde::de::DeserializeOwned;

mod common;
use common::gmipc;

/// Runs `gmipc bench NAME --quick`, checks its PNG and reads its JSON into the bench's struct
/// (a key renamed or mistyped fails here).
fn quick<T: DeserializeOwned>(bench: &str, extra: &[&str]) -> T {
    // Removed when it goes out of scope, pass or fail.
    let out = shared_types::files::ScratchDir::new(&format!("gmipc-bench-{bench}")).unwrap();
    let o = Command::new(gmipc())
        .args(["bench", bench, "--quick", "--out", out.to_str().unwrap()])
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "bench {bench}: {}", String::from_utf8_lossy(&o.stderr));
    let png = std::fs::read(out.join(format!("{bench}.png"))).unwrap();
    assert_eq!(&png[1..4], b"PNG", "{bench}.png");
    let path = out.join(format!("{bench}.json"));
    let head: serde_json::Value = read(&path).unwrap();
    assert_eq!((&head["bench"], &head["quick"]), (&serde_json::json!(bench), &serde_json::json!(true)));
    read(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn ordered(q: &Quantiles) -> bool {
    q.p50 > 0.0 && q.p50.is_finite() && q.p50 <= q.p90 && q.p90 <= q.p99 && q.p99 <= q.max
}

#[test]
fn stage_benches_report_quantiles() {
    let d: CameraBench = quick("camera", &[]);
    assert!(ordered(&d.ms_per_frame) && d.mean_returns > 0.0, "{d:?}");
    let d: PerceptionBench = quick("perception", &[]);
    assert!(ordered(&d.ms_per_frame) && !d.adapter.is_empty(), "{d:?}");
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/gm-ipc-mixed.safetensors");
    // The provider on recorded maps: 30 of them in a quick run, components served.
    let d: IpcBench = quick("ipc", &["--model", model]);
    assert_eq!(d.maps, 30, "{d:?}");
    assert!(ordered(&d.ms_per_map) && d.mean_components > 0.0, "{d:?}");
    let d: PlannerBench = quick("planner", &["--replay", model]);
    let ks: Vec<usize> = d.rows.iter().map(|r| r.ellipses).collect();
    assert_eq!(ks, [1, 2, 7, 12], "three synthetic rows and the replay row");
    assert!(d.rows.iter().all(|r| r.ms.p50 > 0.0));
    assert!(d.rows[..3].iter().all(|r| r.reached.is_some() && r.replay.is_none()), "{d:?}");
    // The replay row plays back what the shipped model served: a whole trial, with barriers.
    let row = &d.rows[3];
    let replay = row.replay.as_ref().expect("the replay row's figures");
    assert!(row.steps > 100, "{row:?}");
    assert!(replay.barriers.max > 0.0 && replay.solver_iterations.p50 > 0.0, "{row:?}");
    // The split: the guide, the linearisation and the QP solves each took some time, and the
    // solves no more than the whole step at the median.
    let s = &replay.split_ms;
    assert!(s.guide.p50 >= 0.0 && s.linearise.p50 >= 0.0 && s.qp.p50 > 0.0, "{row:?}");
    assert!(s.qp.p50 <= row.ms.p50, "{row:?}");
}

#[test]
fn kernel_and_train_benches_compare_what_they_say() {
    let d: KernelsBench = quick("kernels", &[]);
    let a = &d.union_area_ms;
    assert!([a.adapter, a.cpu_1_thread, a.cpu_all_cores].iter().all(|t| t[0] > 0.0), "{d:?}");
    assert_eq!(a.columns, ["p50", "p90", "p99", "max"]);
    let d: TrainBench = quick("train", &[]);
    assert!(d.samples_per_s > 0.0 && ordered(&d.inference_ms) && ordered(&d.train_step_ms), "{d:?}");
}

#[test]
fn transport_and_pipeline_benches_run_their_processes() {
    let d: TransportBench = quick("transport", &[]);
    // Three payloads over iceoryx2, the bare event (the floor) and a socket, each with write,
    // hop and read apart; the bare event carries no payload, so there is nothing to read.
    assert_eq!(d.rows.len(), 9);
    assert!(d.rows.iter().all(|r| r.hop_us[0] > 0.0), "{d:?}");
    let floor: Vec<_> = d.rows.iter().filter(|r| r.transport == "event only").collect();
    assert_eq!(floor.len(), 3);
    assert!(floor.iter().all(|r| r.read_us[0] == 0.0), "{floor:?}");
    assert_eq!(d.hop_above_event_only_us.len(), 3, "{d:?}");
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/gm-ipc-mixed.safetensors");
    let d: PipelineBench = quick("pipeline", &["--model", model]);
    let ms = |k: &str| d.ms.get(k).copied().flatten();
    assert!(ms("end_to_end").is_some_and(|q| q.p50 > 0.0), "{d:?}");
    assert!(!d.realtime);
    // The same at 1/dt (40 steps: 4 s): the same keys; the sim's own time is not a span there.
    let d: PipelineBench = quick("pipeline", &["--model", model, "--realtime"]);
    let ms = |k: &str| d.ms.get(k).copied().flatten();
    assert!(d.realtime);
    assert!(
        ms("end_to_end").is_some_and(|q| q.p99 > 0.0) && ms("planner").is_some_and(|q| q.p50 > 0.0),
        "{d:?}"
    );
    assert!(d.ms.contains_key("sim") && ms("sim").is_none(), "{d:?}");
}
