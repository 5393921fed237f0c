//! Paper eq. (18) as a sequence of convex QPs. Decision vector z = [u_0..u_{N-1}, x_1..x_N,
//! s_(1,1)..s_(N,M)]: inputs, predicted positions, one barrier slack per step and ellipse slot.
//!
//! Rows (clarabel form A z + s = b, s in the cone):
//!   zero cone   x_{k+1} - x_k - dt u_k = 0                          (2N)
//!   nonneg      arena bounds on every x_k                           (4N)
//!               DCBF, linearised at the previous solution:
//!               h(x_{k+1}) - (1 - gamma) h(x_k) + s_(k+1,i) >= 0     (N M)
//!               s >= 0                                              (N M)
//!   SOC         |u_k| <= v_max                                      (3 each, N)
//! M = planner.max_barriers slots always exist; an unused slot has zero coefficients, so the pattern
//! never changes and clarabel's data is updated in place between iterations and steps.

use std::collections::VecDeque;
use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT,
    SolverStatus, SupportedConeT, ZeroConeT,
};
use shared_types::config::{Config, GammaMode, PlannerConfig};
use shared_types::{Command, Component, Mixture, PlanStatus, RobotState, Stamp, Trace};

use crate::ellipse::{Ellipse, chi2_2};
use crate::gamma::adaptive_gamma;
use crate::guide::Guide;
use crate::pattern::Pattern;

/// A slack above this counts as active (the step is "relaxed").
const SLACK_ACTIVE: f64 = 1e-4;
/// Robots keep this far inside the arena border (m).
const ARENA_HALF: f64 = 5.0;

/// The planner's answer for one control step.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub velocity: [f64; 2],
    pub status: PlanStatus,
    pub gamma: f64,
    /// Sequential-QP iterations run.
    pub iterations: u32,
    /// Ellipses turned into barriers.
    pub ellipses: usize,
    /// Largest barrier slack of the final iteration (units of h).
    pub max_slack: f64,
    pub solve_ns: u64,
    /// Predicted positions x_1..x_N of the final iteration (empty on fallback).
    pub predicted: Vec<[f64; 2]>,
    /// Why the step fell back, if it did.
    pub reason: Option<String>,
    /// The point the MPC tracked this step (the goal, or the guide's carrot).
    pub target: [f64; 2],
}

/// Entry ids of one DCBF row.
#[derive(Clone, Copy)]
struct BarrierRow {
    next: [usize; 2],
    prev: Option<[usize; 2]>,
}

pub struct Planner {
    cfg: PlannerConfig,
    n: usize,
    dt: f64,
    vmax: f64,
    radius: f64,
    tau: f64,
    pattern: Pattern,
    values: Vec<f64>,
    csc: Vec<f64>,
    b: Vec<f64>,
    q: Vec<f64>,
    rows: Vec<BarrierRow>,
    barrier_row0: usize,
    solver: DefaultSolver<f64>,
    previous: Option<Vec<[f64; 2]>>,
    fallbacks: u64,
    guide: Guide,
    /// Barrier slots M.
    m: usize,
    /// The ellipses of recent steps, newest last.
    memory: VecDeque<Vec<Ellipse>>,
}

/// A 10 cm guide grid over the 10 m arena.
fn cfg_guide_cells() -> usize {
    100
}

fn settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .max_iter(100)
        .build()
        .expect("static clarabel settings are valid")
}

