//! Perception on simulator frames: recall and footprint IoU without errors, error rates as
//! configured, the kernel's map equal to the CPU reference, and bad clouds handled.

use gmipc_perception::{DetectedBox, Perception};
use gmipc_sim::{Scenario, Scene, Simulator};
use gpu_kernels::Compute;
use shared_types::config::{ComputePolicy, Config};
use shared_types::{CloudHeader, GridSpec, Point};

struct Sample {
    header: CloudHeader,
    points: Vec<Point>,
    hits: Vec<u32>,
    scene: Scene,
    sim_index: usize,
}

/// Frames from each of the paper's scenarios, at the start and part way along the start-goal line.
fn frames(config: &Config, seeds: std::ops::Range<u64>) -> Vec<Sample> {
    let mut out = Vec::new();
    for sc in Scenario::PAPER {
        for seed in seeds.clone() {
            let scene = Scene::generate(sc, seed);
            let mut sim = Simulator::new(scene.clone(), config, seed);
            let dir = [scene.goal[0] - scene.start[0], scene.goal[1] - scene.start[1]];
            let d = dir[0].hypot(dir[1]);
            for k in 0..4 {
                sim.observe();
                out.push(Sample {
                    header: sim.cloud_header(),
                    points: sim.cloud().to_vec(),
                    hits: sim.frame().hits.clone(),
                    scene: scene.clone(),
                    sim_index: k,
                });
                for _ in 0..8 {
                    sim.apply([dir[0] / d * 0.4, dir[1] / d * 0.4]);
                }
            }
        }
    }
    out
}

/// The centre of cell `i` of `g` (world, m).
fn centre(g: &GridSpec, i: usize) -> [f64; 2] {
    [
        g.origin[0] as f64 + ((i % g.cells_x as usize) as f64 + 0.5) * g.cell_size as f64,
        g.origin[1] as f64 + ((i / g.cells_x as usize) as f64 + 0.5) * g.cell_size as f64,
    ]
}

/// One floor return at the centre of each of `cells`, as a camera at the origin looking along
/// +x sees it: world (x, y, 0) is camera (-y, 0.4, x).
fn bare_floor_at(g: &GridSpec, cells: impl Iterator<Item = usize>) -> Vec<Point> {
    cells
        .map(|i| {
            let x = g.origin[0] + ((i % g.cells_x as usize) as f32 + 0.5) * g.cell_size;
            let y = g.origin[1] + ((i / g.cells_x as usize) as f32 + 0.5) * g.cell_size;
            Point { x: -y, y: 0.4, z: x, pixel: 0 }
        })
        .collect()
}

fn cpu_perception(config: &Config) -> Perception {
    Perception::new(config, Compute::new(ComputePolicy::Cpu).unwrap())
}

/// Area of the box footprint that lies on the obstacle footprint (lattice of 2 cm).
fn overlap(b: &DetectedBox, scene: &Scene, obstacle: usize) -> (f64, f64) {
    let rects = scene.obstacles[obstacle].footprint();
    let (lo, hi) = scene.obstacles[obstacle].bounds();
    let r = b.half[0].hypot(b.half[1]) as f64;
    let (x0, x1) = (lo[0].min(b.center[0] as f64 - r), hi[0].max(b.center[0] as f64 + r));
    let (y0, y1) = (lo[1].min(b.center[1] as f64 - r), hi[1].max(b.center[1] as f64 + r));
    let h = 0.02;
    let (mut inter, mut union) = (0usize, 0usize);
    let mut y = y0;
    while y < y1 {
        let mut x = x0;
        while x < x1 {
            let in_fp = rects.iter().any(|q| q.contains([x, y]));
            let in_box = b.footprint_contains([x as f32, y as f32]);
            inter += usize::from(in_fp && in_box);
            union += usize::from(in_fp || in_box);
            x += h;
        }
        y += h;
    }
    (inter as f64 * h * h, union as f64 * h * h)
}

