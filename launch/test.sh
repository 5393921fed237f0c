#!/usr/bin/env bash
# The whole test suite, from a fresh clone: installs what the tests need, builds optimised
# (tests and binaries share one release build), runs every test of every crate.
set -euo pipefail
source "$(dirname "$0")/setup.sh"
cd "$gmipc_root"
ensure_cargo
ensure_software_vulkan
ensure_runtime_dir
ensure_python_clients
start=$(date +%s)
cargo test --release --workspace --locked "$@"
echo "launch/test.sh: all tests passed in $(( $(date +%s) - start )) s"
