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
# Needs root (debootstrap, chroot, mount) and the network to Debian's mirror and PyPI (pip).
#   ROOT=/var/tmp/spharm-bullseye  the Debian 11 root (made once, reused)
#   OUT=build-oldglibc             wheel, auditwheel show and check output land here
#   MIRROR=http://deb.debian.org/debian
#   REBUILD=1                      builds the wheel again (by default one already built in
#                                  ROOT/build/wheels is reused)
# The reference is made by the `python3` on PATH from this tree's in-tree build (scripts/build.sh).
# Prints the wheel's path; OUT/auditwheel.txt and OUT/check.txt keep the records.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
C=${ROOT:-/var/tmp/spharm-bullseye}
out=$root/${OUT:-build-oldglibc}
mirror=${MIRROR:-http://deb.debian.org/debian}
mkdir -p "$out"
# pip inside trusts what the host trusts (a proxy's CA included).
in_root() { chroot "$C" /usr/bin/env -i PATH=/opt/py311/bin:/usr/sbin:/usr/bin:/sbin:/bin HOME=/root \
  PIP_CERT=/etc/ssl/certs/host-ca.crt PIP_DISABLE_PIP_VERSION_CHECK=1 \
  OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}" /bin/bash -euo pipefail -c "$1"; }

# 0. The Debian 11 root: its toolchain, Eigen, SuiteSparse (CHOLMOD), LAPACK/OpenBLAS as the
#    host build uses them, and what CPython's build needs.
if [ ! -x "$C/usr/bin/g++" ]; then
  command -v debootstrap >/dev/null || apt-get install -y -qq debootstrap
  nice debootstrap --variant=buildd --include=cmake,ninja-build,libeigen3-dev,libsuitesparse-dev,liblapack-dev,libopenblas0-pthread,patchelf,zlib1g-dev,libffi-dev,libssl-dev,libbz2-dev,liblzma-dev,ca-certificates,dpkg-dev,xz-utils \
    bullseye "$C" "$mirror" >&2
fi
mountpoint -q "$C/proc" || mount -t proc proc "$C/proc"
trap 'umount "$C/proc" 2>/dev/null || true' EXIT
cp /etc/resolv.conf "$C/etc/resolv.conf"
cp "${SSL_CERT_FILE:-/etc/ssl/certs/ca-certificates.crt}" "$C/etc/ssl/certs/host-ca.crt"

# 1. CPython 3.11 from Debian's source package, plain upstream build (no Debian patches).
if [ ! -x "$C/opt/py311/bin/python3.11" ]; then
  echo "deb-src $mirror bookworm main" >"$C/etc/apt/sources.list.d/bookworm-src.list"
  in_root 'apt-get update -qq && mkdir -p /src && cd /src && apt-get source -qq --download-only python3.11
    rm -rf Python-3.11.* && tar xzf python3.11_3.11.*.orig.tar.gz && cd Python-3.11.*
    ./configure -q --prefix=/opt/py311 --with-ensurepip=install >/dev/null
    make -s -j2 >/dev/null 2>&1 && make -s install >/dev/null 2>&1' >&2
fi

# 2. The wheel, from a copy of this tree's files (those git does not ignore).
rm -rf "$C/build/src" && mkdir -p "$C/build/src" "$C/build/raw" "$C/build/wheels"
git ls-files -z --cached --others --exclude-standard | tar --null -T - -cf - | tar -xf - -C "$C/build/src"
[ "${REBUILD:-0}" = 1 ] && rm -f "$C"/build/raw/*.whl "$C"/build/wheels/*.whl
ls "$C"/build/wheels/spharm_native-*.whl >/dev/null 2>&1 || in_root 'rm -f /build/raw/*.whl
  cd /build/src/packaging/native_wheel
  python3.11 -m pip install -q --upgrade pip auditwheel patchelf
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