#[test]
fn without_errors_visible_obstacles_are_found_and_boxes_fit_their_footprints() {
    let mut config = Config::default();
    config.perception.errors = false;
    let mut perception = cpu_perception(&config);
    let mut cells = vec![0u8; config.grid.spec().len()];
    let (mut eligible, mut found, mut ious) = (0usize, 0usize, Vec::new());
    for f in frames(&config, 0..6) {
        let report = perception.step(&f.header, &f.points, &mut cells);
        for (i, &hits) in f.hits.iter().enumerate() {
            if hits < 100 {
                continue;
            }
            eligible += 1;
            let best = report
                .boxes
                .iter()
                .map(|b| {
                    let (inter, union) = overlap(b, &f.scene, i);
                    let on_obstacle = inter / (4.0 * b.half[0] as f64 * b.half[1] as f64);
                    (on_obstacle, inter / union)
                })
                .fold((0.0, 0.0), |a, b| if b.0 > a.0 { b } else { a });
            if best.0 >= 0.3 {
                found += 1;
                ious.push(best.1);
            }
        }
        assert!(report.occupied_cells > 0 || f.hits.iter().all(|&h| h < 100), "frame {}", f.sim_index);
    }
    let recall = found as f64 / eligible as f64;
    let mean_iou = ious.iter().sum::<f64>() / ious.len() as f64;
    println!(
        "recall {recall:.3} over {eligible} visible obstacles; footprint IoU of matched boxes: mean {mean_iou:.3}"
    );
    assert!(eligible > 50);
    assert!(recall >= 0.95, "recall {recall}");
    assert!(mean_iou > 0.2, "IoU {mean_iou}");
}

#[test]
fn error_rates_match_the_configuration() {
    let mut config = Config::default();
    // Larger rates than the defaults make the comparison sharper on a few hundred frames.
    config.perception.miss_base = 0.2;
    config.perception.false_box_rate = 0.3;
    // The error model's own rates: no support check after it.
    config.perception.min_box_returns = 0;
    let cfg = config.perception.clone();
    let mut perception = cpu_perception(&config);
    let mut cells = vec![0u8; config.grid.spec().len()];
    let (mut missed, mut expected, mut var) = (0.0, 0.0, 0.0);
    let (mut dx, mut size, mut yaw) = (Vec::new(), Vec::new(), Vec::new());
    let (mut false_boxes, mut n_frames) = (0usize, 0usize);
    for f in frames(&config, 0..25) {
        let r = perception.step(&f.header, &f.points, &mut cells);
        n_frames += 1;
        let kept: Vec<&DetectedBox> = r.boxes.iter().filter(|b| !b.false_positive).collect();
        false_boxes += r.boxes.len() - kept.len();
        let mut k = 0;
        for (fit, out) in r.fitted.iter().zip(&r.outcomes) {
            expected += out.p_miss;
            var += out.p_miss * (1.0 - out.p_miss);
            // Kept boxes come out in the order of the fitted ones: compare the two.
            match kept.get(k) {
                Some(b) if b.voxels == fit.voxels && (b.center[2] - fit.center[2]).abs() < 1e-6 => {
                    dx.push((b.center[0] - fit.center[0]) as f64);
                    dx.push((b.center[1] - fit.center[1]) as f64);
                    if fit.half[0] > 0.1 {
                        size.push((b.half[0] / fit.half[0]) as f64 - 1.0);
                    }
                    yaw.push((b.yaw - fit.yaw) as f64);
                    k += 1;
                }
                _ => missed += 1.0,
            }
        }
    }
    let sd = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    println!(
        "misses {missed} (expected {expected:.1} +- {:.1}); centre sd {:.4} m (cfg {}); size sd {:.4} (cfg {}); yaw sd {:.3} deg (cfg {}); false boxes {false_boxes}/{n_frames} frames (cfg {})",
        var.sqrt(),
        sd(&dx),
        cfg.jitter_center,
        sd(&size),
        cfg.jitter_size,
        sd(&yaw).to_degrees(),
        cfg.jitter_yaw_deg,
        cfg.false_box_rate
    );
    assert!((missed - expected).abs() <= 4.0 * var.sqrt(), "misses {missed} vs {expected}");
    // The sample sd of n normal draws has relative standard error about 1 / sqrt(2n).
    for (v, want) in
        [(&dx, cfg.jitter_center), (&size, cfg.jitter_size), (&yaw, cfg.jitter_yaw_deg.to_radians())]
    {
        let tol = 4.0 / (2.0 * v.len() as f64).sqrt();
        assert!((sd(v) / want - 1.0).abs() < tol, "sd {} vs {want} over {}", sd(v), v.len());
    }
    let p = cfg.false_box_rate;
    let fb_sd = (n_frames as f64 * p * (1.0 - p)).sqrt();
    assert!((false_boxes as f64 - n_frames as f64 * p).abs() <= 4.0 * fb_sd, "{false_boxes} false boxes");
}

