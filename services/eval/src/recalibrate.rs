//! Closed-loop calibration of a model's covariance scale: the split-conformal rule of
//! `gmipc_ipc::calibrate`, scored on trials the model itself drives instead of on the
//! data-collection controller's steps. The oracle-driven calibration split sees the obstacles
//! from the paths an oracle takes; the served model takes others (it keeps farther away, sees
//! obstacles later, from other angles), so its coverage there is what matters.
//!
//! A larger scale changes the trajectories it was measured on, so the rule runs in rounds: drive
//! at the current scale, score every step, multiply by the conformal factor, and repeat until the
//! factor is within `tolerance` of 1 (a fixed point: the steps that chose the scale are the steps
//! the scale produces).

use std::ops::Range;
use std::path::Path;

use gmipc_ipc::calibrate::{Calibration, calibrate_targets, valid_steps};
use gmipc_ipc::{Provider, ProviderKind};
use gmipc_sim::{Scenario, Scene};
use gpu_kernels::Compute;
use serde::Serialize;
use shared_types::Point2;
use shared_types::config::{ComputePolicy, Config};

use crate::metrics::{BOOTSTRAP_RESAMPLES, Precisions, group_bootstrap};

/// Scores use V_t thinned evenly to at most this many samples per step.
pub const MAX_SCORED_POINTS: usize = 1024;
/// Closed-loop calibration seeds start here: apart from datagen's ranges (below 3,000,000 for
/// the default bases) and from the evaluation seeds (9,000,000 on).
pub const CLOSED_LOOP_BASE: u64 = 8_000_000;

/// One round: the scale the trials ran at and what they asked for.
#[derive(Debug, Clone, Serialize)]
pub struct Round {
    pub scale_in: f64,
    pub factor: f64,
    pub scale_out: f64,
    pub goals: usize,
    pub trials: usize,
    pub calibration: Calibration,
    /// 95 % interval of `calibration.valid_before` with the trial as the unit (bootstrap over
    /// trials): the steps of one trial are not independent, so this says how far another set
    /// of trials may be from the figure.
    pub valid_before_trials95: [f64; 2],
}

/// A round shrinks the scale by at most this factor.
pub const MIN_FACTOR: f64 = 0.5;

/// What to calibrate and how.
#[derive(Debug, Clone)]
pub struct Request<'a> {
    pub model: &'a Path,
    pub scenario: Scenario,
    pub seeds: Range<u64>,
    pub config: &'a Config,
    pub point_quantile: f64,
    pub epsilon: f64,
    pub max_rounds: usize,
    /// Stop once the round's factor is within this of 1.
    pub tolerance: f64,
    /// Also bound the mean missed fraction of V_t by conformal risk control at this level.
    pub miss: Option<f64>,
}

/// d^2 / tau of `p` to the nearest component (infinity without one).
fn needed(prec: &Precisions, p: &Point2, tau: f64) -> f64 {
    let d = prec.nearest_d2(p);
    if d >= 0.0 { d / tau } else { f64::INFINITY }
}

/// Per step with a visible obstacle of the trials in `seeds`, driven by `provider()`: the scale
/// each V_t sample needs relative to what was served, each trial's steps one entry. Also the
/// number of trials that reached the goal.
fn drive(
    provider: &(impl Fn() -> Result<Provider, String> + Sync),
    scenario: Scenario,
    seeds: Range<u64>,
    config: &Config,
    tick: &(impl Fn() + Sync),
) -> Result<(Vec<Vec<Vec<f64>>>, usize), String> {
    let tau = shared_types::chi2_2(config.ipc.rho);
    let (mut needs, mut goals) = (Vec::new(), 0);
    let mut provider = provider()?;
    for seed in seeds {
        let compute = Compute::new(ComputePolicy::Cpu).map_err(|e| e.to_string())?;
        let mut steps = Vec::new();
        let trial = crate::runner::run_trial_with(
            Scene::generate(scenario, seed),
            config,
            &mut provider,
            compute,
            seed,
            |_, u| u,
            |_, s| {
                if s.truth_points.is_empty() {
                    return;
                }
                // An empty map is a perception miss: an empty row, counted apart by calibrate.
                if !shared_types::heights::any_occupied(s.cells) {
                    steps.push(Vec::new());
                    return;
                }
                let prec = Precisions::new(s.mixture.active());
                let stride = s.truth_points.len().div_ceil(MAX_SCORED_POINTS).max(1);
                steps.push(s.truth_points.iter().step_by(stride).map(|p| needed(&prec, p, tau)).collect());
            },
        );
        goals += usize::from(trial.result.success);
        needs.push(steps);
        tick();
    }
    Ok((needs, goals))
}

