//! Area metrics (paper Sec. IV-C with DESIGN.md's reading of "compactness"): union area of the
//! tau-ellipses, union area / true footprint area, precision |union and footprint| / |union|,
//! compactness = inclusion / union area, and Table IV's solved confidence: the rho at which the
//! union has a given area. Areas come from the Monte Carlo kernel of `gpu_kernels`.

use gmipc_sim::geometry::Rect2;
use gpu_kernels::Compute;
use gpu_kernels::union_area::{AreaEllipse, AreaEstimate, AreaQuery, AreaRect};
use shared_types::Component;
use shared_types::{ARENA_HALF, chi2_2};

/// Samples per area: with the union covering p of the box the relative standard error is
/// sqrt((1 - p) / (p N)), under 1 % for p >= 0.0025 at this N (the estimates carry their own).
pub const SAMPLES: u32 = 1 << 22;
/// Confidences the bisection may return.
pub const RHO_MIN: f64 = 0.01;
pub const RHO_MAX: f64 = 0.9999;

fn ellipses(components: &[Component]) -> Vec<AreaEllipse> {
    components.iter().filter_map(|c| AreaEllipse::from_cov(c.mean, c.cov)).collect()
}

fn rects(footprint: &[Rect2]) -> Vec<AreaRect> {
    footprint
        .iter()
        .map(|r| AreaRect {
            centre: r.center.map(|v| v as f32),
            half: r.half.map(|v| v as f32),
            yaw: r.yaw as f32,
        })
        .collect()
}

/// The area metrics of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepAreas {
    pub union: f64,
    pub union_se: f64,
    pub footprint: f64,
    pub area_ratio: f64,
    pub precision: f64,
    /// inclusion / union area (1/m^2); 0 for an empty union.
    pub compactness: f64,
}

/// Area metrics of `components` at `tau` against the `footprint` rectangles, with the step's
/// inclusion rate.
pub fn step_areas(
    compute: &mut Compute,
    components: &[Component],
    tau: f64,
    footprint: &[Rect2],
    inclusion: f64,
    samples: u32,
) -> Result<StepAreas, String> {
    let (e, r) = (ellipses(components), rects(footprint));
    let (lo, hi) = AreaQuery::bounds(&e, tau as f32, &r);
    let q = AreaQuery { ellipses: &e, tau: tau as f32, rects: &r, samples, seed: 0x9E37, lo, hi };
    let a: AreaEstimate = compute.union_area(&q).map_err(|e| e.to_string())?;
    let union = a.union();
    Ok(StepAreas {
        union,
        union_se: a.union_se(),
        footprint: a.footprint(),
        area_ratio: if a.footprint() > 0.0 { union / a.footprint() } else { 0.0 },
        precision: a.precision(),
        compactness: if union > 0.0 { inclusion / union } else { 0.0 },
    })
}

/// The arena the robot moves in: the union is clipped to it (no set can use what lies outside).
pub const ARENA: ([f32; 2], [f32; 2]) =
    ([-ARENA_HALF as f32, -ARENA_HALF as f32], [ARENA_HALF as f32, ARENA_HALF as f32]);
/// Samples per step of the all-steps area figures (relative standard error about 1 % when the
/// union fills a tenth of its box).
pub const STEP_SAMPLES: u32 = 1 << 18;

/// Union area of the tau-ellipses inside the arena, and the fraction of it outside every true
/// footprint of the scene (`obstacles`: all of them, seen or not), by one Monte Carlo query.
pub fn clipped_union(
    compute: &mut Compute,
    components: &[Component],
    tau: f64,
    obstacles: &[Rect2],
    samples: u32,
) -> Result<(f64, f64), String> {
    let (e, r) = (ellipses(components), rects(obstacles));
    if e.is_empty() {
        return Ok((0.0, 0.0));
    }
    let (lo, hi) = AreaQuery::bounds(&e, tau as f32, &[]);
    let lo = [lo[0].max(ARENA.0[0]), lo[1].max(ARENA.0[1])];
    let hi = [hi[0].min(ARENA.1[0]), hi[1].min(ARENA.1[1])];
    if lo[0] >= hi[0] || lo[1] >= hi[1] {
        return Ok((0.0, 0.0));
    }
    let q = AreaQuery { ellipses: &e, tau: tau as f32, rects: &r, samples, seed: 0x51F1, lo, hi };
    let a: AreaEstimate = compute.union_area(&q).map_err(|e| e.to_string())?;
    let union = a.union();
    Ok((union, if union > 0.0 { 1.0 - a.precision() } else { 0.0 }))
}

