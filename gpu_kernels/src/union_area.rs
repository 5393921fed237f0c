//! Monte Carlo union area (paper Sec. IV-C: compactness, area ratio, precision; Table IV's
//! solved confidence at equal area). N uniform samples in a box that holds every ellipse and
//! rectangle are counted in the union of the ellipses {d^2 <= tau}, in the union of footprint
//! rectangles, and in both; an area is box area * count / N with standard error
//! box area * sqrt(p (1 - p) / N).
//!
//! The samples are a pure function of (index, seed) (a PCG hash, 24 bits per coordinate), so
//! the shader, the CPU reference and repeated calls with another tau see the same points: the
//! union area is then monotone in tau, which the bisection of the solved confidence needs.

use bytemuck::{Pod, Zeroable};

use shared_types::config::ComputePolicy;

use crate::adapter::{AdapterKind, Compute, ComputeError};
use crate::gpu::{Gpu, read_back};

const WORKGROUP: u32 = 256;
/// Samples per shader invocation (sums in registers, three atomics per invocation).
const PER_THREAD: u32 = 64;
/// Inputs beyond these are rejected (the planner never has more than a few dozen).
pub const MAX_ELLIPSES: usize = 64;
pub const MAX_RECTS: usize = 256;

/// A confidence ellipse {x : (x - mean)^T P (x - mean) <= tau}, P the precision (Sigma^-1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AreaEllipse {
    pub mean: [f32; 2],
    pub precision: [f32; 3],
    /// Half extents of the ellipse at tau = 1 along x and y: sqrt(Sigma_xx), sqrt(Sigma_yy).
    pub half: [f32; 2],
}

impl AreaEllipse {
    /// From a covariance [xx, xy, yy]; None when it is not positive definite.
    pub fn from_cov(mean: [f32; 2], cov: [f32; 3]) -> Option<Self> {
        let [a, b, c] = cov.map(f64::from);
        let det = a * c - b * b;
        if !(a > 0.0 && c > 0.0 && det > 0.0 && det.is_finite()) || !mean.iter().all(|v| v.is_finite()) {
            return None;
        }
        Some(Self {
            mean,
            precision: [(c / det) as f32, (-b / det) as f32, (a / det) as f32],
            half: [a.sqrt() as f32, c.sqrt() as f32],
        })
    }
}

/// An oriented rectangle (an obstacle footprint part).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AreaRect {
    pub centre: [f32; 2],
    pub half: [f32; 2],
    pub yaw: f32,
}

/// What to count.
#[derive(Debug, Clone)]
pub struct AreaQuery<'a> {
    pub ellipses: &'a [AreaEllipse],
    pub tau: f32,
    pub rects: &'a [AreaRect],
    pub samples: u32,
    pub seed: u32,
    /// The sampling box; `AreaQuery::bounds` gives one that holds everything at `tau_max`.
    pub lo: [f32; 2],
    pub hi: [f32; 2],
}

impl AreaQuery<'_> {
    /// The smallest axis-aligned box holding every ellipse at `tau_max` and every rectangle.
    pub fn bounds(ellipses: &[AreaEllipse], tau_max: f32, rects: &[AreaRect]) -> ([f32; 2], [f32; 2]) {
        let (mut lo, mut hi) = ([f32::MAX; 2], [f32::MIN; 2]);
        let mut grow = |c: [f32; 2], h: [f32; 2]| {
            for a in 0..2 {
                lo[a] = lo[a].min(c[a] - h[a]);
                hi[a] = hi[a].max(c[a] + h[a]);
            }
        };
        let r = tau_max.max(0.0).sqrt();
        for e in ellipses {
            grow(e.mean, [e.half[0] * r, e.half[1] * r]);
        }
        for q in rects {
            let (c, s) = (q.yaw.cos().abs(), q.yaw.sin().abs());
            grow(q.centre, [c * q.half[0] + s * q.half[1], s * q.half[0] + c * q.half[1]]);
        }
        if lo[0] > hi[0] {
            return ([0.0; 2], [0.0; 2]);
        }
        (lo, hi)
    }
}

/// Sample counts and the areas they give.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AreaEstimate {
    pub samples: u32,
    pub box_area: f64,
    /// Samples in the union of ellipses, in the footprint, in both.
    pub counts: [u32; 3],
}

impl AreaEstimate {
    fn area(&self, i: usize) -> f64 {
        if self.samples == 0 { 0.0 } else { self.box_area * self.counts[i] as f64 / self.samples as f64 }
    }

    /// Standard error of `area(i)`.
    fn se(&self, i: usize) -> f64 {
        if self.samples == 0 {
            return 0.0;
        }
        let p = self.counts[i] as f64 / self.samples as f64;
        self.box_area * (p * (1.0 - p) / self.samples as f64).sqrt()
    }