#[test]
fn the_support_check_drops_false_boxes_over_bare_floor_and_no_real_box() {
    let mut config = Config::default();
    config.perception.false_box_rate = 0.5;
    assert!(config.perception.min_box_returns > 0, "on by default");
    let mut off = config.clone();
    off.perception.min_box_returns = 0;
    let (mut checked, mut unchecked) = (cpu_perception(&config), cpu_perception(&off));
    let mut cells = vec![0u8; config.grid.spec().len()];
    let (mut false_before, mut false_after, mut dropped) = (0, 0, 0);
    for f in frames(&config, 0..25) {
        let a = checked.step(&f.header, &f.points, &mut cells);
        let b = unchecked.step(&f.header, &f.points, &mut cells);
        let real = |r: &gmipc_perception::FrameReport| -> Vec<DetectedBox> {
            r.boxes.iter().filter(|b| !b.false_positive).copied().collect()
        };
        assert_eq!(real(&a), real(&b), "frame {}: a real box was dropped", f.sim_index);
        false_before += b.boxes.iter().filter(|b| b.false_positive).count();
        false_after += a.boxes.iter().filter(|b| b.false_positive).count();
        dropped += a.unsupported;
        assert_eq!(b.unsupported, 0);
    }
    println!("false boxes {false_before} without the check, {false_after} with it ({dropped} dropped)");
    assert!(false_before >= 50, "{false_before}");
    assert_eq!(dropped, false_before - false_after);
    // Only a false box on or beside furniture (within the support margin) keeps returns.
    assert!(false_after * 5 <= false_before, "{false_after} of {false_before} kept");
}

#[test]
fn the_kernel_map_equals_the_cpu_reference_on_simulator_frames() {
    let config = Config::default();
    let software = Compute::new(ComputePolicy::Software).expect("launch/test.sh installs Mesa lavapipe");
    let mut gpu = Perception::new(&config, software);
    let mut cpu = cpu_perception(&config);
    let n = config.grid.spec().len();
    let (mut a, mut b) = (vec![0u8; n], vec![0u8; n]);
    let mut occupied = 0;
    for f in frames(&config, 0..3) {
        let ra = gpu.step(&f.header, &f.points, &mut a);
        let rb = cpu.step(&f.header, &f.points, &mut b);
        assert!(ra.notes.iter().all(|n| !n.contains("rasterize")), "{:?}", ra.notes);
        assert_eq!(a, b, "maps differ");
        assert_eq!(ra.yhat_points, rb.yhat_points);
        occupied += ra.occupied_cells;
    }
    assert!(occupied > 100);
}

#[test]
fn bad_clouds_give_valid_maps_and_reasons() {
    let config = Config::default();
    let mut p = cpu_perception(&config);
    let f = &frames(&config, 0..1)[0];
    let mut cells = vec![7u8; config.grid.spec().len()];

    let r = p.step(&f.header, &[], &mut cells);
    assert!(cells.iter().all(|&c| c == 0) && r.yhat_points == 0);

    let mut bad = f.points.clone();
    for (i, q) in bad.iter_mut().enumerate().step_by(7) {
        *q = Point { x: if i % 2 == 0 { f32::NAN } else { f32::INFINITY }, ..*q };
    }
    let r = p.step(&f.header, &bad, &mut cells);
    assert!(r.non_finite > 0 && r.notes.iter().any(|n| n.contains("non-finite")), "{:?}", r.notes);
    assert!(cells.iter().all(|&c| c <= 1));

    let long: Vec<Point> = f.points.iter().cycle().take(config.camera.pixels() + 500).copied().collect();
    let r = p.step(&f.header, &long, &mut cells);
    assert_eq!(r.truncated, 500);
    assert!(r.notes.iter().any(|n| n.contains("ignored")));

    let mut header = f.header;
    header.camera.yaw = f32::NAN;
    let r = p.step(&header, &f.points, &mut cells);
    assert!(cells.iter().all(|&c| c == 0));
    assert!(r.notes[0].contains("rejected"), "{:?}", r.notes);

    let r = p.step(&f.header, &f.points, &mut [0u8; 10]);
    assert!(r.notes[0].contains("cells"));
}

