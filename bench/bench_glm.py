"""The per-point GLM at scale: 1,000 subjects x 10,242 points (icosphere level 5), a
numeric regressor with 2 covariates (3 regressors besides the intercept), 5,000 Freedman-
Lane permutations, Hotelling T^2 and the normal t, point-wise max-statistic FWE and TFCE
(E = 1, H = 2, on the icosphere's graph); and its scaling in subjects and points.

    python3 bench/bench_glm.py --out bench/results/glm.md            # the whole table
    python3 bench/bench_glm.py --one N P PERMS STATISTIC TFCE        # one run, JSON line

Each run is a subprocess of its own, so its peak resident memory (ru_maxrss, input array
included) is its own. The machine's load average is recorded beside each figure.
"""
import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "addon"))

LEVELS = {642: 3, 2562: 4, 10242: 5}


def cohort(n, level, seed=0):
    """n subjects on the icosphere of `level`: an ellipsoid with smooth random deformations,
    noise, and a local change growing with age; age and two covariates."""
    import spharm_tools.core as sp

    V, F = (np.asarray(a) for a in sp.icosphere(level))
    rng = np.random.default_rng(seed)
    x, y, z = V.T
    basis = np.stack([x, y, z, x * y, y * z, z * x, x * x - y * y, 3 * z * z - 1], axis=1)
    age = rng.uniform(50, 90, n)
    Z = np.column_stack([rng.normal(size=n), rng.integers(0, 2, n)])
    X = np.empty((n, len(V), 3))
    centre = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
    bumpy = np.clip(1 - np.arccos(np.clip(V @ centre, -1, 1)) / 0.3, 0, None)[:, None] * V
    for i0 in range(0, n, 100):
        i1 = min(n, i0 + 100)
        coef = rng.normal(scale=0.05, size=(i1 - i0, basis.shape[1], 3))
        X[i0:i1] = V * np.array([2.0, 1.3, 0.9]) + np.einsum("pj,njd->npd", basis, coef)
        X[i0:i1] += 0.002 * (age[i0:i1] - 70)[:, None, None] * bumpy
    X += rng.normal(scale=0.01, size=X.shape)
    return X, F, age, Z


def one(n, P, perms, statistic, tfce):
    from spharm_tools.population import glm as lm

    X, F, age, Z = cohort(n, LEVELS[P])
    load0 = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    res = lm.glm(X, age, statistic, perms, Z, seed=1, faces=F, procrustes="none",
                 tfce=bool(tfce))
    sec, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"n": n, "P": P, "perms": perms, "statistic": statistic, "tfce": bool(tfce),
            "seconds": sec, "cpu": cpu, "load": [load0, os.getloadavg()[0]],
            "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "input_mb": X.nbytes / 2 ** 20, "fwe_points": int((res.p_fwe < 0.05).sum())}


RUNS = ([(1000, 10242, 5000, "hotelling", t) for t in (0, 1)]
        + [(n, 10242, 500, "hotelling", 0) for n in (250, 500, 1000)]
        + [(1000, P, 500, "hotelling", 0) for P in (2562,)]
        + [(1000, 10242, 500, "hotelling", 1)]
        + [(1000, 10242, 5000, "normal_t", t) for t in (0, 1)])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--one", nargs=5, metavar=("N", "P", "PERMS", "STATISTIC", "TFCE"))
    ap.add_argument("--out", type=Path, default=Path("bench/results/glm.md"))
    ap.add_argument("--rows", type=Path, help="a JSON-lines file of rows measured before (kept)")
    args = ap.parse_args()
    if args.one:
        n, P, perms, statistic, tfce = args.one
        print(json.dumps(one(int(n), int(P), int(perms), statistic, int(tfce))), flush=True)
        return
    rows = [json.loads(line) for line in args.rows.read_text().splitlines()] if args.rows else []
    done = {(r["n"], r["P"], r["perms"], r["statistic"], int(r["tfce"])) for r in rows}
    for run in RUNS:
        if run in done:
            continue
        out = subprocess.run([sys.executable, __file__, "--one", *map(str, run)], check=True,
                             capture_output=True, text=True).stdout
        rows.append(json.loads(out.strip().splitlines()[-1]))
        print(json.dumps(rows[-1]), flush=True)
        write(args.out, rows)


def write(path, rows):
    lines = ["# The per-point GLM at scale", "",
             f"Command: `python3 {' '.join(sys.argv)}` ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
             f"OMP/BLAS threads: {os.environ.get('OMP_NUM_THREADS', 'default')}).", "",
             "The machine (2 cores) was shared with five other sessions while this ran: the "
             "load average beside each figure is the 1-minute average at the start and end "
             "of the call; with a load far above 2 the wall time overstates what 2 free "
             "cores take. CPU is the process's CPU seconds (all threads). Memory: the peak "
             "resident set of the run's own process, the generated input included.", "",
             "Model: points ~ 1 + age + 2 covariates per point; Freedman-Lane permutations; "
             "`glm(X, age, statistic, perms, Z, faces=F, procrustes='none', tfce=...)`.", "",
             "| subjects | points | permutations | statistic | TFCE | seconds | CPU s | load | "
             "peak RSS (MB) | input (MB) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['n']} | {r['P']} | {r['perms']} | {r['statistic']} | "
                     f"{'yes' if r['tfce'] else 'no'} | {r['seconds']:.1f} | {r['cpu']:.1f} | "
                     f"{r['load'][0]:.1f}-{r['load'][1]:.1f} | {r['rss_mb']:.0f} | {r['input_mb']:.0f} |")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
