//! The perception stage (paper Fig. 1a): a depth cloud becomes obstacle boxes, the points inside
//! the boxes become y-hat, and y-hat rasterized into the world grid becomes the occupancy map.
//! A seeded error model makes the boxes as imperfect as a learned detector's.

pub mod boxfit;
mod cells;
pub mod cluster;
pub mod errors;
mod stage;

pub use boxfit::DetectedBox;
pub use stage::{FrameReport, PHASES, Perception};
