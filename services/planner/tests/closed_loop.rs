//! The planner in closed loop with exact single-integrator dynamics and given ellipses.

use gmipc_planner::{Ellipse, Planner};
use shared_types::config::Config;
use shared_types::{Component, PlanStatus, RobotState};

/// h may dip below zero by solver tolerance and the linearisation of the current-state term.
const H_TOL: f64 = 1e-3;

struct Run {
    path: Vec<[f64; 2]>,
    reached: bool,
    min_h: f64,
    statuses: Vec<PlanStatus>,
}

fn drive(start: [f64; 2], goal: [f64; 2], ellipses: &[Ellipse], steps: usize, gamma: f64) -> Run {
    let config = Config::default();
    let mut planner = Planner::new(&config);
    let mut x = start;
    let mut run = Run { path: vec![x], reached: false, min_h: f64::INFINITY, statuses: Vec::new() };
    for _ in 0..steps {
        let plan = planner.plan_with(x, goal, ellipses, gamma);
        assert!(plan.velocity.iter().all(|v| v.is_finite()));
        assert!(plan.velocity[0].hypot(plan.velocity[1]) <= config.robot.max_speed + 1e-9);
        run.statuses.push(plan.status);
        x = [x[0] + plan.velocity[0] * config.run.dt, x[1] + plan.velocity[1] * config.run.dt];
        run.path.push(x);
        run.min_h = ellipses.iter().map(|e| e.h(x)).fold(run.min_h, f64::min);
        if (x[0] - goal[0]).hypot(x[1] - goal[1]) <= config.robot.goal_tolerance {
            run.reached = true;
            break;
        }
    }
    run
}

/// One step of the single integrator, as the simulator takes it (f32 state).
fn advance(robot: &mut RobotState, velocity: [f64; 2], dt: f64) {
    let p = robot.position;
    robot.position = [p[0] + (velocity[0] * dt) as f32, p[1] + (velocity[1] * dt) as f32];
}

fn circle(center: [f64; 2], r: f64) -> Ellipse {
    Ellipse { center, a: r, b: r, theta: 0.0, weight: 1.0 }
}

#[test]
fn goes_round_one_ellipse_and_reaches_the_goal() {
    let e = Ellipse { center: [0.15, 0.0], a: 1.2, b: 0.7, theta: 0.3, weight: 0.9 };
    let run = drive([0.0, -3.5], [0.0, 3.5], &[e], 500, 0.25);
    assert!(run.reached, "ended at {:?}", run.path.last());
    assert!(run.min_h >= -H_TOL, "min h {}", run.min_h);
    assert!(run.statuses.iter().all(|s| *s != PlanStatus::Fallback));
}

#[test]
fn passes_through_a_gap_wider_than_the_robot() {
    // Inflated ellipses 0.6 m apart: the raw obstacles leave 1.0 m for a 0.4 m robot.
    let es = [circle([-1.0, 0.0], 0.7), circle([1.0, 0.0], 0.7)];
    let run = drive([0.05, -3.0], [0.05, 3.0], &es, 500, 0.25);
    assert!(run.reached);
    assert!(run.min_h >= -H_TOL, "min h {}", run.min_h);
    let crossing = run.path.iter().find(|p| p[1] >= 0.0).unwrap();
    assert!(crossing[0].abs() < 0.3, "crossed y = 0 at x = {}", crossing[0]);
}

#[test]
fn started_inside_an_ellipse_it_leaves_it() {
    let e = circle([0.0, 0.0], 1.0);
    // h = 0.9^2 - 1 = -0.19: inside, near the boundary.
    let start = [0.9, 0.0];
    assert!(e.h(start) < 0.0);
    let run = drive(start, [4.0, 0.5], &[e], 40, 0.25);
    let left = run.path.iter().position(|p| e.h(*p) >= 0.0).expect("never left the ellipse");
    assert!(left <= 10, "left after {left} steps");
    let after = &run.path[left..];
    assert!(after.iter().all(|p| e.h(*p) >= -H_TOL), "re-entered the ellipse");
}

#[test]
fn inside_a_set_the_robot_drives_but_never_deeper() {
    // At the centre of a 2 m circle the decay condition would demand h to rise from -1 by 0.25
    // in one 4 cm step; inside a set the planner only forbids going deeper, so the robot drives.
    let e = circle([0.0, 0.0], 2.0);
    let run = drive([0.0, 0.0], [4.0, 0.0], &[e], 80, 0.25);
    for w in run.path.windows(2) {
        assert!(e.h(w[1]) >= e.h(w[0]) - H_TOL, "went deeper: {:?} -> {:?}", w[0], w[1]);
    }
    let end = run.path.last().unwrap();
    assert!(e.h(*end) >= 0.0, "still inside after 80 steps at {end:?}");
}

