#!/usr/bin/env bash
# The README's first command: builds the bundled example (a generated template and individual
# with landmark vertex groups), runs the headless pipeline on it in Debian's Blender, and writes
# out/morph.blend (shape-key morph animation) and out/morph.png (rendered morph stages).
# OUT picks the output folder, DEGREE the expansion degree; extra arguments go to batch.py.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
bash scripts/build.sh
out=${OUT:-out}
mkdir -p "$out"
rm -f "$out/example.blend" "$out/morph.blend" "$out/morph.png" "$out/suzanne.blend" \
  "$out/suzanne_morph.blend" "$out/suzanne_morph.png"
# Blender's own chatter (render progress, file messages) goes to the log; step lines are shown.
run() {
  local log="$out/$1.log"; shift
  local rc=0
  blender --background --factory-startup --python-exit-code 1 "$@" >"$log" 2>&1 || rc=$?
  grep -vE '^(Fra:|Blender [0-9]|Read blend|Info: |Blender quit|$)' "$log" || true
  [ "$rc" -eq 0 ] || { echo "demo: blender failed (exit $rc), see $log" >&2; exit "$rc"; }
}
run example --python blend_examples/make_example.py -- --output "$out/example.blend"
run batch --python addon/spharm_tools/batch.py -- \
  --blend "$out/example.blend" --template template --individual individual \
  --reparameterize --degree "${DEGREE:-20}" --stages 2,6,12 --lod 6,12 --frames 1 80 \
  --output "$out/morph.blend" --render "$out/morph.png" "$@"
# Any mesh: Blender's Suzanne (open, in 3 parts, no landmarks) morphed into the creature, the
# shape keys on her own vertices (a genus-0 proxy maps her; landmark-free alignment).
run suzanne_example --python blend_examples/suzanne_example.py -- --output "$out/suzanne.blend"
run suzanne --python addon/spharm_tools/batch.py -- \
  --blend "$out/suzanne.blend" --template Suzanne --individual creature --proxy auto \
  --register auto --on-template --degree 20 --stages 4 --frames 1 60 --render-frames 1,20,40,60 \
  --engine WORKBENCH --output "$out/suzanne_morph.blend" --render "$out/suzanne_morph.png"
# Blender exits 0 even when rendering failed: the files are the verdict.
for f in "$out/example.blend" "$out/morph.blend" "$out/morph.png" "$out/suzanne_morph.blend" \
         "$out/suzanne_morph.png"; do
  [ -s "$f" ] || { echo "demo: $f was not written" >&2; exit 1; }
done
echo "demo: wrote $out/morph.blend, $out/morph.png, $out/suzanne_morph.blend and $out/suzanne_morph.png"
