#!/usr/bin/env bash
# Builds the installable add-on: dist/spharm_tools-<version>-linux_x64.zip, through Blender's
# own extension builder (bl_pkg's blender_ext.py). The zip holds the Python package, its
# manifest and, listed in the manifest's `wheels`, the native module as manylinux wheels for
# each Python ABI current Blenders use (cp311: 4.2-5.0 and Debian's 3.4.1; cp313: 5.1+), each
# holding the module once per x86-64 level (v2/: portable, v3/: AVX2, v4/: AVX-512; the
# add-on's loader picks the best the CPU runs) and repaired by auditwheel so CHOLMOD,
# OpenBLAS, LAPACK and libgomp travel inside them, plus meshio and its pure-Python dependencies (numpy is in
# Blender). Its files sit in one spharm_tools/ folder, so Blender 3.x installs the same zip as
# a legacy add-on (it then unpacks the wheel of its Python itself, see _load_native.py).
#   PYTHONS="python3 /path/to/python3.13"  interpreters to build wheels for (default: python3 and
#              a Python 3.13: PYTHON313, python3.13 or pyenv's, see python313.sh)
#   OUT=dist  WORK=build-extension
#   OLDGLIBC=1 builds the native wheels (step 1 of this script, run there with WHEELS_ONLY=1)
#              in the Debian 11 root of scripts/oldglibc_root.sh (ROOT; root and the network),
#              for its CPython 3.11 and 3.13: manylinux_2_31 instead of this system's tag; the
#              zip is assembled here from them
#   WHEELS_ONLY=1  stops after the native wheels (WORK/wheels)
#   REBUILD=1  builds the native wheels again (by default a wheel already in WORK/raw/<tag>
#              with every level is reused). The core library does not depend on Python: it is
#              built once a level (WORK/core) and linked into each Python's wheel.
# Prints the zip's path; WORK/auditwheel.txt keeps `auditwheel show` of each native wheel.
# Fails if a wheel is not manylinux-compliant, or if a level's module holds instructions of a
# higher level (objdump: the v2 module no AVX at all, v3 no AVX-512).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
out=${OUT:-dist}; work=${WORK:-build-extension}
. scripts/python313.sh
py313=$(find_python313 || true)
if [ -z "${PYTHONS:-}" ] && [ -z "$py313" ] && [ "${OLDGLIBC:-0}" != 1 ]; then
  echo "package: no Python 3.13 (PYTHON313): the zip gets no cp313 module, Blender 5.1+ will refuse it" >&2
fi
pythons=${PYTHONS:-"python3 $py313"}
py=python3  # runs auditwheel and Blender's builder (the bpy module's copy of blender_ext.py)
version=$("$py" -c 'import tomllib, sys; print(tomllib.load(open(sys.argv[1], "rb"))["version"])' addon/spharm_tools/blender_manifest.toml)

rm -rf "$work/wheels" "$work/stage" "$work/auditwheel.txt"
mkdir -p "$work/wheels" "$work/stage" "$out"