/// Runs the rounds; `progress(round, trials_done)` after each trial. Returns the final scale and
/// every round.
pub fn recalibrate(
    req: &Request<'_>,
    progress: impl Fn(usize, usize) + Sync,
) -> Result<(f64, Vec<Round>), String> {
    let info = gmipc_ipc::persist::load_info(req.model)?;
    if req.seeds.is_empty() {
        return Err("closed-loop calibration needs at least one trial".into());
    }
    let mut scale = info.cov_scale;
    let mut rounds = Vec::new();
    for r in 0..req.max_rounds.max(1) {
        let make = || {
            Provider::new(ProviderKind::Model(req.model.to_path_buf()), req.config)
                .map(|p| p.with_cov_scale(scale))
        };
        make()?;
        let done = std::sync::atomic::AtomicUsize::new(0);
        let tick = || progress(r + 1, done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
        let mid = req.seeds.start + (req.seeds.end - req.seeds.start) / 2;
        let (a, b) = std::thread::scope(|s| {
            let a = s.spawn(|| drive(&make, req.scenario, req.seeds.start..mid, req.config, &tick));
            let b = drive(&make, req.scenario, mid..req.seeds.end, req.config, &tick);
            (a.join().unwrap_or_else(|_| Err("a calibration thread panicked".into())), b)
        });
        let ((mut trials, ga), (nb, gb)) = (a?, b?);
        trials.extend(nb);
        let per_trial: Vec<[usize; 2]> =
            trials.iter().map(|t| valid_steps(t, 1.0, req.point_quantile)).collect();
        let needs: Vec<Vec<f64>> = trials.into_iter().flatten().collect();
        // Unlike training's calibration, this one may shrink (the trials measured the served
        // sets), by at most half a round so that one lucky round cannot collapse the sets.
        let mut c = calibrate_targets(&needs, req.point_quantile, req.epsilon, req.miss, MIN_FACTOR)?;
        c.method = "split conformal on closed-loop trials driven by the model";
        let factor = c.scale;
        let history: Vec<[f64; 2]> = rounds
            .iter()
            .map(|r: &Round| [r.scale_in, r.scale_in * r.factor])
            .chain([[scale, scale * factor]])
            .collect();
        let round = Round {
            scale_in: scale,
            factor,
            scale_out: next_scale(&history),
            goals: ga + gb,
            trials: req.seeds.clone().count(),
            calibration: c,
            valid_before_trials95: group_bootstrap(&per_trial, BOOTSTRAP_RESAMPLES),
        };
        scale = round.scale_out;
        let settled = (factor - 1.0).abs() <= req.tolerance;
        rounds.push(round);
        if settled {
            break;
        }
    }
    Ok((scale, rounds))
}

/// The next scale from the rounds so far, each (scale served, scale its trials needed). Larger
/// sets keep the robot farther away, where views are easier, so the need falls as the served
/// scale grows and plain updates (serve what the last round needed) can swing between two
/// scales. Once two rounds bracket the fixed point (one needed more than it served, one less),
/// the next scale is the secant root between the latest such pair; until then, the last need.
pub fn next_scale(history: &[[f64; 2]]) -> f64 {
    let Some(&[s, need]) = history.last() else { return 1.0 };
    let gap = need - s;
    let other = history.iter().rev().skip(1).find(|[si, ni]| (ni - si) * gap < 0.0);
    match other {
        Some(&[si, ni]) => {
            let gi = ni - si;
            s + gap * (si - s) / (gap - gi)
        }
        None => need,
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn rounds_that_bracket_the_fixed_point_meet_at_the_secant_root() {
        use super::next_scale;
        // Served 3.41, needed 2.71; served 2.71, needed 4.99: the root of need - served lies
        // between, at 2.71 + 2.28 * 0.70 / 2.98.
        let s = next_scale(&[[3.41, 2.71], [2.71, 4.99]]);
        assert!((s - (2.71 + 2.28 * 0.70 / 2.98)).abs() < 1e-9, "{s}");
        // No bracket yet: serve what the last round needed.
        assert_eq!(next_scale(&[[1.0, 2.0], [2.0, 3.0]]), 3.0);
        assert_eq!(next_scale(&[[2.0, 3.0]]), 3.0);
    }

    use shared_types::Component;

    use super::*;

    fn needed(cs: &[Component], p: &Point2, tau: f64) -> f64 {
        super::needed(&Precisions::new(cs), p, tau)
    }

    #[test]
    fn the_needed_scale_is_the_mahalanobis_ratio_to_the_nearest_component() {
        let tau = 2.0;
        let c = |x: f32, var: f32| Component { mean: [x, 0.0], cov: [var, 0.0, var], weight: 1.0 };
        // 1 m from a unit-variance centre: d^2 = 1, needs 1 / tau; the far one needs more.
        let p = Point2 { x: 1.0, y: 0.0 };
        assert!((needed(&[c(0.0, 1.0), c(5.0, 1.0)], &p, tau) - 0.5).abs() < 1e-12);
        // Variance 4 quarters d^2.
        assert!((needed(&[c(0.0, 4.0)], &p, tau) - 0.125).abs() < 1e-12);
        assert_eq!(needed(&[], &p, tau), f64::INFINITY);
        // A degenerate component is skipped, not a NaN.
        assert_eq!(needed(&[c(0.0, 0.0)], &p, tau), f64::INFINITY);
    }
}
