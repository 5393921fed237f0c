//! A coarse global guide for the local MPC. Goal-seeking MPC with barrier constraints stalls in
//! front of concave obstacle sets (the inside of an L-sofa, a chain of ellipses); so each step
//! an A* search over a coarse grid of the arena, with every cell inside an ellipse blocked,
//! gives a path to the goal, and the MPC tracks a point `lookahead` metres along it.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::ellipse::Ellipse;

use shared_types::ARENA_HALF as HALF;
/// The goal's free region is flooded up to this many cells before A* runs: a goal walled in by
/// ellipses is then found unreachable without A* visiting every free cell of the arena first.
const ENCLOSED_LIMIT: usize = 1500;

pub(crate) struct Guide {
    cells: usize,
    size: f64,
    blocked: Vec<bool>,
    cost: Vec<f64>,
    parent: Vec<u32>,
    heap: BinaryHeap<Open>,
    seen: Vec<bool>,
    queue: Vec<u32>,
    /// The previous step's path; on a flip, the cells on or next to it (`kept`, marked only
    /// then) and the fraction of a step's length a step onto them costs
    /// (`planner.guide_kept_route_cost`).
    /// Without it the robot could dither in place: heading follows the command, the view the
    /// heading, the sets the view, and the shortest route flipped side every step (multi-sofa
    /// seeds 9,000,010 with GM-IPC and 9,000,033 with the oracle sat 400 steps in such a
    /// two-step cycle). Only on a flip, since a discount every step bends every path a little
    /// and moves the closed-loop steps the models were calibrated on.
    route: Vec<u32>,
    kept: Vec<bool>,
    kept_cost: f64,
    /// The previous step's carrot direction from the robot.
    last_dir: Option<[f64; 2]>,
    /// The carrot may go on along the path up to this far (m) while the straight line to it
    /// stays clear of every ellipse the robot is not inside (`planner.guide_sight_m`).
    sight: f64,
}

/// The point a fraction `t` of the way from `a` to `b`.
fn lerp(a: [f64; 2], b: [f64; 2], t: f64) -> [f64; 2] {
    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
}

