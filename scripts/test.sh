#!/usr/bin/env bash
# The whole test suite on a fresh Debian machine: installs what it needs, builds, then runs
# the C++ units (ctest), pytest with the pip Python (core API and the bpy module), and pytest
# inside Debian's Blender (scripts/test_blender.sh). Exits non-zero on any failure.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
bash scripts/build.sh
ctest --test-dir build --output-on-failure -j2
${PYTHON:-python3} -m pytest -q tests "$@"
if [ -f scripts/test_blender.sh ]; then bash scripts/test_blender.sh; fi
