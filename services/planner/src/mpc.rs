//! Paper eq. (18) as a sequence of convex QPs (the QP itself: crate::qp), with the guide, the
//! memory of recent ellipses and the braking fallback around it. A robot that has braked for
//! `RETRACE_AFTER` steps in a row drives back along its own path for `RETRACE_STEPS` steps.

use std::collections::VecDeque;
use std::time::Instant;

use shared_types::config::{Config, GammaMode, PlannerConfig};
use shared_types::{ARENA_HALF, Command, Component, Mixture, PlanStatus, RobotState, Stamp, chi2_2};

use crate::ellipse::Ellipse;
use crate::gamma::adaptive_gamma;
use crate::guide::Guide;
use crate::qp::{Qp, sizes};

/// A slack above this counts as active (the step is "relaxed").
const SLACK_ACTIVE: f64 = 1e-4;
/// Braking fallbacks in a row before the robot retraces its path, and the steps it retraces.
/// Why: a robot whose sets have grown over it (it stands where the contract says an obstacle
/// may be, and has not collided) can find no move that enters no set deeper; braking then
/// changes nothing (the view, the map and the sets stay), so it stood until the trial timed
/// out (a corridor between two shelves, docs/RESULTS.md, session 25). The path it drove is free
/// (the obstacles are static), so driving back along it is safe whatever the sets say, and
/// turns the camera.
pub const RETRACE_AFTER: u32 = 10;
pub const RETRACE_STEPS: u32 = 20;
/// Positions of the path kept for retracing.
const TRAIL_MAX: usize = 1000;

/// The planner's answer for one control step.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub velocity: [f64; 2],
    pub status: PlanStatus,
    pub gamma: f64,
    /// Sequential-QP iterations run.
    pub iterations: u32,
    /// Interior-point iterations of clarabel, over every QP of the step.
    pub solver_iterations: u32,
    /// Ellipses turned into barriers.
    pub ellipses: usize,
    /// Largest barrier slack of the final iteration (units of h).
    pub max_slack: f64,
    pub solve_ns: u64,
    /// Parts of solve_ns: the guide's search, linearising the barrier rows, and the QP solves
    /// (data update and clarabel), over every SQP iteration.
    pub guide_ns: u64,
    pub linearise_ns: u64,
    pub qp_ns: u64,
    /// Predicted positions x_1..x_N of the final iteration (empty on fallback).
    pub predicted: Vec<[f64; 2]>,
    /// Why the step fell back, if it did.
    pub reason: Option<String>,
    /// The point the MPC tracked this step (the goal, or the guide's carrot).
    pub target: [f64; 2],
}

pub struct Planner {
    cfg: PlannerConfig,
    n: usize,
    dt: f64,
    vmax: f64,
    radius: f64,
    tau: f64,
    /// One QP per slot count (crate::qp::sizes), smallest first.
    qps: Vec<Qp>,
    previous: Option<Vec<[f64; 2]>>,
    fallbacks: u64,
    guide: Guide,
    /// Barrier slots M.
    m: usize,
    /// The ellipses of recent steps, newest last.
    memory: VecDeque<Vec<Ellipse>>,
    /// Ellipses older than the memory, kept while the robot is near them and does not see
    /// them, newest last.
    near: Vec<Ellipse>,
    /// Half the camera's horizontal field of view (rad) and its nearest range (m).
    half_fov: f64,
    range_min: f64,
    /// Where the robot has been in this trial, newest last (consecutive entries one step apart).
    trail: VecDeque<[f64; 2]>,
    goal: Option<[f64; 2]>,
    /// Braking fallbacks in a row, and retrace steps left.
    braked: u32,
    retrace_left: u32,
}

/// Whether the newer ellipse `c` stands for the older `e`: it covers `e`'s centre, and the robot
/// is inside `c` only where it is inside `e` too.
fn covers(c: &Ellipse, e: &Ellipse, x0: [f64; 2]) -> bool {
    c.contains(e.center) && (!c.contains(x0) || e.contains(x0))
}

/// Adds the ellipses of one older step that no ellipse already in `ellipses` stands for.
fn remember(ellipses: &mut Vec<Ellipse>, past: &[Ellipse], x0: [f64; 2]) {
    let newer = ellipses.len();
    for e in past {
        if !ellipses[..newer].iter().any(|c| covers(c, e, x0)) {
            ellipses.push(*e);
        }
    }
}

/// Whether `x0` is within `d` of the ellipse (inside it grown by `d` on both semi-axes).
fn within(e: &Ellipse, x0: [f64; 2], d: f64) -> bool {
    Ellipse { a: e.a + d, b: e.b + d, ..*e }.contains(x0)
}

/// What the camera sees from the robot's pose.
struct View {
    x0: [f64; 2],
    heading: f64,
    half_fov: f64,
    range_min: f64,
}

