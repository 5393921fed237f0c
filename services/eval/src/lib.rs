//! Evaluation: the in-process trial runner, training-data collection, the paper's metrics
//! (validity, compactness, solved confidence, navigation) and their closed-loop recalibration,
//! the Monte Carlo areas, and the pictures and charts (a small PNG canvas with its own font).

pub mod areas;
pub mod bench_report;
pub mod canvas;
pub mod charts;
pub mod datagen;
pub mod evaluate;
mod font;
pub mod metrics;
pub mod plots;
pub mod recalibrate;
pub mod report;
pub mod runner;
pub mod write;

pub use canvas::{Canvas, Rgb};
