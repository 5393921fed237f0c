//! `gmipc bench kernels`: the Monte Carlo union area (4 million samples, 7 ellipses, two
//! footprint rectangles) and rasterization (one 160 x 120 cloud's worth of points) on the
//! compute adapter in use, against their CPU references on one thread and on all cores.

use std::path::PathBuf;
use std::time::Instant;

use gmipc_eval::bench_report::{KernelsBench, RasterizeTimes, UnionAreaTimes};
use gmipc_eval::charts::{Scale, grouped_bars};
use gpu_kernels::rasterize_cpu;
use gpu_kernels::union_area::{AreaEllipse, AreaQuery, AreaRect, union_area_cpu};
use shared_types::GridSpec;

use crate::Failure;
use crate::bench::{QUANTILES, percentiles, write_outputs};

#[derive(clap::Args)]
pub struct KernelArgs {
    /// Repetitions timed per variant (after 2 warm-up calls).
    #[arg(long, default_value_t = 10)]
    reps: usize,
    /// 2 repetitions: a check that it works, not a measurement.
    #[arg(long)]
    quick: bool,
    /// Directory for kernels.json and kernels.png.
    #[arg(long, value_name = "DIR", default_value = "out/bench-kernels")]
    out: PathBuf,
}

fn time(reps: usize, mut f: impl FnMut() -> Result<(), String>) -> Result<[f64; 4], Failure> {
    let mut ms = Vec::with_capacity(reps);
    for k in 0..reps + 2 {
        let t = Instant::now();
        f().map_err(Failure::runtime)?;
        if k >= 2 {
            ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    Ok(percentiles(&mut ms))
}

pub fn kernels(mut args: KernelArgs) -> Result<(), Failure> {
    if args.quick {
        args.reps = 2;
    }
    if args.reps == 0 {
        return Err(Failure::input("--reps must be at least 1"));
    }
    let mut compute = crate::eval_cmd::compute()?;
    let adapter = compute.report().to_string();
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let ellipses: Vec<AreaEllipse> = (0..7)
        .filter_map(|k| {
            let a = k as f32 * 0.9;
            AreaEllipse::from_cov([1.5 * a.cos(), 1.0 * a.sin()], [0.08 + 0.02 * k as f32, 0.02, 0.06])
        })
        .collect();
    let rects = [
        AreaRect { centre: [0.5, 0.2], half: [0.9, 0.4], yaw: 0.4 },
        AreaRect { centre: [-0.8, -0.1], half: [0.3, 0.7], yaw: -1.0 },
    ];
    let tau = 5.991_465;
    let (lo, hi) = AreaQuery::bounds(&ellipses, tau, &rects);
    let q = AreaQuery { ellipses: &ellipses, tau, rects: &rects, samples: 4 << 20, seed: 5, lo, hi };
    let e = |r: Result<_, gpu_kernels::ComputeError>| r.map(|_| ()).map_err(|e| e.to_string());
    let area = [
        time(args.reps, || e(compute.union_area(&q)))?,
        time(args.reps, || e(union_area_cpu(&q, 1)))?,
        time(args.reps, || e(union_area_cpu(&q, cores)))?,
    ];
    let estimate = compute.union_area(&q).map_err(|e| Failure::runtime(e.to_string()))?;

    let grid = GridSpec::square(128, shared_types::ARENA_HALF as f32);
    let points: Vec<[f32; 2]> = (0..19_200u32)
        .map(|i| {
            let p = gpu_kernels::union_area::sample([-6.0, -6.0], [12.0, 12.0], 9, i);
            [p[0], p[1]]
        })
        .collect();
    let mut counts = vec![0u32; grid.len()];
    let raster = [
        time(args.reps, || compute.rasterize_kernel(&grid, &points, &mut counts).map_err(|e| e.to_string()))?,
        time(args.reps, || {
            rasterize_cpu(&grid, &points, &mut counts);
            Ok(())
        })?,
    ];
    println!("compute adapter: {adapter}; {cores} cores");
    println!(
        "union area, 4,194,304 samples, 7 ellipses + 2 rectangles (area {:.4} m^2 +- {:.4}):",
        estimate.union(),
        estimate.union_se()
    );
    let names = ["adapter", "CPU reference, 1 thread", "CPU reference, all cores"];
    for (n, t) in names.iter().zip(&area) {
        println!(
            "  {n:<26} p50 {:>8.2} ms  p99 {:>8.2} ms  ({:.2}x the 1-thread CPU)",
            t[0],
            t[2],
            area[1][0] / t[0]
        );
    }
    println!("rasterize, 19,200 points into 128 x 128:");
    for (n, t) in names.iter().zip(&raster) {
        println!("  {n:<26} p50 {:>8.3} ms  p99 {:>8.3} ms", t[0], t[2]);
    }
    let columns = QUANTILES.map(String::from);
    let doc = KernelsBench {
        bench: "kernels".into(),
        quick: args.quick,
        adapter: adapter.to_string(),
        cores,
        reps: args.reps,
        union_area_ms: UnionAreaTimes {
            adapter: area[0],
            cpu_1_thread: area[1],
            cpu_all_cores: area[2],
            columns: columns.clone(),
        },
        rasterize_ms: RasterizeTimes { adapter: raster[0], cpu_1_thread: raster[1], columns },
    };
    // p50 of each variant, each kernel on its own scale (about 200 ms against 0.5 ms).
    let chart = grouped_bars(
        "KERNELS, P50 MS",
        &["adapter", "cpu 1 thread", "cpu all cores"],
        &[
            ("union area 4M".to_owned(), area.iter().map(|t| Some(t[0])).collect()),
            ("rasterize 19k".to_owned(), vec![Some(raster[0][0]), Some(raster[1][0]), None]),
        ],
        Scale::PerGroup,
    );
    write_outputs(&args.out, "kernels", &doc, &chart)
}
