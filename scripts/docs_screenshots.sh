#!/usr/bin/env bash
# Retakes the screenshots of docs/blender.md's walk-through (docs/walkthrough/*.png) in Debian's
# Blender with its real UI under Xvfb: installs the packaged zip (scripts/package_extension.sh)
# into a fresh profile, imports the example's two meshes, places their
# landmarks, runs Morph Selected and renders the morph (blend_examples/walkthrough.py).
#   OUT=docs/walkthrough  where the PNGs go;  PANEL=docs/panel.png  the whole panel at the end
set -euo pipefail
cd "$(dirname "$0")/.."
out=${OUT:-docs/walkthrough}
# The zip of this checkout's files (the native wheels are reused once built).
zip=$(bash scripts/package_extension.sh | tail -1)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# A profile of its own: the user's Blender settings and add-ons stay untouched, and the
# factory settings without a splash (a file on the command line keeps it away).
export BLENDER_USER_SCRIPTS=$tmp/profile/scripts BLENDER_USER_CONFIG=$tmp/profile/config
unset PYTHONPATH
blender -b --factory-startup --python-exit-code 1 --python-expr \
  "import bpy; bpy.ops.wm.read_homefile(use_empty=True); bpy.ops.wm.save_as_mainfile(filepath='$tmp/start.blend')" >/dev/null
mkdir -p "$tmp/meshes"
blender -b --factory-startup --python-exit-code 1 --python blend_examples/walkthrough.py -- \
  --prepare --meshes "$tmp/meshes" >/dev/null
rm -rf "$out"
# (3.4 reads and saves the preferences of ~/.config whatever BLENDER_USER_CONFIG says)
HOME=$tmp/home XDG_CONFIG_HOME=$tmp/home/.config xvfb-run -a -s "-screen 0 1400x1300x24" blender --enable-event-simulate "$tmp/start.blend" \
  --python blend_examples/walkthrough.py -- --zip "$zip" --meshes "$tmp/meshes" --out "$out" \
  --panel "${PANEL:-docs/panel.png}"
for f in install import landmarks match running morph render; do
  [ -s "$out/$f.png" ] || { echo "docs_screenshots: $out/$f.png was not written" >&2; exit 1; }
done
ls -l "$out"
