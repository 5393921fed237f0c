//! One trial: scene, camera, robot and ground truth stepped together. This is the core of the
//! sim stage; the `gmipc-sim` binary only wires it to the bus, and the in-process trial runner
//! calls it directly, so both produce the same data.

use shared_types::config::Config;
use shared_types::{CloudHeader, Point, Point2, RobotState, Trace, TruthHeader};

use crate::camera::{DepthCamera, Frame};
use crate::robot::Robot;
use crate::scene::Scene;
use crate::truth::{GroundTruth, collides};

/// Random stream of the camera's noise and dropout.
const STREAM_CAMERA: u64 = 2;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrialStatus {
    Running,
    /// Within the goal tolerance, never having touched an obstacle.
    Reached,
    /// The robot disk touched a footprint: the trial ends there.
    Collided,
    /// `run.max_steps` commands without reaching the goal.
    TimedOut,
}

pub struct Simulator {
    pub scene: Scene,
    config: Config,
    camera: DepthCamera,
    truth: GroundTruth,
    robot: Robot,
    step: u64,
    trial: u64,
    status: TrialStatus,
    frame: Frame,
    visible: Vec<usize>,
    truth_points: Vec<Point2>,
    path_length: f64,
}

impl Simulator {
    pub fn new(scene: Scene, config: &Config, trial: u64) -> Self {
        let camera = DepthCamera::new(&config.camera, &scene);
        let truth = GroundTruth::new(&scene, &config.truth, config.grid.spec());
        let robot = Robot::new(scene.start, scene.goal);
        let status = if collides(&scene, robot.position, config.robot.radius) {
            TrialStatus::Collided
        } else {
            TrialStatus::Running
        };
        Self {
            scene,
            config: config.clone(),
            camera,
            truth,
            robot,
            step: 0,
            trial,
            status,
            frame: Frame::default(),
            visible: Vec::new(),
            truth_points: Vec::new(),
            path_length: 0.0,
        }
    }

    pub fn step(&self) -> u64 {
        self.step
    }

    pub fn status(&self) -> TrialStatus {
        self.status
    }

    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    pub fn truth(&self) -> &GroundTruth {
        &self.truth
    }

    pub fn path_length(&self) -> f64 {
        self.path_length
    }

    pub fn robot_state(&self) -> RobotState {
        let r = &self.robot;
        RobotState {
            position: r.position.map(|v| v as f32),
            velocity: r.velocity.map(|v| v as f32),
            goal: self.scene.goal.map(|v| v as f32),
            heading: r.heading as f32,
            radius: self.config.robot.radius as f32,
        }
    }

    /// Captures the current step: the cloud (with its header) and the ground truth V_t.
    pub fn observe(&mut self) {
        let mut rng = crate::rng_for(self.scene.seed, STREAM_CAMERA, self.step);
        self.camera.capture(self.robot.position, self.robot.heading, &mut rng, &mut self.frame);
        self.see();
    }

    /// `observe`, each return handed to `emit` (in `observe`'s order) instead of kept:
    /// `cloud()` is empty afterwards. The sim stage writes the cloud into shared memory this way.
    pub fn observe_with(&mut self, emit: impl FnMut(Point)) {
        let mut rng = crate::rng_for(self.scene.seed, STREAM_CAMERA, self.step);
        self.camera.capture_with(self.robot.position, self.robot.heading, &mut rng, &mut self.frame, emit);
        self.see();
    }

    fn see(&mut self) {
        self.visible = self.truth.visible(&self.frame.hits);
        self.truth.points(&self.visible, &mut self.truth_points);
    }

    pub fn cloud_header(&self) -> CloudHeader {
        CloudHeader {
            trace: Trace::new(self.step, self.trial),
            robot: self.robot_state(),
            camera: self.frame.pose,
            intrinsics: self.camera.intrinsics(),
            ..Default::default()
        }
    }

    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    pub fn cloud(&self) -> &[Point] {
        &self.frame.points
    }

    /// Obstacles the camera saw in the last `observe`.
    pub fn visible(&self) -> &[usize] {
        &self.visible
    }

    pub fn truth_header(&self) -> TruthHeader {
        TruthHeader {
            trace: Trace::new(self.step, self.trial),
            robot: self.robot_state(),
            collided: u32::from(self.status == TrialStatus::Collided),
            visible_obstacles: self.visible.len() as u32,
            visible_footprint_area: self.truth.area(&self.visible) as f32,
            _reserved: 0,
        }
    }

    pub fn truth_points(&self) -> &[Point2] {
        &self.truth_points
    }

    /// Applies the command for the current step and advances to the next one.
    pub fn apply(&mut self, u: [f64; 2]) -> TrialStatus {
        if self.status != TrialStatus::Running {
            return self.status;
        }
        let before = self.robot.position;
        self.robot.step(u, self.config.run.dt, &self.config.robot);
        let p = self.robot.position;
        self.path_length += (p[0] - before[0]).hypot(p[1] - before[1]);
        self.step += 1;
        let to_goal = (p[0] - self.scene.goal[0]).hypot(p[1] - self.scene.goal[1]);
        self.status = if collides(&self.scene, p, self.config.robot.radius) {
            TrialStatus::Collided
        } else if to_goal <= self.config.robot.goal_tolerance {
            TrialStatus::Reached
        } else if self.step >= self.config.run.max_steps as u64 {
            TrialStatus::TimedOut
        } else {
            TrialStatus::Running
        };
        self.status
    }
}
