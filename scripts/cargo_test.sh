#!/usr/bin/env sh
# `cargo test` as one ctest (cargo.test): the Rust unit, integration, doc and header tests.
# Usage: cargo_test.sh CARGO LOG   (run from the checkout; LOG receives cargo's output as well, so
# scripts/test.sh can count the tests inside from cargo's "test result:" lines)
set -eu
cargo=$1
log=$2
status=0
"$cargo" test --workspace --locked --no-fail-fast >"$log" 2>&1 || status=$?
cat "$log"
exit "$status"
