#!/usr/bin/env bash
# The project's test command: installs what it needs, builds, and runs every test.
# Usage: ./scripts/test.sh   (run from anywhere; CI calls exactly this)
set -euo pipefail
cd "$(dirname "$0")/.."

# The real recordings the tests read live beside the checkout in ../shared/data.
if [ ! -d ../shared/data ]; then
  echo "error: ../shared/data (the recordings the tests read) is missing next to the checkout" >&2
  exit 1
fi

cargo build --all-targets --locked
log=$(mktemp)
trap 'rm -f "$log"' EXIT
status=0
cargo test --locked --no-fail-fast 2>&1 | tee "$log" || status=$?
# One closing line over every test binary (cargo prints one per binary, doc tests last).
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
     END { printf "lgekf: %d passed, %d failed\n", p, f }' "$log"
exit "$status"
