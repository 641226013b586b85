"""How well the cohort runner recovers a known correspondence (issue 10), on the generated
cohort of tests/core/test_cohort.py: 8 smooth copies of a01 (its degree-6 fit on a level-4
icosphere) deformed along their normals by known smooth fields, shuffled and rotated, run at
degree 10 on a level-3 sampling, template = the undeformed base mesh.

    PYTHONPATH=addon python3 bench/bench_recovery.py [--out bench/results/recovery.md]

Rows: each landmark-free chain of run_cohort (and register="none"), with the deformation
fields pose-free (synthetic.make_cohort's default: no translation or rotation hidden in the
"deformation") and, for comparison, with their pose part left in. Two reference rows show
what bounds any method on the same fixture: "closest point, true frame" (each template point
moved to its nearest point on the subject's true mesh in the generating frame: the best a
purely geometric match can do) and "template map pulled back" (the subject expanded on the
template's own map carried over by the true vertex correspondence: only truncation left).
Scores by synthetic.correspondence_error, as ratios to the RMS deformation: median (range)
over the 8 subjects of the sliding error and of the distance off the true surface.
"""
import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parents[1]
sys.path.append(str(ROOT / "addon"))  # after PYTHONPATH
sys.path.append(str(ROOT / "tests" / "core"))
import spharm_tools.core as sp  # noqa: E402
from spharm_tools.population import synthetic  # noqa: E402
from test_cohort import N, SETTINGS, _base_mesh, _errors  # noqa: E402  (the test's fixture)


def ratios(slide, off, size):
    return slide / size, off / size


def reference_rows(coh, d, V, F):
    """The two bounds (module docstring): per subject (slide, off, size)."""
    L, level = SETTINGS["degree"], SETTINGS["level"]
    Vs, _ = sp.icosphere(level)
    S0 = sp.parameterize(V, F)
    Y = sp.reconstruct(sp.expand(V, S0, L), Vs)
    closest, pulled = [], []
    for i in range(N):
        X, Fi = sp.load_mesh(d / f"s{i:02d}.ply")
        Xb = (X - coh.shifts[i]) @ coh.rotations[i]           # the generating frame
        f, b, _ = synthetic.closest_points(Y, Xb, Fi)
        closest.append(synthetic.correspondence_error(coh, i, synthetic._on_mesh(Xb, Fi, f, b), Y))
        j = cKDTree(coh.deformation(i, V)).query(Xb)[1]        # subject vertex -> base vertex
        P = sp.reconstruct(sp.expand(Xb, S0[j], L), Vs)
        pulled.append(synthetic.correspondence_error(coh, i, P, Y))
    return np.array(closest).T, np.array(pulled).T


def fmt(r):
    return f"{np.median(r):.3f} ({r.min():.3f}-{r.max():.3f})"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--chains", nargs="+", default=["none", "foe", "foe+shrec", "foe+shrec+refine"])
    ap.add_argument("--out", default=None, help="markdown file to write (default: print only)")
    args = ap.parse_args()
    V, F = _base_mesh()
    rows = []
    t0 = time.time()
    for pose_free in (True, False):
        d = Path(tempfile.mkdtemp())
        coh = synthetic.make_cohort(V, F, d, N, amplitude=0.12, seed=3, pose_free=pose_free)
        sp.save_mesh(d / "template.ply", V, F)
        for chain in args.chains:
            kw = dict(register="none") if chain == "none" else dict(landmark_free=chain)
            out = d / chain.replace("+", "_")
            sp.run_cohort(coh.manifest, out, workers=0, template=str(d / "template.ply"),
                          progress=False, log=lambda s: None, **SETTINGS, **kw)
            rows.append((pose_free, "register=none" if chain == "none" else chain,
                         *ratios(*_errors(sp.Study(out), coh))))
            print(*rows[-1][:2], fmt(rows[-1][2]), flush=True)
        for name, e in zip(("closest point, true frame", "template map pulled back"),
                           reference_rows(coh, d, V, F)):
            rows.append((pose_free, name, *ratios(*e)))
            print(*rows[-1][:2], fmt(rows[-1][2]), flush=True)
    lines = ["# Correspondence recovery on the generated cohort (issue 10)", "",
             f"Command: `PYTHONPATH=addon python3 bench/bench_recovery.py`"
             f" ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime(t0))}, {time.time() - t0:.0f} s,"
             f" load average at the end {os.getloadavg()[0]:.1f}).", "",
             "Ratios to the RMS deformation, median (range) over the 8 subjects.", "",
             "| deformation fields | chain | sliding error | distance off the true surface |",
             "|---|---|---|---|"]
    lines += [f"| {'pose-free' if pf else 'pose left in'} | {name} | {fmt(s)} | {fmt(o)} |"
              for pf, name, s, o in rows]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