impl View {
    /// Whether the camera sees the ellipse's edge nearest the robot: the provider's output is
    /// then the word on it, so an ellipse kept for being near that it no longer serves there
    /// is dropped rather than outliving the memory.
    fn sees(&self, e: &Ellipse) -> bool {
        let d2 = |p: &[f64; 2]| (p[0] - self.x0[0]).powi(2) + (p[1] - self.x0[1]).powi(2);
        let Some(p) = e.boundary_points(32).min_by(|a, b| d2(a).total_cmp(&d2(b))) else {
            return false;
        };
        let (dx, dy) = (p[0] - self.x0[0], p[1] - self.x0[1]);
        let off = (dy.atan2(dx) - self.heading + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        dx.hypot(dy) >= self.range_min && off.abs() <= self.half_fov
    }
}

/// A 10 cm guide grid over the 10 m arena.
fn cfg_guide_cells() -> usize {
    100
}

impl Planner {
    pub fn new(config: &Config) -> Self {
        let cfg = config.planner.clone();
        let n = cfg.horizon as usize;
        let m = cfg.max_barriers as usize;
        let (dt, vmax) = (config.run.dt, config.robot.max_speed);
        let lim = ARENA_HALF - config.robot.radius;
        let qps = sizes(m).into_iter().map(|s| Qp::new(&cfg, n, s, dt, vmax, lim)).collect();
        Self {
            cfg,
            n,
            dt,
            vmax,
            // What the barriers keep clear of each ellipse.
            radius: config.robot.radius + config.planner.clearance_m,
            tau: chi2_2(config.ipc.rho),
            qps,
            previous: None,
            fallbacks: 0,
            guide: Guide::new(
                cfg_guide_cells(),
                config.planner.guide_kept_route_cost,
                config.planner.guide_sight_m,
            ),
            m,
            memory: VecDeque::new(),
            near: Vec::new(),
            half_fov: config.camera.hfov_deg.to_radians() / 2.0,
            range_min: config.camera.range_min,
            trail: VecDeque::new(),
            goal: None,
            braked: 0,
            retrace_left: 0,
        }
    }

    /// Steps that ended in the braking fallback so far.
    pub fn fallbacks(&self) -> u64 {
        self.fallbacks
    }

    /// Ellipses of the components worth a barrier (weight above the threshold).
    pub fn ellipses(&self, components: &[Component]) -> Vec<Ellipse> {
        components
            .iter()
            .filter(|c| (c.weight as f64) >= self.cfg.weight_threshold)
            .map(|c| Ellipse::from_component(c, self.tau, self.radius))
            .filter(|e| e.a.is_finite() && e.b.is_finite() && e.b > 0.0)
            .collect()
    }

    /// One control step from the robot state and the mixture of this step.
    pub fn plan(&mut self, robot: &RobotState, components: &[Component]) -> Plan {
        let x0 = robot.position.map(|v| v as f64);
        let goal = robot.goal.map(|v| v as f64);
        self.follow_trail(x0, goal);
        let current = self.ellipses(components);
        let near_m = self.cfg.memory_near_m;
        let view =
            View { x0, heading: robot.heading as f64, half_fov: self.half_fov, range_min: self.range_min };
        let keep = |e: &Ellipse| within(e, x0, near_m) && !view.sees(e);
        self.near.retain(keep);
        let mut ellipses = current.clone();
        // Remembered ellipses (obstacles out of view), newest first, each kept only when no
        // ellipse kept so far covers its centre: an obstacle seen for 15 steps leaves one copy,
        // not 15 that would crowd a current obstacle out of the barrier slots. An ellipse the
        // robot is inside covers only what the robot is inside too: its barrier keeps the robot
        // from going deeper, not out of a smaller obstacle within it (multi-sofa seed
        // 9,000,022 collided so).
        // Only newer ellipses replace an older one: those served together at one step (two
        // wings of one L) are all kept (mixed seed 9,000,028: the oracle collided so). The
        // ellipses kept for being near come last, as the oldest.
        for past in self.memory.iter().rev() {
            remember(&mut ellipses, past, x0);
        }
        for e in self.near.iter().rev() {
            remember(&mut ellipses, std::slice::from_ref(e), x0);
        }
        if self.cfg.memory_steps > 0 {
            self.memory.push_back(current);
            while self.memory.len() > self.cfg.memory_steps as usize {
                let Some(old) = self.memory.pop_front() else { break };
                for e in old.into_iter().filter(|e| near_m > 0.0 && keep(e)) {
                    self.near.retain(|n| !covers(&e, n, x0));
                    self.near.push(e);
                }
            }
            let excess = self.near.len().saturating_sub(2 * self.m);
            self.near.drain(..excess);
        }
        let gamma = match self.cfg.gamma_mode {
            GammaMode::Adaptive => adaptive_gamma(x0, &ellipses, &self.cfg),
            GammaMode::Fixed => self.cfg.gamma_fixed,
        };
        if self.retrace_left > 0 {
            self.fallbacks += 1;
            return self.retrace(x0, goal, gamma, "retracing".into());
        }
        let plan = self.plan_with(x0, goal, &ellipses, gamma);
        if plan.status != PlanStatus::Fallback {
            self.braked = 0;
            return plan;
        }
        self.braked += 1;
        if self.braked < RETRACE_AFTER || self.trail.len() < 2 {
            return plan;
        }
        self.braked = 0;
        self.retrace_left = RETRACE_STEPS;
        let why = format!("braked {RETRACE_AFTER} steps in a row ({})", plan.reason.unwrap_or_default());
        self.retrace(x0, goal, gamma, why)
    }