    pub fn union(&self) -> f64 {
        self.area(0)
    }
    pub fn union_se(&self) -> f64 {
        self.se(0)
    }
    pub fn footprint(&self) -> f64 {
        self.area(1)
    }
    pub fn footprint_se(&self) -> f64 {
        self.se(1)
    }
    /// |union and footprint| / |union| (0 for an empty union).
    pub fn precision(&self) -> f64 {
        if self.counts[0] == 0 { 0.0 } else { self.counts[2] as f64 / self.counts[0] as f64 }
    }
}

fn pcg(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

fn unit(v: u32) -> f32 {
    (pcg(v) >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// Sample `i` of a query (the same point the shader draws).
pub fn sample(lo: [f32; 2], size: [f32; 2], seed: u32, i: u32) -> [f32; 2] {
    let u = [unit((2 * i).wrapping_add(seed)), unit((2 * i + 1).wrapping_add(seed))];
    [lo[0] + u[0] * size[0], lo[1] + u[1] * size[1]]
}

/// A rectangle with the cosine and sine of its yaw, as the shader gets it.
type Turned = (AreaRect, f32, f32);

fn turned(rects: &[AreaRect]) -> Vec<Turned> {
    rects.iter().map(|r| (*r, r.yaw.cos(), r.yaw.sin())).collect()
}

fn classify(q: &AreaQuery<'_>, rects: &[Turned], p: [f32; 2]) -> [bool; 2] {
    let u = q.ellipses.iter().any(|e| {
        let (dx, dy) = (p[0] - e.mean[0], p[1] - e.mean[1]);
        e.precision[0] * dx * dx + 2.0 * e.precision[1] * dx * dy + e.precision[2] * dy * dy <= q.tau
    });
    let f = rects.iter().any(|&(r, c, s)| {
        let (dx, dy) = (p[0] - r.centre[0], p[1] - r.centre[1]);
        (c * dx + s * dy).abs() <= r.half[0] && (c * dy - s * dx).abs() <= r.half[1]
    });
    [u, f]
}

fn size(q: &AreaQuery<'_>) -> [f32; 2] {
    [(q.hi[0] - q.lo[0]).max(0.0), (q.hi[1] - q.lo[1]).max(0.0)]
}

fn count_range(q: &AreaQuery<'_>, range: std::ops::Range<u32>) -> [u32; 3] {
    let (sz, rects) = (size(q), turned(q.rects));
    let mut n = [0u32; 3];
    for i in range {
        let [u, f] = classify(q, &rects, sample(q.lo, sz, q.seed, i));
        n[0] += u as u32;
        n[1] += f as u32;
        n[2] += (u && f) as u32;
    }
    n
}

fn check(q: &AreaQuery<'_>) -> Result<(), ComputeError> {
    if q.ellipses.len() > MAX_ELLIPSES || q.rects.len() > MAX_RECTS {
        return Err(ComputeError(format!(
            "union area: {} ellipses and {} rectangles, at most {MAX_ELLIPSES} and {MAX_RECTS}",
            q.ellipses.len(),
            q.rects.len()
        )));
    }
    let finite = q.lo.iter().chain(&q.hi).all(|v| v.is_finite()) && q.tau.is_finite() && q.tau >= 0.0;
    if !finite || q.samples > u32::MAX / 2 {
        return Err(ComputeError(format!(
            "union area: bad query (box {:?}..{:?}, tau {}, {} samples)",
            q.lo, q.hi, q.tau, q.samples
        )));
    }
    Ok(())
}

fn estimate(q: &AreaQuery<'_>, counts: [u32; 3]) -> AreaEstimate {
    let sz = size(q);
    AreaEstimate { samples: q.samples, box_area: sz[0] as f64 * sz[1] as f64, counts }
}

/// CPU reference on `threads` threads (1: the plain reference).
pub fn union_area_cpu(q: &AreaQuery<'_>, threads: usize) -> Result<AreaEstimate, ComputeError> {
    check(q)?;
    let threads = threads.clamp(1, 64) as u32;
    let per = q.samples.div_ceil(threads);
    let counts = std::thread::scope(|s| {
        let parts: Vec<_> = (0..threads)
            .map(|t| {
                let range = (t * per).min(q.samples)..((t + 1) * per).min(q.samples);
                s.spawn(move || count_range(q, range))
            })
            .collect();
        sum_counts(parts.into_iter().map(|h| h.join()))
    })?;
    Ok(estimate(q, counts))
}

/// The workers' counts added up; a worker that panicked is an error, never a part left out
/// (which would undercount the area without a word).
fn sum_counts(parts: impl Iterator<Item = std::thread::Result<[u32; 3]>>) -> Result<[u32; 3], ComputeError> {
    let mut sum = [0u32; 3];
    for (i, part) in parts.enumerate() {
        let n =
            part.map_err(|_| ComputeError(format!("union area: CPU worker {i} panicked; no estimate")))?;
        sum = [sum[0] + n[0], sum[1] + n[1], sum[2] + n[2]];
    }
    Ok(sum)
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Params {
    lo: [f32; 2],
    size: [f32; 2],
    tau: f32,
    ellipses: u32,
    rects: u32,
    samples: u32,
    seed: u32,
    per_thread: u32,
    _pad: [u32; 2],
}

pub(crate) struct AreaPipeline {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    params: wgpu::Buffer,
    ellipses: wgpu::Buffer,
    rects: wgpu::Buffer,
    counts: wgpu::Buffer,
    staging: wgpu::Buffer,
}

impl AreaPipeline {
    fn new(device: &wgpu::Device) -> Self {
        use wgpu::BufferBindingType as B;
        let read = B::Storage { read_only: true };
        let (pipeline, layout) = crate::gpu::compute_pipeline(
            device,
            "union area",
            include_str!("shaders/union_area.wgsl"),
            &[B::Uniform, read, read, B::Storage { read_only: false }],
        );
        let buffer = |label, size, usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as U;
        Self {
            pipeline,
            layout,
            params: buffer("union area params", size_of::<Params>() as u64, U::UNIFORM | U::COPY_DST),
            ellipses: buffer("union area ellipses", (MAX_ELLIPSES * 32) as u64, U::STORAGE | U::COPY_DST),
            rects: buffer("union area rects", (MAX_RECTS * 32) as u64, U::STORAGE | U::COPY_DST),
            counts: buffer("union area counts", 16, U::STORAGE | U::COPY_SRC | U::COPY_DST),
            staging: buffer("union area readback", 16, U::MAP_READ | U::COPY_DST),
        }
    }
}

fn union_area_gpu(gpu: &mut Gpu, q: &AreaQuery<'_>) -> Result<AreaEstimate, ComputeError> {
    let Gpu { device, queue, area, .. } = gpu;
    let area = area.get_or_insert_with(|| AreaPipeline::new(device));
    let threads = q.samples.div_ceil(PER_THREAD);
    let groups = threads.div_ceil(WORKGROUP);
    let max_groups = device.limits().max_compute_workgroups_per_dimension;
    // More samples than one dispatch row holds: more per thread.
    let per_thread =
        if groups > max_groups { q.samples.div_ceil(max_groups * WORKGROUP) } else { PER_THREAD };
    let groups = q.samples.div_ceil(per_thread).div_ceil(WORKGROUP).max(1);
    let sz = size(q);
    let params = Params {
        lo: q.lo,
        size: sz,
        tau: q.tau,
        ellipses: q.ellipses.len() as u32,
        rects: q.rects.len() as u32,
        samples: q.samples,
        seed: q.seed,
        per_thread,
        _pad: [0; 2],
    };
    let ell: Vec<[f32; 8]> = q
        .ellipses
        .iter()
        .map(|e| [e.mean[0], e.mean[1], e.precision[0], e.precision[1], e.precision[2], 0.0, 0.0, 0.0])
        .collect();
    let rects: Vec<[f32; 8]> = turned(q.rects)
        .into_iter()
        .map(|(r, c, s)| [r.centre[0], r.centre[1], r.half[0], r.half[1], c, s, 0.0, 0.0])
        .collect();
    queue.write_buffer(&area.params, 0, bytemuck::bytes_of(&params));
    if !ell.is_empty() {
        queue.write_buffer(&area.ellipses, 0, bytemuck::cast_slice(&ell));
    }
    if !rects.is_empty() {
        queue.write_buffer(&area.rects, 0, bytemuck::cast_slice(&rects));
    }
    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("union area"),
        layout: &area.layout,
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: area.params.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: area.ellipses.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 2, resource: area.rects.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 3, resource: area.counts.as_entire_binding() },
        ],
    });
    let mut encoder =
        device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("union area") });
    encoder.clear_buffer(&area.counts, 0, None);
    {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("union area"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&area.pipeline);
        pass.set_bind_group(0, &bind_group, &[]);
        pass.dispatch_workgroups(groups, 1, 1);
    }
    let bytes = read_back(device, queue, encoder, &area.counts, &area.staging, 12);
    if let Some(e) = gpu.take_error() {
        return Err(ComputeError(format!("union area on the GPU failed: {e}")));
    }
    let bytes = bytes.map_err(ComputeError)?;
    let word =
        |i: usize| u32::from_ne_bytes([bytes[4 * i], bytes[4 * i + 1], bytes[4 * i + 2], bytes[4 * i + 3]]);
    Ok(estimate(q, [word(0), word(1), word(2)]))
}

