//! Top views of the arena.

use gmipc_sim::Scene;
use gmipc_sim::camera::Frame;

use crate::canvas::*;

const SIZE: u32 = 860;

/// Footprints (yellow), start (green), goal (red) and, when given, one camera frame: obstacle
/// returns blue, floor returns light grey, the field of view as two lines.
pub fn scene_plot(scene: &Scene, frame: Option<&Frame>, hfov_deg: f64, robot_radius: f64) -> Canvas {
    let mut c = Canvas::new(SIZE, -5.0, 5.0);
    c.grid(1.0);
    for o in &scene.obstacles {
        let rects = o.footprint();
        let (lo, hi) = o.bounds();
        c.fill_where(lo, hi, YELLOW, 0.85, |p| rects.iter().any(|r| r.contains(p)));
        for r in &rects {
            c.polygon(&r.corners(), DARK_YELLOW, 1.0);
        }
    }
    if let Some(f) = frame {
        for p in &f.points {
            let w = f.pose.to_world(p);
            if w[0].abs() > 5.0 || w[1].abs() > 5.0 {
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
    c.disk(scene.start, robot_radius, GREEN);
    c.label(scene.start, "START", GREEN);
    c.disk(scene.goal, robot_radius, RED);
    c.label(scene.goal, "GOAL", RED);
    let title = format!("{}  SEED {}", scene.scenario.to_uppercase(), scene.seed);
    c.text(30, 8, &title, BLACK, 2);
    c
}
