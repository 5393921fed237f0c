//! Hard size limits of the wire format. Configs are validated against these, so a stage can size
//! its shared-memory segments once at start and never allocate on the hot path.

/// Default depth camera resolution (DESIGN.md): 160 x 120 = 19,200 rays.
pub const DEFAULT_CAMERA_WIDTH: u32 = 160;
pub const DEFAULT_CAMERA_HEIGHT: u32 = 120;
/// Largest camera the config accepts (the cloud service is sized from the config, not this).
pub const MAX_CAMERA_PIXELS: u32 = 1280 * 960;

/// Occupancy grid side in cells, default and accepted range.
pub const DEFAULT_GRID_CELLS: u32 = 128;
pub const MIN_GRID_CELLS: u32 = 8;
pub const MAX_GRID_CELLS: u32 = 1024;

/// Components a mixture message can carry (the paper uses K_max = 5 or 7).
pub const K_MAX: usize = 8;

/// Ground-truth footprint points V_t per step (2.5 cm spacing over a few pieces of furniture).
pub const MAX_TRUTH_POINTS: usize = 65_536;

/// What every publish-subscribe service of a run is created with, by every stage in every
/// language (iceoryx2 refuses to open a service with other limits than it was created with):
/// one publisher, up to four subscribers each holding up to four samples, eight nodes, no
/// history. Event services: `BUS_MAX_NODES` nodes, notifiers and listeners.
pub const BUS_MAX_PUBLISHERS: usize = 1;
pub const BUS_MAX_SUBSCRIBERS: usize = 4;
pub const BUS_BUFFER: usize = 4;
pub const BUS_MAX_NODES: usize = 8;
pub const BUS_HISTORY_SIZE: usize = 0;