    /// Adds `x0` to the trail; a move longer than one step (a new trial, or a step the planner
    /// did not see, whose path between the two positions it does not know), or another goal,
    /// starts a new one.
    fn follow_trail(&mut self, x0: [f64; 2], goal: [f64; 2]) {
        let reach = self.vmax * self.dt + 1e-3;
        let finite = x0.iter().all(|v| v.is_finite());
        let mut from_last = self.trail.back().map(|p| (p[0] - x0[0]).hypot(p[1] - x0[1]));
        if !finite || from_last.is_some_and(|d| d > reach) || self.goal != Some(goal) {
            self.trail.clear();
            self.near.clear();
            (self.braked, self.retrace_left) = (0, 0);
            from_last = None;
        }
        self.goal = Some(goal);
        if finite && !from_last.is_some_and(|d| d < 1e-4) {
            self.trail.push_back(x0);
            if self.trail.len() > TRAIL_MAX {
                self.trail.pop_front();
            }
        }
    }

    /// One step back along the trail (to the position before this one): a fallback step, which
    /// the caller counts.
    fn retrace(&mut self, x0: [f64; 2], goal: [f64; 2], gamma: f64, why: String) -> Plan {
        let start = Instant::now();
        self.retrace_left = self.retrace_left.saturating_sub(1);
        self.previous = None;
        self.trail.pop_back();
        let Some(&p) = self.trail.back() else {
            self.retrace_left = 0;
            return Self::braking(goal, gamma, Some(format!("{why}; no path left to retrace")));
        };
        let (dx, dy) = (p[0] - x0[0], p[1] - x0[1]);
        // A recorded step is at most vmax dt long (up to rounding): never command more.
        let s = (self.vmax * self.dt / dx.hypot(dy).max(1e-12)).min(1.0);
        let mut plan = Self::braking(goal, gamma, Some(format!("{why}: driving back along the path")));
        plan.velocity = [dx * s / self.dt, dy * s / self.dt];
        plan.target = p;
        plan.solve_ns = start.elapsed().as_nanos() as u64;
        plan
    }

    /// A braking plan towards `goal`, not yet counted as a fallback.
    fn braking(goal: [f64; 2], gamma: f64, reason: Option<String>) -> Plan {
        Plan {
            velocity: [0.0; 2],
            status: PlanStatus::Fallback,
            gamma,
            iterations: 0,
            solver_iterations: 0,
            ellipses: 0,
            max_slack: 0.0,
            solve_ns: 0,
            guide_ns: 0,
            linearise_ns: 0,
            qp_ns: 0,
            predicted: Vec::new(),
            reason,
            target: goal,
        }
    }

    /// One message step: the command for a mixture (trace carried over).
    pub fn command(&mut self, mixture: &Mixture) -> (Command, Plan) {
        let mut trace = mixture.trace;
        trace.stamp(Stamp::PlannerReceive);
        let plan = self.plan(&mixture.robot, mixture.active());
        let command = Command {
            trace,
            velocity: plan.velocity.map(|v| v as f32),
            gamma: plan.gamma as f32,
            status: plan.status as u32,
            active_components: plan.ellipses as u32,
            qp_iterations: plan.iterations,
            solve_ns: plan.solve_ns,
            solver_iterations: plan.solver_iterations,
            reserved: 0,
        };
        (command, plan)
    }

