#!/usr/bin/env bash
# The add-on tests inside Debian's Blender (system Python): pytest runs in Blender's process.
# Arguments go to pytest (e.g. -k morph). The same tests run with the bpy module under
# `python3 -m pytest -q tests`.
set -euo pipefail
cd "$(dirname "$0")/.."
exec blender -b --factory-startup --python-exit-code 1 --python tests/blender/run_in_blender.py -- "$@"
