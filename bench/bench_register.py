"""Landmark-guided registration benchmark: the paper's Table 3 (distortion costs of BSTPS,
HSTPS, R-BSTPS, R-HSTPS, each entry (average, worst)) on real cases, for the paper's angle
scheme and for the default tangent scheme, and the R-HSTPS time on a 50K-vertex individual.

    PYTHONPATH=addon python3 bench/bench_register.py          # writes bench/results/register.md
    PYTHONPATH=addon python3 bench/bench_register.py --speed 5   # the R-HSTPS timing table only

Cases (maps from ../shared/data/spheres where shipped; sp.parameterize otherwise, skipped with
a message while it is unavailable):
  * brain_choi12k: its 22 sulcal landmark vertices onto the shipped target sphere positions
    (individual map: sp.parameterize).
  * fsaverage5 white -> pial: individual fsaverage5_white_lh on its Praun-Hoppe map, template
    fsaverage5_pial_lh on the FreeSurfer sphere; 22 shared-numbering vertices of
    data/landmarks/fsaverage5_lh_landmarks.json (object space aligned by align_landmarks);
    and the same pair the other way round.
  * cow_2904 -> bull_6k: the 8 landmarks of data/landmarks/cow_bull_landmarks.json, both maps
    by sp.parameterize.
"""
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.append(str(ROOT / "addon"))  # after PYTHONPATH
import spharm_tools.core as sp  # noqa: E402
from spharm_tools import _native  # noqa: E402
from spharm_tools import registration as rg  # noqa: E402
from spharm_tools.registration import METHODS, RegistrationFoldError  # noqa: E402

DATA = ROOT / ".." / "shared" / "data"
LANDMARKS = ROOT / "data" / "landmarks"
LABELS = {"bstps": "BSTPS", "hstps": "HSTPS", "r-bstps": "R-BSTPS", "r-hstps": "R-HSTPS"}


def unit(X):
    return X / np.linalg.norm(X, axis=1, keepdims=True)


def mesh(name):
    V, F = sp.load_mesh(DATA / "meshes" / f"{name}.ply")
    return np.asarray(V, float), np.asarray(F)


def sphere(name):
    S, _ = sp.load_mesh(DATA / "spheres" / f"{name}.ply")
    return unit(np.asarray(S, float))  # shipped radii are not always 1


def our_map(V, F):
    """sp.parameterize, or None with the reason while it is unavailable or fails."""
    try:
        return unit(np.asarray(sp.parameterize(V, F), float)), None
    except NotImplementedError as e:
        return None, f"sp.parameterize unavailable ({e})"
    except Exception as e:  # a failing parameterization must not stop the other cases
        return None, f"sp.parameterize failed: {type(e).__name__}: {e}"


def cases():
    """(name, S_ind, F_ind, lm_ind_sphere, lm_tpl_sphere) or (name, None, reason)."""
    d = json.loads((DATA / "landmarks" / "brain_choi12k_landmark.json").read_text())
    V, F = mesh("brain_choi12k_landmark")
    S, why = our_map(V, F)
    idx = np.array(d["landmark_vertices"])
    yield ("brain_choi12k (22 sulcal)", S, F, idx, unit(np.array(d["target_sphere_positions"])), why)

    idx = np.array(json.loads((LANDMARKS / "fsaverage5_lh_landmarks.json").read_text())["fsaverage5_lh"])
    Vw, F = mesh("fsaverage5_white_lh")
    Vp, _ = mesh("fsaverage5_pial_lh")
    _, T = sp.align_landmarks(Vw, Vw[idx], Vp[idx])
    print(f"fsaverage5 object space: landmark scale {np.cbrt(np.linalg.det(T[:3, :3])):.4f}")
    S_ind = sphere("fsaverage5_white_lh_sphere_praunhoppe")
    S_tpl = sphere("fsaverage5_sphere_lh")
    yield ("fsaverage5 white (P-H map) -> pial (FreeSurfer)", S_ind, F, idx, S_tpl[idx], None)
    yield ("fsaverage5 pial (FreeSurfer) -> white (P-H map)", S_tpl, F, idx, S_ind[idx], None)

    lm = json.loads((LANDMARKS / "cow_bull_landmarks.json").read_text())
    Vc, Fc = mesh("cow_2904")
    Vb, Fb = mesh("bull_6k")
    Sc, why_c = our_map(Vc, Fc)
    Sb, why_b = our_map(Vb, Fb) if Sc is not None else (None, why_c)
    lm_tpl = Sb[lm["bull_6k"]] if Sb is not None else None
    yield ("cow_2904 -> bull_6k (8)", Sc if Sb is not None else None, Fc, np.array(lm["cow_2904"]),
           lm_tpl, why_c or why_b)


