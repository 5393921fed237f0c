// Counts world-frame points per occupancy cell. Semantics match raster::rasterize_cpu exactly:
// a point with a non-finite coordinate is skipped (tested on the bits, since WGSL lets a
// compiler assume floats are finite); cell = floor((p - origin) * inv_cell) in f32, and points
// outside [0, cells) on either axis are skipped.

struct Params {
    origin: vec2<f32>,
    inv_cell: f32,
    cells_x: u32,
    cells_y: u32,
    count: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> points: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read_write> counts: array<atomic<u32>>;

fn is_finite_bits(v: f32) -> bool {
    return (bitcast<u32>(v) & 0x7f800000u) != 0x7f800000u;
}

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= params.count) {
        return;
    }
    let p = points[i];
    if (!is_finite_bits(p.x) || !is_finite_bits(p.y)) {
        return;
    }
    let f = (p - params.origin) * params.inv_cell;
    if (!(f.x >= 0.0 && f.x < f32(params.cells_x) && f.y >= 0.0 && f.y < f32(params.cells_y))) {
        return;
    }
    let cell = u32(floor(f.y)) * params.cells_x + u32(floor(f.x));
    atomicAdd(&counts[cell], 1u);
}