/// The confidence rho at which the union of `components`' ellipses has area `target` (m^2), by
/// bisection on tau = chi^2_{2,rho} over the same samples (so the area is monotone in tau);
/// clamped to [RHO_MIN, RHO_MAX].
pub fn solved_confidence(
    compute: &mut Compute,
    components: &[Component],
    target: f64,
    samples: u32,
) -> Result<f64, String> {
    let e = ellipses(components);
    if e.is_empty() || !(target > 0.0) {
        return Ok(RHO_MIN);
    }
    let (tau_lo, tau_hi) = (chi2_2(RHO_MIN), chi2_2(RHO_MAX));
    let (lo, hi) = AreaQuery::bounds(&e, tau_hi as f32, &[]);
    let mut area = |tau: f64| -> Result<f64, String> {
        let q = AreaQuery { ellipses: &e, tau: tau as f32, rects: &[], samples, seed: 0x51ED, lo, hi };
        Ok(compute.union_area(&q).map_err(|e| e.to_string())?.union())
    };
    if area(tau_hi)? <= target {
        return Ok(RHO_MAX);
    }
    if area(tau_lo)? >= target {
        return Ok(RHO_MIN);
    }
    let (mut a, mut b) = (tau_lo, tau_hi);
    // 20 halvings of [0.02, 18.4] pin tau to 2e-5, below the area's sampling error.
    for _ in 0..20 {
        let m = 0.5 * (a + b);
        if area(m)? < target {
            a = m;
        } else {
            b = m;
        }
    }
    Ok(1.0 - (-0.5 * (0.5 * (a + b))).exp())
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::config::ComputePolicy;

    fn cpu() -> Compute {
        Compute::new(ComputePolicy::Cpu).unwrap()
    }

    fn unit_circle() -> Component {
        Component { mean: [0.0, 0.0], cov: [1.0, 0.0, 1.0], weight: 1.0 }
    }

    #[test]
    fn a_circle_inside_a_square() {
        // tau = 0.25 with Sigma = I: the disk of radius 0.5 inside the unit square.
        let square = [Rect2 { center: [0.0, 0.0], half: [0.5, 0.5], yaw: 0.0 }];
        let a = step_areas(&mut cpu(), &[unit_circle()], 0.16, &square, 1.0, 1 << 20).unwrap();
        let disk = std::f64::consts::PI * 0.16;
        assert!((a.union - disk).abs() < 4.0 * a.union_se, "{} vs {disk}", a.union);
        assert!((a.footprint - 1.0).abs() < 0.01);
        assert!((a.area_ratio - disk).abs() < 0.01);
        assert_eq!(a.precision, 1.0);
        assert!((a.compactness - 1.0 / disk).abs() < 0.05);
    }

    #[test]
    fn solved_confidence_of_a_disk_matches_the_closed_form() {
        // The union is the disk of radius sqrt(tau): area pi tau, so area A gives
        // tau = A / pi and rho = 1 - exp(-A / (2 pi)).
        let target = 2.0 * std::f64::consts::PI; // tau = 2
        let rho = solved_confidence(&mut cpu(), &[unit_circle()], target, 1 << 20).unwrap();
        let expected = 1.0 - (-1.0f64).exp();
        assert!((rho - expected).abs() < 0.005, "{rho} vs {expected}");
        // Beyond what any rho reaches, and nothing at all.
        assert_eq!(solved_confidence(&mut cpu(), &[unit_circle()], 1e4, 1 << 16).unwrap(), RHO_MAX);
        assert_eq!(solved_confidence(&mut cpu(), &[], 1.0, 1 << 16).unwrap(), RHO_MIN);
    }
}
