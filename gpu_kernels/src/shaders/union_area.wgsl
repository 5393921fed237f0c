// Monte Carlo areas: uniform samples in a box, counted in the union of ellipses, in the union of
// footprint rectangles and in both. Semantics match union_area::sample / count_cpu exactly: the
// sample of index i is lo + u * (hi - lo) with u from the PCG hash of (2i + seed, 2i + 1 + seed)
// (24 bits each, exact in f32), so the shader and the CPU reference see the same points.

struct Params {
    lo: vec2<f32>,
    size: vec2<f32>,
    tau: f32,
    ellipses: u32,
    rects: u32,
    samples: u32,
    seed: u32,
    per_thread: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
// Two vec4 per ellipse: (mean x, mean y, P xx, P xy), (P yy, 0, 0, 0); P is the precision.
@group(0) @binding(1) var<storage, read> ellipses: array<vec4<f32>>;
// Two vec4 per rectangle: (centre x, centre y, half x, half y), (cos yaw, sin yaw, 0, 0).
@group(0) @binding(2) var<storage, read> rects: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> counts: array<atomic<u32>, 3>;

fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn unit(v: u32) -> f32 {
    return f32(pcg(v) >> 8u) * (1.0 / 16777216.0);
}

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    var in_union = 0u;
    var in_foot = 0u;
    var in_both = 0u;
    let first = gid.x * params.per_thread;
    for (var s = 0u; s < params.per_thread; s++) {
        let i = first + s;
        if (i >= params.samples) {
            break;
        }
        let p = params.lo + vec2<f32>(unit(2u * i + params.seed), unit(2u * i + 1u + params.seed)) * params.size;
        var u = false;
        for (var k = 0u; k < params.ellipses; k++) {
            let a = ellipses[2u * k];
            let b = ellipses[2u * k + 1u];
            let d = p - a.xy;
            let m = a.z * d.x * d.x + 2.0 * a.w * d.x * d.y + b.x * d.y * d.y;
            if (m <= params.tau) {
                u = true;
                break;
            }
        }
        var f = false;
        for (var k = 0u; k < params.rects; k++) {
            let a = rects[2u * k];
            let b = rects[2u * k + 1u];
            let d = p - a.xy;
            let lx = b.x * d.x + b.y * d.y;
            let ly = b.x * d.y - b.y * d.x;
            if (abs(lx) <= a.z && abs(ly) <= a.w) {
                f = true;
                break;
            }
        }
        in_union += u32(u);
        in_foot += u32(f);
        in_both += u32(u && f);
    }
    if (in_union > 0u) {
        atomicAdd(&counts[0], in_union);
    }
    if (in_foot > 0u) {
        atomicAdd(&counts[1], in_foot);
    }
    if (in_both > 0u) {
        atomicAdd(&counts[2], in_both);
    }
}
