//! JSON written whole or not at all (shared_types::files).

use std::path::Path;

pub use shared_types::files::atomic_write;

/// Pretty JSON of `value`, written atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(std::io::Error::other)?;
    atomic_write(path, format!("{text}\n").as_bytes())
}