#[test]
fn bad_input_brakes_and_is_counted() {
    let config = Config::default();
    let mut planner = Planner::new(&config);
    let e = circle([0.0, 0.0], 1.0);
    for n in 1..=3 {
        let plan = planner.plan_with([f64::NAN, 0.0], [4.0, 0.0], &[e], 0.25);
        assert_eq!(plan.status, PlanStatus::Fallback);
        assert_eq!(plan.velocity, [0.0, 0.0]);
        assert!(plan.reason.as_deref().unwrap().contains("non-finite"), "{:?}", plan.reason);
        assert_eq!(planner.fallbacks(), n);
    }
    // The planner recovers as soon as the input is good again.
    let plan = planner.plan_with([3.0, 0.0], [4.0, 0.0], &[e], 0.25);
    assert_ne!(plan.status, PlanStatus::Fallback);
    assert_eq!(planner.fallbacks(), 3);
}

#[test]
fn non_finite_inputs_give_a_braking_command() {
    let mut planner = Planner::new(&Config::default());
    let plan = planner.plan_with([f64::NAN, 0.0], [1.0, 1.0], &[], 0.25);
    assert_eq!(plan.status, PlanStatus::Fallback);
    assert_eq!(plan.velocity, [0.0, 0.0]);
}

#[test]
fn commands_are_finite_and_bounded_for_odd_mixtures() {
    let config = Config::default();
    let mut planner = Planner::new(&config);
    let mut seed = 7u64;
    let mut next = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..200 {
        let comps: Vec<Component> = (0..(next() * 9.0) as usize)
            .map(|_| {
                let (a, b) = (next() * 2.0 + 1e-6, next() * 2.0 + 1e-6);
                let c = (next() - 0.5) * 2.0 * (a * b).sqrt() * 0.999;
                Component {
                    mean: [(next() * 10.0 - 5.0) as f32, (next() * 10.0 - 5.0) as f32],
                    cov: [a as f32, c as f32, b as f32],
                    weight: next().max(1e-3) as f32,
                }
            })
            .collect();
        let robot = RobotState {
            position: [(next() * 9.0 - 4.5) as f32, (next() * 9.0 - 4.5) as f32],
            goal: [(next() * 9.0 - 4.5) as f32, (next() * 9.0 - 4.5) as f32],
            radius: 0.2,
            ..Default::default()
        };
        let plan = planner.plan(&robot, &comps);
        assert!(plan.velocity.iter().all(|v| v.is_finite()));
        assert!(plan.velocity[0].hypot(plan.velocity[1]) <= config.robot.max_speed + 1e-9);
        assert!(plan.ellipses <= config.planner.max_barriers as usize);
        if plan.status != PlanStatus::Fallback {
            assert!(plan.gamma >= config.planner.gamma_min && plan.gamma <= config.planner.gamma_max);
        }
    }
}

#[test]
fn light_components_are_not_barriers() {
    let config = Config::default();
    let planner = Planner::new(&config);
    let comps = [
        Component { mean: [0.0, 0.0], cov: [0.1, 0.0, 0.1], weight: 0.9 },
        Component { mean: [1.0, 0.0], cov: [0.1, 0.0, 0.1], weight: 0.01 },
    ];
    let es = planner.ellipses(&comps);
    assert_eq!(es.len(), 1);
    // 95 % ellipse of variance 0.1, grown by the 0.2 m radius and the clearance.
    let grown = 0.2 + config.planner.clearance_m;
    assert!(config.planner.clearance_m > 0.0);
    assert!((es[0].a - ((0.1f64 * 5.991464547).sqrt() + grown)).abs() < 1e-6);
}

#[test]
fn the_guide_leads_out_of_a_concave_trap() {
    // A cup of ellipses open towards the robot, the goal behind its bottom.
    let mut cup: Vec<Ellipse> = (-2..=2).map(|i| circle([i as f64 * 0.45, 0.0], 0.35)).collect();
    cup.push(circle([-1.0, -0.5], 0.35));
    cup.push(circle([1.0, -0.5], 0.35));
    let run = drive([0.0, -1.0], [0.0, 3.0], &cup, 500, 0.25);
    assert!(run.reached, "stuck at {:?}", run.path.last());
    assert!(run.min_h >= -H_TOL, "min h {}", run.min_h);
}

