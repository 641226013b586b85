#!/usr/bin/env bash
# The native wheel for an older glibc, built and checked in that older system: a Debian 11
# (bullseye, glibc 2.31, gcc 10) root made by debootstrap from Debian's mirror, where
#   1. CPython 3.11 (the Python of Blender 4.2-5.0) is built from Debian's own source package
#      (bookworm's python3.11 upstream tarball; Debian 11 ships only 3.9);
#   2. the spharm_native wheel is built at the portable level only (x86-64-v2; one level, not
#      the extension's three: the question here is the C library, not the instruction set)
#      against Debian 11's Eigen, SuiteSparse and OpenBLAS, and repaired by auditwheel, whose
#      `auditwheel show` must report a manylinux tag of glibc 2.31 or older;
#   3. the repaired wheel is installed into a fresh venv there and packaging/check_wheel.py
#      runs it through the add-on's loader: closed-form expansion of the sphere, an ellipsoid
#      parameterized (certificate checked), expanded and reconstructed, and the map and
#      coefficients compared with those of the host's own build (the reference).
# The root and its Python: scripts/oldglibc_root.sh (ROOT, MIRROR; root and the network).
#   OUT=build-oldglibc             wheel, auditwheel show and check output land here
#   REBUILD=1                      builds the wheel again (by default one already built in
#                                  ROOT/build/wheels is reused)
# The reference is made by the `python3` on PATH from this tree's in-tree build (scripts/build.sh).
# Prints the wheel's path; OUT/auditwheel.txt and OUT/check.txt keep the records.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
out=$root/${OUT:-build-oldglibc}
mkdir -p "$out"
. scripts/oldglibc_root.sh

# 0-1. The Debian 11 root, its CPython 3.11 and a copy of this tree.
oldglibc_prepare 3.11

# 2. The wheel, from that copy.
mkdir -p "$C/build/raw" "$C/build/wheels"
[ "${REBUILD:-0}" = 1 ] && rm -f "$C"/build/raw/*.whl "$C"/build/wheels/*.whl
ls "$C"/build/wheels/spharm_native-*.whl >/dev/null 2>&1 || in_root 'rm -f /build/raw/*.whl
  cd /build/src/packaging/native_wheel
  python3.11 -m pip install -q auditwheel patchelf
  python3.11 -m pip wheel -q --no-deps -C cmake.define.SPHARM_ISA_LEVELS=x86-64-v2 \
    -C build-dir=/build/cmake -w /build/raw .
  python3.11 -m auditwheel repair -w /build/wheels /build/raw/spharm_native-*.whl >/build/repair.log 2>&1 \
    || { cat /build/repair.log; exit 1; }' >&2
in_root 'python3.11 -m auditwheel show /build/wheels/spharm_native-*.whl' | tee "$out/auditwheel.txt" >&2
wheel=$(ls "$C"/build/wheels/spharm_native-*.whl)
tag=$(tr '\n' ' ' <"$out/auditwheel.txt" | grep -o 'consistent with the following platform tag: "manylinux_2_[0-9]*_x86_64"' | grep -o '2_[0-9]*' | head -1)
[ -n "$tag" ] && [ "${tag#2_}" -le 31 ] || { echo "oldglibc: the wheel is not manylinux_2_31 or older (${tag:-none})" >&2; exit 1; }
cp "$wheel" "$out/"

# 3. Installed and run in Debian 11, against the host build's results.
python3 packaging/check_wheel.py addon --save "$C/build/reference.npz" >"$out/reference.txt"
in_root "rm -rf /build/venv && python3.11 -m venv /build/venv && /build/venv/bin/pip install -q /build/wheels/$(basename "$wheel")
  rm -rf /build/addon && cp -r /build/src/addon /build/addon && rm -f /build/addon/spharm_tools/_native*.so
  cd /build && /build/venv/bin/python src/packaging/check_wheel.py /build/addon --compare /build/reference.npz" \
  >"$out/check.txt" 2>&1 || { cat "$out/check.txt" >&2; exit 1; }
cat "$out/check.txt" >&2
echo "$out/$(basename "$wheel")"
