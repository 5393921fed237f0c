//! The report files' shapes, shared by their writers and their readers (the tables of
//! `gmipc reproduce`, the benches, the tests), so a renamed or mistyped key fails to compile or
//! to parse instead of printing "-". Key names are the files' public interface: keep them.

use std::path::Path;

use gmipc_sim::record::Outcome;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// Reads a report file into its struct; the error names the file and what is wrong with it.
pub fn read<T: DeserializeOwned>(path: &Path) -> Result<T, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    serde_json::from_slice(&bytes).map_err(|e| format!("{} is not a readable report: {e}", path.display()))
}

/// validity.json (paper Table I and II's columns, and the all-steps area figures).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValidityReport {
    pub model: String,
    pub scenario: String,
    pub seed: u64,
    /// "model" (closed loop) or "oracle" (the data-collection controller drove).
    pub driver: String,
    pub inclusion_final: f64,
    pub inclusion_all: f64,
    pub valid_steps_final_pct: f64,
    pub valid_steps_all_pct: f64,
    pub valid_steps_final_pct_wilson95: [f64; 2],
    pub valid_steps_all_pct_wilson95: [f64; 2],
    /// 95 % interval of `valid_steps_all_pct` with the trial as the unit (percentile bootstrap
    /// over trials): the steps of a trial are not independent, and a few hard trials hold
    /// most invalid steps, so this is the interval to read against a bar; the Wilson interval
    /// above treats every step as independent. Absent from files before session 14.
    #[serde(default)]
    pub valid_steps_all_pct_trials95: [f64; 2],
    /// Invalid steps of each trial, in trial order.
    #[serde(default)]
    pub invalid_steps_by_trial: Vec<usize>,
    pub invalid_steps: InvalidSteps,
    pub inclusion_perceived: f64,
    pub valid_steps_perceived_pct: f64,
    pub steps_nothing_perceived: usize,
    /// Null when no step had a footprint.
    pub area_ratio_all_median: Option<f64>,
    pub area_ratio_all_mean: Option<f64>,
    pub area_ratio_all_p90: Option<f64>,
    pub spurious_area_fraction_all_mean: Option<f64>,
    pub area_all_steps: usize,
    pub area_all_stride: usize,
    pub area_all_samples: u32,
    pub compactness_final_mean: f64,
    pub compactness_final_std: f64,
    pub area_ratio_final_mean: f64,
    pub precision_final_mean: f64,
    pub union_area_relative_se_max: f64,
    pub area_samples: u32,
    pub lemma1: Lemma1,
    pub trials: usize,
    pub steps: usize,
    pub outcomes: Vec<Outcome>,
}

/// Why steps were not valid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct InvalidSteps {
    /// The provider served no component (a perception miss: the map was empty, or every
    /// cluster was dropped).
    pub nothing_served: usize,
    pub none_covered: usize,
    pub partly_covered: usize,
}

/// Lemma 1's bound on the miscoverage at `delta`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Lemma1 {
    pub delta: f64,
    pub trials: usize,
    pub empirical_clipped_inclusion_loss: f64,
    pub bound: f64,
    pub measured_miscoverage: f64,
}

/// confidence.json (paper Table IV).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConfidenceReport {
    pub model: String,
    pub scenario: String,
    pub seed: u64,
    pub solved_confidence_mean: f64,
    pub solved_confidence_std: f64,
    pub area_factor: f64,
    pub step_stride: usize,
    pub steps: usize,
    pub trials: usize,
}

/// nav.json (paper Table III).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NavReport {
    pub model: String,
    pub scenario: String,
    pub seed: u64,
    pub trials: usize,
    pub success_rate: f64,
    pub success_rate_wilson95: [f64; 2],
    /// Over the successful trials (null when none succeeded).
    pub steps_mean: Option<f64>,
    pub path_length_mean_m: Option<f64>,
    pub efficiency_mean: Option<f64>,
    pub ctrl_ms_mean: f64,
    pub collisions: usize,
    pub collision_rate_wilson95: [f64; 2],
    pub timeouts: usize,
    pub fallback_steps: usize,
    pub note: String,
}

/// summary.json of `gmipc run`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub scenario: String,
    pub seed: u64,
    pub ipc: String,
    pub success: bool,
    pub collided: bool,
    pub status: Outcome,
    pub steps: u64,
    pub path_length_m: f64,
    pub path_efficiency: Option<f64>,
    pub fallback_steps: u64,
    pub missed_commands: u64,
    pub compute_adapter: String,
    /// "lockstep" or "realtime".
    pub mode: String,
    pub run_id: String,
    pub wall_s: f64,
    pub latency_ms: StageLatency,
    pub hop_latency_ms: HopLatency,
}

/// Per-stage latency of a run (null where a stage stamped nothing).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageLatency {
    pub sim: Option<Quantiles>,
    pub perception: Option<Quantiles>,
    pub ipc: Option<Quantiles>,
    pub planner: Option<Quantiles>,
    pub end_to_end: Option<Quantiles>,
}

impl StageLatency {
    /// Each stage by its JSON key, end to end first.
    pub fn rows(&self) -> [(&'static str, Option<Quantiles>); 5] {
        [
            ("end_to_end", self.end_to_end),
            ("sim", self.sim),
            ("perception", self.perception),
            ("ipc", self.ipc),
            ("planner", self.planner),
        ]
    }
}

impl HopLatency {
    /// Each hop by its JSON key, in the loop's order.
    pub fn rows(&self) -> [(&'static str, Option<Quantiles>); 4] {
        [
            ("sim_to_perception", self.sim_to_perception),
            ("perception_to_ipc", self.perception_to_ipc),
            ("ipc_to_planner", self.ipc_to_planner),
            ("planner_to_sim", self.planner_to_sim),
        ]
    }
}

/// Latency of each bus hop of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HopLatency {
    pub sim_to_perception: Option<Quantiles>,
    pub perception_to_ipc: Option<Quantiles>,
    pub ipc_to_planner: Option<Quantiles>,
    pub planner_to_sim: Option<Quantiles>,
}

/// p50 / p90 / p99 / max of some samples: the one shape every latency and bench figure has in
/// the JSON reports (`{"p50": …, "p90": …, "p99": …, "max": …}`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quantiles {
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub max: f64,
}

impl Quantiles {
    /// Nearest-rank quantiles of `samples` (NaN sorts last); None for no samples.
    pub fn of(samples: &[f64]) -> Option<Quantiles> {
        let mut v = samples.to_vec();
        v.sort_by(f64::total_cmp);
        let last = v.len().checked_sub(1)?;
        let at = |q: f64| v[(last as f64 * q).round() as usize];
        Some(Quantiles { p50: at(0.5), p90: at(0.9), p99: at(0.99), max: v[last] })
    }

    pub fn array(&self) -> [f64; 4] {
        [self.p50, self.p90, self.p99, self.max]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_nothing_are_none_and_of_something_read_back() {
        assert_eq!(Quantiles::of(&[]), None);
        let v: Vec<f64> = (1..=101).rev().map(f64::from).collect();
        let q = Quantiles::of(&v).unwrap();
        assert_eq!(q.array(), [51.0, 91.0, 100.0, 101.0]);
        let text = serde_json::to_string(&q).unwrap();
        assert_eq!(text, r#"{"p50":51.0,"p90":91.0,"p99":100.0,"max":101.0}"#);
        assert_eq!(serde_json::from_str::<Quantiles>(&text).unwrap(), q);
        assert_eq!(Quantiles::of(&[2.5]).unwrap().array(), [2.5; 4]);
    }
}