    /// One control step with explicit ellipses and gamma.
    pub fn plan_with(&mut self, x0: [f64; 2], goal: [f64; 2], ellipses: &[Ellipse], gamma: f64) -> Plan {
        let start = Instant::now();
        let mut plan = Self::braking(goal, gamma, None);
        if !(x0.iter().chain(&goal).all(|v| v.is_finite()) && gamma.is_finite()) {
            return self.fall_back(plan, start, "non-finite robot state or gamma".into());
        }
        // The M closest ellipses within reach of the horizon; the rest cannot matter yet.
        let m = self.m;
        let reach = self.vmax * self.dt * self.n as f64 + 1.0;
        let mut chosen: Vec<(f64, Ellipse)> = ellipses
            .iter()
            .map(|e| ((x0[0] - e.center[0]).hypot(x0[1] - e.center[1]) - e.a, *e))
            .filter(|(d, _)| *d <= reach)
            .collect();
        chosen.sort_by(|a, b| a.0.total_cmp(&b.0));
        chosen.truncate(m);
        let chosen: Vec<Ellipse> = chosen.into_iter().map(|(_, e)| e).collect();
        plan.ellipses = chosen.len();

        // Track a point along a free path, not the goal itself, when the guide is on.
        let guide_start = Instant::now();
        let target = if self.cfg.guide_lookahead > 0.0 {
            self.guide.carrot(x0, goal, ellipses, self.cfg.guide_lookahead)
        } else {
            goal
        };
        plan.guide_ns = guide_start.elapsed().as_nanos() as u64;
        plan.target = target;
        // The smallest QP with a slot for every chosen ellipse.
        let cfg = &self.cfg;
        let Some(qp) = self.qps.iter_mut().find(|q| q.slots() >= chosen.len()) else {
            return self.fall_back(plan, start, "no QP holds that many barriers".into());
        };
        qp.set_start_and_goal(cfg, x0, target);
        let mut guess = initial_guess(self.previous.as_deref(), x0, target, self.vmax * self.dt, self.n);
        let (mut u, mut failure) = ([0.0; 2], None);
        for it in 0..cfg.sqp_iterations {
            let t = Instant::now();
            qp.linearise(x0, &guess, &chosen, gamma);
            let t2 = Instant::now();
            let (solved, iterations) = qp.solve();
            plan.linearise_ns += (t2 - t).as_nanos() as u64;
            plan.qp_ns += t2.elapsed().as_nanos() as u64;
            plan.iterations = it + 1;
            plan.solver_iterations += iterations;
            if let Err(e) = solved {
                failure = Some(e);
                break;
            }
            let z = qp.solution();
            u = [z[0], z[1]];
            plan.max_slack = qp.max_slack(z, chosen.len());
            guess = qp.positions(z);
        }
        if let Some(why) = failure {
            return self.fall_back(plan, start, why);
        }
        if plan.max_slack > self.cfg.slack_bound {
            let why = format!("barrier slack {:.3} above the bound {}", plan.max_slack, self.cfg.slack_bound);
            return self.fall_back(plan, start, why);
        }
        let speed = u[0].hypot(u[1]);
        // The cone holds |u| <= v_max up to solver tolerance; never send more.
        let scale = if speed > self.vmax { self.vmax / speed } else { 1.0 };
        plan.velocity = [u[0] * scale, u[1] * scale];
        plan.status = if plan.max_slack > SLACK_ACTIVE { PlanStatus::Relaxed } else { PlanStatus::Solved };
        plan.predicted = guess.clone();
        self.previous = Some(guess);
        plan.solve_ns = start.elapsed().as_nanos() as u64;
        plan
    }

    fn fall_back(&mut self, mut plan: Plan, start: Instant, reason: String) -> Plan {
        self.fallbacks += 1;
        self.previous = None;
        plan.velocity = [0.0; 2];
        plan.status = PlanStatus::Fallback;
        plan.reason = Some(reason);
        plan.solve_ns = start.elapsed().as_nanos() as u64;
        plan
    }
}

/// Linearisation points x_1..x_N: the last plan shifted by one step, else a straight run
/// towards the goal at full speed (`step` per step at most).
fn initial_guess(
    previous: Option<&[[f64; 2]]>,
    x0: [f64; 2],
    goal: [f64; 2],
    step: f64,
    n: usize,
) -> Vec<[f64; 2]> {
    if let Some(prev) = previous.filter(|p| !p.is_empty()) {
        let mut g: Vec<[f64; 2]> = prev.iter().skip(1).copied().collect();
        g.push(prev[prev.len() - 1]);
        return g;
    }
    let (dx, dy) = (goal[0] - x0[0], goal[1] - x0[1]);
    let d = dx.hypot(dy).max(1e-9);
    let step = step.min(d / n as f64);
    (1..=n).map(|k| [x0[0] + dx / d * step * k as f64, x0[1] + dy / d * step * k as f64]).collect()
}

impl shared_types::stage::PlannerRole for Planner {
    fn plan(&mut self, mixture: &Mixture) -> (Command, Option<String>) {
        let (command, plan) = self.command(mixture);
        let note = (plan.status == PlanStatus::Fallback).then(|| {
            let reason = plan.reason.unwrap_or_default();
            let what = if plan.velocity == [0.0; 2] { "braking" } else { "retracing" };
            format!("step {}: fallback, {what} ({reason})", mixture.trace.seq)
        });
        (command, note)
    }
}
