//! Diagnostic: every served component, the robot position and a subsample of V_t of each step
//! of closed-loop trials, so that other ways to enlarge the served sets than one covariance
//! scale can be scored offline (`set_family.py`, `set_obstacles.py` beside it).
//!
//! `cargo run --release -p gmipc-eval --example set_dump -- MODEL SCENARIO FIRST_SEED TRIALS [CONFIG] > sets.csv`
//! (MODEL: a weights file, `oracle` or `em`)
//!
//! Rows: `C,trial,step,rx,ry,mx,my,xx,xy,yy` per served component (covariance as served),
//! `P,trial,step,x,y,obstacle` per kept V_t sample (about 256 per step), `M,trial,step,x,y` per
//! occupied map cell (its centre), `F,trial,step,area` with the footprint area of V_t (m^2).
//! C rows come for every step with a map, P, M and F rows only for steps where V_t has samples.

mod dump;

fn main() {
    dump::Dump::from_args("set_dump").run(|t, sim, s, emit| {
        // Components of every step with a map (offline fusion over time needs the steps
        // without V_t too); samples and footprint only where V_t has some.
        if !shared_types::heights::any_occupied(s.cells) {
            return;
        }
        let r = s.map.robot.position;
        for c in s.mixture.active() {
            let [xx, xy, yy] = c.cov;
            emit(format_args!(
                "C,{t},{},{},{},{},{},{xx},{xy},{yy}",
                s.seq, r[0], r[1], c.mean[0], c.mean[1]
            ));
        }
        if s.truth_points.is_empty() {
            return;
        }
        let g = &s.map.grid;
        for (i, _) in s.cells.iter().enumerate().filter(|&(_, &c)| c != 0) {
            let (cx, cy) = ((i % g.cells_x as usize) as f32 + 0.5, (i / g.cells_x as usize) as f32 + 0.5);
            let (x, y) = (g.origin[0] + cx * g.cell_size, g.origin[1] + cy * g.cell_size);
            emit(format_args!("M,{t},{},{x},{y}", s.seq));
        }
        let stride = s.truth_points.len().div_ceil(256).max(1);
        for &o in sim.visible() {
            for p in sim.truth().samples(o).iter().step_by(stride) {
                emit(format_args!("P,{t},{},{},{},{o}", s.seq, p.x, p.y));
            }
        }
        emit(format_args!("F,{t},{},{}", s.seq, sim.truth().area(sim.visible())));
    });
}
