//! The depth camera against analytic geometry, occlusion, range and dropout; ground truth and
//! collisions at their boundaries; determinism of whole trials.

use gmipc_sim::{DepthCamera, Frame, Scenario, Scene, Simulator, collides, rng_for};
use shared_types::config::{CameraConfig, Config};

fn exact_camera() -> CameraConfig {
    CameraConfig { noise_base: 0.0, noise_per_m2: 0.0, dropout: 0.0, ..CameraConfig::default() }
}

fn scene(boxes: &str) -> Scene {
    Scene::parse(&format!("start = [-4.9, -4.9]\ngoal = [4.9, 4.9]\n{boxes}")).unwrap()
}

fn one_box(center: [f64; 3], size: [f64; 3], yaw_deg: f64) -> String {
    format!("[[obstacle]]\n[[obstacle.box]]\ncenter = {center:?}\nsize = {size:?}\nyaw_deg = {yaw_deg}\n")
}

fn capture(cam: &DepthCamera, at: [f64; 2], heading: f64) -> Frame {
    let mut f = Frame::default();
    cam.capture(at, heading, &mut rng_for(1, 2, 0), &mut f);
    f
}

#[test]
fn returns_lie_on_the_box_face_and_the_floor_at_analytic_distances() {
    // A wall-like box whose near face is the plane x = 2.5, camera at the origin facing +x.
    let s = scene(&one_box([3.0, 0.0, 1.0], [1.0, 3.0, 2.0], 0.0));
    let cam = DepthCamera::new(&exact_camera(), &s);
    let f = capture(&cam, [0.0, 0.0], 0.0);
    assert_eq!(
        f.hits[0] as usize + f.points.iter().filter(|p| f.pose.to_world(p)[2].abs() < 1e-4).count(),
        f.points.len()
    );
    let mut on_face = 0;
    for p in &f.points {
        let w = f.pose.to_world(p);
        if (w[2]).abs() < 1e-4 {
            continue; // floor
        }
        assert!((w[0] - 2.5).abs() < 1e-4, "return off the face: {w:?}");
        // Range along the pixel ray equals the analytic distance to the plane.
        let range = (p.x * p.x + p.y * p.y + p.z * p.z).sqrt();
        assert!((range - 2.5 / (p.z / range)).abs() < 1e-3);
        on_face += 1;
    }
    assert!(on_face > 1000, "{on_face}");
}

#[test]
fn a_rotated_box_is_hit_where_geometry_says() {
    // A 1 m cube turned 45 degrees: the centre ray meets its vertical edge at 4 - sqrt(0.5).
    let s = scene(&one_box([4.0, 0.0, 0.5], [1.0, 1.0, 1.0], 45.0));
    let cam = DepthCamera::new(&exact_camera(), &s);
    let dir = nalgebra::Vector3::new(1.0, 0.0, 0.0);
    let (t, what) = cam.trace(&nalgebra::Vector3::new(0.0, 0.0, 0.4), &dir).unwrap();
    assert_eq!(what, Some(0));
    assert!((t - (4.0 - 0.5f64.sqrt())).abs() < 1e-12);
}

#[test]
fn an_obstacle_behind_another_is_hidden() {
    let front = one_box([2.0, 0.0, 1.0], [0.2, 3.0, 2.0], 0.0);
    let back = one_box([4.0, 0.0, 0.5], [0.5, 0.5, 1.0], 0.0);
    let s = scene(&format!("{front}{back}"));
    let cam = DepthCamera::new(&exact_camera(), &s);
    let f = capture(&cam, [0.0, 0.0], 0.0);
    assert!(f.hits[0] > 100);
    assert_eq!(f.hits[1], 0, "the rear box is occluded");
    // Turned away from the wall, the rear box is still behind it; from the side it shows.
    let f = capture(&cam, [4.0, -3.0], std::f64::consts::FRAC_PI_2);
    assert!(f.hits[1] > 100);
}

#[test]
fn returns_outside_the_range_are_absent() {
    let c = exact_camera();
    // The box face is 6.4 m from the camera: beyond range_max = 6.
    let far = scene(&one_box([2.1, 0.0, 0.5], [0.4, 2.0, 1.0], 0.0));
    let f = capture(&DepthCamera::new(&c, &far), [-4.5, 0.0], 0.0);
    assert_eq!(f.hits[0], 0);
    assert!(!f.points.is_empty(), "the floor is still seen");
    for p in &f.points {
        let r = (p.x * p.x + p.y * p.y + p.z * p.z).sqrt() as f64;
        assert!(r >= c.range_min - 1e-5 && r <= c.range_max + 1e-5, "{r}");
    }
    // A wall 0.15 m ahead fills the view closer than range_min = 0.3: nothing returns.
    let near = scene(&one_box([0.25, 0.0, 1.0], [0.2, 4.0, 2.0], 0.0));
    let f = capture(&DepthCamera::new(&c, &near), [0.0, 0.0], 0.0);
    assert!(f.points.is_empty(), "{} returns", f.points.len());
}