#[test]
fn an_obstacle_that_left_the_view_stays_a_barrier_for_memory_steps() {
    // Without the memory of what is near (the next test).
    let mut config = Config::default();
    config.planner.memory_near_m = 0.0;
    let mut planner = Planner::new(&config);
    let robot = RobotState { position: [0.0, -1.0], goal: [0.0, 3.0], radius: 0.2, ..Default::default() };
    let seen = [Component { mean: [0.0, 0.0], cov: [0.05, 0.0, 0.05], weight: 1.0 }];
    assert_eq!(planner.plan(&robot, &seen).ellipses, 1);
    for _ in 0..config.planner.memory_steps {
        assert_eq!(planner.plan(&robot, &[]).ellipses, 1, "remembered");
    }
    assert_eq!(planner.plan(&robot, &[]).ellipses, 0, "forgotten after memory_steps");
    assert_eq!(planner.plan(&robot, &[]).ellipses, 0, "and stays forgotten");
    // A current ellipse over the remembered centre replaces it instead of doubling it.
    let mut planner = Planner::new(&config);
    planner.plan(&robot, &seen);
    let moved = [Component { mean: [0.05, 0.0], cov: [0.06, 0.0, 0.06], weight: 1.0 }];
    assert_eq!(planner.plan(&robot, &moved).ellipses, 1);
    // Two overlapping ellipses served together (the wings of an L, each over the other's
    // centre) are both remembered.
    let mut planner = Planner::new(&config);
    let wings = [
        Component { mean: [0.0, 0.0], cov: [0.3, 0.0, 0.05], weight: 1.0 },
        Component { mean: [0.5, 0.3], cov: [0.05, 0.0, 0.3], weight: 1.0 },
    ];
    assert_eq!(planner.plan(&robot, &wings).ellipses, 2);
    assert_eq!(planner.plan(&robot, &[]).ellipses, 2, "both wings remembered");
}

#[test]
fn an_obstacle_near_the_robot_stays_a_barrier_past_memory_steps_until_the_robot_leaves_it() {
    let config = Config::default();
    let near = config.planner.memory_near_m;
    assert!(near > 0.0, "on by default");
    let mut planner = Planner::new(&config);
    let mut robot = RobotState { position: [0.0, -1.0], goal: [0.0, 3.0], radius: 0.2, ..Default::default() };
    let seen = [Component { mean: [0.0, 0.0], cov: [0.05, 0.0, 0.05], weight: 1.0 }];
    let e = Ellipse::from_component(&seen[0], shared_types::chi2_2(config.ipc.rho), config.robot.radius);
    assert!(-e.b - near < -1.0, "the case: the robot starts within memory_near_m of it");
    // Seen for 20 steps: the near memory keeps one copy, not 20.
    for _ in 0..20 {
        assert_eq!(planner.plan(&robot, &seen).ellipses, 1);
    }
    for step in 0..3 * config.planner.memory_steps {
        assert_eq!(planner.plan(&robot, &[]).ellipses, 1, "step {step}: near, so remembered");
    }
    // Backing away one step at a time (a longer move would start a new trial): remembered
    // while within memory_near_m of its edge, forgotten beyond.
    let step = config.robot.max_speed as f32 * config.run.dt as f32 * 0.9;
    while robot.position[1] > -3.0 {
        robot.position[1] -= step;
        let d = -(robot.position[1] as f64) - e.b;
        let expected = usize::from(d < near);
        if (d - near).abs() > 2.0 * step as f64 {
            assert_eq!(planner.plan(&robot, &[]).ellipses, expected, "{d:.2} m from its edge");
        } else {
            planner.plan(&robot, &[]);
        }
    }
    // Coming back does not bring it back.
    while robot.position[1] < -1.0 {
        robot.position[1] += step;
        assert_eq!(planner.plan(&robot, &[]).ellipses, 0, "forgotten once left");
    }
    // Near, but in view: the provider serves what the camera sees, so an ellipse it stopped
    // serving is not kept past memory_steps.
    let mut planner = Planner::new(&config);
    // (Farther than the camera's nearest range from its edge, which it cannot see nearer.)
    let facing = RobotState { position: [0.0, -1.3], heading: std::f32::consts::FRAC_PI_2, ..robot };
    assert_eq!(planner.plan(&facing, &seen).ellipses, 1);
    for _ in 0..config.planner.memory_steps {
        assert_eq!(planner.plan(&facing, &[]).ellipses, 1, "remembered for memory_steps");
    }
    assert_eq!(planner.plan(&facing, &[]).ellipses, 0, "seen and not served: forgotten");
    // Turning away from it does not bring it back either.
    assert_eq!(planner.plan(&RobotState { heading: 0.0, ..facing }, &[]).ellipses, 0);
}

