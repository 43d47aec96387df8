#!/usr/bin/env bash
# The project's test command: installs what it needs, builds, and runs every test.
# Usage: ./scripts/test.sh   (run from anywhere; CI calls exactly this)
#
# 1. system packages (cmake, C/C++ compilers, valgrind, mono, python3 venv, pkg-config, Eigen,
#    orocos KDL, kdl_parser, urdfdom): installed with apt-get when running as root, otherwise the
#    exact command is printed and the script stops;
# 2. the pinned cbindgen (cbindgen.toml), for the header check in tests/header.rs, and the
#    rustfmt and clippy components;
# 3. a local venv (.venv) with numpy, pytest and the Python bindings (editable);
# 4. cargo test --all-targets --no-run (compiles every Rust target in the test profile, so that
#    cargo.test below only runs them);
# 5. CMake (-DLGEKF_BUILD_TESTS=ON) builds liblgekf and the CLI (release), the C tests and
#    cpp-example/, then ctest runs everything: cargo test (cargo.test), `cargo fmt --all --check`
#    (rust.fmt), `cargo clippy --workspace --all-targets --locked -- -D warnings` (rust.clippy),
#    the C API tests as C11 and C++17 under ASan+UBSan and valgrind, the
#    exported-symbol check, the C++ programs beside KDL (cpp_example.*), the Python pytest, the C#
#    mono test and the packaging test (install, find_package, pkg-config, cpp-example standalone).
# The last line sums every test that ran, counting each Rust test inside cargo.test:
# "lgekf: N passed, N failed".
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$HOME/.cargo/bin:$PATH"

# The real recordings the tests read live beside the checkout in ../shared/data (and the biorbd
# models in ../shared/peers). Without them the tests that read them print "skipped: ..." and
# pass, except on CI (CI set), where every test must run.
if [ ! -d ../shared/data ] || [ ! -d ../shared/peers ]; then
  if [ -n "${CI:-}" ] && [ "${CI}" != false ] && [ "${CI}" != 0 ]; then
    echo "error: ../shared/data or ../shared/peers (what the tests read) is missing next to the checkout, and CI is set" >&2
    exit 1
  fi
  echo "lgekf: warning: ../shared/data or ../shared/peers is missing; the tests that read them are skipped" >&2
fi

# --- 1. system packages ------------------------------------------------------------------------
installed() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q 'install ok installed'; }
missing=()
command -v cmake >/dev/null 2>&1 || missing+=(cmake)
command -v cc >/dev/null 2>&1 || missing+=(gcc)
command -v c++ >/dev/null 2>&1 || missing+=(g++)
command -v valgrind >/dev/null 2>&1 || missing+=(valgrind)
command -v mcs >/dev/null 2>&1 || missing+=(mono-mcs)
command -v mono >/dev/null 2>&1 || missing+=(mono-runtime)
if ! command -v python3 >/dev/null 2>&1; then
  missing+=(python3 python3-venv)
elif ! python3 -c 'import ensurepip, venv' >/dev/null 2>&1; then
  missing+=(python3-venv)
fi
command -v pkg-config >/dev/null 2>&1 || missing+=(pkg-config)
command -v readelf >/dev/null 2>&1 || missing+=(binutils)
# cpp-example/: Eigen, orocos KDL, kdl_parser, urdfdom (headers and libraries).
for pkg in libeigen3-dev liborocos-kdl-dev libkdl-parser-dev liburdfdom-dev; do
  installed "$pkg" || missing+=("$pkg")
done
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" -eq 0 ]; then
    echo "lgekf: installing ${missing[*]}"
    apt-get update
    DEBIAN_FRONTEND=noninteractive apt-get install -y "${missing[@]}"
  else
    echo "error: missing system packages; install them with:" >&2
    echo "  sudo apt-get update && sudo apt-get install -y ${missing[*]}" >&2
    exit 1
  fi
fi

# --- 2. the pinned cbindgen --------------------------------------------------------------------
cbindgen_version=$(sed -n 's/^# cbindgen-version = //p' cbindgen.toml)
if [ "$(cbindgen --version 2>/dev/null || true)" != "cbindgen $cbindgen_version" ]; then
  echo "lgekf: installing cbindgen $cbindgen_version"
  cargo install cbindgen --version "$cbindgen_version" --locked
fi
for component in rustfmt clippy; do
  if ! cargo "${component/rustfmt/fmt}" --version >/dev/null 2>&1; then
    echo "lgekf: installing the $component component"
    rustup component add "$component"
  fi
done

# --- 3. the Python venv ------------------------------------------------------------------------
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
if ! .venv/bin/python -c 'import numpy, pytest' >/dev/null 2>&1; then
  .venv/bin/python -m pip install --quiet --disable-pip-version-check numpy pytest
fi
if ! .venv/bin/python -m pip show --quiet lgekf >/dev/null 2>&1; then
  .venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps -e bindings/python
fi

# --- 4. Rust: every target, built as cargo test builds it (cargo.test in ctest runs them) --------
cargo test --workspace --all-targets --no-run --locked

# --- 5. CMake/ctest: cargo test, C, C++ beside KDL, Python, C#, packaging ------------------------
log=$(mktemp)
trap 'rm -f "$log"' EXIT
cargo_log=build/cargo-test.log
rm -f "$cargo_log"
status=0
{
  cmake -S . -B build -DLGEKF_BUILD_TESTS=ON -DLGEKF_REQUIRE_ALL=ON -DLGEKF_CARGO_PROFILE=release \
    -DLGEKF_PYTHON="$PWD/.venv/bin/python" &&
    cmake --build build -j2 &&
    ctest --test-dir build --output-on-failure -j2
} 2>&1 | tee "$log" || status=$?
if [ "$status" -ne 0 ] && ! grep -q "tests failed out of" "$log"; then
  echo "lgekf: the CMake build failed before ctest ran"
  echo "lgekf: 0 passed, 1 failed"
  exit "$status"
fi

# One closing line: every Rust test inside cargo.test (cargo prints one "test result:" line per
# test binary, doc tests last, into build/cargo-test.log) plus every other ctest test ("100% tests
# passed, 0 tests failed out of 16"); cargo.test itself counts only when it failed without a
# failing Rust test (a build error).
cargo_passed=$(grep -q "cargo.test .*Passed" "$log" && echo 1 || echo 0)
[ -f "$cargo_log" ] || : >"$cargo_log"
awk -v cargo_log="$cargo_log" -v cargo_passed="$cargo_passed" '
  FILENAME == cargo_log {
    if (/^test result:/) for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) cp += $i; if ($(i+1) ~ /^failed/) cf += $i }
    next
  }
  /tests passed, [0-9]+ tests failed out of [0-9]+/ { tf = $4; tt = $NF }
  END {
    p = cp + tt - tf; f = cf + tf
    if (cargo_passed == 1) p -= 1; else if (cf > 0) f -= 1
    printf "lgekf: %d passed, %d failed\n", p, f
  }' "$cargo_log" "$log"
exit "$status"