#[test]
fn dropout_removes_the_configured_fraction_of_pixels() {
    let s = Scene::generate(Scenario::Sofa, 3);
    let all = capture(&DepthCamera::new(&exact_camera(), &s), s.start, 1.0).points.len();
    let c = CameraConfig { dropout: 0.3, ..exact_camera() };
    let kept = capture(&DepthCamera::new(&c, &s), s.start, 1.0).points.len();
    let frac = kept as f64 / all as f64;
    // Binomial over ~10^4 pixels: standard error under 0.005.
    assert!((frac - 0.7).abs() < 0.02, "{frac}");
    let none = CameraConfig { dropout: 1.0, ..exact_camera() };
    assert!(capture(&DepthCamera::new(&none, &s), s.start, 1.0).points.is_empty());
}

#[test]
fn noise_grows_with_range() {
    // Walls 1.5 m and 5 m ahead of a camera at x = -4.5.
    let wall = |x: f64| scene(&one_box([x - 4.5 + 0.5, 0.0, 1.0], [1.0, 8.0, 2.0], 0.0));
    let spread = |x: f64| {
        let s = wall(x);
        let f = capture(&DepthCamera::new(&CameraConfig::default(), &s), [-4.5, 0.0], 0.0);
        let errs: Vec<f64> = f
            .points
            .iter()
            .map(|p| f.pose.to_world(p))
            .filter(|w| w[2] > 0.5)
            .map(|w| (w[0] as f64 - (x - 4.5)).abs())
            .collect();
        errs.iter().sum::<f64>() / errs.len() as f64
    };
    let (near, far) = (spread(1.5), spread(5.0));
    assert!(far > 3.0 * near, "mean error {near} at 1.5 m, {far} at 5 m");
}

#[test]
fn truth_covers_exactly_the_visible_obstacles() {
    let config = Config::default();
    for seed in 0..6 {
        let s = Scene::generate(Scenario::Mixed, seed);
        let mut sim = Simulator::new(s, &config, 0);
        sim.observe();
        let hits = &sim.frame().hits;
        let visible: Vec<usize> =
            (0..hits.len()).filter(|&i| hits[i] >= config.truth.min_visible_hits).collect();
        assert_eq!(sim.visible(), visible.as_slice());
        let expected: Vec<_> = visible.iter().flat_map(|&i| sim.truth().samples(i).to_vec()).collect();
        assert_eq!(sim.truth_points(), expected.as_slice());
        let h = sim.truth_header();
        assert_eq!(h.visible_obstacles as usize, visible.len());
    }
}

#[test]
fn free_cells_keep_a_cell_of_distance_from_every_footprint() {
    let s = Scene::generate(Scenario::MultiSofa, 4);
    let sim = Simulator::new(s.clone(), &Config::default(), 0);
    let g = *sim.truth().grid();
    let cs = g.cell_size as f64;
    let free = sim.truth().free_cells();
    for (k, &f) in free.iter().enumerate() {
        let (i, j) = (k % g.cells_x as usize, k / g.cells_x as usize);
        let c = [g.origin[0] as f64 + (i as f64 + 0.5) * cs, g.origin[1] as f64 + (j as f64 + 0.5) * cs];
        assert_eq!(f == 1, s.clearance(c) > cs);
    }
    let n = free.iter().filter(|&&f| f == 1).count();
    assert!(n > free.len() * 3 / 4 && n < free.len());
}

#[test]
fn collision_check_is_exact_at_the_boundary() {
    let s = scene(&one_box([0.0, 0.0, 0.5], [2.0, 2.0, 1.0], 0.0));
    let r = 0.2;
    assert!(collides(&s, [0.5, 0.0], r), "inside");
    assert!(collides(&s, [1.2, 0.0], r), "touching");
    assert!(!collides(&s, [1.2 + 1e-9, 0.0], r), "just outside");
    // At a corner the disk must clear the corner point itself.
    let d = 1.0 + r / 2f64.sqrt();
    assert!(collides(&s, [d, d], r));
    assert!(!collides(&s, [d + 1e-9, d + 1e-9], r));
}

#[test]
fn the_same_scenario_and_seed_give_bit_identical_clouds() {
    let config = Config::default();
    let run = |seed: u64| {
        let mut sim = Simulator::new(Scene::generate(Scenario::MultiSofa, seed), &config, 0);
        let mut clouds = Vec::new();
        for _ in 0..5 {
            sim.observe();
            clouds.push(bytemuck::cast_slice::<_, u8>(sim.cloud()).to_vec());
            sim.apply([0.3, 0.1]);
        }
        clouds
    };
    assert_eq!(run(8), run(8));
    assert_ne!(run(8), run(9));
}
