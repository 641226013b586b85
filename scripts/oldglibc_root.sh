# Sourced by the scripts that build or check in an older system: a Debian 11 (bullseye,
# glibc 2.31, gcc 10) root made by debootstrap from Debian's mirror, with CPython built there
# from Debian's own source packages (Debian 11 ships only 3.9). Needs root (debootstrap,
# chroot, mount) and the network to Debian's mirror and PyPI.
#   ROOT=/var/tmp/spharm-bullseye  the root (made once, reused)
#   MIRROR=http://deb.debian.org/debian
# Defines:
#   OLDGLIBC_PYTHONS        the Pythons built there, version:suite of its source package
#                           (those of Blender 4.2-5.0 and of 5.1+)
#   oldglibc_root           makes the root (once), mounts /proc, lets pip trust the host's CA
#   oldglibc_python V       CPython V (3.11, 3.13) built there (once), in /opt/pyVV
#   oldglibc_tree           copies this tree's files (those git does not ignore) to /build/src
#                           there, keeping the build-extension/ of earlier copies
#   oldglibc_mount SRC DST  bind-mounts SRC read-only at DST inside the root
#   in_root CMD             runs CMD in bash in the root (PATH: /opt/py311/bin first)
# Every mount is undone when the script exits.
C=${ROOT:-/var/tmp/spharm-bullseye}
mirror=${MIRROR:-http://deb.debian.org/debian}
OLDGLIBC_PYTHONS="3.11:bookworm 3.13:trixie"
oldglibc_mounts=()
trap 'for ((i = ${#oldglibc_mounts[@]} - 1; i >= 0; i--)); do umount "${oldglibc_mounts[i]}" 2>/dev/null || true; done' EXIT

# pip inside trusts what the host trusts (a proxy's CA included).
in_root() { chroot "$C" /usr/bin/env -i PATH=/opt/py311/bin:/usr/sbin:/usr/bin:/sbin:/bin HOME=/root \
  PIP_CERT=/etc/ssl/certs/host-ca.crt PIP_DISABLE_PIP_VERSION_CHECK=1 \
  OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}" /bin/bash -euo pipefail -c "$1"; }

# The toolchain, Eigen, SuiteSparse (CHOLMOD), LAPACK/OpenBLAS as the host build uses them, and
# what CPython's build needs.
oldglibc_root() {
  if [ ! -x "$C/usr/bin/g++" ]; then
    command -v debootstrap >/dev/null || apt-get install -y -qq debootstrap
    nice debootstrap --variant=buildd --include=cmake,ninja-build,libeigen3-dev,libsuitesparse-dev,liblapack-dev,libopenblas0-pthread,patchelf,zlib1g-dev,libffi-dev,libssl-dev,libbz2-dev,liblzma-dev,ca-certificates,dpkg-dev,xz-utils \
      bullseye "$C" "$mirror" >&2
  fi
  if ! mountpoint -q "$C/proc"; then mount -t proc proc "$C/proc"; oldglibc_mounts+=("$C/proc"); fi
  cp /etc/resolv.conf "$C/etc/resolv.conf"
  cp "${SSL_CERT_FILE:-/etc/ssl/certs/ca-certificates.crt}" "$C/etc/ssl/certs/host-ca.crt"
  # ducc0's sdist (scripts/install_deps.sh), for the expansion's fast pass as on the host
  local cache=${SPHARM_DEPS_CACHE:-$HOME/.cache/spharm-tools}
  mkdir -p "$C/root/.cache/spharm-tools"
  cp "$cache"/ducc0-*.tar.gz "$C/root/.cache/spharm-tools/" 2>/dev/null || true
}

# A plain upstream build (no Debian patches) of the source package's tarball.
oldglibc_python() {
  local v=$1 vv=${1/./} suite
  suite=$(tr ' ' '\n' <<<"$OLDGLIBC_PYTHONS" | sed -n "s/^$v://p")
  if [ ! -x "$C/opt/py$vv/bin/python$v" ]; then
    echo "deb-src $mirror $suite main" >"$C/etc/apt/sources.list.d/$suite-src.list"
    in_root "apt-get update -qq && mkdir -p /src && cd /src && apt-get source -qq --download-only python$v
      rm -rf Python-$v.* && tar xf \$(ls python${v}_$v.*.orig.tar.[gx]z | tail -1) && cd Python-$v.*
      ./configure -q --prefix=/opt/py$vv --with-ensurepip=install >/dev/null
      make -s -j2 >/dev/null 2>&1 && make -s install >/dev/null 2>&1" >&2
  fi
  # ensurepip's pip of 3.11.2 predates `pip wheel -C` (config settings)
  in_root "/opt/py$vv/bin/python$v -m pip install -q --root-user-action=ignore --upgrade pip" >&2
}

# (A real folder: CMake 3.18's Ninja build loops re-configuring in a build folder reached
# through a symbolic link.)
oldglibc_tree() {
  mkdir -p "$C/build/src"
  find "$C/build/src" -mindepth 1 -maxdepth 1 ! -name build-extension -exec rm -rf {} +
  git ls-files -z --cached --others --exclude-standard | tar --null -T - -cf - | tar -xf - -C "$C/build/src"
}

# Where the root's CPython of version $1 (3.11, 3.13) is.
oldglibc_python_path() { echo "/opt/py${1/./}/bin/python$1"; }

# The root, CPython of each version given (default: every one of OLDGLIBC_PYTHONS) and the
# tree's copy: what every script working in the root needs first.
oldglibc_prepare() {
  oldglibc_root
  local v
  for v in ${@:-$(for pv in $OLDGLIBC_PYTHONS; do echo "${pv%%:*}"; done)}; do oldglibc_python "$v"; done
  oldglibc_tree
}

oldglibc_mount() {
  mkdir -p "$C$2"
  if ! mountpoint -q "$C$2"; then
    mount --bind "$1" "$C$2" && mount -o remount,bind,ro "$C$2"; oldglibc_mounts+=("$C$2")
  fi
}
