//! The paper's evaluations (Sec. IV-C, Tables I-IV) on held-out scenes: validity (inclusion,
//! stepwise validity, compactness, area ratio, precision, the Lemma 1 bound), solved confidence
//! at equal union area, and navigation. The provider under test drives (closed loop) unless
//! `open_loop` asks for the data-collection controller to drive.

use gmipc_ipc::{Provider, ProviderKind};
use gmipc_sim::{Scenario, Scene};
use gpu_kernels::Compute;
use shared_types::config::{ComputePolicy, Config};
use shared_types::{Component, Point2};

use crate::areas::{SAMPLES, STEP_SAMPLES, clipped_union, solved_confidence, step_areas};
use crate::metrics::{BOOTSTRAP_RESAMPLES, group_bootstrap, inclusion_rate, wilson};
use crate::report::{ConfidenceReport, InvalidSteps, Lemma1, NavReport, ValidityReport};
use crate::runner::{Trial, run_trial_with};
use gmipc_sim::record::TrialResult;

/// Stepwise validity threshold (paper Sec. IV-C).
pub const VALID_INCLUSION: f64 = 0.95;
/// Table IV's target area: this factor times the visible footprint area.
pub const CONFIDENCE_AREA_FACTOR: f64 = 1.5;
/// Table IV aggregates over steps: every this many steps with V_t are solved.
pub const CONFIDENCE_STRIDE: usize = 20;
/// Samples per area in the bisection: the box holds the ellipses at rho = 0.9999, so the union
/// covers a tenth of it or more and the relative standard error stays near 0.5 %.
pub const CONFIDENCE_SAMPLES: u32 = 1 << 18;
/// The all-steps area figures use every this many steps with V_t of a trial (and its last).
pub const AREA_STRIDE: usize = 4;
/// Lemma 1 is reported at this delta.
pub const LEMMA1_DELTA: f64 = 0.05;

/// What to evaluate.
#[derive(Debug, Clone)]
pub struct Spec {
    pub kind: ProviderKind,
    pub scenario: Scenario,
    pub trials: usize,
    pub seed: u64,
    pub config: Config,
    pub open_loop: bool,
}

/// One step with a visible obstacle, as the metrics need it.
struct Seen {
    components: Vec<Component>,
    inclusion: f64,
    footprint: Vec<gmipc_sim::Rect2>,
    footprint_area: f64,
    loss: f64,
    /// Every obstacle of the scene, seen or not (for the spurious area).
    obstacles: std::rc::Rc<Vec<gmipc_sim::Rect2>>,
    /// The map had an occupied cell (a step with an empty map is a perception miss).
    perceived: bool,
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 }
}

/// The mean, or None (null) when there is nothing to average (no successful trial).
fn mean_or_null(v: &[f64]) -> Option<f64> {
    if v.is_empty() { None } else { Some(mean(v)) }
}

fn std(v: &[f64]) -> f64 {
    let m = mean(v);
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

fn log_sigmoid(x: f64) -> f64 {
    if x >= 0.0 { -(-x).exp().ln_1p() } else { x - x.exp().ln_1p() }
}

/// The inclusion loss of eqs. (5)-(7) for one step, clipped to [0, 1] (Lemma 1's L_incl).
pub fn clipped_inclusion_loss(components: &[Component], points: &[Point2], tau: f64, s: f64) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let prec: Vec<([f64; 2], [f64; 3], f64)> = components
        .iter()
        .map(|c| {
            let [xx, xy, yy] = c.cov.map(|v| v as f64);
            let det = xx * yy - xy * xy;
            (c.mean.map(|v| v as f64), [yy / det, -xy / det, xx / det], c.weight as f64)
        })
        .collect();
    let total: f64 = points
        .iter()
        .map(|p| {
            let sum: f64 = prec
                .iter()
                .map(|(m, i, w)| {
                    let (dx, dy) = (p.x as f64 - m[0], p.y as f64 - m[1]);
                    let d = i[0] * dx * dx + 2.0 * i[1] * dx * dy + i[2] * dy * dy;
                    w * log_sigmoid((d - tau) / s)
                })
                .sum();
            // -log(1 - exp(sum)), sum <= 0; capped so one uncovered point cannot dominate.
            let cover = 1.0 - sum.min(0.0).exp();
            (-cover.max(1e-12).ln()).min(1.0)
        })
        .sum();
    (total / points.len() as f64).min(1.0)
}

