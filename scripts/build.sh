#!/usr/bin/env bash
# Builds the native core and places the _native module inside addon/spharm_tools/, for the
# `python3` on PATH (PYTHON picks another) and, when its minor version differs, for Debian's
# /usr/bin/python3 too (the Python Debian's Blender runs; SYSTEM_PYTHON=0 skips that).
# BUILD_DIR picks the build folder (default build/); SPHARM_ARCH the -march= value. This
# in-tree build runs only on the machine that made it, so it defaults to `native` (faster, see
# bench/results/arch.md); releases (wheels, the extension zip) are built portable by
# packaging/ with CMakeLists.txt's x86-64-v2. SPHARM_BUILD_TESTS=OFF skips the GoogleTest units.
set -euo pipefail
cd "$(dirname "$0")/.."
py=${PYTHON:-python3}
dir=${BUILD_DIR:-build}
opts=(-G Ninja -DCMAKE_BUILD_TYPE=Release)
opts+=("-DSPHARM_ARCH=${SPHARM_ARCH-native}")
[ -n "${SPHARM_BUILD_TESTS:-}" ] && opts+=("-DSPHARM_BUILD_TESTS=$SPHARM_BUILD_TESTS")
pybind_dir() { "$1" -c 'import pybind11; print(pybind11.get_cmake_dir())' 2>/dev/null || echo /usr/lib/cmake/pybind11; }
cmake -S . -B "$dir" "${opts[@]}" -DPython_EXECUTABLE="$(command -v "$py")" -Dpybind11_DIR="$(pybind_dir "$py")" >/dev/null
cmake --build "$dir"
sys=/usr/bin/python3
if [ -x "$sys" ] && [ "${SYSTEM_PYTHON:-1}" != 0 ]; then
  tag() { "$1" -c 'import sys; print("%d.%d" % sys.version_info[:2])'; }
  if [ "$(tag "$py")" != "$(tag "$sys")" ]; then
    cmake -S . -B "$dir-system-python" "${opts[@]}" -DPython_EXECUTABLE="$sys" -DSPHARM_BUILD_TESTS=OFF \
      -Dpybind11_DIR="$(pybind_dir "$sys")" >/dev/null
    cmake --build "$dir-system-python"
  fi
fi
