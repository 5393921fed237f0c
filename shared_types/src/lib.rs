//! Everything that crosses a gmipc process boundary: the wire messages, the service names, the
//! size limits and the TOML configuration shared by all stages.
//!
//! Every message is `#[repr(C)]`, `bytemuck::Pod` and iceoryx2 `ZeroCopySend`, so a stage reads
//! it in place in shared memory. Receivers call [`Validate::validate`] before trusting a message.

pub mod bench;
pub mod config;
pub mod files;
pub mod geometry;
pub mod heights;
pub mod layout;
pub mod limits;
pub mod messages;
pub mod mirrors;
pub mod services;
pub mod stage;
pub mod trace;
pub mod validate;

pub use config::{Config, ConfigError};
pub use geometry::{ARENA_HALF, chi2_2};
pub use messages::*;
pub use trace::{Stamp, Trace, monotonic_ns};
pub use validate::{Validate, ValidationError};