def run(S, F, idx, Q, method, scheme):
    t = time.perf_counter()
    try:
        r = sp.register_landmarks(S, F, idx, Q, method, scheme=scheme)
        note = ""
    except RegistrationFoldError as e:
        r, note = e.result, "raised RegistrationFoldError"
    return r, time.perf_counter() - t, note


def pole_note(P, Q):
    """Section 4.3.3's objective for both landmark sets, and how far apart their minimax poles
    are once the individual is rotated onto the template (Kabsch): R-BSTPS rotates each set by
    its own pole, so far-apart poles mean large STPS displacements."""
    pt, pi = rg.pole_point(Q), rg.pole_point(P)
    U, _, Vt = np.linalg.svd(P.T @ Q)
    K = Vt.T @ np.diag([1, 1, np.sign(np.linalg.det(Vt.T @ U.T))]) @ U.T
    gap = np.degrees(np.arccos(min(1.0, abs((K @ pi) @ pt))))
    return (f"pole objective max|P.P_i| template {np.abs(Q @ pt).max():.2f}, individual "
            f"{np.abs(P @ pi).max():.2f}; their minimax poles {gap:.0f} deg apart after the best rotation")


def fmt(a, w):
    f = lambda x: "Inf" if not np.isfinite(x) else (f"{x:.1e}" if x >= 1e3 else f"{x:.2f}")
    return f"({f(a)}, {f(w)})"


def table3(lines):
    lines += ["| Individual | scheme | cost | " + " | ".join(LABELS[m] for m in METHODS) + " |",
              "|---|---|---|" + "---|" * len(METHODS)]
    notes = []
    for name, S, F, idx, Q, why in cases():
        if S is None:
            lines.append(f"| {name} | - | - | " + " | ".join(["not run"] * len(METHODS)) + " |")
            notes.append(f"{name}: not run: {why}")
            continue
        notes.append(f"{name}: {pole_note(S[idx], Q)}")
        for scheme in ("angles", "tangent"):
            res = {m: run(S, F, idx, Q, m, scheme) for m in METHODS}
            for cost in ("ADC", "LDC"):
                k = cost.lower()
                cells = []
                for m in METHODS:
                    r, _, note = res[m]
                    cell = fmt(r.costs[f"{k}_avg"], r.costs[f"{k}_worst"])
                    if r.costs["flipped"]:
                        cell += f" folds {r.costs['flipped']}"
                    cells.append(cell)
                lines.append(f"| {name} | {scheme} | {cost} | " + " | ".join(cells) + " |")
            for m in METHODS:
                r, dt, note = res[m]
                notes.append(f"{name}, {scheme}, {LABELS[m]}: {dt:.2f} s, {r.candidates} rotations, "
                             f"{r.levels} levels, {r.steps} STPS step(s), {r.repaired} vertices untangled, landmark error "
                             f"{r.landmark_error:.1e} rad, flipped {r.costs['flipped']}"
                             + (f", {note}" if note else ""))
            print("\n".join(lines[-2:]), flush=True)
    lines += [""] + [f"- {n}" for n in notes]


