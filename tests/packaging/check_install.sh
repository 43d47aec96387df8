#!/usr/bin/env sh
# Packaging test (ctest packaging.install): what a C/C++ user does with lgekf, end to end.
#   1. `cmake --install` the build tree into a temporary prefix: the header, the libraries, the
#      `lgekf` CLI in bin/ (when built) and the built-in model in share/lgekf, which the CLI loads;
#   2. find_package(lgekf) on that prefix: a C program linked with lgekf::lgekf and one with
#      lgekf::lgekf_static (which must not need liblgekf.so at run time);
#   3. the same on the build tree itself (CMAKE_PREFIX_PATH=<build dir>);
#   4. pkg-config: `pkg-config --cflags --libs lgekf` and `... lgekf-static`;
#   5. cpp-example/ configured and built standalone against the prefix (when its dependencies are
#      there), and its fk_compare run on its own small model.
# Usage: check_install.sh SOURCE_DIR BUILD_DIR WORK_DIR CMAKE CC PKG_CONFIG WITH_CPP_EXAMPLE(0|1)
#        [WITH_CLI(0|1)]
set -eu
src=$1 build=$2 work=$3 cmake=$4 cc=$5 pkgconfig=$6 cpp_example=$7 cli=${8:-0}
rm -rf "$work"
mkdir -p "$work"
prefix="$work/prefix"
consumer="$src/tests/packaging/consumer"
step() { printf '\n== %s\n' "$*"; }

step "install into $prefix"
"$cmake" --install "$build" --prefix "$prefix"

step "the built-in model in share/lgekf"
for f in fullbody.urdf fullbody_layout.json fullbody_opensim_layout.json; do
  cmp "$src/crates/core/assets/$f" "$prefix/share/lgekf/$f"
done
echo "share/lgekf: $(ls "$prefix/share/lgekf" | tr '\n' ' ')"
if [ "$cli" = 1 ]; then
  step "the installed CLI on the installed model"
  [ -x "$prefix/bin/lgekf" ] || { echo "error: $prefix/bin/lgekf is not installed" >&2; exit 1; }
  "$prefix/bin/lgekf" --version
  "$prefix/bin/lgekf" observability --model "$prefix/share/lgekf/fullbody.urdf" \
    --layout "$prefix/share/lgekf/fullbody_layout.json" --random 2
fi

step "find_package(lgekf) on the installed prefix: shared and static"
"$cmake" -S "$consumer" -B "$work/consumer" -DCMAKE_PREFIX_PATH="$prefix" -DCMAKE_C_COMPILER="$cc"
"$cmake" --build "$work/consumer"
"$work/consumer/consumer_shared"
"$work/consumer/consumer_static"
if readelf -d "$work/consumer/consumer_static" | grep -q 'liblgekf'; then
  echo "error: consumer_static depends on liblgekf.so" >&2
  exit 1
fi
readelf -d "$work/consumer/consumer_shared" | grep -q 'liblgekf.so' || {
  echo "error: consumer_shared does not link liblgekf.so" >&2
  exit 1
}

step "find_package(lgekf) on the build tree"
"$cmake" -S "$consumer" -B "$work/consumer-build-tree" -DCMAKE_PREFIX_PATH="$build" -DCMAKE_C_COMPILER="$cc"
"$cmake" --build "$work/consumer-build-tree" --target consumer_shared
"$work/consumer-build-tree/consumer_shared"

step "pkg-config lgekf and lgekf-static"
PKG_CONFIG_PATH="$prefix/lib/pkgconfig"
export PKG_CONFIG_PATH
libdir=$("$pkgconfig" --variable=libdir lgekf)
echo "pkg-config --cflags --libs lgekf: $("$pkgconfig" --cflags --libs lgekf)"
# shellcheck disable=SC2046 # the flags are words
"$cc" -o "$work/pc_shared" "$consumer/consumer.c" $("$pkgconfig" --cflags --libs lgekf) -lm -Wl,-rpath,"$libdir"
"$work/pc_shared"
echo "pkg-config --cflags --libs lgekf-static: $("$pkgconfig" --cflags --libs lgekf-static)"
# shellcheck disable=SC2046
"$cc" -o "$work/pc_static" "$consumer/consumer.c" $("$pkgconfig" --cflags --libs lgekf-static)
"$work/pc_static"

if [ "$cpp_example" = 1 ]; then
  step "cpp-example standalone against the installed prefix"
  "$cmake" -S "$src/cpp-example" -B "$work/cpp-example" -DCMAKE_PREFIX_PATH="$prefix" -DLGEKF_HUMAN_URDF="$work/none.urdf"
  "$cmake" --build "$work/cpp-example" -j2
  "$work/cpp-example/fk_compare" "$src/cpp-example/models/fk_arm.urdf" "$src/cpp-example/models/fk_arm_markers.json" --configs 100
else
  step "cpp-example skipped (its dependencies are missing)"
fi
printf '\npackaging: install (library, assets%s), find_package (shared, static, build tree), pkg-config%s: OK\n' \
  "$([ "$cli" = 1 ] && echo ', CLI' || true)" "$([ "$cpp_example" = 1 ] && echo ', cpp-example standalone' || true)"
