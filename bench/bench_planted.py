"""The planted bump of issue 11 through the whole pipeline, over seeds and noise levels.

Each cohort: synthetic.planted_bump_cohort (12 + 12 subjects, icosphere level 4 meshes,
bump of height 0.3 on group b, smooth random fields of the given noise scale, random
rotations, shuffled vertices), run by sp.run_cohort (degree 15, sampling level 3, the
default landmark-free chain). For each: points significant (p_fwe < 0.05), Dice with the
planted region (bump >= 0.5) and points significant far (over 2 radii) from the bump, for
Hotelling's T^2 and the normal t with the study's default alignment ("none": the pipeline
registered the subjects, and Hotelling's covariance shrinkage 0.1) and with a rigid
least-squares re-alignment, Hotelling without shrinkage ("/none, no shrinkage"), and the
oracle (the same Hotelling test on the known correspondents).

    PYTHONPATH=addon python3 bench/bench_planted.py --out bench/results/planted_bump.md
"""
import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "addon"))
import spharm_tools.core as sp  # noqa: E402
from spharm_tools.population import inference  # noqa: E402
from spharm_tools.population.synthetic import planted_bump_cohort  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_correspondence import write  # noqa: E402


def one(seed, noise, bend, n, perms):
    with tempfile.TemporaryDirectory() as tmp:
        coh = planted_bump_cohort(tmp, n, noise=noise, bend=bend, seed=seed)
        sp.run_cohort(str(coh.manifest), str(Path(tmp) / "study"), template="s00", degree=15,
                      level=3, workers=0, progress=False)
        study = sp.Study(str(Path(tmp) / "study"))
        _, where, true_points = coh.truth(study)
        cells = {}

        def score(name, res):
            cells[name] = coh.score(where, res.p_fwe < 0.05)

        score("oracle", inference.group_test(true_points, coh.groups, "a", "b", n_perm=perms))
        for stat in ("hotelling", "normal_t"):
            for pr in ("none", "rigid"):
                score(f"{stat}/{pr}", study.group_test("group", "a", "b", stat, n_perm=perms,
                                                       procrustes=pr))
        score("hotelling/none, no shrinkage", study.group_test("group", "a", "b", n_perm=perms,
                                                               procrustes="none", shrinkage=0))
        return int(coh.regions(where)[0].sum()), cells


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[16, 17, 18, 19])
    ap.add_argument("--noise", type=float, nargs="+", default=[0.03, 0.04, 0.05])
    ap.add_argument("--symmetric-seeds", type=int, nargs="*", default=[16, 17],
                    help="seeds also run on the plain (symmetric) ellipsoid at noise 0.04")
    ap.add_argument("--n", type=int, default=12, help="subjects per group")
    ap.add_argument("--perms", type=int, default=1000)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    runs = [(s, z, 0.5) for z in args.noise for s in args.seeds]
    runs += [(s, 0.04, 0.0) for s in args.symmetric_seeds]
    cols = ["oracle", "hotelling/none", "normal_t/none", "hotelling/none, no shrinkage", "hotelling/rigid",
            "normal_t/rigid"]
    lines = ["| base | noise | seed | planted | " + " | ".join(cols) + " |",
             "|---|---|---|---|" + "---|" * len(cols)]
    t0 = time.time()
    load0 = os.getloadavg()
    summary = {}
    for seed, noise, bend in runs:
        planted, cells = one(seed, noise, bend, args.n, args.perms)
        row = [f"{'bent' if bend else 'plain'}", f"{noise:g}", str(seed), str(planted)]
        row += [f"{cells[c][0]} / {cells[c][1]:.2f} / {cells[c][2]}" for c in cols]
        lines.append("| " + " | ".join(row) + " |")
        print(lines[-1], flush=True)
        for c in cols:
            summary.setdefault((bend, noise, c), []).append(cells[c])
    lines += ["", "Summary over seeds (bent base): Dice median (min-max); runs with any point "
              "significant far from the bump.", "",
              "| noise | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for noise in args.noise:
        row = [f"{noise:g}"]
        for c in cols:
            v = summary[(0.5, noise, c)]
            d = [x[1] for x in v]
            row.append(f"{np.median(d):.2f} ({min(d):.2f}-{max(d):.2f}); far in {sum(x[2] > 0 for x in v)}/{len(v)}")
        lines.append("| " + " | ".join(row) + " |")
    write("Planted bump through the pipeline (issue 11)", t0, load0,
          [f"{args.n} + {args.n} subjects; each cell: points significant (p_fwe < 0.05) / Dice "
           "with the planted region / points significant far from it. Columns: statistic / "
           "alignment before the test.", ""], lines, args.out)


if __name__ == "__main__":
    main()
