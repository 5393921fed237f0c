//! Diagnostic: with MODEL driving closed-loop trials, every step's perceived clusters and what
//! each of several model files would serve for each cluster, so that serving each cluster from
//! a specialist (a chair file for chairs, a sofa file for sofas) can be scored offline
//! (`route_score.py` beside it) without building a provider first.
//!
//! `cargo run --release -p gmipc-eval --example route_dump -- MODEL SCENARIO FIRST_SEED TRIALS FILE... > routes.csv`
//!
//! Rows: `O,trial,obstacle,kind` per obstacle; `R,trial,step,x,y,heading,vx,vy` the robot;
//! `S,trial,step,slot,cx,cy,cells,along,lateral,in_view,tallest_m` per cluster (extents in the
//! view frame, m); `C,trial,step,file,slot,mx,my,xx,xy,yy,weight` per component that FILE serves
//! (file = its index among FILE..., covariance times its calibrated scale);
//! `P,trial,step,x,y,obstacle,seen` per kept V_t sample (seen: an occupied map cell within one
//! cell of it); `F,trial,step,area` the footprint area of V_t. Only steps with V_t samples are
//! written. A FILE written `FILE@T` is served under symmetry T of the arena (0-7: T % 4 quarter
//! turns after a reflection in x when T >= 4) and its components turned back (test-time
//! augmentation; `ensemble_score.py` combines files). S rows are the clusters as the first FILE
//! sees them (with or without the floor-only cells); a C row's slot is its own file's cluster
//! index, so compare slots across files only when they cluster alike (none or all with
//! `slot_above_floor`).

mod dump;

use gmipc_ipc::model::{GmIpc, state_features};
use gmipc_ipc::slot_net::{PER_SLOT, pose_of};
use gmipc_ipc::slots::extract;
use gmipc_ipc::train::{Transform, cell_index};
use shared_types::heights::code_height;

struct File {
    model: GmIpc,
    scale: f64,
    least: f64,
    above_floor: bool,
    /// `FILE@T`: the model sees the step under symmetry T of the square (0-7: T % 4 quarter
    /// turns after a reflection in x when T >= 4), and its components are turned back.
    symmetry: u8,
}

