//! Split-conformal calibration of the covariance scale (DESIGN.md lists "finite-sample coverage
//! by conformal calibration of tau" beyond the paper). Scaling every Sigma by c is the same as
//! testing d^2 <= c tau, so the labelled 95 % ellipses stay 95 % ellipses of the served mixture.
//!
//! Each held-out step n gets the score c_n = the smallest scale at which a fraction
//! `point_quantile` of its V_t lies in the union of ellipses (a step the network cannot cover at
//! any scale, such as an empty map, scores infinity). The served scale is the
//! ceil((n + 1)(1 - epsilon))-th smallest score: for exchangeable steps, a new step is then valid
//! (inclusion >= `point_quantile`) with probability at least 1 - epsilon. Steps of one trial are
//! correlated, so the guarantee is approximate; the closed-loop evaluation measures what it gives.

use burn::prelude::*;
use rand::SeedableRng;
use serde::Serialize;

use crate::dataset::Split;
use crate::model::GmIpc;
use crate::train::{TrainOptions, batch};

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Calibration {
    pub method: &'static str,
    pub point_quantile: f64,
    pub epsilon: f64,
    /// The served factor (at least 1: calibration never shrinks what training gave).
    pub scale: f64,
    /// The conformal quantile before the floor at 1.
    pub conformal_scale: f64,
    pub samples: usize,
    /// Served steps no finite scale covers (no component with a finite distance).
    pub uncoverable: usize,
    /// Steps where nothing was served (an empty map: a perception miss no scale can fix),
    /// counted apart and left out of the ranking, so they do not inflate every set.
    pub nothing_served: usize,
    /// The conformal-risk-control target on the mean missed fraction of V_t, when one was set,
    /// and the scale it alone asked for.
    pub miss_target: Option<f64>,
    pub risk_scale: Option<f64>,
    /// The served steps' scores (the scale each needs) at 50, 90, 95, 98 and 99 %: how heavy
    /// the tail is that sets the scale.
    pub score_quantiles: [f64; 5],
    /// On the calibration split, before and after scaling: mean inclusion and the fraction of
    /// steps with inclusion >= point_quantile.
    pub inclusion_before: f64,
    pub valid_before: f64,
    pub inclusion_after: f64,
    pub valid_after: f64,
}

/// Per step of `split`: for every stored V_t sample, d^2 / tau to the nearest active component
/// (weight >= `min_weight`, as the provider serves them) in Mahalanobis terms (infinity without
/// one): the scale that sample needs.
pub fn needed_scales(
    model: &GmIpc,
    split: &Split,
    tau: f64,
    min_weight: f64,
    device: &Device,
) -> Vec<Vec<f64>> {
    let opts = TrainOptions::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut out = Vec::with_capacity(split.steps());
    let idx: Vec<usize> = (0..split.steps()).collect();
    let mut map = vec![0u8; split.cells()];
    for chunk in idx.chunks(64) {
        let b = batch(split, chunk, &opts, &mut rng, device);
        let m = model.forward(b.maps, b.states);
        let get = |t: Tensor<3>| t.into_data().try_into_vec_as::<f64>().unwrap_or_default();
        let (means, covs) = (get(m.means), get(m.covs));
        let weights = m.weights.into_data().try_into_vec_as::<f64>().unwrap_or_default();
        let k = model.components();
        for (j, &n) in chunk.iter().enumerate() {
            split.map(n, &mut map);
            // The served provider returns no components for an empty map: an empty row.
            if !shared_types::heights::any_occupied(&map) {
                out.push(Vec::new());
                continue;
            }
            let need = split
                .truth(n)
                .iter()
                .map(|p| {
                    (0..k)
                        .filter(|&i| weights[j * k + i] >= min_weight)
                        .map(|i| {
                            let c = &covs[(j * k + i) * 3..(j * k + i) * 3 + 3];
                            let mu = &means[(j * k + i) * 2..(j * k + i) * 2 + 2];
                            let (dx, dy) = (p[0] as f64 - mu[0], p[1] as f64 - mu[1]);
                            let det = c[0] * c[2] - c[1] * c[1];
                            (c[2] * dx * dx - 2.0 * c[1] * dx * dy + c[0] * dy * dy) / det / tau
                        })
                        .filter(|d| d.is_finite())
                        .fold(f64::INFINITY, f64::min)
                })
                .collect();
            out.push(need);
        }
    }
    out
}

