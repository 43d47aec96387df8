#!/usr/bin/env bash
# Runs the README's C, Python and shell snippets as written (the Rust one is a doc test of the
# root crate, src/lib.rs). Usage: readme_snippets.sh LIBDIR PYTHON   (from the checkout)
#   LIBDIR  the directory with liblgekf.so (cargo's target/release)
#   PYTHON  a Python with numpy and the lgekf package installed (.venv/bin/python)
# Each fenced block runs from the checkout root; any failure fails the script. In the shell
# blocks, `./scripts/test.sh` is not run (this script is part of it).
set -euo pipefail
cd "$(dirname "$0")/.."
libdir=$1
python=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# Writes the fenced blocks with info string $1 to $work/$1.N, one file per block.
extract() {
  awk -v lang="$1" -v dir="$work" '
    $0 == "```" lang { n++; file = dir "/" lang "." n; inside = 1; next }
    inside && /^```/ { inside = 0; close(file); next }
    inside { print > file }' README.md
}
for lang in c python sh; do extract "$lang"; done

ran=0
for f in "$work"/c.*; do
  [ -e "$f" ] || continue
  cc -std=c11 -Wall -Wextra -Wpedantic -Werror -Iinclude -x c "$f" -o "$work/snippet" \
    -L"$libdir" -llgekf -lm -Wl,-rpath,"$libdir"
  "$work/snippet"
  echo "readme: C snippet ${f##*.} ok"
  ran=$((ran + 1))
done
for f in "$work"/python.*; do
  [ -e "$f" ] || continue
  LGEKF_LIBRARY="$libdir/liblgekf.so" "$python" "$f"
  echo "readme: Python snippet ${f##*.} ok"
  ran=$((ran + 1))
done
for f in "$work"/sh.*; do
  [ -e "$f" ] || continue
  grep -v '^\./scripts/test\.sh' "$f" >"$f.run" || true
  bash -euo pipefail "$f.run"
  echo "readme: shell snippet ${f##*.} ok"
  ran=$((ran + 1))
done
if [ "$ran" -lt 4 ]; then
  echo "readme: expected a C, a Python and two shell snippets, ran $ran" >&2
  exit 1
fi
echo "readme: $ran snippets ran"
