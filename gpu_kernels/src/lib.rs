//! Compute kernels of gmipc: each is a WGSL compute shader with a CPU reference of identical
//! semantics, behind one [`Compute`] context that picks the adapter by policy
//! (`GMIPC_COMPUTE=auto|gpu|software|cpu`) and says which one it took.

mod adapter;
mod gpu;
pub mod raster;
pub mod union_area;

pub use adapter::{AdapterKind, AdapterReport, Compute, ComputeError, policy_from_env};
pub use raster::{AUTO_CPU_POINTS, rasterize_cpu};
pub use union_area::AUTO_CPU_SAMPLES;
