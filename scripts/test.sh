#!/usr/bin/env bash
# The project's test command: installs what it needs, builds, and runs every test.
# Usage: ./scripts/test.sh   (run from anywhere; CI calls exactly this)
#
# 1. system tools (cmake, C/C++ compilers, valgrind, mono, python3 venv): installed with apt-get
#    when running as root, otherwise the exact command is printed and the script stops;
# 2. the pinned cbindgen (cbindgen.toml), for the header check in tests/header.rs;
# 3. a local venv (.venv) with numpy, pytest and the Python bindings (editable);
# 4. cargo build + cargo test (Rust unit, integration and header tests);
# 5. CMake + ctest: the C API tests as C11 and C++17 under ASan+UBSan, a valgrind run, the
#    Python pytest and the C# mono test.
# The last line sums every test that ran: "lgekf: N passed, N failed".
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$HOME/.cargo/bin:$PATH"

# The real recordings the tests read live beside the checkout in ../shared/data.
if [ ! -d ../shared/data ]; then
  echo "error: ../shared/data (the recordings the tests read) is missing next to the checkout" >&2
  exit 1
fi

# --- 1. system tools ---------------------------------------------------------------------------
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

# --- 4. Rust -------------------------------------------------------------------------------------
cargo build --all-targets --locked
log=$(mktemp)
trap 'rm -f "$log"' EXIT
status=0
cargo test --locked --no-fail-fast 2>&1 | tee "$log" || status=$?

# --- 5. C, C++, Python, C# through CMake/ctest ---------------------------------------------------
ctest_status=0
{
  cmake -S . -B build -DLGEKF_REQUIRE_ALL=ON -DLGEKF_PYTHON="$PWD/.venv/bin/python" &&
    cmake --build build -j2 &&
    ctest --test-dir build --output-on-failure -j2
} 2>&1 | tee -a "$log" || ctest_status=$?
if [ "$ctest_status" -ne 0 ] && ! grep -q "tests failed out of" "$log"; then
  echo "lgekf: the CMake build failed before ctest ran" | tee -a "$log"
  echo "test result: FAILED. 0 passed; 1 failed" >>"$log"
fi
[ "$ctest_status" -eq 0 ] || status=$ctest_status

# One closing line over every test binary (cargo prints one per binary, doc tests last) and
# ctest's summary ("100% tests passed, 0 tests failed out of 12").
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
     /tests passed, [0-9]+ tests failed out of [0-9]+/ { f += $4; p += $NF - $4 }
     END { printf "lgekf: %d passed, %d failed\n", p, f }' "$log"
exit "$status"
