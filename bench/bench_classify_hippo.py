"""Classification of SPHARM-MAT's hippocampus cohort, group a against b (5 + 5), by leave-
one-out with its permutation p-value (Study.classify / population.classify), on the
points of the cohort runner's study (built as bench_stats_hippo.py builds it) and on
SPHARM-MAT's own maps (its CALD maps, FOE-aligned, on the same icosphere).

    python3 bench/bench_classify_hippo.py ../shared/data/cohorts/spharmmat_hippo \
        --out bench/results [--n-perm 1000]

writes classify_hippo.md (or --name) into --out.
"""
import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "addon"))
import spharm_tools.core as sp  # noqa: E402
from bench_stats_hippo import LEVEL, spharmmat_points, study_points  # noqa: E402
from spharm_tools.population import classify as cl  # noqa: E402

RUNS = (("lda", "points"), ("svm", "points"), ("lda", "coefficients"))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("cohort", type=Path, help="the spharmmat_hippo folder")
    ap.add_argument("--out", type=Path, default=Path("bench/results"))
    ap.add_argument("--n-perm", type=int, default=1000)
    ap.add_argument("--runs", default=",".join(f"{m}:{f}" for m, f in RUNS),
                    help="method:features pairs, comma-separated (default %(default)s)")
    ap.add_argument("--name", default="classify_hippo.md", help="the results file's name")
    args = ap.parse_args()
    des = args.cohort / "des"
    Vs = np.asarray(sp.icosphere(LEVEL)[0])
    load = os.getloadavg()
    rows = []
    with tempfile.TemporaryDirectory() as work:
        t0 = time.perf_counter()
        ids, _, study = study_points(des, Path(work))
        built = time.perf_counter() - t0
        ids_m, X_m = spharmmat_points(des, Vs)
        labels_m = np.array([i[0] for i in ids_m])
        for method, features in (r.split(":", 1) for r in args.runs.split(",")):
            t = time.perf_counter()
            res = study.classify("group", "a", "b", method, features, "loo", args.n_perm)
            rows.append(("spharm-tools study", method, features, res, time.perf_counter() - t))
            print(rows[-1][:3], res.accuracy, res.p_value, flush=True)
            if features != "coefficients":
                t = time.perf_counter()
                res = cl.classify(X_m, labels_m, "a", "b", method, features, "loo", args.n_perm)
                rows.append(("SPHARM-MAT maps", method, features, res, time.perf_counter() - t))
                print(rows[-1][:3], res.accuracy, res.p_value, flush=True)
    lines = ["# Classification of SPHARM-MAT's hippocampus cohort (a vs b, 5 + 5)", "",
             "Command: `python3 " + " ".join([sys.argv[0]] + sys.argv[1:]) + "`", "",
             f"Date {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; machine shared with "
             f"other sessions (2 cores, load average {load[0]:.1f} at the start). The study: "
             f"`sp.run_cohort` at degree 15, icosphere level {LEVEL} ({len(Vs)} points), "
             f"{built:.0f} s. Leave-one-out; p-value from {args.n_perm} label permutations, each "
             "rerunning the whole cross-validation (sklearn permutation_test_score); chance is "
             "0.5. LDA: Ledoit-Wolf shrinkage on the training fold's PCA span; SVM: linear, C "
             "tuned by 3-fold CV inside each training fold. SPHARM-MAT maps: its CALD maps "
             "FOE-aligned and reconstructed on the same icosphere (no coefficients row).", "",
             "| points from | method | features | LOO accuracy | permutation p | seconds |",
             "|---|---|---|---|---|---|"]
    for source, method, features, res, sec in rows:
        lines.append(f"| {source} | {method} | {features} | {res.accuracy:.2f} "
                     f"({int(round(res.accuracy * 10))}/10) | {res.p_value:.3f} | {sec:.0f} |")
    lines += ["", "With 5 + 5 subjects one subject is 0.1 of accuracy, and the smallest "
              "p-value that 10 subjects' 252 distinct labelings allow is about 1/252."]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / args.name).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