# 1. The native module, once per Python ABI and x86-64 level, with its libraries vendored.
native_wheels() {
  "$py" -c "import auditwheel" 2>/dev/null || "$py" -m pip install -q auditwheel patchelf
  [ "${REBUILD:-0}" = 1 ] && rm -rf "$work/raw"
  mkdir -p "$work/raw"
  levels=$("$py" -c 'import tomllib, sys; print(tomllib.load(open(sys.argv[1], "rb"))["tool"]["scikit-build"]["cmake"]["define"]["SPHARM_ISA_LEVELS"])' packaging/native_wheel/pyproject.toml)
  level_dirs=$(echo "$levels" | tr ';' '\n' | sed 's/^x86-64-//')
  has_levels() {  # the wheel $1 holds the module of every level
    "$py" - "$1" $level_dirs <<'PY'
import sys, zipfile
names = zipfile.ZipFile(sys.argv[1]).namelist()
sys.exit(not all(any(n.startswith(f"spharm_native/{v}/_native.") for n in names) for v in sys.argv[2:]))
PY
  }
  core_built=0
  for p in $pythons; do
    tag=$("$p" -c 'import sys; print("cp%d%d" % sys.version_info[:2])')
    raw=$(ls "$work"/raw/"$tag"/spharm_native-*-"$tag"-*.whl 2>/dev/null | tail -1 || true)
    if [ -z "$raw" ] || ! has_levels "$raw"; then
      if [ "$core_built" = 0 ]; then
        echo "package: building the core library at ${levels//;/, }" >&2
        cmake -S . -B "$work/core" -G Ninja -DCMAKE_BUILD_TYPE=Release -DSPHARM_BUILD_PYTHON=OFF \
          -DSPHARM_BUILD_TESTS=OFF "-DSPHARM_ISA_LEVELS=$levels" >/dev/null
        nice cmake --build "$work/core" >&2
        core_built=1
      fi
      echo "package: building the native wheel for $tag" >&2
      rm -rf "$work/raw/$tag"
      # A CMake folder per Python: one shared folder would keep the first Python in its cache.
      (cd packaging/native_wheel && nice "$p" -m pip wheel -q --no-deps -C build-dir="$root/$work/cmake-$tag" \
         -C cmake.define.SPHARM_CORE_PREBUILT="$root/$work/core" -w "$root/$work/raw/$tag" .)
    fi
    nice "$py" -m auditwheel repair -w "$work/wheels" "$work"/raw/"$tag"/spharm_native-*-"$tag"-*.whl \
      >"$work/repair-$tag.log" 2>&1 || { cat "$work/repair-$tag.log" >&2; exit 1; }
  done
  # No module may use instructions above its level: v2 none of AVX (VEX: v-mnemonics, ymm),
  # v3 none of AVX-512 (zmm, mask registers, xmm/ymm16-31). Vendored OpenBLAS dispatches on its own.
  higher_isa() {  # prints the count of instructions above level $2 in the module $1
    local pattern
    case "$2" in
      v2) pattern='^\s*[0-9a-f]+:\s+v[a-z0-9]+\s|%[yz]mm|%k[0-7]' ;;
      v3) pattern='%zmm|%k[0-7]|%[xy]mm(1[6-9]|2[0-9]|3[01])' ;;
      *) echo 0; return ;;
    esac
    objdump -d --no-show-raw-insn "$1" | grep -cE "$pattern" || true
  }
  rm -rf "$work/isa"; mkdir -p "$work/isa"
  for w in "$work"/wheels/spharm_native-*.whl; do
    (cd "$work/isa" && "$py" -m zipfile -e "$root/$w" "$(basename "$w")")
    for v in $level_dirs; do
      so=$(ls "$work/isa/$(basename "$w")/spharm_native/$v"/_native.*.so)
      n=$(higher_isa "$so" "$v")
      [ "$n" = 0 ] || { echo "package: $(basename "$w") $v/: $n instructions above x86-64-$v" >&2; exit 1; }
    done
    echo "package: $(basename "$w"): levels $(echo $level_dirs), none above its level (objdump)" >&2
  done
  for w in "$work"/wheels/spharm_native-*.whl; do
    show=$("$py" -m auditwheel show "$w" 2>/dev/null)
    echo "$show" >>"$work/auditwheel.txt"
    platform=$(echo "$show" | tr '\n' ' ' | grep -o 'consistent with the following platform tag: "manylinux_[0-9_]*x86_64"' | grep -o '"[^"]*"')
    [ -n "$platform" ] || { echo "$show" >&2; echo "package: $w is not manylinux-compliant" >&2; exit 1; }
    echo "package: $(basename "$w"): auditwheel show: $platform" >&2
  done
}
if [ "${OLDGLIBC:-0}" = 1 ]; then
  . scripts/oldglibc_root.sh
  oldglibc_prepare
  in_pythons=""
  for pv in $OLDGLIBC_PYTHONS; do in_pythons+=" $(oldglibc_python_path "${pv%%:*}")"; done
  in_root "cd /build/src && PYTHONS='$in_pythons' WHEELS_ONLY=1 REBUILD=${REBUILD:-0} nice bash scripts/package_extension.sh" >&2
  cp "$C"/build/src/build-extension/wheels/spharm_native-*.whl "$work/wheels/"
  cp "$C/build/src/build-extension/auditwheel.txt" "$work/auditwheel.txt"
else
  native_wheels
fi
[ "${WHEELS_ONLY:-0}" = 1 ] && exit 0

# 2. meshio and what it needs, as wheels (numpy ships with Blender).
# Per Python ABI of the native wheels (pure-Python today; all the same, should one become binary).
for tag in $(ls "$work"/wheels/spharm_native-*.whl | grep -o -- '-cp3[0-9]*-' | tr -d 'cp-' | sort -u); do
  "$py" -m pip download -q --only-binary=:all: --python-version "$tag" \
    --platform manylinux_2_28_x86_64 --platform any -d "$work/deps" meshio
done
cp "$work"/deps/*.whl "$work/wheels/"
rm -f "$work"/wheels/numpy-*.whl

# 3. The package, its manifest listing the wheels, built by Blender's builder.
pkg="$work/stage/spharm_tools"
bash scripts/stage_addon.sh "$work/stage"  # the modules, manifest and package data
mkdir -p "$pkg/wheels"
cp "$work"/wheels/*.whl "$pkg/wheels/"
"$py" - "$pkg" <<'PY'
import sys
from pathlib import Path
pkg = Path(sys.argv[1])
wheels = sorted(p.name for p in (pkg / "wheels").glob("*.whl"))
manifest = pkg / "blender_manifest.toml"
text = manifest.read_text()
lines = "wheels = [\n" + "".join(f'  "./wheels/{w}",\n' for w in wheels) + "]\n\n"
at = text.index("[permissions]")  # top-level keys go before the first table
manifest.write_text(text[:at] + lines + text[at:])
PY
cli=$("$py" -c 'import bpy, pathlib; print(pathlib.Path(bpy.utils.resource_path("LOCAL")) / "scripts/addons_core/bl_pkg/cli/blender_ext.py")' 2>/dev/null | tail -1)
"$py" "$cli" validate "$pkg" >&2
rm -rf "$work/built"; mkdir -p "$work/built"
"$py" "$cli" build --source-dir "$pkg" --output-dir "$work/built" --split-platforms >&2
built=$(ls "$work"/built/spharm_tools-"$version"-linux_x64.zip)
# One top folder, spharm_tools/: Blender 4.2+ finds the manifest there, 3.x installs it as is.
"$py" - "$built" "$out/spharm_tools-$version-linux_x64.zip" <<'PY'
import sys, zipfile
src, dst = sys.argv[1:]
with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
    for info in zin.infolist():
        data = zin.read(info)
        info.filename = "spharm_tools/" + info.filename
        zout.writestr(info, data)
PY
echo "$out/spharm_tools-$version-linux_x64.zip"
