"""SHREC benchmark: the cost of scoring parameter rotations (the hot loop of the search) in the
native batched, OpenMP-parallel scorer against a per-rotation Python loop (rotate_coefficients
then a numpy Kabsch), and whole align_shrec calls, at several degrees.

    PYTHONPATH=addon python3 bench/bench_shrec.py [--repeats 5]   # writes bench/results/shrec.md
"""
import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
sys.path.append(str(ROOT / "addon"))  # after PYTHONPATH
import spharm_tools.core as sp  # noqa: E402
from spharm_tools import _native  # noqa: E402


def surface(L, seed):
    rng = np.random.default_rng(seed)
    S, _ = sp.icosphere(4)
    th, ph = sp.sphere_angles(S)
    Y = sp.sph_harm(min(L, 20), th, ph).real[:, 1:]
    deg = np.floor(np.sqrt(np.arange(1, Y.shape[1] + 1)))
    V = S * np.array([2.0, 1.3, 0.8]) * (1 + 0.05 * (Y @ (rng.normal(size=Y.shape[1]) / (1 + deg) ** 1.5)))[:, None]
    C = np.zeros(((L + 1) ** 2, 3), complex)      # degrees above 20 zero: the cost is the same
    k = (min(L, 20) + 1) ** 2
    C[:k] = sp.expand(V, S, min(L, 20))
    return C


def python_loop(C, Ct, Rs, degree):
    K = (degree + 1) ** 2
    b = Ct[1:K]
    out = []
    for R in Rs:
        a = sp.rotate_coefficients(C[:K], R)[1:]
        H = np.real(a.conj().T @ b)
        U, s, Vt = np.linalg.svd(H)
        d = np.sign(np.linalg.det(Vt.T @ U.T))
        out.append(np.linalg.norm(a) ** 2 + np.linalg.norm(b) ** 2 - 2 * (s[0] + s[1] + d * s[2]))
    return np.array(out)


def timed(f, repeats):
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = f()
        ts.append(time.perf_counter() - t0)
    return r, ts


def fmt(ts):
    return f"{statistics.median(ts):.4f} / {min(ts):.4f} / {max(ts):.4f}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "shrec.md"))
    args = ap.parse_args()
    lines = ["# SHREC: rotation scoring and whole alignments", "",
             "Command: `PYTHONPATH=addon python3 bench/bench_shrec.py"
             + (f" --repeats {args.repeats}" if args.repeats != 5 else "") + "`", "",
             f"Load before: `{os.popen('uptime').read().strip()}`; OpenMP threads: {_native.num_threads()}", "",
             "## Scoring 2000 parameter rotations (seconds, median / min / max)", "",
             "| degree | native batched | Python loop (rotate_coefficients + numpy Kabsch) | speed-up | max rel. diff |",
             "|---|---|---|---|---|"]
    Rs = Rotation.random(2000, random_state=1).as_matrix()
    for L in (12, 20, 40, 85):
        C, Ct = surface(L, 1), surface(L, 2)
        nat, tn = timed(lambda: _native.score_rotations(C, Ct, Rs.reshape(-1, 9), L, False)[0], args.repeats)
        py, tp = timed(lambda: python_loop(C, Ct, Rs, L), max(1, args.repeats // 2))
        diff = float(np.max(np.abs(np.asarray(nat) - py) / np.abs(py).max()))
        lines.append(f"| {L} | {fmt(tn)} | {fmt(tp)} | {statistics.median(tp) / statistics.median(tn):.1f}x | {diff:.1e} |")
    lines += ["", "## align_shrec (seconds, median / min / max; a known rotation recovered)", "",
              "| degree | search_degree | candidates | time | param. rotation error (deg) |", "|---|---|---|---|---|"]
    for L, Ls in ((15, 12), (40, 12), (40, 20), (85, 12)):
        Ct = surface(L, 3)
        Rp0, Ro0 = Rotation.random(2, random_state=L + Ls).as_matrix()
        C = sp.rotate_coefficients(Ct, Rp0) @ Ro0.T
        res, ts = timed(lambda: sp.align_shrec(C, Ct, search_degree=Ls), args.repeats)
        err = np.degrees(np.arccos(np.clip((np.trace(res.param_rotation @ Rp0) - 1) / 2, -1, 1)))
        lines.append(f"| {L} | {Ls} | {res.candidates} | {fmt(ts)} | {err:.1e} |")
    lines += ["", f"Load after: `{os.popen('uptime').read().strip()}`", ""]
    Path(args.out).write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