/// The scale at which a fraction `q` of one step's samples are covered.
fn step_score(need: &[f64], q: f64) -> f64 {
    if need.is_empty() {
        return 0.0;
    }
    let mut v = need.to_vec();
    v.sort_by(f64::total_cmp);
    let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[i]
}

/// (valid, served) steps of `need` at `scale`: a served step is valid when at least `q` of its
/// samples are covered. Nothing-served steps (empty rows) count in neither.
pub fn valid_steps(need: &[Vec<f64>], scale: f64, q: f64) -> [usize; 2] {
    let rates = covered(need, scale);
    [valid_of(&rates, q), rates.len()]
}

fn valid_of(rates: &[f64], q: f64) -> usize {
    rates.iter().filter(|&&r| r >= q).count()
}

/// The covered fraction of each served step's samples at `scale`.
fn covered(need: &[Vec<f64>], scale: f64) -> Vec<f64> {
    need.iter()
        .filter(|s| !s.is_empty())
        .map(|s| s.iter().filter(|&&d| d <= scale).count() as f64 / s.len() as f64)
        .collect()
}

fn measure(need: &[Vec<f64>], scale: f64, q: f64) -> (f64, f64) {
    let rates = covered(need, scale);
    let n = rates.len().max(1) as f64;
    (rates.iter().sum::<f64>() / n, valid_of(&rates, q) as f64 / n)
}

/// The smallest scale c at which the conformal-risk-control bound on the mean missed fraction
/// of V_t, (n R(c) + 1) / (n + 1) with R the empirical mean over the n served steps, is at most
/// `alpha` (None when no finite scale gets there). The missed fraction is monotone in c, so
/// bisection on log c finds it.
pub fn risk_scale(need: &[Vec<f64>], alpha: f64) -> Option<f64> {
    let steps: Vec<&Vec<f64>> = need.iter().filter(|s| !s.is_empty()).collect();
    let n = steps.len() as f64;
    let bound = |c: f64| {
        let r: f64 = steps.iter().map(|s| s.iter().filter(|&&d| d > c).count() as f64 / s.len() as f64).sum();
        (r + 1.0) / (n + 1.0)
    };
    let (mut lo, mut hi) = (1e-3f64.ln(), 1e4f64.ln());
    if steps.is_empty() || bound(hi.exp()) > alpha {
        return None;
    }
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if bound(mid.exp()) <= alpha { hi = mid } else { lo = mid }
    }
    Some(hi.exp())
}

/// The calibrated scale for the per-step needs of a held-out split, never below 1 (training's
/// calibration only enlarges what the network gives). A step is a row of needs; an empty row is
/// a step where nothing was served.
pub fn calibrate(need: &[Vec<f64>], point_quantile: f64, epsilon: f64) -> Result<Calibration, String> {
    calibrate_with_floor(need, point_quantile, epsilon, 1.0)
}

/// `calibrate` with the served factor floored at `floor` instead of 1.
pub fn calibrate_with_floor(
    need: &[Vec<f64>],
    point_quantile: f64,
    epsilon: f64,
    floor: f64,
) -> Result<Calibration, String> {
    calibrate_targets(need, point_quantile, epsilon, None, floor)
}

