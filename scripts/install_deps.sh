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
          python3-nibabel blender xvfb xauth)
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
if ! "$py" -c "import numpy, scipy, pytest, pybind11, meshio, bpy, nibabel, nrrd" >/dev/null 2>&1; then
  "$py" -m pip install -q -r "$req"
fi
