//! What the integration tests share: the workspace's binaries (built beside bus-peer, whose path
//! only integration tests are told).

use std::path::PathBuf;

/// The release binary `name` of this workspace.
pub fn bin(name: &str) -> PathBuf {
    let path = PathBuf::from(env!("CARGO_BIN_EXE_bus-peer")).with_file_name(name);
    assert!(
        path.exists(),
        "{} is not built: run launch/test.sh (or cargo build --release --workspace)",
        path.display()
    );
    path
}

/// A built example of this crate (cargo test builds every example before running the tests).
#[allow(dead_code)]
pub fn example(name: &str) -> PathBuf {
    let path = PathBuf::from(env!("CARGO_BIN_EXE_bus-peer")).with_file_name("examples").join(name);
    assert!(path.exists(), "{} is not built: run launch/test.sh", path.display());
    path
}

pub fn gmipc() -> PathBuf {
    bin("gmipc")
}