#[test]
fn a_remembered_obstacle_inside_an_ellipse_round_the_robot_stays_a_barrier() {
    // A small obstacle beside the robot, then out of view, while a served ellipse 6 m across
    // holds both the robot and the obstacle's centre: that ellipse keeps the robot only from
    // going deeper into it, so the remembered obstacle must still be a barrier of its own.
    let config = Config::default();
    let tau = shared_types::chi2_2(config.ipc.rho);
    let mut planner = Planner::new(&config);
    let robot = RobotState { position: [0.0, -0.6], goal: [0.0, 3.0], radius: 0.2, ..Default::default() };
    let small = Component { mean: [0.0, 0.0], cov: [0.02, 0.0, 0.02], weight: 1.0 };
    let giant = Component { mean: [0.5, 0.5], cov: [1.5, 0.0, 1.5], weight: 1.0 };
    let eg = Ellipse::from_component(&giant, tau, config.robot.radius);
    assert!(
        eg.contains([0.0, -0.6]) && eg.contains([0.0, 0.0]),
        "the case: the robot and the obstacle inside"
    );
    assert_eq!(planner.plan(&robot, &[small, giant]).ellipses, 2);
    let es = Ellipse::from_component(&small, tau, config.robot.radius);
    let mut robot = robot;
    for step in 0..config.planner.memory_steps {
        let plan = planner.plan(&robot, &[giant]);
        assert_eq!(plan.ellipses, 2, "step {step}: the remembered obstacle is a barrier");
        advance(&mut robot, plan.velocity, config.run.dt);
        let h = es.h([robot.position[0] as f64, robot.position[1] as f64]);
        assert!(h >= -H_TOL, "step {step}: the robot is inside the remembered obstacle (h {h})");
    }
}

#[test]
fn remembered_copies_of_one_obstacle_never_push_a_current_one_out_of_the_qp() {
    // Obstacle A beside the robot, in view for memory_steps steps, then out of view; obstacle B
    // just ahead, on the way to the goal. The memory holds memory_steps copies of A, each nearer
    // than B: kept apart, they fill every barrier slot and B is not a barrier at all. (A stays
    // near the robot, so the memory of what is near keeps it past memory_steps.)
    let config = Config::default();
    let mut planner = Planner::new(&config);
    let robot = RobotState { position: [0.0, 0.0], goal: [4.0, 0.0], radius: 0.2, ..Default::default() };
    let a = Component { mean: [-0.4, 0.5], cov: [0.02, 0.0, 0.02], weight: 1.0 };
    let b = Component { mean: [0.75, 0.0], cov: [0.02, 0.0, 0.02], weight: 1.0 };
    assert!(
        config.planner.memory_steps > config.planner.max_barriers,
        "the case needs more copies than slots"
    );
    for _ in 0..config.planner.memory_steps {
        planner.plan(&robot, &[a]);
    }
    let eb = Ellipse::from_component(&b, shared_types::chi2_2(config.ipc.rho), config.robot.radius);
    let mut robot = robot;
    for step in 0..20 {
        let plan = planner.plan(&robot, &[b]);
        // A once (remembered, near), and B.
        assert_eq!(plan.ellipses, 2, "step {step}");
        // A plan (not a braking fallback) never predicts a position inside B...
        if plan.status != PlanStatus::Fallback {
            let min_h = plan.predicted.iter().map(|p| eb.h(*p)).fold(f64::INFINITY, f64::min);
            assert!(min_h >= -H_TOL, "step {step}: the plan enters B: min h {min_h}");
        }
        // ...and the robot never gets there.
        advance(&mut robot, plan.velocity, config.run.dt);
        let h = eb.h([robot.position[0] as f64, robot.position[1] as f64]);
        assert!(h >= -H_TOL, "step {step}: the robot is inside B (h {h})");
    }
}

