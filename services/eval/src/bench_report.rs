//! The JSON files `gmipc bench NAME` writes (NAME.json beside NAME.png), one struct per bench,
//! shared by the benches and the tests that read them back. Times in milliseconds unless a key
//! says `_us`; `bench` repeats the bench's name, `quick` says the figures are a check, not a
//! measurement.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::report::Quantiles;

/// `gmipc bench camera`: depth-camera ray casting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraBench {
    pub bench: String,
    pub quick: bool,
    pub width: u32,
    pub height: u32,
    pub scenario: String,
    pub frames: usize,
    pub ms_per_frame: Quantiles,
    pub mean_returns: f64,
}

/// `gmipc bench perception`: point cloud to occupancy map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PerceptionBench {
    pub bench: String,
    pub quick: bool,
    pub scenario: String,
    pub frames: usize,
    pub adapter: String,
    pub adapter_kind: String,
    pub ms_per_frame: Quantiles,
}

/// `gmipc bench ipc`: the mixture provider on recorded maps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IpcBench {
    pub bench: String,
    pub quick: bool,
    pub model: String,
    pub scenario: String,
    pub seed: u64,
    pub maps: usize,
    pub runs: usize,
    pub mean_components: f64,
    pub ms_per_map: Quantiles,
}

/// `gmipc bench planner`: synthetic rows (1, 2, 7 ellipses) and the replay row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerBench {
    pub bench: String,
    pub quick: bool,
    pub horizon: usize,
    pub sqp_iterations: usize,
    pub rows: Vec<PlannerRow>,
}

/// One row of the planner bench; the replay fields only on the replay row, `reached` only on
/// the synthetic ones.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerRow {
    /// Ellipses given (synthetic) or the barrier slots (replay).
    pub ellipses: usize,
    pub steps: usize,
    pub ms: Quantiles,
    pub fallback_steps: u64,
    pub runs: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reached: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none", flatten)]
    pub replay: Option<ReplayFigures>,
}

/// What the replay row adds: what was replayed and where the time went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayFigures {
    /// The model whose served mixtures were recorded.
    pub replay: String,
    pub scenario: String,
    pub seed: u64,
    pub memory_steps: usize,
    pub barriers: Median,
    pub solver_iterations: Tail,
    pub split_ms: ReplaySplit,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Median {
    pub p50: f64,
    pub max: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tail {
    pub p50: f64,
    pub p99: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReplaySplit {
    pub guide: Tail,
    pub linearise: Tail,
    pub qp: Tail,
}

/// `gmipc bench kernels`: the compute shaders against their CPU references.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KernelsBench {
    pub bench: String,
    pub quick: bool,
    pub adapter: String,
    pub cores: usize,
    pub reps: usize,
    pub union_area_ms: UnionAreaTimes,
    pub rasterize_ms: RasterizeTimes,
}

/// [p50, p90, p99, max] per variant, as `columns` names them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UnionAreaTimes {
    pub adapter: [f64; 4],
    pub cpu_1_thread: [f64; 4],
    pub cpu_all_cores: [f64; 4],
    pub columns: [String; 4],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RasterizeTimes {
    pub adapter: [f64; 4],
    pub cpu_1_thread: [f64; 4],
    pub columns: [String; 4],
}

/// `gmipc bench train`: one training step and one inference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainBench {
    pub bench: String,
    pub quick: bool,
    pub backend: String,
    pub components: usize,
    pub batch: usize,
    pub steps: usize,
    pub train_step_ms: Quantiles,
    pub samples_per_s: f64,
    pub inference_ms: Quantiles,
}

/// `gmipc bench transport`: one hop between two processes, microseconds [p50, p99].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransportBench {
    pub bench: String,
    pub quick: bool,
    pub period_us: u64,
    pub rows: Vec<TransportRow>,
    /// Null where a row it divides is missing.
    pub hop_4mib_over_1kib: Option<f64>,
    pub hop_plus_read_4mib_socket_over_iceoryx2: Option<f64>,
    /// Per payload size: the iceoryx2 hop's p50 above the bare event's.
    pub hop_above_event_only_us: Vec<Option<f64>>,
    pub units: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransportRow {
    pub bytes: usize,
    /// "iceoryx2", "event only" (the floor: an event, no payload) or "uds".
    pub transport: String,
    pub messages: usize,
    pub write_us: [f64; 2],
    pub hop_us: [f64; 2],
    pub read_us: [f64; 2],
    pub hop_plus_read_us: [f64; 2],
    pub hop_split_us: HopSplit,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HopSplit {
    pub hand_over: [f64; 2],
    pub signal: [f64; 2],
    pub wake_up: [f64; 2],
}

/// `gmipc bench pipeline`: the median over runs of each stage's and hop's quantiles (null where
/// no run measured it: the sim's own time in real time).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PipelineBench {
    pub bench: String,
    pub quick: bool,
    pub realtime: bool,
    pub model: String,
    pub runs: usize,
    pub ms: BTreeMap<String, Option<Quantiles>>,
    pub adapter: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_planner_rows_keep_their_flat_keys() {
        let q = Quantiles { p50: 1.0, p90: 2.0, p99: 3.0, max: 4.0 };
        let t = Tail { p50: 0.1, p99: 0.2 };
        let rows = vec![
            PlannerRow {
                ellipses: 1,
                steps: 50,
                ms: q,
                fallback_steps: 0,
                runs: 1,
                reached: Some(1),
                replay: None,
            },
            PlannerRow {
                ellipses: 12,
                steps: 300,
                ms: q,
                fallback_steps: 2,
                runs: 1,
                reached: None,
                replay: Some(ReplayFigures {
                    replay: "models/m.safetensors".into(),
                    scenario: "mixed".into(),
                    seed: 9,
                    memory_steps: 15,
                    barriers: Median { p50: 6.0, max: 12.0 },
                    solver_iterations: Tail { p50: 11.0, p99: 19.0 },
                    split_ms: ReplaySplit { guide: t, linearise: t, qp: t },
                }),
            },
        ];
        let doc = PlannerBench { bench: "planner".into(), quick: true, horizon: 20, sqp_iterations: 1, rows };
        let v = serde_json::to_value(&doc).unwrap();
        // The replay figures sit in the row itself, as before the structs.
        assert_eq!(v["rows"][1]["split_ms"]["qp"]["p99"], 0.2);
        assert_eq!(v["rows"][1]["replay"], "models/m.safetensors");
        assert!(v["rows"][0].get("replay").is_none() && v["rows"][1].get("reached").is_none());
        assert_eq!(serde_json::from_value::<PlannerBench>(v).unwrap(), doc);
    }
}
