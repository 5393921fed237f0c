//! The rasterization shader on the software Vulkan adapter equals the CPU reference exactly.
//! launch/test.sh installs Mesa lavapipe so this runs everywhere the suite runs.

use gpu_kernels::{AdapterKind, Compute, rasterize_cpu};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shared_types::GridSpec;
use shared_types::config::ComputePolicy;

fn software() -> Compute {
    let c = Compute::new(ComputePolicy::Software)
        .unwrap_or_else(|e| panic!("{e} (launch/test.sh installs it: apt-get install mesa-vulkan-drivers)"));
    assert_eq!(c.kind(), AdapterKind::Software);
    c
}

fn assert_same(compute: &mut Compute, grid: &GridSpec, points: &[[f32; 2]]) -> Vec<u32> {
    let mut expected = vec![0; grid.len()];
    rasterize_cpu(grid, points, &mut expected);
    let mut got = vec![u32::MAX; grid.len()];
    compute.rasterize(grid, points, &mut got).unwrap();
    if let Some(i) = (0..grid.len()).find(|&i| got[i] != expected[i]) {
        panic!(
            "cell {i}: shader counted {}, CPU reference {} ({} points)",
            got[i],
            expected[i],
            points.len()
        );
    }
    got
}

#[test]
fn random_points_in_and_around_the_arena() {
    let mut compute = software();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let grid = GridSpec::square(128, 5.0);
    for n in [1, 255, 256, 257, 19_200, 200_000] {
        let points: Vec<[f32; 2]> =
            (0..n).map(|_| [rng.random_range(-7.0..7.0), rng.random_range(-7.0..7.0)]).collect();
        let got = assert_same(&mut compute, &grid, &points);
        let inside = points.iter().filter(|p| p.iter().all(|v| (-5.0..5.0).contains(v))).count() as u32;
        assert_eq!(got.iter().sum::<u32>(), inside);
    }
}

#[test]
fn borders_non_finite_and_extreme_values() {
    let mut compute = software();
    let grid = GridSpec::square(128, 5.0);
    let mut points = Vec::new();
    for i in 0..=128 {
        let b = -5.0 + i as f32 * grid.cell_size;
        for v in [b, f32::from_bits(b.to_bits() + 1), f32::from_bits(b.to_bits().wrapping_sub(1))] {
            points.extend([[v, 0.0], [0.0, v], [v, v]]);
        }
    }
    let specials = [
        f32::NAN,
        -f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::MAX,
        f32::MIN,
        f32::MIN_POSITIVE,
        -0.0,
        1e30,
        -1e30,
        5.0,
        -5.0,
    ];
    for &a in &specials {
        for &b in &specials {
            points.push([a, b]);
        }
        points.extend([[a, 1.0], [1.0, a]]);
    }
    let got = assert_same(&mut compute, &grid, &points);
    assert!(got.iter().sum::<u32>() > 0);
}

#[test]
fn empty_input_gives_an_empty_grid_even_after_a_full_one() {
    let mut compute = software();
    let grid = GridSpec::square(64, 5.0);
    assert_same(&mut compute, &grid, &[[0.0, 0.0]; 1000]);
    let got = assert_same(&mut compute, &grid, &[]);
    assert!(got.iter().all(|&c| c == 0));
}

#[test]
fn buffers_are_reused_across_sizes_and_grids() {
    let mut compute = software();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let odd = GridSpec { cells_x: 37, cells_y: 91, origin: [-1.3, 2.2], cell_size: 0.031, _reserved: 0 };
    for (grid, n) in
        [(GridSpec::square(128, 5.0), 50_000), (odd, 10), (GridSpec::square(256, 5.0), 3_000), (odd, 40_000)]
    {
        let points: Vec<[f32; 2]> =
            (0..n).map(|_| [rng.random_range(-6.0..6.0), rng.random_range(-6.0..6.0)]).collect();
        assert_same(&mut compute, &grid, &points);
    }
}

#[test]
fn more_points_than_one_dispatch_row_holds() {
    // One dispatch takes at most 65,535 workgroups of 256 points: this needs two.
    let mut compute = software();
    let grid = GridSpec::square(16, 5.0);
    let n = 65_535 * 256 + 1_000;
    let points: Vec<[f32; 2]> =
        (0..n).map(|i| [(i % 97) as f32 * 0.1 - 4.8, (i % 89) as f32 * 0.1 - 4.4]).collect();
    let got = assert_same(&mut compute, &grid, &points);
    assert_eq!(got.iter().map(|&c| c as usize).sum::<usize>(), n);
}

#[test]
fn cpu_policy_needs_no_adapter() {
    let mut compute = Compute::new(ComputePolicy::Cpu).unwrap();
    assert_eq!(compute.kind(), AdapterKind::CpuReference);
    let grid = GridSpec::square(8, 5.0);
    let mut got = vec![0; grid.len()];
    compute.rasterize(&grid, &[[0.1, 0.1], [f32::NAN, 0.0]], &mut got).unwrap();
    assert_eq!(got.iter().sum::<u32>(), 1);
    let err = compute.rasterize(&grid, &[], &mut [0; 3]).unwrap_err();
    assert!(err.0.contains("8 x 8"), "{err}");
}

#[test]
fn auto_counts_small_inputs_on_the_cpu_and_large_ones_on_the_adapter_alike() {
    // On a machine with a software adapter only (as in CI), auto picks it; either way both sides
    // of the threshold must give the CPU reference's counts.
    let mut auto = Compute::new(ComputePolicy::Auto).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let grid = GridSpec::square(128, 5.0);
    for n in
        [gpu_kernels::AUTO_CPU_POINTS - 1, gpu_kernels::AUTO_CPU_POINTS, 3 * gpu_kernels::AUTO_CPU_POINTS]
    {
        let points: Vec<[f32; 2]> =
            (0..n).map(|_| [rng.random_range(-6.0..6.0), rng.random_range(-6.0..6.0)]).collect();
        assert_same(&mut auto, &grid, &points);
    }
}