impl Planner {
    pub fn new(config: &Config) -> Self {
        let cfg = config.planner.clone();
        let n = cfg.horizon as usize;
        let m = cfg.max_barriers as usize;
        let (nu, nx) = (2 * n, 2 * n);
        let vars = nu + nx + n * m;
        let u = |k: usize, d: usize| 2 * k + d;
        let x = |k: usize, d: usize| nu + 2 * (k - 1) + d; // k in 1..=n
        let s = |k: usize, i: usize| nu + nx + (k - 1) * m + i;
        let rows_total = 2 * n + 4 * n + 2 * n * m + 3 * n;
        let mut p = Pattern::new(rows_total, vars);
        let mut values = Vec::new();
        let mut push = |p: &mut Pattern, r, c, v: f64| {
            let id = p.add(r, c);
            values.push(v);
            id
        };
        let dt = config.run.dt;
        let mut row = 0;
        for k in 0..n {
            for d in 0..2 {
                push(&mut p, row, x(k + 1, d), 1.0);
                if k > 0 {
                    push(&mut p, row, x(k, d), -1.0);
                }
                push(&mut p, row, u(k, d), -dt);
                row += 1;
            }
        }
        for k in 1..=n {
            for d in 0..2 {
                push(&mut p, row, x(k, d), 1.0);
                push(&mut p, row + 1, x(k, d), -1.0);
                row += 2;
            }
        }
        let barrier_row0 = row;
        let mut rows = Vec::with_capacity(n * m);
        for k in 0..n {
            for i in 0..m {
                let next = [push(&mut p, row, x(k + 1, 0), 0.0), push(&mut p, row, x(k + 1, 1), 0.0)];
                let prev =
                    (k > 0).then(|| [push(&mut p, row, x(k, 0), 0.0), push(&mut p, row, x(k, 1), 0.0)]);
                push(&mut p, row, s(k + 1, i), -1.0);
                rows.push(BarrierRow { next, prev });
                row += 1;
            }
        }
        for k in 1..=n {
            for i in 0..m {
                push(&mut p, row, s(k, i), -1.0);
                row += 1;
            }
        }
        for k in 0..n {
            push(&mut p, row + 1, u(k, 0), -1.0);
            push(&mut p, row + 2, u(k, 1), -1.0);
            row += 3;
        }
        debug_assert_eq!(row, rows_total);
        p.finish();

        let mut pdiag = vec![0.0; vars];
        for k in 0..n {
            pdiag[u(k, 0)] = 2.0 * cfg.input_weight;
            pdiag[u(k, 1)] = 2.0 * cfg.input_weight;
        }
        for k in 1..=n {
            let w = if k == n { cfg.terminal_weight } else { cfg.goal_weight };
            pdiag[x(k, 0)] = 2.0 * w;
            pdiag[x(k, 1)] = 2.0 * w;
        }
        for k in 1..=n {
            for i in 0..m {
                pdiag[s(k, i)] = 2.0 * cfg.slack_quadratic;
            }
        }
        let pmat = CscMatrix::new(vars, vars, (0..=vars).collect(), (0..vars).collect(), pdiag);
        let vmax = config.robot.max_speed;
        let mut b = vec![0.0; rows_total];
        let lim = ARENA_HALF - config.robot.radius;
        for r in 0..4 * n {
            b[2 * n + r] = lim;
        }
        for i in 0..n * m {
            b[barrier_row0 + i] = 1.0;
        }
        for k in 0..n {
            b[barrier_row0 + 2 * n * m + 3 * k] = vmax;
        }
        let mut q = vec![0.0; vars];
        for k in 1..=n {
            for i in 0..m {
                q[s(k, i)] = cfg.slack_linear;
            }
        }
        let cones: Vec<SupportedConeT<f64>> = [ZeroConeT(2 * n), NonnegativeConeT(4 * n + 2 * n * m)]
            .into_iter()
            .chain((0..n).map(|_| SecondOrderConeT(3)))
            .collect();
        let amat = p.matrix(&values);
        let solver = DefaultSolver::new(&pmat, &q, &amat, &b, &cones, settings())
            .expect("the planner's QP structure is valid by construction");
        let csc = vec![0.0; p.len()];
        Self {
            cfg,
            n,
            dt,
            vmax,
            radius: config.robot.radius,
            tau: chi2_2(config.ipc.rho),
            pattern: p,
            values,
            csc,
            b,
            q,
            rows,
            barrier_row0,
            solver,
            previous: None,
            fallbacks: 0,
            guide: Guide::new(cfg_guide_cells()),
            m,
            memory: VecDeque::new(),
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
        let current = self.ellipses(components);
        let mut ellipses = current.clone();
        // Remembered ellipses (obstacles out of view), newest first, each kept only when no
        // ellipse kept so far covers its centre: an obstacle seen for 15 steps leaves one copy,
        // not 15 that would crowd a current obstacle out of the barrier slots.
        for past in self.memory.iter().rev() {
            for e in past {
                if !ellipses.iter().any(|c| c.contains(e.center)) {
                    ellipses.push(*e);
                }
            }
        }
        if self.cfg.memory_steps > 0 {
            self.memory.push_back(current);
            while self.memory.len() > self.cfg.memory_steps as usize {
                self.memory.pop_front();
            }
        }
        let gamma = match self.cfg.gamma_mode {
            GammaMode::Adaptive => adaptive_gamma(x0, &ellipses, &self.cfg),
            GammaMode::Fixed => self.cfg.gamma_fixed,
        };
        self.plan_with(x0, goal, &ellipses, gamma)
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
        };
        (command, plan)
    }

    /// The command for a step whose input could not be trusted: stand still.
    pub fn hold(trace: &Trace) -> Command {
        let mut trace = *trace;
        trace.stamp(Stamp::PlannerReceive);
        Command { trace, status: PlanStatus::Hold as u32, ..Default::default() }
    }

