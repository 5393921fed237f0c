//! One size of the planner's QP: paper eq. (18) linearised at a guess, with M barrier slots.
//! Decision vector z = [u_0..u_{N-1}, x_1..x_N, slacks]: inputs, predicted positions, and two
//! slacks per slot, one for the first step's row (the one that keeps the next position safe)
//! and one shared by the rows of steps 2..N.
//!
//! Rows (clarabel form A z + s = b, s in the cone):
//!   zero cone   x_{k+1} - x_k - dt u_k = 0                          (2N)
//!   nonneg      arena bounds on every x_k                           (4N)
//!               DCBF, linearised at the guess:
//!               h(x_{k+1}) - (1 - gamma) h(x_k) + slack >= 0         (N M)
//!               slacks >= 0                                         (2 M)
//!   SOC         |u_k| <= v_max                                      (3 each, N)
//!
//! The pattern never changes, so clarabel's data is updated in place between iterations and
//! steps. The planner keeps one QP per slot count it may need (0, 1, 2, 4, 8, M) and solves the
//! smallest that holds the step's ellipses: a slot no ellipse uses costs nothing.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT,
    SolverStatus, SupportedConeT, ZeroConeT,
};
use shared_types::config::PlannerConfig;

use crate::ellipse::Ellipse;
use crate::pattern::Pattern;

/// Where each variable and row block sits.
#[derive(Clone, Copy)]
struct Layout {
    n: usize,
    m: usize,
}

impl Layout {
    fn u(&self, k: usize, d: usize) -> usize {
        2 * k + d
    }

    /// Predicted position x_k, k in 1..=N.
    fn x(&self, k: usize, d: usize) -> usize {
        2 * self.n + 2 * (k - 1) + d
    }

    /// The slack of slot i on the row of step k (1..=N): its own for k = 1, shared after.
    fn slack(&self, k: usize, i: usize) -> usize {
        4 * self.n + 2 * i + usize::from(k > 1)
    }

    fn vars(&self) -> usize {
        4 * self.n + 2 * self.m
    }

    fn barrier_row0(&self) -> usize {
        6 * self.n
    }

    fn soc_row0(&self) -> usize {
        self.barrier_row0() + self.n * self.m + 2 * self.m
    }

    fn rows(&self) -> usize {
        self.soc_row0() + 3 * self.n
    }
}

/// Entry ids of one DCBF row.
#[derive(Clone, Copy)]
struct BarrierRow {
    next: [usize; 2],
    prev: Option<[usize; 2]>,
}

fn settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .max_iter(100)
        // Each refinement step is one more triangular solve per KKT solve (a third of the QP's
        // time); off, 50-trial navigation was no worse (docs/BENCHMARKS.md, session 12).
        .iterative_refinement_enable(false)
        .build()
        .expect("static clarabel settings are valid")
}

pub(crate) struct Qp {
    layout: Layout,
    pattern: Pattern,
    values: Vec<f64>,
    csc: Vec<f64>,
    b: Vec<f64>,
    q: Vec<f64>,
    rows: Vec<BarrierRow>,
    solver: DefaultSolver<f64>,
}

impl Qp {
    /// The QP of horizon `n` with `m` barrier slots; positions stay within +-`lim`.
    pub fn new(cfg: &PlannerConfig, n: usize, m: usize, dt: f64, vmax: f64, lim: f64) -> Self {
        let l = Layout { n, m };
        let mut p = Pattern::new(l.rows(), l.vars());
        let mut values = Vec::new();
        let mut push = |p: &mut Pattern, r, c, v: f64| {
            values.push(v);
            p.add(r, c)
        };
        for k in 0..n {
            for d in 0..2 {
                push(&mut p, 2 * k + d, l.x(k + 1, d), 1.0);
                if k > 0 {
                    push(&mut p, 2 * k + d, l.x(k, d), -1.0);
                }
                push(&mut p, 2 * k + d, l.u(k, d), -dt);
            }
        }
        for k in 1..=n {
            for d in 0..2 {
                let r = 2 * n + 4 * (k - 1) + 2 * d;
                push(&mut p, r, l.x(k, d), 1.0);
                push(&mut p, r + 1, l.x(k, d), -1.0);
            }
        }
        let mut rows = Vec::with_capacity(n * m);
        for k in 0..n {
            for i in 0..m {
                let r = l.barrier_row0() + k * m + i;
                let next = [push(&mut p, r, l.x(k + 1, 0), 0.0), push(&mut p, r, l.x(k + 1, 1), 0.0)];
                let prev =
                    (k > 0).then(|| [push(&mut p, r, l.x(k, 0), 0.0), push(&mut p, r, l.x(k, 1), 0.0)]);
                push(&mut p, r, l.slack(k + 1, i), -1.0);
                rows.push(BarrierRow { next, prev });
            }
        }
        for j in 0..2 * m {
            push(&mut p, l.barrier_row0() + n * m + j, 4 * n + j, -1.0);
        }
        for k in 0..n {
            push(&mut p, l.soc_row0() + 3 * k + 1, l.u(k, 0), -1.0);
            push(&mut p, l.soc_row0() + 3 * k + 2, l.u(k, 1), -1.0);
        }
        p.finish();

        let mut pdiag = vec![0.0; l.vars()];
        let mut q = vec![0.0; l.vars()];
        for k in 0..n {
            pdiag[l.u(k, 0)] = 2.0 * cfg.input_weight;
            pdiag[l.u(k, 1)] = 2.0 * cfg.input_weight;
        }
        for k in 1..=n {
            let w = if k == n { cfg.terminal_weight } else { cfg.goal_weight };
            pdiag[l.x(k, 0)] = 2.0 * w;
            pdiag[l.x(k, 1)] = 2.0 * w;
        }
        for j in 4 * n..l.vars() {
            pdiag[j] = 2.0 * cfg.slack_quadratic;
            q[j] = cfg.slack_linear;
        }
        let pmat =
            CscMatrix::new(l.vars(), l.vars(), (0..=l.vars()).collect(), (0..l.vars()).collect(), pdiag);
        let mut b = vec![0.0; l.rows()];
        b[2 * n..6 * n].fill(lim);
        b[l.barrier_row0()..l.barrier_row0() + n * m].fill(1.0);
        for k in 0..n {
            b[l.soc_row0() + 3 * k] = vmax;
        }
        let cones: Vec<SupportedConeT<f64>> = [ZeroConeT(2 * n), NonnegativeConeT(4 * n + n * m + 2 * m)]
            .into_iter()
            .chain((0..n).map(|_| SecondOrderConeT(3)))
            .collect();
        let amat = p.matrix(&values);
        let solver = DefaultSolver::new(&pmat, &q, &amat, &b, &cones, settings())
            .expect("the planner's QP structure is valid by construction");
        let csc = vec![0.0; p.len()];
        Self { layout: l, pattern: p, values, csc, b, q, rows, solver }
    }

