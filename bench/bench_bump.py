"""Where the planted bump's signal goes through the pipeline (issue 11's open item).

    python3 bench/bench_bump.py [--out bench/results/bump.md]

The cohort of tests/core/test_statistics.py::test_through_the_pipeline (16 ellipsoids with
smooth random deformations, a bump along the normals in group b, vertex orders shuffled,
rotated at random) is run through run_cohort with each landmark-free chain, and the
per-point Hotelling test (1000 permutations) is scored against the planted region: points
significant (p_fwe < 0.05), Dice with the planted cap, significant points far from it, and
the median T^2 inside and outside the cap. The first row uses the true correspondence (the
generating vertices at the sampling's nearest base vertex): the ceiling of what any
correspondence can give on this cohort.
"""
import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.spatial
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "addon"))
sys.path.insert(0, str(ROOT / "tests" / "core"))
import spharm_tools.core as sp  # noqa: E402
from spharm_tools.population import statistics as st  # noqa: E402
from test_statistics import bump, cap_angle, dice, ellipsoid, smooth_fields  # noqa: E402

CENTRE = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
RADIUS = 0.35


def cohort(folder):
    """The test's cohort, written to folder: (base V, per-subject generating X, vertex orders,
    groups)."""
    rng = np.random.default_rng(16)
    V, F = (np.asarray(a) for a in sp.icosphere(4))
    normals = st.vertex_normals(ellipsoid(V), F)
    rows, Xs, orders, groups = ["id,mesh,group"], [], [], []
    for i in range(16):
        grp = "a" if i < 8 else "b"
        X = ellipsoid(V) + smooth_fields(V, rng, 1, 0.05)[0]
        if grp == "b":
            X = X + 0.3 * bump(V, CENTRE, RADIUS)[:, None] * normals
        order = rng.permutation(len(V))
        R = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        sp.save_mesh(str(folder / f"s{i:02d}.ply"), X[order] @ R.T, np.argsort(order)[F].astype(np.int32))
        rows.append(f"s{i:02d},s{i:02d}.ply,{grp}")
        Xs.append(X), orders.append(order), groups.append(grp)
        if i == 0:
            X0 = X[order] @ R.T
    (folder / "cohort.csv").write_text("\n".join(rows) + "\n")
    return V, Xs, orders, np.array(groups), X0


def score(P, groups, where):
    res = st.group_test(P, groups, "a", "b", n_perm=1000, seed=0)
    found = res.p_fwe < 0.05
    planted = bump(where, CENTRE, RADIUS) >= 0.5
    far = int(np.sum(found & (cap_angle(where, CENTRE) > 2 * RADIUS)))
    return (int(found.sum()), int(planted.sum()), dice(found, planted), far,
            float(np.median(res.statistic[planted])), float(np.median(res.statistic[~planted])))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "bump.md"))
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        V, Xs, orders, groups, X0 = cohort(tmp)
        S3, _ = sp.icosphere(3)
        idx = scipy.spatial.cKDTree(V).query(S3)[1]
        rows.append(("true correspondence", "-") + score(np.stack([X[idx] for X in Xs]), groups, S3))
        for steps in ("foe+shrec", "foe+shrec+refine"):
            t0 = time.perf_counter()
            sp.run_cohort(str(tmp / "cohort.csv"), str(tmp / steps), template="s00", degree=15, level=3,
                          workers=0, progress=False, landmark_free=steps)
            wall = time.perf_counter() - t0
            study = sp.Study(str(tmp / steps))
            T = study.template()
            Vt = (X0 - np.asarray(T["frame_center"])) @ np.asarray(T["frame_rotation"]).T
            nearest = scipy.spatial.cKDTree(Vt).query(study.points()[list(study.done).index("s00")])[1]
            rows.append((steps, f"{wall:.0f}") + score(study.points(), groups, V[orders[0][nearest]]))
    import os
    lines = ["# The planted bump through the pipeline", "", "Command: `python3 bench/bench_bump.py`", "",
             f"Load average (1, 5, 15 min) at the end: {', '.join(f'{x:.1f}' for x in os.getloadavg())}", "",
             "| correspondence | run (s) | significant | planted | Dice | far | median T² in cap | median T² outside |",
             "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r[0]} | {r[1]} | {r[2]} | {r[3]} | {r[4]:.2f} | {r[5]} | {r[6]:.1f} | {r[7]:.1f} |" for r in rows]
    text = "\n".join(lines) + "\n"
    Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
