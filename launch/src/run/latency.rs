//! Latency from the Trace stamps in steps.csv: per-stage compute and per-hop transport.

use shared_types::Stamp;

use crate::bench::percentiles;

/// One row's stamps (ns, 0 = missing), in `Stamp` order.
pub type Stamps = [u64; Stamp::COUNT];

pub fn parse_stamps(steps: &[gmipc_sim::record::CsvStep]) -> Vec<Stamps> {
    steps.iter().map(|s| s.stamps_ns).collect()
}

fn span(s: &Stamps, a: Stamp, b: Stamp) -> Option<f64> {
    let (x, y) = (s[a as usize], s[b as usize]);
    (x > 0 && y >= x).then(|| (y - x) as f64 / 1e6)
}

pub struct Row {
    pub name: &'static str,
    pub values: Vec<f64>,
}

/// Rows of the latency table. `sim_compute` only makes sense in lockstep (in real time the
/// sim sleeps between steps).
pub fn table(stamps: &[Stamps], sim_compute: bool) -> Vec<Row> {
    use Stamp::*;
    let collect = |a: Stamp, b: Stamp| stamps.iter().filter_map(|s| span(s, a, b)).collect::<Vec<_>>();
    let sim = if sim_compute {
        // From receiving step k's command to publishing step k+1: stepping and ray casting.
        stamps
            .windows(2)
            .filter_map(|w| {
                let (got, next) = (w[0][SimReceive as usize], w[1][SimPublish as usize]);
                (got > 0 && next >= got).then(|| (next - got) as f64 / 1e6)
            })
            .collect()
    } else {
        Vec::new()
    };
    vec![
        Row { name: "sim", values: sim },
        Row { name: "perception", values: collect(PerceptionReceive, PerceptionPublish) },
        Row { name: "ipc", values: collect(IpcReceive, IpcPublish) },
        Row { name: "planner", values: collect(PlannerReceive, PlannerPublish) },
        Row { name: "hop sim->perception", values: collect(SimPublish, PerceptionReceive) },
        Row { name: "hop perception->ipc", values: collect(PerceptionPublish, IpcReceive) },
        Row { name: "hop ipc->planner", values: collect(IpcPublish, PlannerReceive) },
        Row { name: "hop planner->sim", values: collect(PlannerPublish, SimReceive) },
        Row { name: "end_to_end", values: collect(SimPublish, SimReceive) },
    ]
}

/// p50 / p90 / p99 / max of `values` as JSON; null for none.
pub fn print(rows: &[Row]) {
    println!(
        "latency per control step (ms)   {:>8} {:>8} {:>8} {:>8} {:>6}",
        "p50", "p90", "p99", "max", "n"
    );
    for r in rows {
        if r.values.is_empty() {
            println!("  {:<29} {:>8}", r.name, "-");
            continue;
        }
        let mut v = r.values.clone();
        let [p50, p90, p99, max] = percentiles(&mut v);
        println!("  {:<29} {p50:>8.3} {p90:>8.3} {p99:>8.3} {max:>8.3} {:>6}", r.name, v.len());
    }
}
