"""Correspondence bias and its refinement (NOTES section 10), on a generated two-group cohort:
8 + 8 smooth random deformations of one blob mesh (vertex order shuffled, rotated at random),
group b with a local radial bump of `--bump` x the RMS radius. Each subject: sp.parameterize
-> sp.align_foe (degree 20) -> sp.align_shrec to the template -> sampling on icosphere
`--level`; then with sp.refine_correspondence too. Per-point Hotelling T^2 (group a vs b),
family-wise p-values by the maximum statistic over `--perms` label permutations; Dice of the
significant set (p < 0.05) with the bump's footprint, and the fraction of the surface
significant far from it. The "truth" row uses the known vertex correspondence.

    PYTHONPATH=addon python3 bench/bench_correspondence.py   # writes bench/results/correspondence.md
"""
import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
sys.path.append(str(ROOT / "addon"))  # after PYTHONPATH
import spharm_tools.core as sp  # noqa: E402


def smooth_field(S, rng, L=4, amp=0.08):
    th, ph = sp.sphere_angles(S)
    Y = sp.sph_harm(L, th, ph).real[:, 1:]
    return Y @ (amp * rng.normal(size=(Y.shape[1], 3)) / np.sqrt(Y.shape[1]))


def hotelling(A, B):
    """Per-point two-sample Hotelling T^2 of A (na, P, 3) against B (nb, P, 3)."""
    na, nb = len(A), len(B)
    d = A.mean(0) - B.mean(0)
    Ca = np.einsum("npi,npj->pij", A - A.mean(0), A - A.mean(0))
    Cb = np.einsum("npi,npj->pij", B - B.mean(0), B - B.mean(0))
    Sp = (Ca + Cb) / (na + nb - 2) + 1e-12 * np.eye(3)
    return na * nb / (na + nb) * np.einsum("pi,pi->p", d, np.linalg.solve(Sp, d[..., None])[..., 0])


def fwer_p(X, labels, perms, rng):
    t = hotelling(X[labels == 0], X[labels == 1])
    mx = np.empty(perms)
    for k in range(perms):
        lab = rng.permutation(labels)
        mx[k] = hotelling(X[lab == 0], X[lab == 1]).max()
    return (1 + (mx[None, :] >= t[:, None]).sum(1)) / (perms + 1)


def dice(a, b):
    return 2 * np.sum(a & b) / max(1, a.sum() + b.sum())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=8)
    ap.add_argument("--bump", type=float, default=0.3)
    ap.add_argument("--level", type=int, default=3)
    ap.add_argument("--degree", type=int, default=20)
    ap.add_argument("--perms", type=int, default=1000)
    ap.add_argument("--warp", default="6:1e-4,10:1e-5",
                    help="refinement settings warp_degree:smoothness, comma separated")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "correspondence.md"))
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    S0, F0 = sp.icosphere(4)
    base = S0 * np.array([1.6, 1.0, 0.7]) * (1 + 0.15 * np.sin(3 * S0[:, 0]) * S0[:, 1])[:, None]
    mu = base.mean(0)
    rms = np.sqrt(np.mean(np.sum((base - mu) ** 2, axis=1)))
    centre = S0 @ (np.array([0.2, 1.0, 0.4]) / np.linalg.norm([0.2, 1.0, 0.4]))
    g = np.exp(-np.arccos(np.clip(centre, -1, 1)) ** 2 / 0.35 ** 2)
    normal = (base - mu) / np.linalg.norm(base - mu, axis=1, keepdims=True)

    St, Fs = sp.icosphere(args.level)
    Ct = sp.align_foe(base, sp.parameterize(base, F0), args.degree)
    Yt = sp.reconstruct(Ct, St)
    tree = cKDTree(base - mu)
    # footprint: sample points whose template point is near a vertex the bump moves by > 10%
    foot = g[tree.query(Yt - Yt.mean(0))[1]] > 0.1

    labels = np.array([0] * args.n + [1] * args.n)
    settings = [(int(a), float(b)) for a, b in (w.split(":") for w in args.warp.split(","))]
    refined = {f"refined, warp_degree {d}, smoothness {sm:g}": (d, sm) for d, sm in settings}
    sets = {"sampled after SHREC": [], **{k: [] for k in refined}, "truth (known correspondence)": []}
    t_align = t_refine = 0.0
    for i, lab in enumerate(labels):
        V = base + smooth_field(S0, rng) + (args.bump * rms * g[:, None] * normal if lab else 0)
        perm = rng.permutation(len(V))
        inv = np.argsort(perm)
        R = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        Vs = (V @ R.T)[perm]
        Fp = inv[F0]
        t0 = time.perf_counter()
        C = sp.align_foe(Vs, sp.parameterize(Vs, Fp), args.degree)
        res = sp.align_shrec(C, Ct)
        t_align += time.perf_counter() - t0
        sets["sampled after SHREC"].append(sp.reconstruct(res.coeffs, St))
        for name, (d, sm) in refined.items():
            t0 = time.perf_counter()
            ref = sp.refine_correspondence(res.coeffs, Ct, sampling=(St, Fs), warp_degree=d, smoothness=sm)
            t_refine += (time.perf_counter() - t0) / len(refined)
            sets[name].append(ref.points)
        # truth: the template point's vertex, carried to this subject, in the template frame
        k = tree.query(Yt - Yt.mean(0))[1]
        Xk = V[k]
        U, _, Wt = np.linalg.svd((Xk - Xk.mean(0)).T @ (Yt - Yt.mean(0)))
        D = np.diag([1, 1, np.sign(np.linalg.det(Wt.T @ U.T))])
        Rk = Wt.T @ D @ U.T
        sets["truth (known correspondence)"].append((Xk - Xk.mean(0)) @ Rk.T + Yt.mean(0))
        print(f"subject {i} group {'ab'[lab]}: shrec {res.distance:.4f} refine {ref.rms_before:.4f} -> {ref.rms_after:.4f}", flush=True)

    lines = ["# Correspondence refinement on a generated two-group cohort (NOTES section 10)", "",
             f"Command: `PYTHONPATH=addon python3 bench/bench_correspondence.py` (defaults: n = {args.n} + {args.n}, bump "
             f"{args.bump} x RMS radius, degree {args.degree}, icosphere level {args.level}, {args.perms} permutations)", "",
             f"Load: `{os.popen('uptime').read().strip()}`; alignment (parameterize + FOE + SHREC) "
             f"{t_align / len(labels):.2f} s per subject, refinement {t_refine / len(labels):.2f} s per subject and setting.", "",
             f"Bump footprint: {foot.mean():.1%} of the sample points.", "",
             "| correspondence | significant (FWER p < 0.05) | significant far from the bump | Dice with the bump |",
             "|---|---|---|---|"]
    for name, pts in sets.items():
        p = fwer_p(np.array(pts), labels, args.perms, np.random.default_rng(1))
        sig = p < 0.05
        lines.append(f"| {name} | {sig.mean():.1%} | {np.mean(sig & ~foot) / np.mean(~foot):.1%} | {dice(sig, foot):.2f} |")
    lines.append("")
    Path(args.out).write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
