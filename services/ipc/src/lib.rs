//! The IPC stage: from (occupancy map, robot state) to a Gaussian mixture whose confidence
//! ellipses should contain the true obstacle footprint. Providers that need no training live
//! here now (`em`, `oracle`); the learned GM-IPC network plugs in as another provider.

pub mod assign;
pub mod calibrate;
pub mod dataset;
pub mod em;
pub mod losses;
pub mod model;
pub mod nearby;
pub mod persist;
mod provider;
pub mod seen;
pub mod slot_net;
pub mod slots;
pub mod train;

pub use provider::{Provider, ProviderKind};

/// The burn device of a backend name: `flex` (CPU, always built), `ndarray` (CPU, with the
/// `ndarray` feature), `wgpu` (GPU, with the `wgpu` feature).
pub fn backend_device(name: &str) -> Result<burn::prelude::Device, String> {
    match name {
        "flex" => Ok(burn::prelude::Device::flex()),
        #[cfg(feature = "ndarray")]
        #[allow(deprecated)]
        "ndarray" => Ok(burn::prelude::Device::ndarray()),
        #[cfg(feature = "wgpu")]
        "wgpu" => Ok(burn::prelude::Device::wgpu(burn::prelude::DeviceKind::DefaultDevice)),
        #[cfg(not(feature = "ndarray"))]
        "ndarray" => Err(not_built(name)),
        #[cfg(not(feature = "wgpu"))]
        "wgpu" => Err(not_built(name)),
        other => Err(format!("unknown backend {other:?}: expected flex, ndarray or wgpu")),
    }
}

#[cfg(not(all(feature = "ndarray", feature = "wgpu")))]
fn not_built(name: &str) -> String {
    format!("backend {name} is not built in: rebuild with `cargo build --release -p gmipc --features {name}`")
}