    /// One control step with explicit ellipses and gamma.
    pub fn plan_with(&mut self, x0: [f64; 2], goal: [f64; 2], ellipses: &[Ellipse], gamma: f64) -> Plan {
        let start = Instant::now();
        let mut plan = Plan {
            velocity: [0.0; 2],
            status: PlanStatus::Fallback,
            gamma,
            iterations: 0,
            ellipses: 0,
            max_slack: 0.0,
            solve_ns: 0,
            predicted: Vec::new(),
            reason: None,
            target: goal,
        };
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
        let target = if self.cfg.guide_lookahead > 0.0 {
            self.guide.carrot(x0, goal, ellipses, self.cfg.guide_lookahead)
        } else {
            goal
        };
        plan.target = target;
        self.set_start_and_goal(x0, target);
        let mut guess = self.initial_guess(x0, target);
        for it in 0..self.cfg.sqp_iterations {
            self.linearise(x0, &guess, &chosen, gamma);
            if let Err(e) = self.push_data() {
                return self.fall_back(plan, start, format!("solver data update failed: {e}"));
            }
            self.solver.solve();
            plan.iterations = it + 1;
            let status = self.solver.solution.status;
            if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
                return self.fall_back(plan, start, format!("QP status {status:?}"));
            }
            let z = &self.solver.solution.x;
            if z.iter().any(|v| !v.is_finite()) {
                return self.fall_back(plan, start, "non-finite QP solution".into());
            }
            guess = (0..self.n).map(|k| [z[2 * self.n + 2 * k], z[2 * self.n + 2 * k + 1]]).collect();
        }
        let z = &self.solver.solution.x;
        let slack0 = 4 * self.n;
        plan.max_slack = (0..self.n)
            .flat_map(|k| (0..chosen.len()).map(move |i| slack0 + k * m + i))
            .map(|i| z[i])
            .fold(0.0, f64::max);
        if plan.max_slack > self.cfg.slack_bound {
            let why = format!("barrier slack {:.3} above the bound {}", plan.max_slack, self.cfg.slack_bound);
            return self.fall_back(plan, start, why);
        }
        let u = [z[0], z[1]];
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

    fn set_start_and_goal(&mut self, x0: [f64; 2], goal: [f64; 2]) {
        self.b[0] = x0[0];
        self.b[1] = x0[1];
        let n = self.n;
        for k in 1..=n {
            let w = if k == n { self.cfg.terminal_weight } else { self.cfg.goal_weight };
            self.q[2 * n + 2 * (k - 1)] = -2.0 * w * goal[0];
            self.q[2 * n + 2 * (k - 1) + 1] = -2.0 * w * goal[1];
        }
    }

    /// Linearisation points x_1..x_N: the last plan shifted by one step, else a straight run
    /// towards the goal at full speed.
    fn initial_guess(&self, x0: [f64; 2], goal: [f64; 2]) -> Vec<[f64; 2]> {
        if let Some(prev) = &self.previous {
            let mut g: Vec<[f64; 2]> = prev.iter().skip(1).copied().collect();
            g.push(*prev.last().unwrap());
            return g;
        }
        let (dx, dy) = (goal[0] - x0[0], goal[1] - x0[1]);
        let d = dx.hypot(dy).max(1e-9);
        let step = (self.vmax * self.dt).min(d / self.n as f64);
        (1..=self.n).map(|k| [x0[0] + dx / d * step * k as f64, x0[1] + dy / d * step * k as f64]).collect()
    }

    fn linearise(&mut self, x0: [f64; 2], guess: &[[f64; 2]], ellipses: &[Ellipse], gamma: f64) {
        for k in 0..self.n {
            for i in 0..self.m {
                // A set the robot is already inside (possible only where it is too large: the
                // robot has not collided) can be left but not entered deeper: h(x_{k+1}) >=
                // h(x_k). The decay (1 - gamma) h would demand an escape faster than the robot
                // can drive, and braking there forever helps no one.
                let keep = match ellipses.get(i) {
                    Some(e) if e.h(x0) < 0.0 => 1.0,
                    _ => 1.0 - gamma,
                };
                let slot = k * self.m + i;
                let row = self.rows[slot];
                let r = self.barrier_row0 + slot;
                let Some(e) = ellipses.get(i) else {
                    for id in row.next.into_iter().chain(row.prev.into_iter().flatten()) {
                        self.values[id] = 0.0;
                    }
                    self.b[r] = 1.0;
                    continue;
                };
                let xn = guess[k];
                let (hn, gn) = (e.h(xn), e.grad(xn));
                self.values[row.next[0]] = -gn[0];
                self.values[row.next[1]] = -gn[1];
                let mut rhs = hn - gn[0] * xn[0] - gn[1] * xn[1];
                match row.prev {
                    None => rhs -= keep * e.h(x0),
                    Some(ids) => {
                        let xp = guess[k - 1];
                        let (hp, gp) = (e.h(xp), e.grad(xp));
                        self.values[ids[0]] = keep * gp[0];
                        self.values[ids[1]] = keep * gp[1];
                        rhs -= keep * (hp - gp[0] * xp[0] - gp[1] * xp[1]);
                    }
                }
                self.b[r] = rhs;
            }
        }
    }

    fn push_data(&mut self) -> Result<(), String> {
        self.pattern.scatter(&self.values, &mut self.csc);
        self.solver.update_A(&self.csc).map_err(|e| e.to_string())?;
        self.solver.update_b(&self.b).map_err(|e| e.to_string())?;
        self.solver.update_q(&self.q).map_err(|e| e.to_string())?;
        Ok(())
    }
}
