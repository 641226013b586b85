"""The paper's Tables 1 and 2 (section 5.1) on the shared meshes.

    python3 bench/bench_tables.py [--degrees 10 40 85] [--cases bunny_closed_37k ...] [--ours]

Table 1: E_a (RMS vertex error, model scaled to the unit box) and the compression ratio
CR = (N * 3) / ((L+1)^2 * 2 * 3) at degrees 10, 40 and 85. Table 2: E_m (max error) and E_a
at degree 85. Each row says which spherical map it used: the shipped reference spheres
(Praun-Hoppe's own SphereParam, as behind the paper's Table 1; FreeSurfer; Conte69) where they
exist, sp.parameterize (ours) otherwise (igea_134k) and, with --ours, for every surface.

Two fits per row: "exact" is sp.expand's default (method auto: the exact least-squares
answer), "IRF x1" is the paper's iterative residual fitting as published (one sweep:
method="irf", irf_passes=1, initial degree 10, bands of 5). The paper's own numbers stand next
to ours where the model is the same (bunny, horse), or a different resolution of it (marked).

Writes bench/results/tables.md. Needs ../shared (skips with a message when absent).
"""
import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.append(str(ROOT / "addon"))  # after PYTHONPATH
DATA = ROOT / ".." / "shared" / "data"
OUT = ROOT / "bench" / "results" / "tables.md"
# Exact-fit coefficients, reused by bench/figures/make_figures.py (fig. 7) when present.
COEFFS = Path(tempfile.gettempdir()) / "spharm-bench-coeffs"


def coeff_file(surface, map_label, L):
    return COEFFS / f"{surface}__{map_label.split(' ')[0].lower()}__L{L}.npy"

# (surface, map label, sphere file or None for sp.parameterize)
CASES = [
    ("armadillo_43k", "Praun-Hoppe", "armadillo_43k_sphere_praunhoppe"),
    ("bunny_closed_37k", "Praun-Hoppe", "bunny_closed_37k_sphere_praunhoppe"),
    ("horse_48k", "Praun-Hoppe", "horse_48k_sphere_praunhoppe"),
    ("igea_134k", "ours (sp.parameterize)", None),
    ("fsaverage5_white_lh", "FreeSurfer", "fsaverage5_sphere_lh"),
    ("fsaverage5_white_lh", "Praun-Hoppe", "fsaverage5_white_lh_sphere_praunhoppe"),
    ("fsaverage5_pial_lh", "FreeSurfer", "fsaverage5_sphere_lh"),
    ("conte69_32k_lh", "Conte69", "conte69_32k_lh_sphere"),
]
CORTICES = {"fsaverage5_white_lh", "fsaverage5_pial_lh", "conte69_32k_lh"}

# The paper's Table 1 (E_a at 10 / 40 / 85, its vertex count) and Table 2 (E_m, E_a at 85).
PAPER_T1 = {
    "bunny_closed_37k": ("Bunny", 34817, (1.42e-2, 1.77e-3, 6.61e-4), "same model"),
    "horse_48k": ("Horse", 48476, (1.26e-2, 2.39e-3, 1.11e-3), "same model"),
    "armadillo_43k": ("Armadillo", 106289, (2.14e-2, 4.68e-3, 3.66e-3), "paper's has 106K vertices"),
    "igea_134k": ("Venus", 50002, (7.77e-3, 1.62e-3, 5.33e-4), "paper's Venus has 50K vertices; Cheng et al.'s has this mesh's 134345"),
}
PAPER_T2 = {
    # Ours (IRF, degree 85) and Cheng et al. 2004 (subdivision fitting) as printed.
    "igea_134k": "paper (Venus 50K): 0.0061 / 0.0005; Cheng et al. (Venus 134345, this mesh): 0.0111 / 0.0023",
    "armadillo_43k": "paper (Armadillo 106K): 0.0848 / 0.0037; Cheng et al. (172974): 0.0212 / 0.0020",
}


def unit(X):
    return X / np.linalg.norm(X, axis=1, keepdims=True)


def load_case(sp, surface, sphere, progress=print):
    """(V, F, S, map seconds or None, note) for a case; S is None with the reason in note."""
    V, F = sp.load_mesh(DATA / "meshes" / f"{surface}.ply")
    V, F = np.asarray(V, float), np.asarray(F)
    if sphere is not None:
        S, _ = sp.load_mesh(DATA / "spheres" / f"{sphere}.ply")
        return V, F, unit(np.asarray(S, float)), None, ""  # shipped radii are not always 1
    progress(f"  sp.parameterize({surface}) ...")
    t = time.perf_counter()
    try:
        S = unit(np.asarray(sp.parameterize(V, F), float))
    except NotImplementedError as e:
        return V, F, None, None, f"pending: sp.parameterize is not available yet ({e})"
    except Exception as e:  # a failing map must not stop the other rows
        return V, F, None, None, f"pending: sp.parameterize failed ({type(e).__name__}: {e})"
    dt = time.perf_counter() - t
    q = sp.parameterization_quality(V, F, S)
    return V, F, S, dt, (f"map {dt:.0f} s, {q['flipped']} flipped, ADC ({q['adc_avg']:.2f}, "
                         f"{q['adc_worst']:.2f})")


