#!/usr/bin/env sh
# Every function the header declares is exported by the shared library (nm -D), and the library
# exports no lgekf_ function the header does not declare.
# Usage: check_symbols.sh include/lgekf.h target/debug/liblgekf.so
set -eu
header=$1
library=$2
declared=$(grep -oE '\blgekf_[a-z0-9_]+\(' "$header" | tr -d '(' | sort -u)
exported=$(nm -D --defined-only "$library" | awk '$2 == "T" && $3 ~ /^lgekf_/ { print $3 }' | sort -u)
missing=$(printf '%s\n' "$declared" | grep -vxF "$exported" || true)
extra=$(printf '%s\n' "$exported" | grep -vxF "$declared" || true)
n=$(printf '%s\n' "$declared" | wc -l)
if [ -n "$missing" ] || [ -n "$extra" ]; then
  [ -z "$missing" ] || printf 'declared but not exported:\n%s\n' "$missing"
  [ -z "$extra" ] || printf 'exported but not declared:\n%s\n' "$extra"
  exit 1
fi
echo "all $n functions of $(basename "$header") are exported by $(basename "$library"):"
printf '%s\n' "$exported" | tr '\n' ' '
echo
