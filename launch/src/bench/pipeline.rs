//! `gmipc bench pipeline`: the four-process run of `gmipc run` with the learned model (lockstep,
//! or at 1/dt with `--realtime`), several times; per-stage compute, per-hop transport and end to end per control step
//! (p50/p90/p99/max, the median over runs of each), and the payload copies on the hot path.

use std::path::PathBuf;
use std::process::Command;

use gmipc_eval::bench_report::PipelineBench;
use gmipc_eval::charts::{Scale, grouped_bars};
use gmipc_eval::report::{Quantiles, RunSummary, read};

use crate::Failure;

#[derive(clap::Args)]
pub struct PipelineArgs {
    /// The mixture provider the ipc stage serves.
    #[arg(long, default_value = "models/gm-ipc-mixed.safetensors")]
    model: String,
    #[arg(long, default_value_t = 3)]
    runs: usize,
    /// One short run: a check that it works, not a measurement.
    #[arg(long)]
    quick: bool,
    /// The same runs stepped at 1/dt wall clock (`gmipc run --realtime`): every stage sleeps
    /// between periods, as on a robot, instead of being woken by the previous stage at once.
    #[arg(long)]
    realtime: bool,
    /// Directory for the runs and pipeline.json.
    #[arg(long, value_name = "DIR", default_value = "out/bench-pipeline")]
    out: PathBuf,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
}

pub fn pipeline(a: PipelineArgs) -> Result<(), Failure> {
    let runs = if a.quick { 1 } else { a.runs.max(1) };
    let exe = std::env::current_exe().map_err(|e| Failure::runtime(e.to_string()))?;
    let mut summaries = Vec::new();
    for r in 0..runs {
        let dir = a.out.join(format!("run-{r}"));
        let mut cmd = Command::new(&exe);
        cmd.args(["run", "--scenario", "mixed", "--seed", "9000000", "--ipc", &a.model, "--out"]).arg(&dir);
        if a.quick {
            cmd.args(["--steps", "40"]);
        }
        if a.realtime {
            cmd.arg("--realtime");
        }
        let o = cmd.output().map_err(|e| Failure::runtime(format!("cannot start gmipc run: {e}")))?;
        if !o.status.success() {
            return Err(Failure::runtime(format!(
                "gmipc run failed: {}",
                String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or("")
            )));
        }
        let s: RunSummary = read(&dir.join("summary.json")).map_err(Failure::runtime)?;
        eprintln!("run {}/{runs}: {} steps, {}", r + 1, s.steps, s.status);
        summaries.push(s);
    }
    // Every figure by its key: the stages, then the hops, for each run.
    let figures = |s: &RunSummary| -> Vec<(&'static str, Option<Quantiles>)> {
        s.latency_ms.rows().into_iter().chain(s.hop_latency_ms.rows()).collect()
    };
    let keys: Vec<&'static str> = figures(&summaries[0]).into_iter().map(|(k, _)| k).collect();
    let mode = if a.realtime { "real-time" } else { "lockstep" };
    println!(
        "{runs} {mode} runs of mixed seed 9000000 with {}; ms per control step, median over runs",
        a.model
    );
    println!("{:<34} {:>8} {:>8} {:>8} {:>8}", "", "p50", "p90", "p99", "max");
    let (mut table, mut groups) = (std::collections::BTreeMap::new(), Vec::new());
    let per_run: Vec<Vec<(&'static str, Option<Quantiles>)>> = summaries.iter().map(figures).collect();
    for (i, key) in keys.iter().enumerate() {
        let q: Vec<f64> = (0..4)
            .map(|p| median(per_run.iter().filter_map(|f| f[i].1.map(|q| q.array()[p])).collect()))
            .collect();
        // A figure no run reported (the sim's own time in real time) prints as "-".
        let cell = |v: f64| if v.is_finite() { format!("{v:>8.3}") } else { format!("{:>8}", "-") };
        println!("{:<34} {} {} {} {}", key, cell(q[0]), cell(q[1]), cell(q[2]), cell(q[3]));
        let measured = q.iter().all(|v| v.is_finite());
        table.insert(key.to_string(), measured.then(|| crate::bench::quantiles([q[0], q[1], q[2], q[3]])));
        let short =
            key.replace("end_to_end", "end to end").replace("perception", "perc").replace("planner", "plan");
        groups.push((short.replace("_to_", ">"), vec![Some(q[0]), Some(q[2])]));
    }
    let doc = PipelineBench {
        bench: "pipeline".into(),
        quick: a.quick,
        realtime: a.realtime,
        model: a.model.clone(),
        runs,
        ms: table,
        adapter: summaries[0].compute_adapter.clone(),
    };
    let chart = grouped_bars("PIPELINE MS PER STEP: STAGES, HOPS", &["p50", "p99"], &groups, Scale::Shared);
    crate::bench::write_outputs(&a.out, "pipeline", &doc, &chart)
}
