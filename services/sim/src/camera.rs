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
    /// fx and cx as the rays were made (the intrinsics carry them as f32).
    fx: f64,
    cx: f64,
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
        Self { config: config.clone(), intrinsics, rays, boxes, obstacles: scene.obstacles.len(), fx, cx }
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
        self.trace_among(origin, dir, self.boxes.iter())
    }

    /// `trace` against `boxes` only (a frame's candidates for one column, in scene order, so
    /// that ties go the same way).
    #[inline]
    fn trace_among<'a>(
        &self,
        origin: &Vector3<f64>,
        dir: &Vector3<f64>,
        boxes: impl Iterator<Item = &'a PreparedBox>,
    ) -> Option<(f64, Option<usize>)> {
        let mut best = (dir.z < 0.0).then(|| (-origin.z / dir.z, None));
        for b in boxes {
            if let Some(t) = b.hit(origin, dir) {
                if best.is_none_or(|(bt, _)| t < bt) {
                    best = Some((t, Some(b.obstacle)));
                }
            }
        }
        best
    }

    /// The image columns whose rays can meet box `b` from `origin` (camera axes `right`,
    /// `forward`), padded by one column; None when none can. A column's rays all lie in one
    /// vertical plane, so a ray meets the box only if its floor-plane projection meets the box's
    /// footprint: the columns whose lateral / forward ratio lies in the footprint's range.
    fn columns(
        &self,
        b: &PreparedBox,
        origin: [f64; 2],
        right: [f64; 2],
        forward: [f64; 2],
    ) -> Option<(u32, u32)> {
        let w = self.config.width;
        let (c, s) = (b.cos, b.sin);
        let corners = [[1.0, 1.0], [1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0]].map(|[i, j]| {
            let (lx, ly) = (i * b.half[0], j * b.half[1]);
            let p = [b.center.x + c * lx - s * ly - origin[0], b.center.y + s * lx + c * ly - origin[1]];
            (p[0] * right[0] + p[1] * right[1], p[0] * forward[0] + p[1] * forward[1])
        });
        // Clip the footprint (convex, in camera floor coordinates) to the half-plane in front.
        const FRONT: f64 = 1e-9;
        let (mut lo, mut hi, mut any) = (f64::INFINITY, f64::NEG_INFINITY, false);
        let mut take = |l: f64, f: f64| {
            let r = l / f;
            (lo, hi, any) = (lo.min(r), hi.max(r), true);
        };
        for k in 0..4 {
            let ((l0, f0), (l1, f1)) = (corners[k], corners[(k + 1) % 4]);
            if f0 >= FRONT {
                take(l0, f0);
            }
            if (f0 >= FRONT) != (f1 >= FRONT) {
                let t = (FRONT - f0) / (f1 - f0);
                take(l0 + t * (l1 - l0), FRONT);
            }
        }
        if !any {
            return None;
        }
        // The origin over the footprint (under a table top): every column.
        let d = [origin[0] - b.center.x, origin[1] - b.center.y];
        let local = [c * d[0] + s * d[1], -s * d[0] + c * d[1]];
        if local[0].abs() <= b.half[0] + 1e-9 && local[1].abs() <= b.half[1] + 1e-9 {
            return Some((0, w - 1));
        }
        // Column u's ratio is (u + 0.5 - cx) / fx.
        let (fx, cx) = (self.fx, self.cx);
        let u0 = (lo * fx + cx - 0.5).ceil() - 1.0;
        let u1 = (hi * fx + cx - 0.5).floor() + 1.0;
        if u1 < 0.0 || u0 > f64::from(w - 1) || u0.is_nan() || u1.is_nan() {
            return None;
        }
        Some((u0.max(0.0) as u32, u1.min(f64::from(w - 1)) as u32))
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
        // Per column, the boxes its rays can meet: most boxes are outside most columns.
        let (o2, r2, f2) = ([robot[0], robot[1]], [right.x, right.y], [forward.x, forward.y]);
        let spans: Vec<(u32, u32)> =
            self.boxes.iter().map(|b| self.columns(b, o2, r2, f2).unwrap_or((1, 0))).collect();
        let width = c.width as usize;
        for (pixel, ray) in self.rays.iter().enumerate() {
            // Draw both numbers for every pixel so the noise of one pixel never depends on
            // what another one hit.
            let (u1, u2): (f64, f64) = (rng.random(), rng.random());
            let drop = rng.random::<f64>() < c.dropout;
            let world = right * ray.x + down * ray.y + forward * ray.z;
            let u = (pixel % width) as u32;
            let candidates =
                self.boxes.iter().zip(&spans).filter(|&(_, &(a, b))| a <= u && u <= b).map(|(b, _)| b);
            let Some((t, what)) = self.trace_among(&origin, &world, candidates) else { continue };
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scenario;
    use rand::SeedableRng;

    /// The column culling never drops a box a ray meets: every pixel's trace among its
    /// column's candidates equals the trace against every box, over many scenes and poses,
    /// beside and under furniture included.
    #[test]
    fn culled_traces_equal_full_traces() {
        let config = CameraConfig::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (mut rays, mut culled) = (0usize, 0usize);
        for (k, scenario) in Scenario::ALL.into_iter().cycle().take(24).enumerate() {
            let scene = Scene::generate(scenario, 500 + k as u64);
            let cam = DepthCamera::new(&config, &scene);
            for _ in 0..12 {
                // Half the poses next to (or inside) an obstacle's footprint.
                let robot = if rng.random::<bool>() && !cam.boxes.is_empty() {
                    let b = cam.boxes[rng.random_range(0..cam.boxes.len())];
                    let (ex, ey) = (b.half[0] + 0.3, b.half[1] + 0.3);
                    [b.center.x + rng.random_range(-ex..ex), b.center.y + rng.random_range(-ey..ey)]
                } else {
                    [rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0)]
                };
                let heading = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
                let (s, co) = heading.sin_cos();
                let (right, down, forward) =
                    (Vector3::new(s, -co, 0.0), Vector3::new(0.0, 0.0, -1.0), Vector3::new(co, s, 0.0));
                let origin = Vector3::new(robot[0], robot[1], config.mount_height);
                let spans: Vec<_> = cam
                    .boxes
                    .iter()
                    .map(|b| cam.columns(b, robot, [right.x, right.y], [forward.x, forward.y]))
                    .collect();
                for (pixel, ray) in cam.rays.iter().enumerate() {
                    let world = right * ray.x + down * ray.y + forward * ray.z;
                    let u = (pixel % config.width as usize) as u32;
                    let candidates = cam
                        .boxes
                        .iter()
                        .zip(&spans)
                        .filter(|(_, s)| s.is_some_and(|(a, b)| a <= u && u <= b))
                        .map(|(b, _)| b);
                    let n = candidates.clone().count();
                    assert_eq!(
                        cam.trace_among(&origin, &world, candidates),
                        cam.trace(&origin, &world),
                        "scene {k}, robot {robot:?}, heading {heading}, pixel {pixel}"
                    );
                    rays += cam.boxes.len();
                    culled += cam.boxes.len() - n;
                }
            }
        }
        // And it does cull: most box tests are skipped.
        assert!(culled * 2 > rays, "{culled} of {rays}");
    }
}
