//! Latency from the Trace stamps in steps.csv: per-stage compute and per-hop transport.

use shared_types::Stamp;

use crate::bench::percentiles;

/// One row's stamps (ns, 0 = missing), in `Stamp` order.
pub type Stamps = [u64; Stamp::COUNT];

/// Milliseconds from stamp `a` to stamp `b` of one step, if both were stamped and in order.
pub fn span(s: &Stamps, a: Stamp, b: Stamp) -> Option<f64> {
    let (x, y) = (s[a as usize], s[b as usize]);
    (x > 0 && y >= x).then(|| (y - x) as f64 / 1e6)
}

/// Every stage's compute, every hop and the loop, by name: the rows of the latency table after
/// the sim's own, and the recording's /latency channel.
pub const SPANS: [(&str, Stamp, Stamp); 8] = {
    use Stamp::*;
    [
        ("perception", PerceptionReceive, PerceptionPublish),
        ("ipc", IpcReceive, IpcPublish),
        ("planner", PlannerReceive, PlannerPublish),
        ("hop sim->perception", SimPublish, PerceptionReceive),
        ("hop perception->ipc", PerceptionPublish, IpcReceive),
        ("hop ipc->planner", IpcPublish, PlannerReceive),
        ("hop planner->sim", PlannerPublish, SimReceive),
        ("end_to_end", SimPublish, SimReceive),
    ]
};

pub struct Row {
    pub name: &'static str,
    pub values: Vec<f64>,
}

/// Rows of the latency table. `sim_compute` only makes sense in lockstep (in real time the
/// sim sleeps between steps).
pub fn table(steps: &[gmipc_sim::record::CsvStep], sim_compute: bool) -> Vec<Row> {
    use Stamp::*;
    let collect =
        |a: Stamp, b: Stamp| steps.iter().filter_map(|s| span(&s.stamps_ns, a, b)).collect::<Vec<_>>();
    let sim = if sim_compute {
        // From receiving step k's command to publishing step k+1: stepping and ray casting.
        steps
            .windows(2)
            .filter_map(|w| {
                let (got, next) = (w[0].stamps_ns[SimReceive as usize], w[1].stamps_ns[SimPublish as usize]);
                (got > 0 && next >= got).then(|| (next - got) as f64 / 1e6)
            })
            .collect()
    } else {
        Vec::new()
    };
    std::iter::once(Row { name: "sim", values: sim })
        .chain(SPANS.iter().map(|&(name, a, b)| Row { name, values: collect(a, b) }))
        .collect()
}

/// The latency table on stdout: p50 / p90 / p99 / max and the count of each row.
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
