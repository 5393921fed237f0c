//! The depth camera: one ray per pixel against the boxes and the floor, with range limits,
//! range-dependent noise and pixel dropout (DESIGN.md conventions, values from the config).

use nalgebra::Vector3;
use rand::Rng;
use shared_types::config::CameraConfig;
use shared_types::{CameraPose, Intrinsics, Point};

use crate::geometry::slab_hit;
use crate::scene::Scene;

/// What the camera saw in one frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Frame {
    pub pose: CameraPose,
    /// Returns in the camera frame, row-major over the pixels that returned anything.
    pub points: Vec<Point>,
    /// Returns per obstacle (index into `Scene::obstacles`); floor returns are not counted.
    pub hits: Vec<u32>,
}

/// A box ready for ray casting: sine and cosine of its yaw computed once per scene.
#[derive(Clone, Copy)]
struct PreparedBox {
    center: Vector3<f64>,
    half: [f64; 3],
    cos: f64,
    sin: f64,
    obstacle: usize,
}

impl PreparedBox {
    #[inline]
    fn hit(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        let d = origin - self.center;
        let (c, s) = (self.cos, self.sin);
        let o = [c * d.x + s * d.y, -s * d.x + c * d.y, d.z];
        let v = [c * dir.x + s * dir.y, -s * dir.x + c * dir.y, dir.z];
        slab_hit(o, v, self.half)
    }
}

pub struct DepthCamera {
    config: CameraConfig,
    intrinsics: Intrinsics,
    /// Unit ray of each pixel in the camera frame.
    rays: Vec<Vector3<f64>>,
    boxes: Vec<PreparedBox>,
    obstacles: usize,
}

impl DepthCamera {
    pub fn new(config: &CameraConfig, scene: &Scene) -> Self {
        let (w, h) = (config.width, config.height);
        let fx = w as f64 / 2.0 / (config.hfov_deg.to_radians() / 2.0).tan();
        let fy = h as f64 / 2.0 / (config.vfov_deg.to_radians() / 2.0).tan();
        let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
        let rays = (0..h)
            .flat_map(|v| (0..w).map(move |u| (u, v)))
            .map(|(u, v)| {
                Vector3::new((u as f64 + 0.5 - cx) / fx, (v as f64 + 0.5 - cy) / fy, 1.0).normalize()
            })
            .collect();
        let boxes = scene
            .obstacles
            .iter()
            .enumerate()
            .flat_map(|(i, o)| {
                o.boxes.iter().map(move |b| PreparedBox {
                    center: Vector3::from(b.center),
                    half: b.half,
                    cos: b.yaw.cos(),
                    sin: b.yaw.sin(),
                    obstacle: i,
                })
            })
            .collect();
        let intrinsics = Intrinsics {
            width: w,
            height: h,
            fx: fx as f32,
            fy: fy as f32,
            cx: cx as f32,
            cy: cy as f32,
            range_min: config.range_min as f32,
            range_max: config.range_max as f32,
        };
        Self { config: config.clone(), intrinsics, rays, boxes, obstacles: scene.obstacles.len() }
    }

    pub fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }

    pub fn pose(&self, robot: [f64; 2], heading: f64) -> CameraPose {
        CameraPose {
            position: [robot[0] as f32, robot[1] as f32, self.config.mount_height as f32],
            yaw: heading as f32,
        }
    }

    /// The true distance along a camera-frame unit ray and what it hit (None: the floor).
    pub fn trace(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> Option<(f64, Option<usize>)> {
        let mut best = (dir.z < 0.0).then(|| (-origin.z / dir.z, None));
        for b in &self.boxes {
            if let Some(t) = b.hit(origin, dir) {
                if best.is_none_or(|(bt, _)| t < bt) {
                    best = Some((t, Some(b.obstacle)));
                }
            }
        }
        best
    }

    /// One frame from the robot at `robot` facing `heading`, into `frame` (reusing its memory).
    pub fn capture(&self, robot: [f64; 2], heading: f64, rng: &mut impl Rng, frame: &mut Frame) {
        let mut points = std::mem::take(&mut frame.points);
        points.clear();
        self.capture_with(robot, heading, rng, frame, |p| points.push(p));
        frame.points = points;
    }

    /// `capture` handing each return to `emit` instead of `frame.points` (left empty): the sim
    /// stage writes them straight into the loaned shared-memory slice. Same returns, same order.
    pub fn capture_with(
        &self,
        robot: [f64; 2],
        heading: f64,
        rng: &mut impl Rng,
        frame: &mut Frame,
        mut emit: impl FnMut(Point),
    ) {
        let c = &self.config;
        let (s, co) = heading.sin_cos();
        let (right, down, forward) =
            (Vector3::new(s, -co, 0.0), Vector3::new(0.0, 0.0, -1.0), Vector3::new(co, s, 0.0));
        let origin = Vector3::new(robot[0], robot[1], c.mount_height);
        frame.pose = self.pose(robot, heading);
        frame.points.clear();
        frame.hits.clear();
        frame.hits.resize(self.obstacles, 0);
        for (pixel, ray) in self.rays.iter().enumerate() {
            // Draw both numbers for every pixel so the noise of one pixel never depends on
            // what another one hit.
            let (u1, u2): (f64, f64) = (rng.random(), rng.random());
            let drop = rng.random::<f64>() < c.dropout;
            let world = right * ray.x + down * ray.y + forward * ray.z;
            let Some((t, what)) = self.trace(&origin, &world) else { continue };
            let sigma = c.noise_base + c.noise_per_m2 * t * t;
            let gauss = (-2.0 * (1.0 - u1).ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
            let range = t + sigma * gauss;
            if drop || range < c.range_min || range > c.range_max {
                continue;
            }
            emit(Point {
                x: (ray.x * range) as f32,
                y: (ray.y * range) as f32,
                z: (ray.z * range) as f32,
                pixel: pixel as u32,
            });
            if let Some(i) = what {
                frame.hits[i] += 1;
            }
        }
    }
}
