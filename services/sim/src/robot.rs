//! The robot: a single integrator x+ = x + u dt with a speed limit. The camera turns towards
//! the direction of travel, smoothed, and holds its heading while the robot stands still.

use serde::{Deserialize, Serialize};
use shared_types::config::RobotConfig;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Robot {
    pub position: [f64; 2],
    pub velocity: [f64; 2],
    pub heading: f64,
}

/// Below this speed (m/s) the heading is left alone: the direction of a near-zero command is noise.
const TURN_MIN_SPEED: f64 = 0.02;

impl Robot {
    /// At `start`, facing `goal`.
    pub fn new(start: [f64; 2], goal: [f64; 2]) -> Self {
        Self { position: start, velocity: [0.0; 2], heading: (goal[1] - start[1]).atan2(goal[0] - start[0]) }
    }

    /// Applies `u` for `dt`. A command above the speed limit is scaled down; a non-finite one
    /// is treated as zero (the planner must never send one, but the robot never trusts it).
    pub fn step(&mut self, u: [f64; 2], dt: f64, config: &RobotConfig) {
        let u = if u.iter().all(|v| v.is_finite()) { u } else { [0.0; 2] };
        let speed = u[0].hypot(u[1]);
        let scale = if speed > config.max_speed { config.max_speed / speed } else { 1.0 };
        let u = [u[0] * scale, u[1] * scale];
        self.position = [self.position[0] + u[0] * dt, self.position[1] + u[1] * dt];
        self.velocity = u;
        if speed * scale > TURN_MIN_SPEED {
            let target = u[1].atan2(u[0]);
            let diff = (target - self.heading + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            self.heading = (self.heading + config.heading_smoothing * diff).rem_euclid(std::f64::consts::TAU);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_integrator_with_speed_limit() {
        let cfg = RobotConfig::default();
        let mut r = Robot::new([0.0, 0.0], [1.0, 0.0]);
        r.step([0.2, 0.0], 0.1, &cfg);
        assert!((r.position[0] - 0.02).abs() < 1e-12);
        r.step([3.0, 4.0], 0.1, &cfg);
        assert!((r.velocity[0].hypot(r.velocity[1]) - cfg.max_speed).abs() < 1e-12);
        let before = r.position;
        r.step([f64::NAN, 1.0], 0.1, &cfg);
        assert_eq!(r.position, before);
    }

    #[test]
    fn heading_turns_smoothly_towards_travel() {
        let cfg = RobotConfig::default();
        let mut r = Robot::new([0.0, 0.0], [1.0, 0.0]);
        r.step([0.0, 0.3], 0.1, &cfg);
        assert!((r.heading - std::f64::consts::FRAC_PI_4).abs() < 1e-9, "half way at smoothing 0.5");
        let h = r.heading;
        r.step([0.0, 0.0], 0.1, &cfg);
        assert_eq!(r.heading, h, "standing still keeps the heading");
    }
}
