#!/usr/bin/env bash
# The extension zip installed and run on glibc 2.31: in the Debian 11 root of
# scripts/oldglibc_root.sh, the zip's own test (tests/blender/test_extension.py) through
# scripts/test_matrix.sh, with the bpy module from PyPI in a venv of the root's CPython 3.11
# (bpy 4.2: Blender 4.2-5.0's Python) and 3.13 (bpy 5.1+): the zip is installed into a fresh
# Blender profile, enabled, its native module must come from the zip's wheel, and check,
# parameterize, expand, register and morph run on a shared mesh through its operators; a copy
# without the running Python's wheel must be refused.
#   ZIP=dist/spharm_tools-<version>-linux_x64.zip  (OLDGLIBC=1 scripts/package_extension.sh)
#   MATRIX="4.2.23 5.3.1"  bpy versions; each is first fetched with `pip download` in the root,
#                          which takes only a wheel whose tag that glibc accepts
#   DATA=../shared/data    bind-mounted read-only into the root for the test
#   OUT=build-oldglibc     check-extension.txt: what ran there and its output
# Root and the network (PyPI, Debian's mirror), as scripts/oldglibc_root.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
out=$root/${OUT:-build-oldglibc}
zip=${ZIP:-$(ls dist/spharm_tools-*-linux_x64.zip | tail -1)}
matrix=${MATRIX:-"4.2.23 5.3.1"}
data=$(realpath "${DATA:-$root/../shared/data}")
mkdir -p "$out"
. scripts/oldglibc_root.sh
oldglibc_prepare
mkdir -p "$C/build/src/dist" && cp "$zip" "$C/build/src/dist/"
oldglibc_mount "$data" /build/shared/data  # conftest's ../shared/data of /build/src

# What the bpy module loads beside glibc (X11, GL), as in any desktop system.
in_root 'apt-get install -y -qq libx11-6 libxrender1 libxxf86vm1 libxfixes3 libxi6 libxkbcommon0 libsm6 libgl1 libegl1 libwayland-client0 >/dev/null' >&2
log=$out/check-extension.txt
{
  echo "\$ ldd --version | head -1"; in_root 'ldd --version | head -1'
  for v in $matrix; do
    case $v in 4.*|5.0.*) p=$(oldglibc_python_path 3.11) ;; *) p=$(oldglibc_python_path 3.13) ;; esac
    echo "\$ $p -m pip download --no-deps -d /build/pkgs bpy==$v"
    in_root "$p -m pip download -q --no-deps -d /build/pkgs bpy==$v && ls /build/pkgs | grep -F 'bpy-$v-'"
  done
  echo "\$ auditwheel show (each native wheel of $(basename "$zip"))"
  in_root "python3 -c 'import auditwheel' 2>/dev/null || python3 -m pip install -q auditwheel
    rm -rf /build/zip && mkdir /build/zip && cd /build/zip && python3 -m zipfile -e /build/src/dist/$(basename "$zip") . &&
    for w in spharm_tools/wheels/spharm_native-*.whl; do python3 -m auditwheel show \$w; done"
  echo "\$ MATRIX='$matrix' PYTHON313=/opt/py313/bin/python3.13 bash scripts/test_matrix.sh -k test_zip"
  in_root "cd /build/src && MATRIX='$matrix' MATRIX_VENVS=/build/venvs PYTHON313=/opt/py313/bin/python3.13 \
    nice bash scripts/test_matrix.sh -k test_zip 2>&1"
} 2>&1 | tee "$log" >&2
