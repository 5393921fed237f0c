#!/usr/bin/env bash
# The recipe of the shipped models/gm-ipc-mixed file (docs/RESULTS.md, session 30), longer than
# `gmipc reproduce`'s: mixed and furnished data on whole-trial evidence maps with the floor seen
# free, two DAgger rounds, a slot network 192 wide. About 45 min on the 2-core development
# machine. The same commands, run by hand in session 30, made the shipped file; this script has
# not yet been run end to end (the chain is deterministic: session 29's, run again, gave the
# same scale and figures to the last digit).
#
#   launch/recipes/gm-ipc-mixed.sh OUT_DIR        # writes OUT_DIR/gm-ipc-mixed.{safetensors,json,train.csv}
set -euo pipefail
usage() { sed -n 2,9p "$0" | sed 's/^# \{0,1\}//'; }
if [[ $# -eq 1 && ($1 == -h || $1 == --help) ]]; then
    usage
    exit 0
elif [[ $# -ne 1 ]]; then
    usage >&2
    exit 2
fi
here=$(cd "$(dirname "$0")" && pwd)
out=$(mkdir -p "$1" && cd "$1" && pwd)
source "$here/../setup.sh"
cd "$gmipc_root"
ensure_cargo
ensure_runtime_dir
# Always built from this checkout (a no-op when up to date): the file depends on the binary.
cargo build --release --locked --workspace --bins
gmipc="$gmipc_root/target/release/gmipc"
maps="$here/whole-trial-evidence.toml"
train_flags=(--own-obstacles --calibrated-area 1.0 --slot-seen --components 8 --epochs 30 --patience 8)
calibrate_flags=(--scenario mixed --trials 160 --rounds 3 --epsilon 0.02 --miss 0.008 --serve-weight 0.05)
cd "$out"
step() { echo "== $(date +%T) $*"; }

step "1/8 oracle-driven data: 100 mixed and 30 furnished trials"
"$gmipc" datagen --config "$maps" --seen --scenario mixed --trials 100 --out data/mixed --force
"$gmipc" datagen --config "$maps" --seen --scenario furnished --trials 30 --out data/furnished --force
round0=(--data data/mixed --data data/furnished)
step "2/8 round-0 network (drives the first DAgger round)"
"$gmipc" train "${round0[@]}" "${train_flags[@]}" --out round0.safetensors
step "3/8 first DAgger round (seed 200)"
"$gmipc" datagen --scenario mixed --trials 100 --seed 200 --driver round0.safetensors --out data/mixed-dagger --force
"$gmipc" datagen --scenario furnished --trials 30 --seed 200 --driver round0.safetensors --out data/furnished-dagger --force
round1=("${round0[@]}" --data data/mixed-dagger --data data/furnished-dagger)
step "4/8 round-1 network"
"$gmipc" train "${round1[@]}" "${train_flags[@]}" --out round1.safetensors
step "5/8 round-1 closed-loop calibration (it drives the second round)"
"$gmipc" calibrate --model round1.safetensors "${calibrate_flags[@]}"
step "6/8 second DAgger round (seed 400)"
"$gmipc" datagen --scenario mixed --trials 100 --seed 400 --driver round1.safetensors --out data/mixed-dagger2 --force
"$gmipc" datagen --scenario furnished --trials 30 --seed 400 --driver round1.safetensors --out data/furnished-dagger2 --force
step "7/8 the file: all six data sets, a slot network 192 wide"
"$gmipc" train "${round1[@]}" --data data/mixed-dagger2 --data data/furnished-dagger2 "${train_flags[@]}" \
    --slot-width 192 --out gm-ipc-mixed.safetensors
step "8/8 closed-loop calibration"
"$gmipc" calibrate --model gm-ipc-mixed.safetensors "${calibrate_flags[@]}"
step "done: $out/gm-ipc-mixed.safetensors"