#[derive(PartialEq)]
struct Open {
    f: f64,
    cell: u32,
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        other.f.total_cmp(&self.f).then(other.cell.cmp(&self.cell))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Guide {
    /// A grid of `cells` x `cells` over the arena; `kept_cost` in (0, 1] (1: no hysteresis).
    pub fn new(cells: usize, kept_cost: f64, sight: f64) -> Self {
        let n = cells * cells;
        Self {
            cells,
            size: 2.0 * HALF / cells as f64,
            blocked: vec![false; n],
            cost: vec![f64::INFINITY; n],
            parent: vec![u32::MAX; n],
            heap: BinaryHeap::new(),
            seen: vec![false; n],
            queue: Vec::new(),
            route: Vec::new(),
            kept: vec![false; n],
            kept_cost,
            last_dir: None,
            sight,
        }
    }

    fn cell_of(&self, p: [f64; 2]) -> usize {
        let f = |v: f64| (((v + HALF) / self.size).floor().max(0.0) as usize).min(self.cells - 1);
        f(p[1]) * self.cells + f(p[0])
    }

    fn centre(&self, c: usize) -> [f64; 2] {
        let (i, j) = (c % self.cells, c / self.cells);
        [-HALF + (i as f64 + 0.5) * self.size, -HALF + (j as f64 + 0.5) * self.size]
    }

    /// The point `lookahead` metres along the shortest free path from `x0` to `goal`; the goal
    /// itself when it is nearer, there is nothing in the way, or no free path exists. When that
    /// point lies more than 90 degrees from the previous step's (the route flips side), the
    /// search runs again with the previous path discounted (`kept_cost`), so the route only
    /// flips for one clearly shorter; otherwise the path is the plain shortest one.
    pub fn carrot(&mut self, x0: [f64; 2], goal: [f64; 2], ellipses: &[Ellipse], lookahead: f64) -> [f64; 2] {
        if ellipses.is_empty() {
            self.forget_route();
            return goal;
        }
        self.blocked.fill(false);
        for e in ellipses {
            // Only the cells of the ellipse's bounding square can be inside it.
            let (lo, hi) = (
                self.cell_of([e.center[0] - e.a, e.center[1] - e.a]),
                self.cell_of([e.center[0] + e.a, e.center[1] + e.a]),
            );
            let (i0, j0, i1, j1) = (lo % self.cells, lo / self.cells, hi % self.cells, hi / self.cells);
            let h = e.tester();
            for j in j0..=j1 {
                for i in i0..=i1 {
                    let c = j * self.cells + i;
                    if !self.blocked[c] && h(self.centre(c)) < 0.0 {
                        self.blocked[c] = true;
                    }
                }
            }
        }
        let (start, end) = (self.cell_of(x0), self.cell_of(goal));
        // A robot inside an ellipse, or a goal inside one, still gets a path.
        self.blocked[start] = false;
        self.blocked[end] = false;
        if self.enclosed(end, start) {
            self.forget_route();
            return goal;
        }
        let Some(mut path) = self.search(start, end, 1.0) else {
            self.forget_route();
            return goal;
        };
        let mut carrot = self.sighted(&path, x0, goal, end, lookahead, ellipses);
        let dir = [carrot[0] - x0[0], carrot[1] - x0[1]];
        let flipped = self.last_dir.is_some_and(|d| d[0] * dir[0] + d[1] * dir[1] < 0.0);
        if flipped && self.kept_cost < 1.0 && !self.route.is_empty() {
            self.mark_route();
            if let Some(kept) = self.search(start, end, self.kept_cost) {
                carrot = self.sighted(&kept, x0, goal, end, lookahead, ellipses);
                path = kept;
            }
        }
        self.route = path;
        self.last_dir = Some([carrot[0] - x0[0], carrot[1] - x0[1]]);
        carrot
    }

    /// The point `lookahead` metres along `path`, or farther along it, up to `sight` metres,
    /// while the straight line from the robot to it crosses no ellipse the robot is outside.
    fn sighted(
        &self,
        path: &[u32],
        x0: [f64; 2],
        goal: [f64; 2],
        end: usize,
        lookahead: f64,
        ellipses: &[Ellipse],
    ) -> [f64; 2] {
        let near = self.along(path, x0, goal, end, lookahead);
        if self.sight <= lookahead {
            return near;
        }
        let clear = |p: [f64; 2]| ellipses.iter().all(|e| e.contains(x0) || e.misses(x0, p));
        if near == goal || !clear(near) {
            return near;
        }
        let mut best = near;
        let mut prev = x0;
        let mut gone = 0.0;
        for p in self.vertices(path, end, goal) {
            let d = (p[0] - prev[0]).hypot(p[1] - prev[1]);
            let next = if gone + d >= self.sight { lerp(prev, p, (self.sight - gone) / d) } else { p };
            if gone + d > lookahead {
                if !clear(next) {
                    return best;
                }
                best = next;
            }
            if gone + d >= self.sight {
                return best;
            }
            gone += d;
            prev = p;
        }
        best
    }

    /// The path's points from the robot's cell on (not including it): cell centres, the goal
    /// itself for its cell.
    fn vertices<'a>(
        &'a self,
        path: &'a [u32],
        end: usize,
        goal: [f64; 2],
    ) -> impl Iterator<Item = [f64; 2]> + 'a {
        path.iter()
            .rev()
            .skip(1)
            .map(move |&c| if c as usize == end { goal } else { self.centre(c as usize) })
    }

    /// The point `lookahead` metres along `path` (cells from `end` back to the robot's).
    fn along(&self, path: &[u32], x0: [f64; 2], goal: [f64; 2], end: usize, lookahead: f64) -> [f64; 2] {
        let mut prev = x0;
        let mut left = lookahead;
        for p in self.vertices(path, end, goal) {
            let d = (p[0] - prev[0]).hypot(p[1] - prev[1]);
            if d >= left {
                return lerp(prev, p, left / d);
            }
            left -= d;
            prev = p;
        }
        goal
    }

    fn forget_route(&mut self) {
        self.route.clear();
        self.last_dir = None;
    }

    /// Whether the free cells 4-connected to `end` (A* moves diagonally only where both
    /// orthogonal cells are free, so its reach is exactly this region) are fewer than
    /// ENCLOSED_LIMIT and do not include `start`: then no path exists.
    fn enclosed(&mut self, end: usize, start: usize) -> bool {
        self.seen.fill(false);
        self.queue.clear();
        self.seen[end] = true;
        self.queue.push(end as u32);
        let n = self.cells;
        let mut next = 0;
        while next < self.queue.len() {
            let c = self.queue[next] as usize;
            next += 1;
            if c == start || self.queue.len() > ENCLOSED_LIMIT {
                return false;
            }
            let (i, j) = (c % n, c / n);
            let around = [
                (i + 1 < n).then(|| c + 1),
                (i > 0).then(|| c - 1),
                (j + 1 < n).then(|| c + n),
                (j > 0).then(|| c - n),
            ];
            for d in around.into_iter().flatten() {
                if !self.blocked[d] && !self.seen[d] {
                    self.seen[d] = true;
                    self.queue.push(d as u32);
                }
            }
        }
        true
    }

    /// Marks the previous path and its 8 neighbours as the kept cells of the next search.
    fn mark_route(&mut self) {
        self.kept.fill(false);
        let n = self.cells as i64;
        for &c in &self.route {
            let (i, j) = ((c as usize % self.cells) as i64, (c as usize / self.cells) as i64);
            for (a, b) in (-1..=1).flat_map(|di| (-1..=1).map(move |dj| (i + di, j + dj))) {
                if a >= 0 && b >= 0 && a < n && b < n {
                    self.kept[(b * n + a) as usize] = true;
                }
            }
        }
    }

    /// Cells from `end` back to `start`; a step onto a kept cell costs `kept_cost` of its
    /// length (1: the plain shortest path).
    fn search(&mut self, start: usize, end: usize, kept_cost: f64) -> Option<Vec<u32>> {
        self.cost.fill(f64::INFINITY);
        self.parent.fill(u32::MAX);
        self.heap.clear();
        let target = self.centre(end);
        // Scaled by the kept route's discount, the distance still never overestimates.
        let h = |g: &Guide, c: usize| {
            let p = g.centre(c);
            kept_cost * (p[0] - target[0]).hypot(p[1] - target[1])
        };
        self.cost[start] = 0.0;
        self.heap.push(Open { f: h(self, start), cell: start as u32 });
        let n = self.cells as i64;
        while let Some(Open { f, cell }) = self.heap.pop() {
            let c = cell as usize;
            if c == end {
                let mut path = vec![cell];
                let mut at = c;
                while at != start {
                    at = self.parent[at] as usize;
                    path.push(at as u32);
                }
                return Some(path);
            }
            if f > self.cost[c] + h(self, c) + 1e-9 {
                continue;
            }
            let (i, j) = ((c % self.cells) as i64, (c / self.cells) as i64);
            for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
                let (a, b) = (i + di, j + dj);
                if a < 0 || b < 0 || a >= n || b >= n {
                    continue;
                }
                let d = (b * n + a) as usize;
                if self.blocked[d] {
                    continue;
                }
                // No corner cutting between two blocked cells.
                if di != 0
                    && dj != 0
                    && (self.blocked[(j * n + a) as usize] || self.blocked[(b * n + i) as usize])
                {
                    continue;
                }
                let step = if di != 0 && dj != 0 { std::f64::consts::SQRT_2 } else { 1.0 } * self.size;
                let g = self.cost[c] + if kept_cost < 1.0 && self.kept[d] { kept_cost * step } else { step };
                if g < self.cost[d] {
                    self.cost[d] = g;
                    self.parent[d] = cell;
                    self.heap.push(Open { f: g + h(self, d), cell: d as u32 });
                }
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A wall across the straight line, shifted sideways by `dx`.
    fn wall(dx: f64) -> Vec<Ellipse> {
        (-3..=3)
            .map(|i| Ellipse { center: [i as f64 * 0.5 + dx, 0.0], a: 0.4, b: 0.3, theta: 0.0, weight: 1.0 })
            .collect()
    }

    #[test]
    fn the_carrot_goes_round_a_wall_of_ellipses() {
        let wall = wall(0.0);
        let mut g = Guide::new(100, 0.8, 0.0);
        let c = g.carrot([0.0, -1.0], [0.0, 2.0], &wall, 1.2);
        // Straight ahead is blocked: the carrot leads sideways towards an end of the wall.
        assert!(c[0].abs() > 0.5, "{c:?}");
        assert!(wall.iter().all(|e| e.h(c) >= 0.0));
        assert_eq!(g.carrot([0.0, -1.0], [0.0, 2.0], &[], 1.2), [0.0, 2.0]);
    }

    #[test]
    fn the_carrot_goes_farther_while_the_robot_can_see_it() {
        let (x0, goal) = ([0.0, -4.0], [0.0, 4.0]);
        let dist = |c: [f64; 2]| (c[0] - x0[0]).hypot(c[1] - x0[1]);
        // Nothing near the straight path: 1.2 m without sight, 3 m with it.
        let aside = [Ellipse { center: [3.0, 0.0], a: 0.5, b: 0.5, theta: 0.0, weight: 1.0 }];
        let c = Guide::new(100, 0.8, 0.0).carrot(x0, goal, &aside, 1.2);
        assert!((dist(c) - 1.2).abs() < 0.1, "{c:?}");
        let c = Guide::new(100, 0.8, 3.0).carrot(x0, goal, &aside, 1.2);
        assert!((dist(c) - 3.0).abs() < 0.15, "{c:?}");
        // Round a wall's end: farther than 1.2 m, and never behind the wall from the robot.
        let wall = wall(0.0);
        let (x0, goal) = ([0.0, -1.0], [0.0, 2.0]);
        let near = Guide::new(100, 0.8, 0.0).carrot(x0, goal, &wall, 1.2);
        let far = Guide::new(100, 0.8, 3.0).carrot(x0, goal, &wall, 1.2);
        let dist = |c: [f64; 2]| (c[0] - x0[0]).hypot(c[1] - x0[1]);
        assert!(dist(far) > dist(near) + 0.2, "{near:?} {far:?}");
        assert!(wall.iter().all(|e| e.misses(x0, far)), "{far:?}");
    }

    #[test]
    fn the_route_keeps_its_side_until_the_other_is_clearly_shorter() {
        let (x0, goal) = ([0.0, -1.0], [0.0, 2.0]);
        // Shifted left, the way round the right end is shorter.
        let mut g = Guide::new(100, 0.8, 0.0);
        assert!(g.carrot(x0, goal, &wall(-0.3), 1.2)[0] > 0.5);
        // Shifted slightly right, the left is 6 % shorter: a guide without a route goes left,
        // this one stays right, and one without hysteresis follows the shorter side.
        assert!(Guide::new(100, 0.8, 0.0).carrot(x0, goal, &wall(0.1), 1.2)[0] < -0.5);
        assert!(g.carrot(x0, goal, &wall(0.1), 1.2)[0] > 0.5, "kept the right");
        let mut off = Guide::new(100, 1.0, 0.0);
        off.carrot(x0, goal, &wall(-0.3), 1.2);
        assert!(off.carrot(x0, goal, &wall(0.1), 1.2)[0] < -0.5);
        // Shifted far right, the left is much shorter: the route switches.
        assert!(g.carrot(x0, goal, &wall(1.0), 1.2)[0] < -0.5, "switched");
        // Nothing in the way forgets the route.
        assert_eq!(g.carrot(x0, goal, &[], 1.2), goal);
        assert!(g.carrot(x0, goal, &wall(0.1), 1.2)[0] < -0.5);
    }

    #[test]
    fn a_goal_walled_in_is_found_unreachable_by_the_flood_and_a_reachable_one_is_not() {
        let mut g = Guide::new(100, 0.8, 0.0);
        // A ring of circles round the goal at (3, 3): no free path in.
        let ring: Vec<Ellipse> = (0..16)
            .map(|k| {
                let t = k as f64 * std::f64::consts::TAU / 16.0;
                Ellipse {
                    center: [3.0 + 0.8 * t.cos(), 3.0 + 0.8 * t.sin()],
                    a: 0.3,
                    b: 0.3,
                    theta: 0.0,
                    weight: 1.0,
                }
            })
            .collect();
        assert_eq!(g.carrot([-3.0, -3.0], [3.0, 3.0], &ring, 1.2), [3.0, 3.0], "no path: the goal itself");
        let (start, end) = (g.cell_of([-3.0, -3.0]), g.cell_of([3.0, 3.0]));
        assert!(g.enclosed(end, start));
        assert!(g.search(start, end, 1.0).is_none(), "A* agrees");
        // Open the ring: the flood reaches far, and A* finds the way.
        let open: Vec<Ellipse> = ring.iter().copied().skip(3).collect();
        g.carrot([-3.0, -3.0], [3.0, 3.0], &open, 1.2);
        assert!(!g.enclosed(end, start));
        assert!(g.search(start, end, 1.0).is_some());
    }
}
