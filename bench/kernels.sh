#!/usr/bin/env bash
# Per-frame medians on fullbody3d (predict + marker update, IMU update with 13 IMUs) for every
# kernel of lgekf-kernels the CPU runs (LGEKF_KERNEL=portable|avx2|avx512), alternated in one
# command: the host's speed drifts, so compare within a round. BASELINE=<another frame_loop
# binary> (e.g. built from an older commit) joins every round.
#
#   bash bench/kernels.sh [rounds, default 3] [frames per run, default 2000]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
MODEL="${BIORBD_PEER:-$ROOT/../shared/peers/biorbd}/models/fullbody3d.bioMod"
cargo build --release -p lgekf-experiments --bin frame_loop
BIN="${CARGO_TARGET_DIR:-$ROOT/target}/release/frame_loop"
kernels="portable"
grep -qw avx2 /proc/cpuinfo && grep -qw fma /proc/cpuinfo && kernels="$kernels avx2"
grep -qw avx512f /proc/cpuinfo && kernels="$kernels avx512"
echo "== $(grep -m1 'model name' /proc/cpuinfo | sed 's/.*: //'), $(nproc) cores, $(uptime | sed 's/.*load average/load average/')"
for _ in $(seq "${1:-3}"); do
    if [ -n "${BASELINE:-}" ]; then
        echo -n "baseline: "; "$BASELINE" "${2:-2000}" "$MODEL" | head -1
    fi
    for k in $kernels; do
        echo -n "$k: "; LGEKF_KERNEL=$k "$BIN" "${2:-2000}" "$MODEL" | head -1
    done
done
