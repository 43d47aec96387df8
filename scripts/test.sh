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
cargo test --locked --no-fail-fast
