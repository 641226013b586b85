#!/usr/bin/env bash
# The add-on tests (tests/blender) in every Blender of the support matrix:
#   debian      Debian's Blender binary (3.4.1 on Debian 12), legacy add-on, system Python
#   4.2.23 4.5.17 5.0.1   the bpy module from PyPI (Python 3.11)
#   5.3.1       the newest bpy on PyPI (Python 3.13: scripts/python313.sh finds one; without
#               it the leg is skipped, with that message)
# Each bpy gets its own virtualenv under MATRIX_VENVS (default ~/.cache/spharm-venvs), made and
# filled on first use (bpy, pytest, scipy, meshio, zarr, matplotlib, libigl, scikit-learn; ~450 MB a version). The
# native module comes from the in-tree build, or else the extension's wheel
# (scripts/package_extension.sh), or else is built for that Python (build-py313/ for 3.13).
# Prints a Markdown table of the results and exits non-zero if any version failed.
#   MATRIX="debian 4.2.23 5.3.1"  picks versions;  arguments go to pytest (e.g. -k morph).
#   MATRIX_REPORT=file            also writes the table there.
set -uo pipefail
cd "$(dirname "$0")/.."
venvs=${MATRIX_VENVS:-$HOME/.cache/spharm-venvs}
matrix=${MATRIX:-"debian 4.2.23 4.5.17 5.0.1 5.3.1"}
. scripts/python313.sh
py313=$(find_python313 || true)

python_for() {  # base interpreter of a bpy version: 5.1+ wheels are Python 3.13 only
  case "$1" in
    4.*|5.0.*) command -v python3.11 || command -v python3 ;;
    *) [ -n "$py313" ] && echo "$py313" ;;
  esac
}

venv_for() {  # makes the venv of bpy $1 (once) and prints its python
  local v=$1 dir="$venvs/bpy-$1"
  if ! "$dir/bin/python" -c "import bpy, pytest, scipy, meshio, pybind11, zarr, matplotlib, igl, sklearn" >/dev/null 2>&1; then
    mkdir -p "$venvs"
    [ -x "$dir/bin/python" ] || "$(python_for "$v")" -m venv "$dir" || return 1
    "$dir/bin/python" -m pip install -q "bpy==$v" pytest scipy meshio pybind11 "zarr>=3" matplotlib "libigl>=2.5,<3" "scikit-learn>=1.3,<1.8" >&2 || return 1
  fi
  echo "$dir/bin/python"
}

native_for() {  # a native module for the Python $1: in-tree, installed, the extension's wheel, or built
  local py=$1 suffix tag wheel
  native_path=""
  suffix=$("$py" -c 'import sysconfig; print(sysconfig.get_config_var("EXT_SUFFIX"))')
  [ -f "addon/spharm_tools/_native$suffix" ] && return 0
  "$py" -c "import spharm_native.v2._native" >/dev/null 2>&1 && return 0
  tag=$("$py" -c 'import sys; print("%d%d" % sys.version_info[:2])')
  # The repaired wheel of scripts/package_extension.sh, unpacked beside the venv (PYTHONPATH of
  # this run only; the clean-profile install test leaves it out).
  wheel=$(ls build-extension/wheels/spharm_native-*-cp$tag-*.whl 2>/dev/null | tail -1)
  if [ -n "$wheel" ]; then
    native_path="$PWD/build-extension/site-cp$tag"
    if [ ! -d "$native_path/spharm_native" ] || [ "$wheel" -nt "$native_path/spharm_native" ]; then
      rm -rf "$native_path"  # a wheel built since: unpack it again
      "$py" -m pip install -q --no-deps --target "$native_path" "$wheel" >&2
    fi
    return 0
  fi
  PYTHON="$py" BUILD_DIR="build-py$tag" SYSTEM_PYTHON=0 SPHARM_BUILD_TESTS=OFF nice bash scripts/build.sh >&2
}

summary() {  # pytest's closing counts of a log, e.g. "52 passed, 3 skipped"
  grep -E '^[=]* ?[0-9]+ (passed|failed|error)' "$1" | tail -1 | sed -E 's/=//g; s/ in [0-9.]+s.*//; s/^ *//'
}

rows=() failed=0 n_ok=0 n_bad=0 n_skip=0
for v in $matrix; do
  log=$(mktemp); rc=0
  if [ "$v" != debian ] && [ -z "$(python_for "$v")" ]; then
    # Not a failure of the add-on: this machine lacks the Python that bpy $v is built for.
    echo "matrix: bpy $v skipped: it needs Python 3.13 and none was found (set PYTHON313; Debian 13 has python3.13)" >&2
    rows+=("| bpy $v (extension) | 3.13 | skipped: no Python 3.13 on this machine (PYTHON313) |")
    n_skip=$((n_skip + 1)); continue
  fi
  if [ "$v" = debian ]; then
    label="Debian Blender $(blender -v 2>/dev/null | awk '/^Blender/{print $2; exit}') (legacy add-on)"
    pyver=$(/usr/bin/python3 -c 'import sys; print("%d.%d" % sys.version_info[:2])')
    bash scripts/test_blender.sh "$@" >"$log" 2>&1 || rc=$?
  else
    label="bpy $v (extension)"
    py=$(venv_for "$v") || { rows+=("| $label | - | venv/pip install failed |"); failed=1; n_bad=$((n_bad + 1)); continue; }
    pyver=$("$py" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
    native_for "$py" || { rows+=("| $label | $pyver | native build failed |"); failed=1; n_bad=$((n_bad + 1)); continue; }
    # test_ui_session drives Debian's Blender whatever the bpy: once, from scripts/test.sh
    PYTHONPATH="$native_path${PYTHONPATH:+:$PYTHONPATH}" \
      "$py" -m pytest -q -p no:cacheprovider tests/blender --ignore=tests/blender/test_ui_session.py "$@" >"$log" 2>&1 || rc=$?
  fi
  result=$(summary "$log"); [ -n "$result" ] || result="no pytest summary"
  if [ $rc -ne 0 ]; then
    failed=1; result="FAILED (exit $rc): $result"
    tail -30 "$log" >&2
  fi
  if [ $rc -eq 0 ]; then n_ok=$((n_ok + 1)); else n_bad=$((n_bad + 1)); fi
  echo "matrix: $label: $result" >&2
  rows+=("| $label | $pyver | $result |")
  rm -f "$log"
done
table=$(printf '| Blender | Python | tests/blender |\n|---|---|---|\n'; printf '%s\n' "${rows[@]}")
echo "$table"
[ -n "${MATRIX_REPORT:-}" ] && echo "$table" >"$MATRIX_REPORT"
echo "matrix: $n_ok passed, $n_bad failed, $n_skip skipped"  # Blender versions, not tests
exit $failed
