//! Rasterization of world-frame points into the occupancy grid: per-cell point counts.
//!
//! Semantics (shared by the shader and the CPU reference, bit for bit):
//! - a point with a NaN or infinite coordinate is skipped;
//! - `f = (p - origin) * inv_cell` in f32, with `inv_cell = 1 / cell_size` rounded to f32 once;
//! - the point lands in cell (floor(f.x), floor(f.y)) when 0 <= f < cells on both axes, so a
//!   point on an inner border belongs to the cell above it and the far border is outside.

use bytemuck::{Pod, Zeroable};
use shared_types::GridSpec;

use shared_types::config::ComputePolicy;

use crate::adapter::{AdapterKind, Compute, ComputeError};
use crate::gpu::{Gpu, read_back};

const WORKGROUP: u32 = 256;
const MAX_GROUPS_X: u32 = 65_535;

/// The reciprocal cell size `cell_of` takes (the kernel's arithmetic, so CPU and GPU agree).
pub fn inv_cell(grid: &GridSpec) -> f32 {
    1.0 / grid.cell_size
}

/// The cell index of a point, or None when it is skipped.
#[inline]
pub fn cell_of(grid: &GridSpec, inv_cell: f32, p: [f32; 2]) -> Option<usize> {
    if !(p[0].is_finite() && p[1].is_finite()) {
        return None;
    }
    let fx = (p[0] - grid.origin[0]) * inv_cell;
    let fy = (p[1] - grid.origin[1]) * inv_cell;
    if !(fx >= 0.0 && fx < grid.cells_x as f32 && fy >= 0.0 && fy < grid.cells_y as f32) {
        return None;
    }
    Some(fy.floor() as usize * grid.cells_x as usize + fx.floor() as usize)
}

/// CPU reference: `counts[j * cells_x + i]` = points in cell (i, j). `counts` is overwritten.
pub fn rasterize_cpu(grid: &GridSpec, points: &[[f32; 2]], counts: &mut [u32]) {
    assert_eq!(counts.len(), grid.len(), "counts must have one entry per grid cell");
    counts.fill(0);
    let inv = inv_cell(grid);
    for &p in points {
        if let Some(c) = cell_of(grid, inv, p) {
            counts[c] += 1;
        }
    }
}

/// Occupancy (0 or 1 per cell) from counts: occupied when at least `min_points` fell in it.
pub fn occupancy_from_counts(counts: &[u32], min_points: u32, cells: &mut [u8]) {
    for (c, &n) in cells.iter_mut().zip(counts) {
        *c = u8::from(n >= min_points.max(1));
    }
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Params {
    origin: [f32; 2],
    inv_cell: f32,
    cells_x: u32,
    cells_y: u32,
    count: u32,
    _pad: [u32; 2],
}

/// The compiled shader and buffers, grown on demand and reused between frames.
pub(crate) struct RasterPipeline {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    params: wgpu::Buffer,
    points: Option<wgpu::Buffer>,
    counts: Option<(wgpu::Buffer, wgpu::Buffer)>,
}

impl RasterPipeline {
    fn new(device: &wgpu::Device) -> Self {
        use wgpu::BufferBindingType as B;
        let (pipeline, layout) = crate::gpu::compute_pipeline(
            device,
            "rasterize",
            include_str!("shaders/rasterize.wgsl"),
            &[B::Uniform, B::Storage { read_only: true }, B::Storage { read_only: false }],
        );
        let params = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("rasterize params"),
            size: size_of::<Params>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Self { pipeline, layout, params, points: None, counts: None }
    }

    fn ensure_buffers(&mut self, device: &wgpu::Device, points: usize, cells: usize) {
        let point_bytes = (points.max(1).next_power_of_two() * 8) as u64;
        if self.points.as_ref().is_none_or(|b| b.size() < point_bytes) {
            self.points = Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("rasterize points"),
                size: point_bytes,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        let count_bytes = (cells * 4) as u64;
        if self.counts.as_ref().is_none_or(|(b, _)| b.size() != count_bytes) {
            let counts = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("rasterize counts"),
                size: count_bytes,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_SRC
                    | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let staging = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("rasterize readback"),
                size: count_bytes,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.counts = Some((counts, staging));
        }
    }
}

/// Points per dispatch: within one dispatch row and the device's storage binding limit.
fn chunk_points(device: &wgpu::Device) -> usize {
    let limits = device.limits();
    let by_binding = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size) as usize / 8;
    let by_dispatch = (limits.max_compute_workgroups_per_dimension.min(MAX_GROUPS_X) * WORKGROUP) as usize;
    (by_binding.min(by_dispatch) / WORKGROUP as usize * WORKGROUP as usize).max(WORKGROUP as usize)
}

fn rasterize_gpu(
    gpu: &mut Gpu,
    grid: &GridSpec,
    points: &[[f32; 2]],
    counts: &mut [u32],
) -> Result<(), ComputeError> {
    let Gpu { device, queue, raster, .. } = gpu;
    let raster = raster.get_or_insert_with(|| RasterPipeline::new(device));
    let chunk = chunk_points(device);
    raster.ensure_buffers(device, points.len().min(chunk), grid.len());
    let (points_buf, (counts_buf, staging)) =
        (raster.points.as_ref().unwrap(), raster.counts.as_ref().unwrap());
    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("rasterize"),
        layout: &raster.layout,
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: raster.params.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: points_buf.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 2, resource: counts_buf.as_entire_binding() },
        ],
    });

    let mut encoder =
        device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("rasterize") });
    encoder.clear_buffer(counts_buf, 0, None);
    // Queue writes land before the next submit, so each chunk gets a submit of its own.
    for part in points.chunks(chunk) {
        let params = Params {
            origin: grid.origin,
            inv_cell: inv_cell(grid),
            cells_x: grid.cells_x,
            cells_y: grid.cells_y,
            count: part.len() as u32,
            _pad: [0; 2],
        };
        queue.write_buffer(&raster.params, 0, bytemuck::bytes_of(&params));
        queue.write_buffer(points_buf, 0, bytemuck::cast_slice(part));
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("rasterize"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&raster.pipeline);
            pass.set_bind_group(0, &bind_group, &[]);
            pass.dispatch_workgroups((part.len() as u32).div_ceil(WORKGROUP), 1, 1);
        }
        queue.submit([encoder.finish()]);
        encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("rasterize") });
    }
    let bytes = read_back(device, queue, encoder, counts_buf, staging, (grid.len() * 4) as u64);
    if let Some(e) = gpu.take_error() {
        return Err(ComputeError(format!("rasterize on the GPU failed: {e}")));
    }
    counts.copy_from_slice(bytemuck::cast_slice(&bytes.map_err(ComputeError)?));
    Ok(())
}

