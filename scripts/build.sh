#!/usr/bin/env bash
# Builds the native core and places the _native module inside addon/spharm_tools/, for the
# `python3` on PATH and, when its minor version differs, for Debian's /usr/bin/python3 too
# (the Python Debian's Blender runs). BUILD_DIR picks the build folder (default build/).
set -euo pipefail
cd "$(dirname "$0")/.."
py=${PYTHON:-python3}
dir=${BUILD_DIR:-build}
cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=Release -DPython_EXECUTABLE="$(command -v "$py")" >/dev/null
cmake --build "$dir"
sys=/usr/bin/python3
if [ -x "$sys" ]; then
  tag() { "$1" -c 'import sys; print("%d.%d" % sys.version_info[:2])'; }
  if [ "$(tag "$py")" != "$(tag "$sys")" ]; then
    cmake -S . -B "$dir-system-python" -G Ninja -DCMAKE_BUILD_TYPE=Release \
      -DPython_EXECUTABLE="$sys" -DSPHARM_BUILD_TESTS=OFF \
      -Dpybind11_DIR="$("$sys" -c 'import pybind11; print(pybind11.get_cmake_dir())' 2>/dev/null || echo /usr/lib/cmake/pybind11)" >/dev/null
    cmake --build "$dir-system-python"
  fi
fi
