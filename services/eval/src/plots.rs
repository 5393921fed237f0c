//! Top views of the arena.

use gmipc_sim::Scene;
use gmipc_sim::camera::Frame;

use crate::canvas::*;

const SIZE: u32 = 860;

/// Footprints (yellow), start (green), goal (red) and, when given, one camera frame: obstacle
/// returns blue, floor returns light grey, the field of view as two lines.
/// The arena with its grid and the true footprints filled yellow (outlined box by box when
/// `outline`).
fn arena_with_footprints(scene: &Scene, outline: bool) -> Canvas {
    let mut c = Canvas::new(SIZE, -shared_types::ARENA_HALF, shared_types::ARENA_HALF);
    c.grid(1.0);
    for o in &scene.obstacles {
        let rects = o.footprint();
        let (lo, hi) = o.bounds();
        c.fill_where(lo, hi, YELLOW, 0.85, |p| rects.iter().any(|r| r.contains(p)));
        if outline {
            for r in &rects {
                c.polygon(&r.corners(), DARK_YELLOW, 1.0);
            }
        }
    }
    c
}

/// Start (green) and goal (red) as robot-sized disks with labels, and the title.
fn start_goal_title(c: &mut Canvas, scene: &Scene, robot_radius: f64, title: &str) {
    c.disk(scene.start, robot_radius, GREEN);
    c.label(scene.start, "START", GREEN);
    c.disk(scene.goal, robot_radius, RED);
    c.label(scene.goal, "GOAL", RED);
    c.text(30, 8, title, BLACK, 2);
}

pub fn scene_plot(scene: &Scene, frame: Option<&Frame>, hfov_deg: f64, robot_radius: f64) -> Canvas {
    let mut c = arena_with_footprints(scene, true);
    if let Some(f) = frame {
        for p in &f.points {
            let w = f.pose.to_world(p);
            if w[0].abs() as f64 > shared_types::ARENA_HALF || w[1].abs() as f64 > shared_types::ARENA_HALF {
                continue;
            }
            let colour = if w[2] > 0.03 { BLUE } else { [190, 200, 215] };
            c.dot([w[0] as f64, w[1] as f64], 1.2, colour);
        }
        let (x, y, yaw) = (f.pose.position[0] as f64, f.pose.position[1] as f64, f.pose.yaw as f64);
        for side in [-1.0, 1.0] {
            let a = yaw + side * hfov_deg.to_radians() / 2.0;
            c.line([x, y], [x + 1.5 * a.cos(), y + 1.5 * a.sin()], PURPLE, 1.5);
        }
    }
    let title = format!("{}  SEED {}", scene.scenario.to_uppercase(), scene.seed);
    start_goal_title(&mut c, scene, robot_radius, &title);
    c
}

fn ellipses(c: &mut Canvas, m: &shared_types::Mixture, tau: f64, width: f64) {
    for comp in m.active() {
        let pts = gmipc_planner::Ellipse::from_component(comp, tau, 0.0).boundary(64);
        c.polygon(&pts, PURPLE, width);
    }
}

/// One step as the IPC stage saw it: true footprints yellow, that step's map blue, its 95 %
/// ellipses purple, the robot black with a heading tick, the path so far grey.
pub fn step_plot(
    scene: &Scene,
    path: &[[f64; 2]],
    cells: &[u8],
    grid: &shared_types::GridSpec,
    mixture: &shared_types::Mixture,
    rho: f64,
    title: &str,
) -> Canvas {
    let mut c = arena_with_footprints(scene, false);
    let cs = grid.cell_size as f64;
    for (k, &v) in cells.iter().enumerate().filter(|(_, v)| **v != 0) {
        let (i, j) = (k % grid.cells_x as usize, k / grid.cells_x as usize);
        let p =
            [grid.origin[0] as f64 + (i as f64 + 0.5) * cs, grid.origin[1] as f64 + (j as f64 + 0.5) * cs];
        c.dot(p, 2.2, height_blue(v));
    }
    ellipses(&mut c, mixture, shared_types::chi2_2(rho), 2.0);
    for w in path.windows(2) {
        c.line(w[0], w[1], DARK_GREY, 1.5);
    }
    let r = mixture.robot;
    let pos = [r.position[0] as f64, r.position[1] as f64];
    c.disk(pos, 0.2, BLACK);
    let h = r.heading as f64;
    c.line(pos, [pos[0] + 0.6 * h.cos(), pos[1] + 0.6 * h.sin()], BLACK, 2.0);
    c.text(30, 8, title, BLACK, 2);
    c
}

/// A perceived cell's colour: pale blue for floor only, the full blue at 0.9 m and taller, so
/// an L's back shows darker than its seat.
fn height_blue(code: u8) -> Rgb {
    let t = (shared_types::heights::code_height(code).unwrap_or(0.0) as f64 / 0.9).clamp(0.0, 1.0);
    let pale = [170.0, 200.0, 250.0];
    std::array::from_fn(|k| (pale[k] + t * (BLUE[k] as f64 - pale[k])).round() as u8)
}

/// Like the paper's Fig. 5: true footprints yellow, perceived cells blue, the 95 % ellipses of
/// every `every`-th step's mixture, the path, start and goal.
pub fn trajectory_plot(
    scene: &Scene,
    path: &[[f64; 2]],
    seen: &[u8],
    grid: Option<&shared_types::GridSpec>,
    mixtures: &[shared_types::Mixture],
    rho: f64,
    every: usize,
    title: &str,
) -> Canvas {
    let mut c = arena_with_footprints(scene, false);
    if let Some(g) = grid {
        let cs = g.cell_size as f64;
        for (k, _) in seen.iter().enumerate().filter(|(_, s)| **s != 0) {
            let (i, j) = (k % g.cells_x as usize, k / g.cells_x as usize);
            let p = [g.origin[0] as f64 + (i as f64 + 0.5) * cs, g.origin[1] as f64 + (j as f64 + 0.5) * cs];
            c.dot(p, 1.6, BLUE);
        }
    }
    let tau = shared_types::chi2_2(rho);
    for m in mixtures.iter().step_by(every.max(1)) {
        ellipses(&mut c, m, tau, 1.0);
    }
    for w in path.windows(2) {
        c.line(w[0], w[1], BLACK, 2.0);
    }
    start_goal_title(&mut c, scene, 0.2, title);
    c
}
