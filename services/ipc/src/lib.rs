//! The IPC stage: from (occupancy map, robot state) to a Gaussian mixture whose confidence
//! ellipses should contain the true obstacle footprint. Providers that need no training live
//! here now (`em`, `oracle`); the learned GM-IPC network plugs in as another provider.

pub mod dataset;
pub mod em;
pub mod losses;
pub mod model;
pub mod persist;
mod provider;
pub mod train;

pub use provider::{Provider, ProviderKind};