#[test]
fn the_same_frame_gives_the_same_map() {
    let config = Config::default();
    let f = &frames(&config, 2..3)[1];
    let n = config.grid.spec().len();
    let (mut a, mut b) = (vec![0u8; n], vec![0u8; n]);
    cpu_perception(&config).step(&f.header, &f.points, &mut a);
    cpu_perception(&config).step(&f.header, &f.points, &mut b);
    assert_eq!(a, b);
}

fn surfaces(mut config: Config) -> Config {
    config.perception.map = shared_types::config::MapSource::Surfaces;
    config
}

#[test]
fn a_surfaces_map_holds_the_obstacles_faces_and_not_the_floor_in_their_boxes() {
    let mut config = Config::default();
    config.perception.errors = false;
    let g = config.grid.spec();
    let n = g.len();
    let (mut boxes_cells, mut surface_cells) = (0usize, 0usize);
    for f in frames(&config, 0..4) {
        let (mut a, mut b) = (vec![0u8; n], vec![0u8; n]);
        cpu_perception(&config).step(&f.header, &f.points, &mut a);
        cpu_perception(&surfaces(config.clone())).step(&f.header, &f.points, &mut b);
        boxes_cells += a.iter().filter(|&&c| c != 0).count();
        for (i, (&x, &y)) in a.iter().zip(&b).enumerate() {
            if y == 0 {
                continue;
            }
            surface_cells += 1;
            assert_ne!(x, 0, "a surfaces cell the boxes map lacks");
            // Both maps took the same cell's tallest return above the floor.
            assert_eq!(x, y, "heights of one cell differ between the maps");
            // A returned surface lies on an obstacle: the cell centre is within its half
            // diagonal plus the depth noise of a far return (up to about 0.15 m) of a footprint.
            let c = centre(&g, i);
            let d = f.scene.obstacles.iter().map(|o| o.distance(c)).fold(f64::INFINITY, f64::min);
            assert!(d <= 0.75 * g.cell_size as f64 + 0.15, "cell at {c:?} is {d} m from every obstacle");
        }
    }
    // The floor inside the boxes (an L-sofa's open corner, the space under a chair) is a good
    // part of what the boxes map marks (about a third on these frames).
    assert!(surface_cells > 0 && 5 * surface_cells < 4 * boxes_cells, "{surface_cells} of {boxes_cells}");
}

#[test]
fn floor_seen_where_an_obstacle_was_clears_it_from_a_surfaces_map_only() {
    let mut config = Config::default();
    config.perception.errors = false;
    let g = config.grid.spec();
    let f = frames(&config, 1..2).into_iter().find(|f| f.hits.iter().any(|&h| h > 50)).unwrap();
    for (cfg, kept) in [(config.clone(), true), (surfaces(config.clone()), false)] {
        let mut p = cpu_perception(&cfg);
        let mut first = vec![0u8; g.len()];
        p.step(&f.header, &f.points, &mut first);
        let occupied: Vec<usize> = (0..g.len()).filter(|&i| first[i] != 0).collect();
        assert!(!occupied.is_empty());
        // The next frame sees bare floor at the centre of every cell the first one marked.
        let mut header = f.header;
        header.trace.seq += 1;
        header.camera = shared_types::CameraPose { position: [0.0, 0.0, 0.4], yaw: 0.0 };
        let floor = bare_floor_at(&g, occupied.iter().copied());
        let mut second = vec![0u8; g.len()];
        let report = p.step(&header, &floor, &mut second);
        assert!(report.boxes.is_empty(), "bare floor has no obstacle");
        let left = occupied.iter().filter(|&&i| second[i] != 0).count();
        if kept {
            assert_eq!(left, occupied.len(), "the boxes map remembers the last frames");
        } else {
            assert_eq!(left, 0, "floor seen free clears the surfaces map");
        }
    }
}

fn evidence_maps(mut config: Config) -> Config {
    config.perception.map = shared_types::config::MapSource::Evidence;
    config
}