fn main() {
    // MODEL SCENARIO FIRST_SEED TRIALS are checked before any FILE is loaded.
    let d = dump::Dump::from_first_four_args("route_dump");
    let min_weight = d.config.ipc.min_weight;
    let files: Vec<String> = std::env::args().skip(5).collect();
    let device = burn::prelude::Device::flex();
    let files: Vec<File> = files
        .iter()
        .map(|spec| {
            let (p, symmetry) = match spec.rsplit_once('@') {
                Some((p, t)) => (
                    p,
                    t.parse::<u8>().ok().filter(|t| *t < 8).unwrap_or_else(|| {
                        eprintln!("route_dump: {spec}: the symmetry after @ is 0-7");
                        std::process::exit(2)
                    }),
                ),
                None => (spec.as_str(), 0),
            };
            let (model, info) =
                gmipc_ipc::persist::load(std::path::Path::new(p), &device).unwrap_or_else(|e| {
                    eprintln!("route_dump: {p}: {e}");
                    std::process::exit(1)
                });
            File {
                model,
                scale: info.cov_scale,
                least: info.serve_threshold(min_weight),
                above_floor: info.architecture.slot_above_floor,
                symmetry,
            }
        })
        .collect();
    if files.is_empty() {
        eprintln!("route_dump: usage: MODEL SCENARIO FIRST_SEED TRIALS FILE...");
        std::process::exit(2);
    }
    let mut announced = std::collections::HashSet::new();
    let scenario = d.scenario();
    d.run(|t, sim, s, emit| {
        if announced.insert(t) {
            for (i, o) in gmipc_sim::Scene::generate(scenario, t).obstacles.iter().enumerate() {
                emit(format_args!("O,{t},{i},{:?}", o.kind));
            }
        }
        if !shared_types::heights::any_occupied(s.cells) || s.truth_points.is_empty() {
            return;
        }
        let g = s.map.grid.cells_x as usize;
        let state = state_features(&gmipc_ipc::dataset::state_vector(&s.map.robot));
        let pose = pose_of(&state);
        // The clusters as the first file sees them (without floor-only cells if it cuts them).
        let mut seen = s.cells.to_vec();
        if files[0].above_floor {
            seen.iter_mut().filter(|c| **c <= shared_types::heights::FLOOR_ONLY).for_each(|c| *c = 0);
        }
        let slots = extract(&seen, g, &pose, 4);
        emit(format_args!(
            "R,{t},{},{},{},{},{},{}",
            s.seq, pose.position[0], pose.position[1], pose.heading, pose.velocity[0], pose.velocity[1]
        ));
        for (j, sl) in slots.iter().enumerate() {
            let tallest = sl
                .members
                .iter()
                .map(|m| {
                    let grid = &s.map.grid;
                    let cell = |v: f64, o: f32| (((v as f32 - o) / grid.cell_size) as usize).min(g - 1);
                    let (cx, cy) = (cell(m[0], grid.origin[0]), cell(m[1], grid.origin[1]));
                    code_height(seen[cy * g + cx]).unwrap_or(0.0)
                })
                .fold(0.0f32, f32::max);
            let [a0, a1, l0, l1] = sl.extent;
            emit(format_args!(
                "S,{t},{},{j},{},{},{},{},{},{},{tallest}",
                s.seq,
                sl.centroid[0],
                sl.centroid[1],
                sl.cells,
                a1 - a0,
                l1 - l0,
                sl.in_view
            ));
        }
        let raw = gmipc_ipc::dataset::state_vector(&s.map.robot);
        for (f, file) in files.iter().enumerate() {
            let tf = Transform::symmetry(file.symmetry);
            let m = if file.symmetry == 0 {
                file.model.infer(s.cells, &[], g, &state, &device)
            } else {
                let mut cells = vec![0u8; g * g];
                for (c, &v) in s.cells.iter().enumerate().filter(|(_, v)| **v != 0) {
                    let centre = gmipc_ipc::slots::cell_centre(c, g).map(|x| x as f32);
                    if let Some(d) = cell_index(tf.point(centre), g) {
                        cells[d] = v;
                    }
                }
                let (p, v, goal) =
                    (tf.point([raw[0], raw[1]]), tf.vector([raw[2], raw[3]]), tf.point([raw[4], raw[5]]));
                let st = state_features(&[p[0], p[1], v[0], v[1], goal[0], goal[1], tf.heading(raw[6])]);
                file.model.infer(&cells, &[], g, &st, &device)
            };
            let v = |t: burn::prelude::Tensor<3>| t.into_data().try_into_vec_as::<f64>().unwrap_or_default();
            let (mut means, mut covs) = (v(m.means), v(m.covs));
            if file.symmetry != 0 {
                // Back to the world: with R's columns the images of the unit vectors, mean
                // R^T m and covariance R^T S R.
                let ([a, c], [b, d]) =
                    (tf.vector([1.0, 0.0]).map(f64::from), tf.vector([0.0, 1.0]).map(f64::from));
                for k in 0..means.len() / 2 {
                    let (x, y) = (means[2 * k], means[2 * k + 1]);
                    means[2 * k..2 * k + 2].copy_from_slice(&[a * x + c * y, b * x + d * y]);
                    let (sxx, sxy, syy) = (covs[3 * k], covs[3 * k + 1], covs[3 * k + 2]);
                    covs[3 * k..3 * k + 3].copy_from_slice(&[
                        a * a * sxx + 2.0 * a * c * sxy + c * c * syy,
                        a * b * sxx + (a * d + b * c) * sxy + c * d * syy,
                        b * b * sxx + 2.0 * b * d * sxy + d * d * syy,
                    ]);
                }
            }
            let weights = m.weights.into_data().try_into_vec_as::<f64>().unwrap_or_default();
            for (k, &w) in weights.iter().enumerate() {
                // An empty slot's components have weight ~0.
                if w < file.least {
                    continue;
                }
                let c = &covs[3 * k..3 * k + 3];
                emit(format_args!(
                    "C,{t},{},{f},{},{},{},{},{},{},{w}",
                    s.seq,
                    k / PER_SLOT,
                    means[2 * k],
                    means[2 * k + 1],
                    c[0] * file.scale,
                    c[1] * file.scale,
                    c[2] * file.scale
                ));
            }
        }
        let stride = s.truth_points.len().div_ceil(256).max(1);
        let grid = &s.map.grid;
        // Whether the map holds an occupied cell within one cell of the sample.
        let seen_at = |x: f32, y: f32| {
            let (i, j) = (
                ((x - grid.origin[0]) / grid.cell_size) as i64,
                ((y - grid.origin[1]) / grid.cell_size) as i64,
            );
            (-1..=1).any(|dj| {
                (-1..=1).any(|di| {
                    let (a, b) = (i + di, j + dj);
                    a >= 0
                        && b >= 0
                        && a < g as i64
                        && b < g as i64
                        && s.cells[b as usize * g + a as usize] != 0
                })
            })
        };
        for &o in sim.visible() {
            for p in sim.truth().samples(o).iter().step_by(stride) {
                emit(format_args!("P,{t},{},{},{},{o},{}", s.seq, p.x, p.y, u8::from(seen_at(p.x, p.y))));
            }
        }
        emit(format_args!("F,{t},{},{}", s.seq, sim.truth().area(sim.visible())));
    });
}