/// Under the `auto` policy on a software adapter, queries of fewer samples than this are
/// counted by the CPU reference on one thread: llvmpipe runs the shader on the same cores with
/// a dispatch and read-back on top: with the kernel for every query (2^18 samples per step),
/// a validity evaluation takes 2.3 times the CPU time, for the same counts (docs/BENCHMARKS.md,
/// session 23). A hardware GPU, the explicit `gpu` and `software` policies
/// and larger queries always run the kernel.
pub const AUTO_CPU_SAMPLES: u32 = 1 << 20;

impl Compute {
    /// Monte Carlo areas of a query on the adapter this context uses (the CPU reference on
    /// one thread when it has none, and for small queries under `auto` on a software adapter:
    /// AUTO_CPU_SAMPLES).
    pub fn union_area(&mut self, q: &AreaQuery<'_>) -> Result<AreaEstimate, ComputeError> {
        check(q)?;
        let report = self.report();
        let small = report.policy == ComputePolicy::Auto
            && report.kind == AdapterKind::Software
            && q.samples < AUTO_CPU_SAMPLES;
        match self.gpu.as_mut() {
            Some(gpu) if !small => union_area_gpu(gpu, q),
            _ => union_area_cpu(q, 1),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_worker_that_panicked_is_an_error_not_an_undercount() {
        let ok = || Ok::<_, Box<dyn std::any::Any + Send>>([3u32, 2, 1]);
        assert_eq!(sum_counts([ok(), ok()].into_iter()).unwrap(), [6, 4, 2]);
        let died = std::thread::spawn(|| -> [u32; 3] { panic!("worker") }).join();
        let e = sum_counts([ok(), died, ok()].into_iter()).unwrap_err();
        assert!(e.0.contains("worker 1 panicked"), "{e}");
    }

    fn circle(r: f32) -> AreaEllipse {
        // tau = 1 with Sigma = r^2 I: the disk of radius r.
        AreaEllipse::from_cov([0.0, 0.0], [r * r, 0.0, r * r]).unwrap()
    }

    #[test]
    fn a_circle_inside_a_square_has_area_pi_r2_and_precision_of_the_overlap() {
        let e = [circle(0.45)];
        let sq = [AreaRect { centre: [0.0, 0.0], half: [0.5, 0.5], yaw: 0.3 }];
        let (lo, hi) = AreaQuery::bounds(&e, 1.0, &sq);
        let q = AreaQuery { ellipses: &e, tau: 1.0, rects: &sq, samples: 1 << 20, seed: 7, lo, hi };
        let a = union_area_cpu(&q, 2).unwrap();
        let pi_r2 = std::f64::consts::PI * 0.45 * 0.45;
        assert!((a.union() - pi_r2).abs() < 4.0 * a.union_se(), "{} vs {pi_r2}", a.union());
        assert!((a.footprint() - 1.0).abs() < 4.0 * a.footprint_se());
        // The disk of radius 0.45 lies inside the unit square whatever its yaw: precision 1.
        assert_eq!(a.precision(), 1.0);
        assert!(a.union_se() / a.union() < 0.01);
    }

    #[test]
    fn more_threads_count_the_same_samples() {
        let e = [circle(1.0), AreaEllipse::from_cov([1.0, 0.5], [0.3, 0.1, 0.2]).unwrap()];
        let (lo, hi) = AreaQuery::bounds(&e, 5.99, &[]);
        let q = AreaQuery { ellipses: &e, tau: 5.99, rects: &[], samples: 100_003, seed: 1, lo, hi };
        assert_eq!(union_area_cpu(&q, 1).unwrap(), union_area_cpu(&q, 3).unwrap());
    }

    #[test]
    fn the_union_grows_with_tau_on_the_same_samples() {
        let e = [circle(0.3), AreaEllipse::from_cov([0.8, 0.0], [0.05, 0.0, 0.2]).unwrap()];
        let (lo, hi) = AreaQuery::bounds(&e, 9.0, &[]);
        let mut last = 0;
        for tau in [0.5f32, 1.0, 2.0, 4.0, 9.0] {
            let q = AreaQuery { ellipses: &e, tau, rects: &[], samples: 50_000, seed: 3, lo, hi };
            let n = union_area_cpu(&q, 1).unwrap().counts[0];
            assert!(n >= last);
            last = n;
        }
    }

    #[test]
    fn bad_covariances_and_queries_are_rejected() {
        assert!(AreaEllipse::from_cov([0.0, 0.0], [1.0, 2.0, 1.0]).is_none());
        assert!(AreaEllipse::from_cov([f32::NAN, 0.0], [1.0, 0.0, 1.0]).is_none());
        let q = AreaQuery {
            ellipses: &[],
            tau: f32::NAN,
            rects: &[],
            samples: 10,
            seed: 0,
            lo: [0.0; 2],
            hi: [1.0; 2],
        };
        assert!(union_area_cpu(&q, 1).is_err());
    }
}
