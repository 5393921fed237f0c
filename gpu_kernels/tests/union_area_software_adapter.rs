//! The Monte Carlo union-area shader on the software Vulkan adapter against its CPU reference:
//! both draw the same samples, so counts may differ only where rounding (a fused multiply-add
//! in the shader) moves a sample across a boundary; the test allows a few per million, far
//! inside the stated standard error.

use gpu_kernels::union_area::{AreaEllipse, AreaQuery, AreaRect, union_area_cpu};
use gpu_kernels::{AdapterKind, Compute};
use shared_types::config::ComputePolicy;

fn software() -> Compute {
    let c = Compute::new(ComputePolicy::Software)
        .unwrap_or_else(|e| panic!("{e} (launch/test.sh installs it: apt-get install mesa-vulkan-drivers)"));
    assert_eq!(c.kind(), AdapterKind::Software);
    c
}

fn seven() -> Vec<AreaEllipse> {
    (0..7)
        .map(|k| {
            let a = k as f32 * 0.9;
            AreaEllipse::from_cov([1.2 * a.cos(), 0.8 * a.sin()], [0.04 + 0.01 * k as f32, 0.01, 0.03])
                .unwrap()
        })
        .collect()
}

#[test]
fn shader_counts_equal_the_cpu_reference_within_the_stated_error() {
    let mut compute = software();
    let ellipses = seven();
    let rects = [
        AreaRect { centre: [0.5, 0.2], half: [0.6, 0.3], yaw: 0.4 },
        AreaRect { centre: [-0.8, -0.1], half: [0.2, 0.5], yaw: -1.0 },
    ];
    let tau = 5.991_465;
    let (lo, hi) = AreaQuery::bounds(&ellipses, tau, &rects);
    for samples in [1, 1000, 1 << 22] {
        let q = AreaQuery { ellipses: &ellipses, tau, rects: &rects, samples, seed: 11, lo, hi };
        let cpu = union_area_cpu(&q, 2).unwrap();
        let gpu = compute.union_area(&q).unwrap();
        for i in 0..3 {
            let diff = (cpu.counts[i] as i64 - gpu.counts[i] as i64).unsigned_abs();
            assert!(
                diff <= 4 + samples as u64 / 250_000,
                "count {i}: cpu {:?} gpu {:?}",
                cpu.counts,
                gpu.counts
            );
        }
        if samples == 1 << 22 {
            assert!(
                gpu.union_se() / gpu.union() < 0.01,
                "standard error {} of {}",
                gpu.union_se(),
                gpu.union()
            );
            assert!((gpu.union() - cpu.union()).abs() < gpu.union_se());
        }
    }
}

#[test]
fn nothing_to_count_gives_zero_areas() {
    let mut compute = software();
    let q =
        AreaQuery { ellipses: &[], tau: 1.0, rects: &[], samples: 4096, seed: 0, lo: [0.0; 2], hi: [1.0; 2] };
    let a = compute.union_area(&q).unwrap();
    assert_eq!(a.counts, [0, 0, 0]);
    assert_eq!(a.precision(), 0.0);
}

#[test]
fn auto_counts_small_queries_on_the_cpu_and_large_ones_on_the_adapter_alike() {
    // On a machine with a software adapter only (as in CI), auto picks it; either side of the
    // threshold must give the CPU reference's counts (exactly below it, within rounding above).
    let mut auto = Compute::new(ComputePolicy::Auto).unwrap();
    let ellipses = seven();
    let tau = 5.991_465;
    let (lo, hi) = AreaQuery::bounds(&ellipses, tau, &[]);
    let n = gpu_kernels::AUTO_CPU_SAMPLES;
    for samples in [n - 1, n, 2 * n] {
        let q = AreaQuery { ellipses: &ellipses, tau, rects: &[], samples, seed: 3, lo, hi };
        let (cpu, got) = (union_area_cpu(&q, 1).unwrap(), auto.union_area(&q).unwrap());
        let diff = (cpu.counts[0] as i64 - got.counts[0] as i64).unsigned_abs();
        let exact = samples < n && auto.kind() == AdapterKind::Software;
        assert!(
            if exact { diff == 0 } else { diff <= 4 + samples as u64 / 250_000 },
            "{samples} samples: cpu {:?}, auto {:?}",
            cpu.counts,
            got.counts
        );
    }
}
