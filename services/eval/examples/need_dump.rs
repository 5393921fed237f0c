//! Diagnostic: one CSV row per served component of closed-loop trials, with its shape, its pose
//! relative to the robot, and the scale its nearest V_t samples need (1 = covered as served).
//! Each row also carries its step's 95 % need over all of V_t and over the obstacles that left
//! perceived cells within 0.3 m of their footprint. RESULTS.md's "Locally adaptive scores" read
//! it to ask what predicts a hard step.
//!
//! `cargo run --release -p gmipc-eval --example need_dump -- MODEL SCENARIO FIRST_SEED TRIALS [CONFIG] > need.csv`

mod dump;

use gmipc_eval::metrics::Precisions;
use shared_types::{Component, GridSpec, Point2};

/// A visible obstacle counts as perceived when an occupied cell lies this close to its footprint.
const PERCEIVED_MARGIN: f64 = 0.3;
const HEADER: &str = "trial,step,k,ncomp,weight,area,dist,bearing,major,minor,cells,nsamp,need50,need95,need100,step_need95,visible,unperceived,step_need95_perceived";

fn quantile(v: &mut [f64], f: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((f * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
}

fn near_occupied(g: &GridSpec, cells: &[u8], p: &Point2) -> bool {
    let cs = g.cell_size as f64;
    let reach = (PERCEIVED_MARGIN / cs).ceil() as i64;
    let ci = ((p.x as f64 - g.origin[0] as f64) / cs).floor() as i64;
    let cj = ((p.y as f64 - g.origin[1] as f64) / cs).floor() as i64;
    (-reach..=reach).flat_map(|dj| (-reach..=reach).map(move |di| (ci + di, cj + dj))).any(|(i, j)| {
        i >= 0
            && j >= 0
            && i < g.cells_x as i64
            && j < g.cells_y as i64
            && cells[(j * g.cells_x as i64 + i) as usize] != 0
    })
}

/// (sqrt of the larger, sqrt of the smaller eigenvalue, det) of a 2x2 covariance.
fn axes(c: &Component) -> (f64, f64, f64) {
    let [xx, xy, yy] = c.cov.map(|v| v as f64);
    let (det, tr) = (xx * yy - xy * xy, xx + yy);
    let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
    ((tr / 2.0 + disc).sqrt(), (tr / 2.0 - disc).max(0.0).sqrt(), det)
}

fn main() {
    let mut dump = dump::Dump::from_args("need_dump");
    let tau = shared_types::chi2_2(dump.config.ipc.rho);
    dump.header(HEADER);
    dump.run(|t, sim, s, emit| {
            if s.truth_points.is_empty() || !shared_types::heights::any_occupied(s.cells) {
                return;
            }
            let comps = s.mixture.active();
            let single: Vec<Precisions> =
                comps.iter().map(|c| Precisions::new(std::slice::from_ref(c))).collect();
            let mut per: Vec<Vec<f64>> = vec![Vec::new(); comps.len()];
            let mut all = Vec::new();
            for p in s.truth_points.iter().step_by(s.truth_points.len().div_ceil(1024).max(1)) {
                let nearest =
                    single.iter().map(|q| q.nearest_d2(p)).enumerate().min_by(|a, b| a.1.total_cmp(&b.1));
                let Some((i, d2)) = nearest else { continue };
                all.push(d2 / tau);
                per[i].push(d2 / tau);
            }
            let step95 = quantile(&mut all, 0.95);
            let prec = Precisions::new(comps);
            let (mut unperceived, mut perceived) = (0, Vec::new());
            for &o in sim.visible() {
                let samples = sim.truth().samples(o);
                if !samples.iter().step_by(7).any(|p| near_occupied(&s.map.grid, s.cells, p)) {
                    unperceived += 1;
                    continue;
                }
                let stride = samples.len().div_ceil(512).max(1);
                perceived.extend(samples.iter().step_by(stride).map(|p| prec.nearest_d2(p) / tau));
            }
            let step95p = quantile(&mut perceived, 0.95);
            let r = s.map.robot;
            let cells = s.cells.iter().filter(|&&c| c != 0).count();
            for (i, c) in comps.iter().enumerate() {
                let (major, minor, det) = axes(c);
                let (dx, dy) = ((c.mean[0] - r.position[0]) as f64, (c.mean[1] - r.position[1]) as f64);
                let pi = std::f64::consts::PI;
                let bearing = (dy.atan2(dx) - r.heading as f64 + pi).rem_euclid(2.0 * pi) - pi;
                let n = per[i].len();
                let (a, b, d) =
                    (quantile(&mut per[i], 0.5), quantile(&mut per[i], 0.95), quantile(&mut per[i], 1.0));
                emit(format_args!(
                    "{t},{},{i},{},{:.4},{:.4},{:.3},{:.3},{major:.3},{minor:.3},{cells},{n},{a:.4},{b:.4},{d:.4},{step95:.4},{},{unperceived},{step95p:.4}",
                    s.seq,
                    comps.len(),
                    c.weight,
                    pi * det.max(0.0).sqrt() * tau,
                    dx.hypot(dy),
                    bearing,
                    s.truth.visible_obstacles,
                ));
            }
    });
}
