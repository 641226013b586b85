"""Smoke check of an installed spharm_native wheel on the system it runs on: the add-on's
loader picks the wheel's module, which then parameterizes, expands and reconstructs small
surfaces against oracles that do not come from the module itself.

    python3 packaging/check_wheel.py ADDON_DIR [--save REF.npz | --compare REF.npz]

ADDON_DIR holds the spharm_tools package (the repository's addon/), without an in-tree
_native build, so that the installed spharm_native wheel is the module that loads. Checks:
1. the unit sphere expanded on its own map: the coefficients of x, y and z are the degree-1
   ones of the closed form (x = sqrt(2 pi / 3) (Y_1^-1 - Y_1^1), y = i sqrt(2 pi / 3)
   (Y_1^-1 + Y_1^1), z = sqrt(4 pi / 3) Y_1^0), all others zero;
2. an ellipsoid mesh parameterized (its certificate: every triangle positively oriented on
   the sphere), expanded at degree 6 and reconstructed: the surface's error against the
   closed-form ellipsoid is small;
3. --compare, against what another build (the reference: the host's) saved with --save: the
   ellipsoid expanded on the reference's own map gives the reference's coefficients (to 1e-10
   of their size: a least-squares fit, the same up to rounding), and this build's map is
   certified bijective with an area distortion near the reference map's (each build's map is
   its own: optimisation paths part at the last bit between compilers and instruction sets).
Prints one line per check and exits non-zero on the first failure.
"""
import argparse
import platform
import sys

import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("addon")
    ap.add_argument("--save")
    ap.add_argument("--compare")
    a = ap.parse_args()
    sys.path.insert(0, a.addon)
    from spharm_tools import _load_native, expansion, parameterization, reconstruction, sampling
    from spharm_tools.parameterization import parameterization_quality

    print(f"python {platform.python_version()}, libc {' '.join(platform.libc_ver())}, "
          f"native {_load_native.native_isa()} from {sys.modules['spharm_tools._native'].__file__}")

    S, F = sampling.icosphere(3)
    C = expansion.expand(S, S, 3)
    want = np.zeros_like(C)
    k = np.sqrt(2 * np.pi / 3)
    want[1] = [k, 1j * k, 0]              # row l*l + l + m: (1, -1)
    want[2] = [0, 0, np.sqrt(4 * np.pi / 3)]  # (1, 0)
    want[3] = [-k, 1j * k, 0]             # (1, 1)
    err = np.abs(C - want).max()
    check(err < 1e-9, f"1. unit sphere, degree 3: max |C - closed form| = {err:.3g}")

    axes = np.array([1.0, 0.7, 0.45])
    V = S * axes
    M = parameterization.parameterize(V, F)
    Fa = M[F]
    signed = np.einsum("ij,ij->i", np.cross(Fa[:, 1] - Fa[:, 0], Fa[:, 2] - Fa[:, 0]), Fa[:, 0])
    check(bool(np.all(signed > 0)), f"2. ellipsoid map: {int(np.sum(signed <= 0))} of {len(F)} "
          "triangles not positively oriented on the sphere")
    C6 = expansion.expand(V, M, 6)
    R = reconstruction.reconstruct(C6, M)
    # Distance of each reconstructed point from the ellipsoid, along its radius.
    off = np.abs(1 - 1 / np.linalg.norm(R / axes, axis=1)).max()
    check(off < 2e-2, f"2. ellipsoid, degree 6: reconstructed points off the ellipsoid by at "
          f"most {off:.3g} of their radius")
    q = parameterization_quality(V, F, M)
    if a.save:
        np.savez(a.save, map=M, coefficients=C6, adc=q["adc_avg"])
        print(f"saved the reference to {a.save}")
    if a.compare:
        ref = np.load(a.compare)
        Cr = expansion.expand(V, ref["map"], 6)
        dc = np.abs(Cr - ref["coefficients"]).max() / np.abs(ref["coefficients"]).max()
        check(dc < 1e-10, f"3. expanded on the reference's map: max |C - C_ref| / max |C_ref| = {dc:.3g}"
              + (" (bit-identical)" if dc == 0 else ""))
        adc, adc_ref = q["adc_avg"], float(ref["adc"])
        check(q["bijective"] and abs(adc - adc_ref) <= 0.1 * adc_ref,
              f"3. this build's own map: bijective {q['bijective']}, mean area distortion "
              f"{adc:.4f} (the reference's map: {adc_ref:.4f}), max |map - map_ref| = "
              f"{np.abs(M - ref['map']).max():.3g}")


def check(ok, line):
    print(("ok   " if ok else "FAIL ") + line)
    if not ok:
        sys.exit(1)


if __name__ == "__main__":
    main()