#[test]
fn an_evidence_map_remembers_only_surfaces_and_a_boxes_map_also_the_floor_in_old_boxes() {
    // Errors on: jittered boxes are what smear the floor round furniture.
    let config = Config::default();
    let g = config.grid.spec();
    let all = frames(&config, 0..3);
    let (mut smear, mut remembered) = (0usize, 0usize);
    for run in all.chunks(4) {
        for (cfg, evidence) in [(config.clone(), false), (evidence_maps(config.clone()), true)] {
            let mut p = cpu_perception(&cfg);
            let mut map = vec![0u8; g.len()];
            for f in run {
                p.step(&f.header, &f.points, &mut map);
            }
            // This frame alone, as a perception without memory sees it.
            let last = run.last().unwrap();
            let mut now = vec![0u8; g.len()];
            cpu_perception(&cfg).step(&last.header, &last.points, &mut now);
            for i in (0..g.len()).filter(|&i| map[i] != 0 && now[i] == 0) {
                let floor = map[i] <= shared_types::heights::FLOOR_ONLY;
                if !evidence {
                    smear += usize::from(floor);
                    continue;
                }
                remembered += 1;
                assert!(!floor, "an evidence map remembered a floor-only cell");
                let c = centre(&g, i);
                let d = last.scene.obstacles.iter().map(|o| o.distance(c)).fold(f64::INFINITY, f64::min);
                assert!(
                    d <= 0.75 * g.cell_size as f64 + 0.15,
                    "remembered cell at {c:?} is {d} m from every obstacle"
                );
            }
        }
    }
    assert!(
        smear > 0 && remembered > 0,
        "{smear} floor cells in the boxes memory, {remembered} surfaces in the evidence one"
    );
}

#[test]
fn floor_seen_bare_for_three_frames_clears_a_surface_seen_once_from_an_evidence_map() {
    let mut config = evidence_maps(Config::default());
    config.perception.errors = false;
    let g = config.grid.spec();
    let f = frames(&config, 1..2).into_iter().find(|f| f.hits.iter().any(|&h| h > 50)).unwrap();
    let mut p = cpu_perception(&config);
    let mut first = vec![0u8; g.len()];
    p.step(&f.header, &f.points, &mut first);
    let surfaces: Vec<usize> =
        (0..g.len()).filter(|&i| first[i] > shared_types::heights::FLOOR_ONLY).collect();
    assert!(!surfaces.is_empty());
    // Then bare floor at the centre of every marked cell.
    let mut header = f.header;
    header.camera = shared_types::CameraPose { position: [0.0, 0.0, 0.4], yaw: 0.0 };
    let floor = bare_floor_at(&g, (0..g.len()).filter(|&i| first[i] != 0));
    let mut left = Vec::new();
    for _ in 0..3 {
        header.trace.seq += 1;
        let mut map = vec![0u8; g.len()];
        p.step(&header, &floor, &mut map);
        left.push((0..g.len()).filter(|&i| map[i] != 0).count());
    }
    // Frame 1 still shows exactly the surfaces (the floor in the first frame's boxes is gone),
    // frame 2 too (odds 0.85 - 0.8 > 0), frame 3 nothing.
    assert_eq!(left, [surfaces.len(), surfaces.len(), 0]);
}

#[test]
fn each_cell_carries_the_height_of_the_furniture_it_shows() {
    let mut config = surfaces(Config::default());
    config.perception.errors = false;
    let g = config.grid.spec();
    let (mut tall, mut seat) = (0usize, 0usize);
    for f in frames(&config, 0..3) {
        let mut cells = vec![0u8; g.len()];
        cpu_perception(&config).step(&f.header, &f.points, &mut cells);
        for (i, &c) in cells.iter().enumerate().filter(|(_, c)| **c != 0) {
            let h = shared_types::heights::code_height(c).unwrap() as f64;
            let p = centre(&g, i);
            let o = f.scene.obstacles.iter().min_by(|a, b| a.distance(p).total_cmp(&b.distance(p))).unwrap();
            let top = o.boxes.iter().map(|b| b.center[2] + b.half[2]).fold(0.0, f64::max);
            assert!(h <= top + 0.05, "cell at {p:?} reads {h} m, its obstacle's top is {top} m");
            tall += usize::from(h > 0.7);
            seat += usize::from((0.3..0.55).contains(&h));
        }
    }
    // Backs (0.75-1.0 m) and seats (0.38-0.50 m) both show.
    assert!(tall > 20 && seat > 20, "{tall} tall cells, {seat} seat-high cells");
}
