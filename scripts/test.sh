#!/usr/bin/env bash
# The whole test suite on a fresh Debian machine: installs what it needs, builds, packages the
# extension zip (scripts/package_extension.sh: the portable native wheels, reused once built;
# PACKAGE=0 skips it and the install tests then skip), then runs the C++ units (ctest), pytest
# with the pip Python (core API and the bpy module), pytest inside Debian's Blender
# (scripts/test_blender.sh), and the add-on tests in more bpy versions (scripts/test_matrix.sh:
# CI_MATRIX, default a 4.x LTS and the newest bpy, "" for none). Exits non-zero on any failure.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
bash scripts/build.sh
if [ "${PACKAGE:-1}" != 0 ]; then bash scripts/package_extension.sh; fi
ctest --test-dir build --output-on-failure -j2
${PYTHON:-python3} -m pytest -q tests "$@"
if [ -f scripts/test_blender.sh ]; then bash scripts/test_blender.sh; fi
# More Blenders of the support matrix: a 4.x LTS and the newest bpy (on Python 3.13; its leg
# skips with a message where no Python 3.13 exists), each in its own venv made on first use.
MATRIX="${CI_MATRIX-4.2.23 5.3.1}"
if [ -n "$MATRIX" ]; then MATRIX="$MATRIX" bash scripts/test_matrix.sh; fi
