#!/usr/bin/env bash
# One command: lgekf vs biorbd's KalmanReconsMarkers side by side (issue 7, points 3 and 4).
#
#   bash bench/side_by_side.sh [extra args for bench/side_by_side.py, e.g. --sigmas 1 --keep]
#
# Creates .venv-biorbd in the repo root (biorbd + numpy from PyPI; Python 3.11 by default,
# override with PYTHON=...), builds crates/experiments/src/bin/side_by_side.rs in release, then runs
# bench/side_by_side.py: same fullbody3d model, trajectory and noise as
# ../shared/peers/biorbd/bench_kalman.py, both filters back to back, and prints the table.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
PEER="${BIORBD_PEER:-$ROOT/../shared/peers/biorbd}"
VENV="$ROOT/.venv-biorbd"
export PYTHONDONTWRITEBYTECODE=1  # never write into the read-only peer folder
PYTHON="${PYTHON:-python3.11}"
command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3

if ! "$VENV/bin/python" -c "import biorbd, numpy" >/dev/null 2>&1; then
    echo "== creating $VENV (pip install biorbd numpy)"
    "$PYTHON" -m venv "$VENV"
    "$VENV/bin/pip" install -q --disable-pip-version-check biorbd numpy
fi

echo "== building crates/experiments/src/bin/side_by_side.rs (release)"
cargo build --release -p lgekf-experiments --bin side_by_side
BIN="${CARGO_TARGET_DIR:-$ROOT/target}/release/side_by_side"

echo "== machine: $(nproc) cores, $(uptime | sed 's/.*load average/load average/')"
"$VENV/bin/python" "$ROOT/bench/side_by_side.py" --lgekf-bin "$BIN" --peer "$PEER" "$@"
echo "== done: $(uptime | sed 's/.*load average/load average/')"