def fibonacci_mesh(n):
    from scipy.spatial import ConvexHull
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    ph = np.pi * (1 + 5 ** 0.5) * i
    S = np.c_[np.sqrt(1 - z * z) * np.cos(ph), np.sqrt(1 - z * z) * np.sin(ph), z]
    F = ConvexHull(S).simplices.astype(np.int32)
    a, b, c = S[F[:, 0]], S[F[:, 1]], S[F[:, 2]]
    flip = np.einsum("ij,ij->i", a, np.cross(b, c)) < 0
    F[flip] = F[flip][:, [0, 2, 1]]
    return S, F


def speed(lines, repeat=3):
    """R-HSTPS on 50K-vertex individuals with 22 landmarks whose targets are a smooth warp of
    them plus a rotation: a Fibonacci-sphere mesh and horse_48k's Praun-Hoppe map; the
    minimum and median of `repeat` runs after a warm-up."""
    from scipy.spatial.transform import Rotation
    rng = np.random.default_rng(0)
    S_h = sphere("horse_48k_sphere_praunhoppe")
    _, F_h = mesh("horse_48k")
    lines += ["", "| individual | vertices | faces | R-HSTPS time (s): median (min-max) | rotations | ADC (avg, worst) "
              "| LDC (avg, worst) | flipped | untangled | landmark error (rad) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, (S, F) in (("Fibonacci sphere", fibonacci_mesh(50000)), ("horse_48k (P-H map)", (S_h, F_h))):
        idx = rng.choice(len(S), 22, replace=False)
        X = S[idx]
        Q = unit(X + 0.25 * np.c_[np.sin(2 * X[:, 1]), np.sin(2 * X[:, 2]), np.sin(2 * X[:, 0])])
        Q = Q @ Rotation.random(random_state=5).as_matrix().T
        sp.register_landmarks(S, F, idx, Q)  # warm-up (page faults, thread start)
        times = []
        for _ in range(repeat):
            t = time.perf_counter()
            r = sp.register_landmarks(S, F, idx, Q)
            times.append(time.perf_counter() - t)
        c = r.costs
        lines.append(f"| {name} | {len(S)} | {len(F)} | {np.median(times):.2f} ({min(times):.2f}-{max(times):.2f}) | "
                     f"{r.candidates} | {fmt(c['adc_avg'], c['adc_worst'])} | {fmt(c['ldc_avg'], c['ldc_worst'])} "
                     f"| {c['flipped']} | {r.repaired} | {r.landmark_error:.1e} |")
        print(lines[-1], flush=True)


def main():
    if "--speed" in sys.argv:  # the timing table alone: --speed [REPEAT]
        i = sys.argv.index("--speed")
        lines = [f"R-HSTPS speed, {_native.num_threads()} OpenMP threads, load average {os.getloadavg()[0]:.1f}"]
        speed(lines, int(sys.argv[i + 1]) if len(sys.argv) > i + 1 else 5)
        print(f"load average at the end {os.getloadavg()[0]:.1f}")
        return
    load = os.getloadavg()[0]
    lines = ["# Registration benchmark (paper section 4, Table 3)", "",
             "Command: `PYTHONPATH=addon python3 bench/bench_register.py` "
             f"({_native.num_threads()} OpenMP threads; load average {load:.1f} at the start: "
             "times are noisy when the machine is shared).", "",
             "Each entry is (average, worst) of eqs. 7-10 for the individual's new map against its "
             "original map; `folds N` marks a map with N flipped faces (its worst costs are Inf, as in "
             "the paper's Table 3). `angles` is the paper's (delta theta, delta phi) scheme, `tangent` the "
             "default geodesic scheme. R-HSTPS runs fold-free (it raises rather than return a fold); the "
             "other three are the paper's methods as published and may fold.", ""]
    table3(lines)
    speed(lines)
    out = ROOT / "bench" / "results" / "register.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
