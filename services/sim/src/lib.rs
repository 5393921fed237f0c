//! The simulator: indoor furniture scenes built from oriented boxes, a depth camera that ray
//! casts them, a single-integrator robot, and the ground truth the paper's metrics need.
//! Everything is a pure function of (scenario, seed, step).

pub mod camera;
pub mod furnishings;
pub mod furniture;
pub mod geometry;
pub mod record;
pub mod robot;
pub mod scene;
pub mod scene_file;
pub mod simulator;
pub mod truth;

pub use camera::{DepthCamera, Frame};
pub use furniture::{FurnitureKind, Obstacle};
pub use geometry::{Box3, Rect2};
pub use record::RecordedSim;
pub use robot::Robot;
pub use scene::{Scenario, Scene};
pub use simulator::{Simulator, TrialStatus};
pub use truth::{GroundTruth, collides};

/// A seeded generator for one purpose (`stream`) of one step: independent streams keep, say,
/// camera noise from shifting when the scene generator draws one more number.
pub fn rng_for(seed: u64, stream: u64, step: u64) -> rand_chacha::ChaCha8Rng {
    use rand::SeedableRng;
    let mut s = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    s.set_stream(stream);
    s.set_word_pos((step as u128) << 20);
    s
}