    pub fn slots(&self) -> usize {
        self.layout.m
    }

    /// The current position (first dynamics rows) and the tracked point (stage costs).
    pub fn set_start_and_goal(&mut self, cfg: &PlannerConfig, x0: [f64; 2], goal: [f64; 2]) {
        let l = self.layout;
        self.b[0] = x0[0];
        self.b[1] = x0[1];
        for k in 1..=l.n {
            let w = if k == l.n { cfg.terminal_weight } else { cfg.goal_weight };
            self.q[l.x(k, 0)] = -2.0 * w * goal[0];
            self.q[l.x(k, 1)] = -2.0 * w * goal[1];
        }
    }

    /// The barrier rows linearised at `guess` (x_1..x_N) for `ellipses` (at most `slots()`;
    /// the rest of the slots are switched off). The first row uses the exact h(x0).
    pub fn linearise(&mut self, x0: [f64; 2], guess: &[[f64; 2]], ellipses: &[Ellipse], gamma: f64) {
        let l = self.layout;
        for k in 0..l.n {
            for i in 0..l.m {
                let slot = k * l.m + i;
                let row = self.rows[slot];
                let r = l.barrier_row0() + slot;
                let Some(e) = ellipses.get(i) else {
                    for id in row.next.into_iter().chain(row.prev.into_iter().flatten()) {
                        self.values[id] = 0.0;
                    }
                    self.b[r] = 1.0;
                    continue;
                };
                // A set the robot is already inside (possible only where it is too large: the
                // robot has not collided) can be left but not entered deeper: h(x_{k+1}) >=
                // h(x_k). The decay (1 - gamma) h would demand an escape faster than the robot
                // can drive, and braking there forever helps no one.
                let keep = if e.h(x0) < 0.0 { 1.0 } else { 1.0 - gamma };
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

    /// Pushes the data and solves: Ok when `solution()` can be used, else why not. Also the
    /// interior-point iterations it took.
    pub fn solve(&mut self) -> (Result<(), String>, u32) {
        self.pattern.scatter(&self.values, &mut self.csc);
        let pushed = self
            .solver
            .update_A(&self.csc)
            .and_then(|_| self.solver.update_b(&self.b))
            .and_then(|_| self.solver.update_q(&self.q));
        if let Err(e) = pushed {
            return (Err(format!("solver data update failed: {e}")), 0);
        }
        self.solver.solve();
        let s = &self.solver.solution;
        let z = &s.x[..];
        let out = if !matches!(s.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            Err(format!("QP status {:?}", s.status))
        } else if z.iter().any(|v| !v.is_finite()) {
            Err("non-finite QP solution".into())
        } else {
            Ok(())
        };
        (out, s.iterations)
    }

    pub fn solution(&self) -> &[f64] {
        &self.solver.solution.x
    }

    /// x_1..x_N of a solution.
    pub fn positions(&self, z: &[f64]) -> Vec<[f64; 2]> {
        (1..=self.layout.n).map(|k| [z[self.layout.x(k, 0)], z[self.layout.x(k, 1)]]).collect()
    }

    /// The largest slack of the first `used` slots.
    pub fn max_slack(&self, z: &[f64], used: usize) -> f64 {
        let l = self.layout;
        (0..used.min(l.m)).flat_map(|i| [l.slack(1, i), l.slack(2, i)]).map(|j| z[j]).fold(0.0, f64::max)
    }
}

/// The slot counts the planner keeps a QP for, up to `max`.
pub(crate) fn sizes(max: usize) -> Vec<usize> {
    let mut s: Vec<usize> = [0, 1, 2, 4, 8].into_iter().filter(|&m| m < max).collect();
    s.push(max);
    s
}