def fits(sp, V, S, degrees, surface, label):
    """{(fit, L): (E_m, E_a, seconds, info)} for the exact fit and the paper's one-sweep IRF."""
    out = {}
    COEFFS.mkdir(exist_ok=True)
    for L in degrees:
        for fit, kw in (("exact", dict(method="auto")),
                        ("irf1", dict(method="irf", irf_passes=1))):
            t = time.perf_counter()
            C, info = sp.expand(V, S, L, return_info=True, **kw)
            dt = time.perf_counter() - t
            Em, Ea = sp.reconstruction_error(V, sp.reconstruct(C, S))
            out[fit, L] = (Em, Ea, dt, info)
            if fit == "exact":
                np.save(coeff_file(surface, label, L), C)
            print(f"    L={L:3d} {fit:5s} E_m {Em:.3e} E_a {Ea:.3e}  {dt:7.1f} s ({info['method']})",
                  flush=True)
    return out


def e(x):
    return f"{x:.2e}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--degrees", type=int, nargs="+", default=[10, 40, 85])
    ap.add_argument("--cases", nargs="+", help="surface names (default: all rows)")
    ap.add_argument("--ours", action="store_true",
                    help="add a row on sp.parameterize's map for every surface with a reference sphere")
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args()
    if not DATA.is_dir():
        print(f"skipped: {DATA} is absent (the shared meshes live beside the repository)")
        return 0
    import spharm_tools.core as sp

    cases = list(CASES)
    if args.ours:
        seen = {c[0] for c in CASES if c[2] is None}
        cases += [(s, "ours (sp.parameterize)", None) for s, _, m in CASES
                  if m is not None and not (s in seen or seen.add(s))]
    if args.cases:
        cases = [c for c in cases if c[0] in args.cases]
    degrees = sorted(args.degrees)
    load0 = os.getloadavg()
    rows = []
    for surface, label, sphere in cases:
        print(f"{surface} on {label}", flush=True)
        V, F, S, _, note = load_case(sp, surface, sphere)
        r = fits(sp, V, S, degrees, surface, label) if S is not None else None
        rows.append((surface, label, len(V), len(F), r, note))
        write(sp, args, degrees, rows, load0, os.getloadavg())  # after every row: partial runs count
    return 0


def write(sp, args, degrees, rows, load0, load1):
    top = degrees[-1]

    cmd = "python3 bench/bench_tables.py" + ("" if degrees == [10, 40, 85] else
                                             " --degrees " + " ".join(map(str, degrees)))
    cmd += " --ours" if args.ours else ""
    L = ["# Tables 1 and 2 (paper section 5.1): reconstruction error and compression", "",
         f"Command: `{cmd}`. Load average (1 min) on the 2-core "
         f"machine {load0[0]:.1f} at the start, {load1[0]:.1f} at the end (times below are "
         "indicative only; speed is in BENCHMARKS.md, Speed and scale).", "",
         "E_a = RMS and E_m = max vertex distance between the surface and its reconstruction at "
         "the same sphere points, the surface scaled so its bounding box fits [0, 1]^3. "
         "**exact** = `sp.expand` default (exact least squares); **IRF x1** = the paper's IRF as "
         "published (one sweep). CR = (N*3) / ((L+1)^2*2*3).", "",
         "## Table 1: E_a and compression ratio", "",
         "| surface | map | vertices | faces | " +
         " | ".join(f"E_a L={d} exact | E_a L={d} IRF x1 | CR L={d}" for d in degrees) + " |",
         "|---|---|---|---|" + "---|---|---|" * len(degrees)]
    for surface, label, n, m, r, note in rows:
        if r is None:
            cells = [f"{note}", "", ""] + ["", "", ""] * (len(degrees) - 1)
        else:
            cells = []
            for d in degrees:
                cells += [e(r["exact", d][1]), e(r["irf1", d][1]),
                          f"{sp.compression_ratio(n, d):.1f}:1"]
        L.append(f"| {surface}{' (cortex)' if surface in CORTICES else ''} | {label} | {n} | {m} | "
                 + " | ".join(cells) + " |")
    if degrees == [10, 40, 85]:
        L += ["", "The paper's Table 1 (IRF on Praun-Hoppe maps), for comparison:", "",
              "| our surface | paper's object | its vertices | E_a L=10 | E_a L=40 | E_a L=85 | CR L=10 / 40 / 85 | note |",
              "|---|---|---|---|---|---|---|---|"]
        for s, (name, n, ea, note) in PAPER_T1.items():
            cr = " / ".join(f"{sp.compression_ratio(n, d):.1f}:1" for d in degrees)
            L.append(f"| {s} | {name} | {n} | {e(ea[0])} | {e(ea[1])} | {e(ea[2])} | {cr} | {note} |")

    L += ["", f"## Table 2: E_m and E_a at degree {top}", "",
          "| surface | map | vertices | E_m exact | E_a exact | E_m IRF x1 | E_a IRF x1 | time exact (s) | time IRF x1 (s) | paper's (E_m / E_a) |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for surface, label, n, m, r, note in rows:
        ref = PAPER_T2.get(surface, "")
        if r is None:
            L.append(f"| {surface} | {label} | {n} | {note} | | | | | | {ref} |")
            continue
        ex, ir = r["exact", top], r["irf1", top]
        L.append(f"| {surface} | {label} | {n} | {ex[0]:.4f} | {ex[1]:.4f} | {ir[0]:.4f} | {ir[1]:.4f} | "
                 f"{ex[2]:.1f} | {ir[2]:.1f} | {ref} |")
    notes = [f"- {s} on {lab}: {note}" for s, lab, _, _, r, note in rows if note and r is not None]
    if notes:
        L += ["", "Maps computed here:", ""] + notes
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(L) + "\n")
    print(f"wrote {args.out} ({len(rows)} rows)", flush=True)


if __name__ == "__main__":
    sys.exit(main())
