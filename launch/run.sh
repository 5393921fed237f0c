#!/usr/bin/env bash
# The main job, from a fresh clone: installs what gmipc needs, builds it, and runs it.
# Until the four-process pipeline lands (issue "Four processes"), the job is `gmipc info`:
# the compute adapter gmipc uses here and the configuration it loads.
set -euo pipefail
source "$(dirname "$0")/setup.sh"
cd "$gmipc_root"
ensure_cargo
ensure_software_vulkan
ensure_runtime_dir
cargo build --release --locked --bin gmipc
exec target/release/gmipc info "$@"
