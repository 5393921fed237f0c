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

pub fn gmipc() -> PathBuf {
    bin("gmipc")
}
