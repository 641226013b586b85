#!/usr/bin/env bash
# The whole test suite on a fresh Debian machine: installs what it needs, builds, then runs
# the C++ units (ctest), pytest with the pip Python (core API and the bpy module), and pytest
# inside Debian's Blender (scripts/test_blender.sh), and with CI_MATRIX the add-on tests in more
# bpy versions (scripts/test_matrix.sh). Exits non-zero on any failure.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
bash scripts/build.sh
ctest --test-dir build --output-on-failure -j2
${PYTHON:-python3} -m pytest -q tests "$@"
if [ -f scripts/test_blender.sh ]; then bash scripts/test_blender.sh; fi
# More Blenders of the support matrix, e.g. CI_MATRIX="4.2.23 5.3.1" (a 4.x LTS and the newest
# bpy, on Python 3.13): the add-on tests in their own venvs (made on first use). Off until bpy
# 4.2.23's exit crash is gone (docs/blender.md), which would fail the run after passing tests.
MATRIX="${CI_MATRIX-}"
if [ -n "$MATRIX" ]; then MATRIX="$MATRIX" bash scripts/test_matrix.sh; fi
