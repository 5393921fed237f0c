#!/usr/bin/env bash
# The main job, from a fresh clone: installs what gmipc needs, builds it, and runs one trial of
# the mixed scenario as four processes (sim, perception, ipc, planner) on iceoryx2, with the
# shipped GM-IPC network (models/gm-ipc-mixed) on an evaluation scene; prints the summary and
# the latency table.
# It records the run (run.mcap, for Foxglove). Extra arguments go to `gmipc run` (e.g. --seed 7,
# --realtime, --ipc oracle).
set -euo pipefail
source "$(dirname "$0")/setup.sh"
cd "$gmipc_root"
ensure_cargo
ensure_software_vulkan
ensure_runtime_dir
cargo build --release --locked --workspace --bins
out="${GMIPC_OUT:-out/run-mixed}"
target/release/gmipc run --scenario mixed --seed 9000000 --ipc models/gm-ipc-mixed.safetensors --record --out "$out" "$@"
echo
echo "summary.json:"
cat "$out/summary.json"
echo
echo "recording: $out/run.mcap: open it in Foxglove (https://app.foxglove.dev or the desktop app,"
echo "File > Open local file); panels: 3D (frame world), Plot (/planner/command.speed, /latency.end_to_end_ms)"
