"""Are two builds' spherical maps the same? For refactors that must not change a result.

  # once per build, with that build's spharm_tools first on PYTHONPATH, one thread:
  OMP_NUM_THREADS=1 PYTHONPATH=<tree>/addon python3 bench/compare_maps.py write maps_x.npz
  # then, with any build (it measures the quality of both sets of maps):
  python3 bench/compare_maps.py compare maps_x.npz maps_y.npz

`write` maps the shared meshes given by --meshes with sp.parameterize (default options).
The meshes are read once with this tree's loader into --input (an .npz reused by every build)
so that each build gets the same arrays. `compare` prints, per mesh: bit equality, the largest
coordinate difference, the rotation that best aligns the two maps (Kabsch) and the largest
difference left after it, and each map's certificate and quality: flipped faces, ADC and LDC
(eqs. 7-10) and E_a of a degree-20 fit (sp.expand + sp.reconstruct + sp.reconstruction_error).
"""
import argparse
import time
from pathlib import Path

import numpy as np

import spharm_tools.core as sp

MESHES = ["knight_502", "cactus_620", "hand_1197", "bunny_npm_1839", "spot_2930"]
DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "meshes"


def write(out, inp, meshes):
    if not Path(inp).exists():
        arrays = {}
        for n in meshes:
            V, F = sp.load_mesh(DATA / f"{n}.ply")
            arrays["V_" + n], arrays["F_" + n] = V, F
        np.savez(inp, **arrays)
    src = np.load(inp)
    maps = {}
    for n in meshes:
        t = time.perf_counter()
        maps[n] = sp.parameterize(src["V_" + n], src["F_" + n])
        print(f"{n}: {time.perf_counter() - t:.1f} s ({sp.__file__})", flush=True)
    np.savez(out, **maps)


def quality(V, F, S, degree):
    q = sp.parameterization_quality(V, F, S)
    _, Ea = sp.reconstruction_error(V, sp.reconstruct(sp.expand(V, S, degree), S))
    return (f"bijective {q['bijective']}, flipped {q['flipped']}, ADC avg {q['adc_avg']:.6f} "
            f"worst {q['adc_worst']:.4f}, LDC avg {q['ldc_avg']:.6f} worst {q['ldc_worst']:.4f}, "
            f"E_a(L={degree}) {Ea:.6e}")


def compare(a, b, inp, degree):
    A, B, src = np.load(a), np.load(b), np.load(inp)
    for n in A.files:
        X, Y = A[n], B[n]
        U, _, Wt = np.linalg.svd(Y.T @ X)
        R = U @ np.diag([1, 1, np.linalg.det(U @ Wt)]) @ Wt  # Y @ R is closest to X
        angle = np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))
        print(f"{n}: bit-identical {np.array_equal(X, Y)}, max |dS| {np.abs(X - Y).max():.3g}, "
              f"best rotation {angle:.3g} deg, max |dS| after it {np.abs(Y @ R - X).max():.3g}")
        V, F = src["V_" + n], src["F_" + n]
        print(f"  {a}: {quality(V, F, X, degree)}")
        print(f"  {b}: {quality(V, F, Y, degree)}")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("mode", choices=["write", "compare"])
    p.add_argument("files", nargs="+", help="write: the output .npz; compare: two .npz")
    p.add_argument("--meshes", nargs="+", default=MESHES)
    p.add_argument("--input", default="maps_input.npz", help="the meshes' arrays (made if absent)")
    p.add_argument("--degree", type=int, default=20)
    a = p.parse_args()
    if a.mode == "write":
        write(a.files[0], a.input, a.meshes)
    else:
        compare(a.files[0], a.files[1], a.input, a.degree)


if __name__ == "__main__":
    main()