/// `calibrate_with_floor`, and with `miss` also the smallest scale whose risk-control bound on
/// the mean missed fraction of V_t is at most `miss` (the larger of the two is served).
pub fn calibrate_targets(
    need: &[Vec<f64>],
    point_quantile: f64,
    epsilon: f64,
    miss: Option<f64>,
    floor: f64,
) -> Result<Calibration, String> {
    if miss.is_some_and(|m| !(m > 0.0 && m < 1.0)) {
        return Err(format!("calibration needs a miss target in (0, 1), got {miss:?}"));
    }
    if !(0.0..=1.0).contains(&point_quantile) || !(epsilon > 0.0 && epsilon < 1.0) {
        return Err(format!(
            "calibration needs point_quantile in [0, 1] and epsilon in (0, 1), got {point_quantile} and {epsilon}"
        ));
    }
    let mut scores: Vec<f64> =
        need.iter().filter(|s| !s.is_empty()).map(|s| step_score(s, point_quantile)).collect();
    let nothing_served = need.len() - scores.len();
    if scores.is_empty() {
        return Err(format!(
            "calibration has no served step with a visible obstacle ({nothing_served} with nothing served)"
        ));
    }
    scores.sort_by(f64::total_cmp);
    let n = scores.len();
    let uncoverable = scores.iter().filter(|s| !s.is_finite()).count();
    let rank = (((n + 1) as f64) * (1.0 - epsilon)).ceil() as usize;
    if rank > n {
        return Err(format!(
            "{n} calibration steps are too few for epsilon {epsilon}: need at least {}",
            (1.0 / epsilon).ceil() as usize
        ));
    }
    let conformal = scores[rank - 1];
    if !conformal.is_finite() {
        return Err(format!(
            "{uncoverable} of {n} served calibration steps cannot be covered at any scale (no component with a finite distance): more than epsilon = {epsilon} allows; epsilon {:.4} or more would",
            // The smallest epsilon whose conformal rank falls on a finite score, rounded up.
            ((uncoverable + 1) as f64 / (n + 1) as f64 * 1e4).ceil() / 1e4
        ));
    }
    let at = |q: f64| scores[((q * n as f64).ceil() as usize).clamp(1, n) - 1];
    let score_quantiles = [0.5, 0.9, 0.95, 0.98, 0.99].map(at);
    let risk = match miss {
        Some(alpha) if 1.0 / (n + 1) as f64 > alpha => {
            return Err(format!(
                "{n} served calibration steps are too few for a miss target of {alpha}: need at least {} (or no miss target)",
                (1.0 / alpha - 1.0).ceil() as usize
            ));
        }
        Some(alpha) => Some(risk_scale(need, alpha).ok_or_else(|| {
            format!("no finite scale brings the mean missed fraction of the {n} served steps under {alpha}")
        })?),
        None => None,
    };
    let scale = conformal.max(risk.unwrap_or(0.0)).max(floor);
    let (inclusion_before, valid_before) = measure(need, 1.0, point_quantile);
    let (inclusion_after, valid_after) = measure(need, scale, point_quantile);
    Ok(Calibration {
        method: "split conformal on the validation split",
        point_quantile,
        epsilon,
        scale,
        conformal_scale: conformal,
        samples: n,
        uncoverable,
        nothing_served,
        miss_target: miss,
        risk_scale: risk,
        score_quantiles,
        inclusion_before,
        valid_before,
        inclusion_after,
        valid_after,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scale_is_the_conformal_rank_of_the_step_scores() {
        // Ten steps, each of one sample needing scale 1..=10; epsilon 0.2 -> rank ceil(11 * 0.8) = 9.
        let need: Vec<Vec<f64>> = (1..=10).map(|s| vec![s as f64]).collect();
        let c = calibrate(&need, 1.0, 0.2).unwrap();
        assert_eq!(c.conformal_scale, 9.0);
        assert_eq!(c.scale, 9.0);
        assert!((c.valid_after - 0.9).abs() < 1e-12);
        assert!((c.valid_before - 0.1).abs() < 1e-12);
        // The same count, and an empty (nothing served) step in neither.
        let mut with_empty = need.clone();
        with_empty.push(Vec::new());
        assert_eq!(valid_steps(&with_empty, 1.0, 1.0), [1, 10]);
        assert_eq!(valid_steps(&with_empty, 9.0, 1.0), [9, 10]);
    }

    #[test]
    fn a_step_is_scored_by_its_point_quantile() {
        // 95 % of the samples need at most 0.5, one needs 100: with q = 0.95 the step needs 0.5.
        let mut step = vec![0.5; 19];
        step.push(100.0);
        assert_eq!(step_score(&step, 0.95), 0.5);
        assert_eq!(step_score(&step, 1.0), 100.0);
        // Already covered at the trained size: the floor at 1 keeps it.
        let need = vec![step; 30];
        let c = calibrate(&need, 0.95, 0.05).unwrap();
        assert_eq!((c.conformal_scale, c.scale), (0.5, 1.0));
    }

    #[test]
    fn too_many_uncoverable_steps_are_an_error_that_says_so() {
        let mut need: Vec<Vec<f64>> = (0..10).map(|_| vec![1.0]).collect();
        need[0] = vec![f64::INFINITY];
        need[1] = vec![f64::INFINITY];
        let e = calibrate(&need, 1.0, 0.1).unwrap_err();
        assert!(e.contains("2 of 10 served"), "{e}");
        // It names the smallest epsilon that works: (2 + 1) / 11 = 0.2728 rounded up.
        assert!(e.contains("epsilon 0.2728 or more"), "{e}");
        assert_eq!(calibrate(&need, 1.0, 0.2728).unwrap().conformal_scale, 1.0);
        assert!(calibrate(&need, 1.0, 0.27).is_err());
        assert!(calibrate(&need, 1.0, 0.01).unwrap_err().contains("too few"));
    }

    #[test]
    fn nothing_served_steps_are_counted_apart_and_do_not_set_the_scale() {
        // 20 served steps needing 1..=20 and five where nothing was served (empty rows): the
        // rank is over the 20 alone, ceil(21 * 0.9) = 19.
        let mut need: Vec<Vec<f64>> = (1..=20).map(|s| vec![s as f64]).collect();
        need.extend((0..5).map(|_| Vec::new()));
        let c = calibrate(&need, 1.0, 0.1).unwrap();
        assert_eq!((c.conformal_scale, c.samples, c.nothing_served, c.uncoverable), (19.0, 20, 5, 0));
    }

    #[test]
    fn risk_control_bounds_the_mean_missed_fraction() {
        // 99 steps of 100 samples needing 0.01..=1.00; one step of a sample that needs 50.
        let mut need: Vec<Vec<f64>> =
            (0..99).map(|_| (1..=100).map(|i| i as f64 / 100.0).collect()).collect();
        need.push(vec![50.0]);
        // alpha 0.05: (100 R + 1) / 101 <= 0.05 -> R <= 0.0405; the lone step alone costs 0.01,
        // so 99 steps may miss 3 of their 100 samples each: c = 0.97.
        let c = risk_scale(&need, 0.05).unwrap();
        assert!((0.96..0.971).contains(&c), "{c}");
        let r: f64 = need.iter().map(|s| s.iter().filter(|&&d| d > c).count() as f64 / s.len() as f64).sum();
        assert!((r + 1.0) / 101.0 <= 0.05);
        // A target below what the lone step allows at any finite scale: 1 / 101 > 0.009.
        assert!(risk_scale(&need[..99], 0.009).is_none());
        let t = calibrate_targets(&need, 0.95, 0.1, Some(0.05), 0.0).unwrap();
        assert_eq!(t.scale, t.conformal_scale.max(c));
        assert!(calibrate_targets(&need, 0.95, 0.1, Some(1.5), 0.0).is_err());
        // 100 steps cannot show a mean miss under 1 / 101.
        let e = calibrate_targets(&need, 0.95, 0.1, Some(0.005), 0.0).unwrap_err();
        assert!(e.contains("too few") && e.contains("199"), "{e}");
    }
}
