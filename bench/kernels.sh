#!/usr/bin/env bash
# Per-frame medians on fullbody3d (predict + marker update, IMU update with 13 IMUs) with the
# four-lane kernels (LGEKF_NO_AVX512=1) and the default ones (eight AVX-512 lanes where the CPU
# has them), alternated in one command: the host's speed drifts, so compare within a pair.
#
#   bash bench/kernels.sh [pairs, default 5] [frames per run, default 2000]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
MODEL="${BIORBD_PEER:-$ROOT/../shared/peers/biorbd}/models/fullbody3d.bioMod"
cargo build --release -p lgekf-experiments --bin frame_loop
BIN="${CARGO_TARGET_DIR:-$ROOT/target}/release/frame_loop"
echo "== $(grep -m1 'model name' /proc/cpuinfo | sed 's/.*: //'), $(nproc) cores, $(uptime | sed 's/.*load average/load average/')"
for _ in $(seq "${1:-5}"); do
    LGEKF_NO_AVX512=1 "$BIN" "${2:-2000}" "$MODEL" | head -1
    "$BIN" "${2:-2000}" "$MODEL" | head -1
done