/// Runs the trials of `spec`, calling `on_trial(k, trial, seen)` after each.
fn run(spec: &Spec, mut on_trial: impl FnMut(usize, &Trial, Vec<Seen>)) -> Result<(), String> {
    let tau = shared_types::chi2_2(spec.config.ipc.rho);
    let smoothing = match &spec.kind {
        ProviderKind::Model(p) => gmipc_ipc::persist::load_info(p).map(|i| i.smoothing).unwrap_or(1.0),
        _ => 1.0,
    };
    // Closed loop, the tested provider is the driver; open loop it only answers the oracle's maps.
    let mut tested =
        if spec.open_loop { Some(Provider::new(spec.kind.clone(), &spec.config)?) } else { None };
    let driver = if spec.open_loop { ProviderKind::Oracle } else { spec.kind.clone() };
    let mut driver = Provider::new(driver, &spec.config)?;
    for k in 0..spec.trials {
        let seed = spec.seed + k as u64;
        let scene = Scene::generate(spec.scenario, seed);
        let compute = Compute::new(ComputePolicy::Cpu).map_err(|e| e.to_string())?;
        let mut seen = Vec::new();
        let obstacles =
            std::rc::Rc::new(scene.obstacles.iter().flat_map(|o| o.footprint()).collect::<Vec<_>>());
        let trial = run_trial_with(
            scene.clone(),
            &spec.config,
            &mut driver,
            compute,
            seed,
            |_, u| u,
            |sim, s| {
                if s.truth_points.is_empty() {
                    return;
                }
                let components = match &mut tested {
                    Some(t) => t.mixture(s.map, s.cells, Some((s.truth, s.truth_points))).active().to_vec(),
                    None => s.mixture.active().to_vec(),
                };
                let footprint: Vec<_> =
                    sim.visible().iter().flat_map(|&i| scene.obstacles[i].footprint()).collect();
                seen.push(Seen {
                    inclusion: inclusion_rate(&components, s.truth_points, tau),
                    loss: clipped_inclusion_loss(&components, s.truth_points, tau, smoothing),
                    footprint_area: sim.truth().area(sim.visible()),
                    footprint,
                    components,
                    obstacles: obstacles.clone(),
                    perceived: shared_types::heights::any_occupied(s.cells),
                });
            },
        );
        on_trial(k, &trial, seen);
    }
    Ok(())
}

/// Table I's figures, trial by trial.
#[derive(Default)]
struct ValidityAcc {
    all: Vec<f64>,
    finals: Vec<f64>,
    compact: Vec<f64>,
    ratio: Vec<f64>,
    precision: Vec<f64>,
    union_se: Vec<f64>,
    trial_loss: Vec<f64>,
    trial_miss: Vec<f64>,
    outcomes: Vec<gmipc_sim::record::Outcome>,
    /// Invalid steps by cause: nothing served, served but none of V_t covered, partly covered.
    invalid: [usize; 3],
    /// Inclusion of the steps whose map had an occupied cell.
    perceived: Vec<f64>,
    /// Every AREA_STRIDE-th step: union (clipped to the arena) over the V_t footprint area,
    /// and the fraction of the union outside every footprint.
    ratio_all: Vec<f64>,
    spurious_all: Vec<f64>,
    /// Per sampled step: trial, step, inclusion, V_t footprint (m^2), union (m^2), spurious
    /// fraction, components served.
    rows: Vec<[f64; 7]>,
    /// Per trial: valid steps, steps.
    per_trial: Vec<[usize; 2]>,
}

/// Columns of `validity_steps.csv` (the rows of ValidityAcc).
pub const STEP_COLUMNS: [&str; 7] =
    ["trial", "step", "inclusion", "footprint_m2", "union_m2", "spurious_fraction", "components"];

