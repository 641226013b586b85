#!/usr/bin/env bash
# Installs what building and testing spharm-tools needs on a Debian machine (12 or 13):
# Debian's toolchain, Eigen, SuiteSparse, GoogleTest, Blender and Xvfb, and the Python
# packages for the `python3` on PATH (which may be a pyenv interpreter, not Debian's).
# Idempotent: installs only what is missing.
set -euo pipefail

# python3-nibabel: GIfTI / FreeSurfer / NIfTI files in Debian's Blender (its system Python).
# libopenblas0-pthread: CHOLMOD's dense kernels and the expansion's dense Cholesky (liblapack-dev)
# on an optimised, multithreaded BLAS/LAPACK instead of the reference one (the spherical map of
# igea_134k: 38.8 s -> 27.0 s on 2 cores; the float Cholesky of degree 85: 1.7 s -> 1.05 s a core).
apt_pkgs=(build-essential cmake ninja-build libeigen3-dev libsuitesparse-dev liblapack-dev libgtest-dev libopenblas0-pthread
          pybind11-dev python3-dev python3-numpy python3-scipy python3-pytest python3-meshio
          python3-nibabel blender xvfb xauth python3-matplotlib python3-pip)
missing=()
for p in "${apt_pkgs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# The pip Python: build tools, test tools, and the bpy module for in-process Blender tests.
py=${PYTHON:-python3}
req="$(dirname "$0")/requirements-dev.txt"
if ! "$py" -c "import numpy, scipy, pytest, pybind11, meshio, bpy, nibabel, nrrd, dask, distributed, zarr, dask_jobqueue, tqdm, hypothesis, matplotlib, auditwheel, vtk, igl, statsmodels, sklearn, numba" >/dev/null 2>&1; then
  "$py" -m pip install -q -r "$req"
fi

# ducc0's source distribution (pinned; GPL-2.0-or-later): CMake compiles the few of its sources
# that make expand's fast pass (CMakeLists.txt). Kept in a cache folder, never in the repository;
# --no-binary for ducc0 alone (for every package it would build numpy from source too).
cache=${SPHARM_DEPS_CACHE:-$HOME/.cache/spharm-tools}
ducc0_version=0.42.0  # = SPHARM_DUCC0_VERSION in CMakeLists.txt
if [ ! -f "$cache/ducc0-$ducc0_version.tar.gz" ]; then
  mkdir -p "$cache"
  "$py" -m pip download -q --no-deps --no-build-isolation --no-binary ducc0 "ducc0==$ducc0_version" -d "$cache"
fi

# Debian's Blender runs Debian's /usr/bin/python3: the population layer needs zarr v3 (which
# needs numpy >= 1.26; Debian 12 ships 1.24) and SciPy >= 1.11 (false_discovery_control) there.
# numpy stays below 2 so Debian's compiled modules (matplotlib) keep working. The panel's
# classification needs scikit-learn there, its TFCE numba (it runs uncompiled, slowly, without).
if [ -x /usr/bin/python3 ] && ! /usr/bin/python3 -c "import zarr, sklearn, numba, scipy.stats; scipy.stats.false_discovery_control" >/dev/null 2>&1; then
  /usr/bin/python3 -m pip install -q --break-system-packages "numpy>=1.26,<2" "scipy>=1.11,<1.14" "zarr>=3" "scikit-learn>=1.3,<1.8" "numba>=0.59,<0.62"
fi
# The genus-0 proxy (spharm_tools.proxy) in Debian's Blender: libigl (its wheel needs only
# numpy and scipy, which the line above provides).
if [ -x /usr/bin/python3 ] && ! /usr/bin/python3 -c "import igl" >/dev/null 2>&1; then
  /usr/bin/python3 -m pip install -q --break-system-packages --no-deps "libigl>=2.5,<3"
fi
