//! The MPC-CBF planner of paper Sec. III-E: every mixture component becomes a confidence
//! ellipse inflated by the robot radius, every ellipse a discrete-time control barrier
//! function, all inside one MPC solved by clarabel as a sequence of convex QPs.

pub mod ellipse;
pub mod gamma;
mod guide;
mod mpc;
mod pattern;
mod qp;

pub use ellipse::Ellipse;
pub use gamma::adaptive_gamma;
pub use mpc::{Plan, Planner, RETRACE_AFTER, RETRACE_STEPS};