/// The q-quantile (nearest rank) of `v`, or None (null) when it is empty.
fn quantile(v: &[f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    Some(s[((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1])
}

/// validity.json's figures and the sampled steps behind its all-steps area figures (the rows
/// of validity_steps.csv, `STEP_COLUMNS`).
#[derive(Debug, Clone)]
pub struct Validity {
    pub report: ValidityReport,
    pub area_steps: Vec<[f64; 7]>,
}

impl ValidityAcc {
    fn add(&mut self, compute: &mut Compute, tau: f64, trial: &Trial, seen: &[Seen]) -> Result<(), String> {
        if let Some(last) = seen.last() {
            self.finals.push(last.inclusion);
            let a = step_areas(compute, &last.components, tau, &last.footprint, last.inclusion, SAMPLES)
                .map_err(|e| format!("union area: {e}"))?;
            self.compact.push(a.compactness);
            self.ratio.push(a.area_ratio);
            self.precision.push(a.precision);
            if a.union > 0.0 {
                self.union_se.push(a.union_se / a.union);
            }
            self.trial_loss.push(mean(&seen.iter().map(|s| s.loss).collect::<Vec<_>>()));
            self.trial_miss.push(1.0 - mean(&seen.iter().map(|s| s.inclusion).collect::<Vec<_>>()));
        }
        self.all.extend(seen.iter().map(|s| s.inclusion));
        let valid = seen.iter().filter(|s| s.inclusion >= VALID_INCLUSION).count();
        self.per_trial.push([valid, seen.len()]);
        self.perceived.extend(seen.iter().filter(|s| s.perceived).map(|s| s.inclusion));
        let last = seen.len().saturating_sub(1);
        for (i, s) in seen.iter().enumerate().filter(|(i, _)| i % AREA_STRIDE == 0 || *i == last) {
            let (union, spurious) = clipped_union(compute, &s.components, tau, &s.obstacles, STEP_SAMPLES)
                .map_err(|e| format!("union area at step {i}: {e}"))?;
            if s.footprint_area > 0.0 {
                self.ratio_all.push(union / s.footprint_area);
                self.spurious_all.push(spurious);
            }
            let trial = self.outcomes.len() as f64;
            let n = s.components.len() as f64;
            self.rows.push([trial, i as f64, s.inclusion, s.footprint_area, union, spurious, n]);
        }
        for s in seen.iter().filter(|s| s.inclusion < VALID_INCLUSION) {
            self.invalid[if s.components.is_empty() {
                0
            } else if s.inclusion == 0.0 {
                1
            } else {
                2
            }] += 1;
        }
        self.outcomes.push(trial.result.status);
        Ok(())
    }

    fn doc(&self, spec: &Spec) -> Validity {
        let valid = |v: &[f64]| v.iter().filter(|&&r| r >= VALID_INCLUSION).count();
        let (all, finals) = (&self.all, &self.finals);
        let (va, vf) = (valid(all), valid(finals));
        let m = self.trial_loss.len().max(1) as f64;
        let hoeffding = ((1.0 / LEMMA1_DELTA).ln() / (2.0 * m)).sqrt();
        let pct = |k: usize, n: usize| 100.0 * k as f64 / n.max(1) as f64;
        let report = ValidityReport {
            model: spec.kind.to_string(),
            scenario: spec.scenario.as_str().into(),
            seed: spec.seed,
            driver: if spec.open_loop { "oracle" } else { "model" }.into(),
            inclusion_final: mean(finals),
            inclusion_all: mean(all),
            valid_steps_final_pct: pct(vf, finals.len()),
            valid_steps_all_pct: pct(va, all.len()),
            valid_steps_final_pct_wilson95: wilson(vf, finals.len()).map(|v| 100.0 * v),
            valid_steps_all_pct_wilson95: wilson(va, all.len()).map(|v| 100.0 * v),
            valid_steps_all_pct_trials95: group_bootstrap(&self.per_trial, BOOTSTRAP_RESAMPLES)
                .map(|v| 100.0 * v),
            invalid_steps_by_trial: self.per_trial.iter().map(|t| t[1] - t[0]).collect(),
            invalid_steps: InvalidSteps {
                nothing_served: self.invalid[0],
                none_covered: self.invalid[1],
                partly_covered: self.invalid[2],
            },
            inclusion_perceived: mean(&self.perceived),
            valid_steps_perceived_pct: pct(valid(&self.perceived), self.perceived.len()),
            steps_nothing_perceived: all.len() - self.perceived.len(),
            area_ratio_all_median: quantile(&self.ratio_all, 0.5),
            area_ratio_all_mean: mean_or_null(&self.ratio_all),
            area_ratio_all_p90: quantile(&self.ratio_all, 0.9),
            spurious_area_fraction_all_mean: mean_or_null(&self.spurious_all),
            area_all_steps: self.ratio_all.len(),
            area_all_stride: AREA_STRIDE,
            area_all_samples: STEP_SAMPLES,
            compactness_final_mean: mean(&self.compact),
            compactness_final_std: std(&self.compact),
            area_ratio_final_mean: mean(&self.ratio),
            precision_final_mean: mean(&self.precision),
            union_area_relative_se_max: self.union_se.iter().cloned().fold(0.0, f64::max),
            area_samples: SAMPLES,
            lemma1: Lemma1 {
                delta: LEMMA1_DELTA,
                trials: self.trial_loss.len(),
                empirical_clipped_inclusion_loss: mean(&self.trial_loss),
                bound: mean(&self.trial_loss) + hoeffding,
                measured_miscoverage: mean(&self.trial_miss),
            },
            trials: spec.trials,
            steps: all.len(),
            outcomes: self.outcomes.clone(),
        };
        Validity { report, area_steps: self.rows.clone() }
    }
}

/// Table IV's solved confidences, trial by trial.
#[derive(Default)]
struct ConfidenceAcc {
    solved: Vec<f64>,
}

impl ConfidenceAcc {
    fn add(&mut self, compute: &mut Compute, seen: &[Seen]) -> Result<(), String> {
        for s in seen.iter().step_by(CONFIDENCE_STRIDE) {
            let target = CONFIDENCE_AREA_FACTOR * s.footprint_area;
            self.solved.push(
                solved_confidence(compute, &s.components, target, CONFIDENCE_SAMPLES)
                    .map_err(|e| format!("union area: {e}"))?,
            );
        }
        Ok(())
    }

    fn doc(&self, spec: &Spec) -> ConfidenceReport {
        ConfidenceReport {
            model: spec.kind.to_string(),
            scenario: spec.scenario.as_str().into(),
            seed: spec.seed,
            solved_confidence_mean: mean(&self.solved),
            solved_confidence_std: std(&self.solved),
            area_factor: CONFIDENCE_AREA_FACTOR,
            step_stride: CONFIDENCE_STRIDE,
            steps: self.solved.len(),
            trials: spec.trials,
        }
    }
}

/// validity.json and confidence.json from the same trials (either may be skipped).
fn validity_confidence(
    spec: &Spec,
    compute: &mut Compute,
    mut progress: impl FnMut(usize, &Trial),
    want: [bool; 2],
) -> Result<(Validity, ConfidenceReport), String> {
    let tau = shared_types::chi2_2(spec.config.ipc.rho);
    let (mut v, mut c) = (ValidityAcc::default(), ConfidenceAcc::default());
    let mut error = None;
    run(spec, |k, trial, seen| {
        if error.is_none() {
            let r = (|| {
                if want[0] {
                    v.add(compute, tau, trial, &seen)?;
                }
                if want[1] {
                    c.add(compute, &seen)?;
                }
                Ok::<(), String>(())
            })();
            error = r.err();
        }
        progress(k, trial);
    })?;
    if let Some(e) = error {
        return Err(e);
    }
    Ok((v.doc(spec), c.doc(spec)))
}

/// validity.json (issue 8 item 4).
pub fn validity(
    spec: &Spec,
    compute: &mut Compute,
    progress: impl FnMut(usize, &Trial),
) -> Result<Validity, String> {
    Ok(validity_confidence(spec, compute, progress, [true, false])?.0)
}

/// confidence.json: the rho at which the union has CONFIDENCE_AREA_FACTOR times the visible
/// footprint area, averaged over every CONFIDENCE_STRIDE-th step with V_t of every trial.
pub fn confidence(
    spec: &Spec,
    compute: &mut Compute,
    progress: impl FnMut(usize, &Trial),
) -> Result<ConfidenceReport, String> {
    Ok(validity_confidence(spec, compute, progress, [false, true])?.1)
}

/// Both from one set of trials.
pub fn validity_and_confidence(
    spec: &Spec,
    compute: &mut Compute,
    progress: impl FnMut(usize, &Trial),
) -> Result<(Validity, ConfidenceReport), String> {
    validity_confidence(spec, compute, progress, [true, true])
}

/// Columns of `nav_trials.csv` (`Nav::rows`: one per trial, in seed order; efficiency is NaN for
/// a trial that did not reach the goal).
pub const NAV_COLUMNS: [&str; 6] =
    ["seed", "outcome", "steps", "path_length_m", "efficiency", "fallback_steps"];

/// nav.json's figures and the trial rows behind them.
#[derive(Debug, Clone)]
pub struct Nav {
    pub report: NavReport,
    pub rows: Vec<TrialResult>,
}

/// nav.json: success = goal within 500 steps without collision.
pub fn nav(spec: &Spec, mut progress: impl FnMut(usize, &Trial)) -> Result<Nav, String> {
    let (mut rows, mut ctrl) = (Vec::new(), Vec::new());
    run(spec, |k, trial, _| {
        ctrl.extend(trial.ctrl_ms.iter().copied());
        rows.push(trial.result.clone());
        progress(k, trial);
    })?;
    // Every figure but the control time is a function of the trial rows.
    let reached: Vec<&TrialResult> = rows.iter().filter(|r| r.success).collect();
    let success = reached.len();
    let steps: Vec<f64> = reached.iter().map(|r| r.steps as f64).collect();
    let length: Vec<f64> = reached.iter().map(|r| r.path_length_m).collect();
    let efficiency: Vec<f64> = rows.iter().filter_map(|r| r.path_efficiency).collect();
    let collisions = rows.iter().filter(|r| r.collided).count();
    let timeouts = rows.iter().filter(|r| !r.success && !r.collided).count();
    let fallbacks = rows.iter().map(|r| r.fallback_steps as usize).sum();
    let n = spec.trials;
    let report = NavReport {
        model: spec.kind.to_string(),
        scenario: spec.scenario.as_str().into(),
        seed: spec.seed,
        trials: n,
        success_rate: success as f64 / n.max(1) as f64,
        success_rate_wilson95: wilson(success, n),
        steps_mean: mean_or_null(&steps),
        path_length_mean_m: mean_or_null(&length),
        efficiency_mean: mean_or_null(&efficiency),
        ctrl_ms_mean: mean(&ctrl),
        collisions,
        collision_rate_wilson95: wilson(collisions, n),
        timeouts,
        fallback_steps: fallbacks,
        note: "steps, path length and efficiency over successful trials; ctrl_ms = mixture provider + MPC per step; fallback_steps: fallback steps (braking, or retracing the path) over all trials".into(),
    };
    Ok(Nav { report, rows })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clipped_loss_is_small_inside_and_one_far_outside() {
        let c = [Component { mean: [0.0, 0.0], cov: [0.01, 0.0, 0.01], weight: 1.0 }];
        let inside = [Point2 { x: 0.0, y: 0.0 }];
        let far = [Point2 { x: 3.0, y: 0.0 }];
        let tau = 5.991;
        assert!(clipped_inclusion_loss(&c, &inside, tau, 0.5) < 1e-4);
        assert_eq!(clipped_inclusion_loss(&c, &far, tau, 0.5), 1.0);
        assert_eq!(clipped_inclusion_loss(&[], &far, tau, 0.5), 1.0);
        // It bounds the hard miscoverage of a half-covered set from above.
        let half = [inside[0], far[0]];
        assert!(clipped_inclusion_loss(&c, &half, tau, 0.5) >= 1.0 - inclusion_rate(&c, &half, tau));
    }
}