/// The component whose planner ellipse (tau-ellipse grown by the robot's radius and clearance)
/// has centre `c`, semi-axes `a` >= `b` and angle `theta`.
fn component_for(config: &Config, c: [f64; 2], a: f64, b: f64, theta: f64) -> Component {
    let (tau, r) = (shared_types::chi2_2(config.ipc.rho), config.robot.radius + config.planner.clearance_m);
    let (l1, l2) = (((a - r) / tau.sqrt()).powi(2), ((b - r) / tau.sqrt()).powi(2));
    let (s, co) = theta.sin_cos();
    let cov = [co * co * l1 + s * s * l2, s * co * (l1 - l2), s * s * l1 + co * co * l2];
    Component { mean: [c[0] as f32, c[1] as f32], cov: cov.map(|v| v as f32), weight: 1.0 }
}

/// Four sets grown over a robot at `at`: every way out goes deeper into one (found by a random
/// search over such sets, in which the MPC braked through the rest of the trial).
fn boxed_in(config: &Config, at: [f64; 2]) -> Vec<Component> {
    [
        ([-0.116, -0.040], 1.095, 0.609, 0.707),
        ([-0.661, -0.259], 1.472, 0.446, 1.072),
        ([0.345, 0.584], 0.674, 0.344, 0.823),
        ([0.596, -0.806], 1.651, 0.561, 0.832),
    ]
    .map(|(c, a, b, t)| component_for(config, [at[0] + c[0], at[1] + c[1]], a, b, t))
    .to_vec()
}

#[test]
fn a_robot_the_sets_have_closed_round_brakes_then_drives_back_along_its_own_path() {
    let config = Config::default();
    let mut planner = Planner::new(&config);
    let mut robot = RobotState { position: [0.0, -2.0], goal: [0.0, 3.0], radius: 0.2, ..Default::default() };
    let mut driven = vec![robot.position];
    for _ in 0..25 {
        let plan = planner.plan(&robot, &[]);
        advance(&mut robot, plan.velocity, config.run.dt);
        driven.push(robot.position);
    }
    let sets = boxed_in(&config, [robot.position[0] as f64, robot.position[1] as f64]);
    let mut moved_at = None;
    let steps = gmipc_planner::RETRACE_AFTER - 1 + gmipc_planner::RETRACE_STEPS;
    for step in 0..steps {
        let plan = planner.plan(&robot, &sets);
        assert_eq!(plan.status, PlanStatus::Fallback, "step {step}: {:?}", plan.reason);
        let before = robot.position;
        advance(&mut robot, plan.velocity, config.run.dt);
        if robot.position != before {
            moved_at.get_or_insert(step);
            // Each step lands on the position the robot held one step earlier on its way in.
            let k = driven.iter().rposition(|p| *p == before).expect("retracing from a driven position");
            let back = driven[k - 1];
            let off = (robot.position[0] - back[0]).hypot(robot.position[1] - back[1]);
            assert!(off < 1e-5, "step {step}: {off} m off the driven path");
            assert!(plan.reason.as_deref().unwrap().contains("driving back"), "{:?}", plan.reason);
        } else {
            assert!(moved_at.is_none(), "step {step}: stopped while retracing");
        }
    }
    // Braked RETRACE_AFTER - 1 steps, then drove back RETRACE_STEPS steps.
    assert_eq!(moved_at, Some(gmipc_planner::RETRACE_AFTER - 1));
    let (end, entered) = (robot.position, driven[driven.len() - 1 - gmipc_planner::RETRACE_STEPS as usize]);
    assert!((end[0] - entered[0]).abs() < 1e-5 && (end[1] - entered[1]).abs() < 1e-5, "{end:?} {entered:?}");
    assert_eq!(planner.fallbacks(), steps as u64);
}

#[test]
fn a_robot_that_jumped_has_no_path_to_retrace_and_brakes() {
    // A trial that starts where the last one ended is another path: nothing of the old one
    // may be driven back along.
    let config = Config::default();
    let mut planner = Planner::new(&config);
    let mut robot = RobotState { position: [0.0, -2.0], goal: [0.0, 3.0], radius: 0.2, ..Default::default() };
    for _ in 0..25 {
        let plan = planner.plan(&robot, &[]);
        advance(&mut robot, plan.velocity, config.run.dt);
    }
    robot.position[0] += 1.0;
    let at = [robot.position[0] as f64, robot.position[1] as f64];
    let sets = boxed_in(&config, at);
    for step in 0..2 * gmipc_planner::RETRACE_AFTER {
        let plan = planner.plan(&robot, &sets);
        assert_eq!(plan.status, PlanStatus::Fallback, "step {step}: {:?}", plan.reason);
        assert_eq!(plan.velocity, [0.0, 0.0], "step {step}: {:?}", plan.reason);
    }
}