/// Under the `auto` policy on a software adapter, fewer points than this are counted on the
/// CPU: at 19,200 points (a typical y-hat) the CPU reference takes 0.20 ms and llvmpipe's
/// dispatch and read-back 0.50 ms (`gmipc bench kernels`, docs/BENCHMARKS.md). A hardware GPU,
/// and the explicit `gpu` and `software` policies, always run the kernel.
pub const AUTO_CPU_POINTS: usize = 32_768;

impl Compute {
    /// Per-cell point counts of `points` on `grid`: on the adapter this context uses, except
    /// small inputs under `auto` on a software adapter (AUTO_CPU_POINTS).
    pub fn rasterize(
        &mut self,
        grid: &GridSpec,
        points: &[[f32; 2]],
        counts: &mut [u32],
    ) -> Result<(), ComputeError> {
        let report = self.report();
        let small = report.policy == ComputePolicy::Auto
            && report.kind == AdapterKind::Software
            && points.len() < AUTO_CPU_POINTS;
        if small && counts.len() == grid.len() {
            rasterize_cpu(grid, points, counts);
            return Ok(());
        }
        self.rasterize_kernel(grid, points, counts)
    }

    /// Per-cell point counts of `points` on `grid`, on the adapter this context uses whatever
    /// the input size (the CPU reference only without an adapter).
    pub fn rasterize_kernel(
        &mut self,
        grid: &GridSpec,
        points: &[[f32; 2]],
        counts: &mut [u32],
    ) -> Result<(), ComputeError> {
        if counts.len() != grid.len() {
            return Err(ComputeError(format!(
                "rasterize: {} counts given for a {} x {} grid",
                counts.len(),
                grid.cells_x,
                grid.cells_y
            )));
        }
        if points.len() > u32::MAX as usize / 2 {
            return Err(ComputeError(format!(
                "rasterize: {} points is more than one call takes",
                points.len()
            )));
        }
        match self.gpu.as_mut() {
            Some(gpu) => rasterize_gpu(gpu, grid, points, counts),
            None => {
                rasterize_cpu(grid, points, counts);
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> GridSpec {
        GridSpec::square(128, 5.0)
    }

    fn counts_of(points: &[[f32; 2]]) -> Vec<u32> {
        let mut c = vec![0; grid().len()];
        rasterize_cpu(&grid(), points, &mut c);
        c
    }

    #[test]
    fn inner_border_belongs_to_the_upper_cell_and_far_border_is_outside() {
        let g = grid();
        let inv = 1.0 / g.cell_size;
        // cell_size = 10/128 is exact in f32, so these borders are exact.
        assert_eq!(cell_of(&g, inv, [-5.0, -5.0]), Some(0));
        assert_eq!(cell_of(&g, inv, [-5.0 + g.cell_size, -5.0]), Some(1));
        assert_eq!(cell_of(&g, inv, [-5.0, -5.0 + 2.0 * g.cell_size]), Some(2 * 128));
        assert_eq!(cell_of(&g, inv, [5.0, 0.0]), None);
        assert_eq!(cell_of(&g, inv, [0.0, 5.0]), None);
        assert_eq!(cell_of(&g, inv, [4.9999, 4.9999]), Some(128 * 128 - 1));
        assert_eq!(cell_of(&g, inv, [-5.000001, 0.0]), None);
    }

    #[test]
    fn non_finite_points_are_skipped() {
        let c = counts_of(&[[f32::NAN, 0.0], [0.0, f32::INFINITY], [f32::NEG_INFINITY, 1.0], [0.0, 0.0]]);
        assert_eq!(c.iter().sum::<u32>(), 1);
        assert_eq!(c[64 * 128 + 64], 1);
    }

    #[test]
    fn counts_accumulate_and_are_overwritten() {
        let mut c = vec![7; grid().len()];
        rasterize_cpu(&grid(), &[[0.01, 0.01]; 3], &mut c);
        assert_eq!(c.iter().sum::<u32>(), 3);
        let mut occ = vec![9u8; c.len()];
        occupancy_from_counts(&c, 1, &mut occ);
        assert_eq!(occ.iter().map(|&v| v as u32).sum::<u32>(), 1);
    }
}
