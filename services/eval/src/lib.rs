//! Evaluation: pictures of scenes and runs (and, as the issues land, metrics, the trial runner
//! and the paper's tables).

pub mod areas;
pub mod canvas;
pub mod charts;
pub mod datagen;
pub mod evaluate;
mod font;
pub mod metrics;
pub mod plots;
pub mod recalibrate;
pub mod runner;
pub mod write;

pub use canvas::{Canvas, Rgb};
