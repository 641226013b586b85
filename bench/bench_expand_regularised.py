"""lsf where the Gram matrix needs the regularised fit (issue 15): this build against a
baseline build, side by side in one run, one thread.

    python3 bench/bench_expand_regularised.py --baseline /work/wt-expand-base [--repeat 5]
        [--cases cohort_10k:85 camel_10k:85 bull_6k:77 spot_2930:53]
        [--out bench/results/expand_regularised.md]

--baseline is another checkout with its module built (scripts/build.sh), e.g. main's commit
in a `git worktree`. Cases: `cohort_10k` is a generated cohort subject (bench_cohort.blob's
10,242-vertex blob deformed as synthetic.make_cohort does, vertex order shuffled), the
others shared meshes; each on our map (sp.parameterize, made once by this build: the map
code is the same in both). Each timed fit is `sp.expand(V, S, L, "lsf")` in a fresh process
with OMP_NUM_THREADS=1, the builds alternating run by run. Reported: median, min and max
wall time of the fit, the weight it chose (info["regularization"]), E_a at the points and
E_a held out (at the face centroids, which the fit never saw, against the mesh's
centroids), and the 1-minute load average before and after.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data"

# One fit in a fresh process: argv = addon folder, npz, degree; prints a JSON line.
FIT = r"""
import json, sys, time
import numpy as np
sys.path.insert(0, sys.argv[1])
import spharm_tools.core as sp
d = np.load(sys.argv[2]); V, F, S = d["V"], d["F"], d["S"]; L = int(sys.argv[3])
t = time.perf_counter()
C, info = sp.expand(V, S, L, "lsf", return_info=True)
t = time.perf_counter() - t
Sc = S[F].mean(axis=1); Sc /= np.linalg.norm(Sc, axis=1, keepdims=True)
print(json.dumps(dict(seconds=t, regularization=info.get("regularization", 0),
                      ea=sp.reconstruction_error(V, sp.reconstruct(C, S))[1],
                      ea_held_out=sp.reconstruction_error(V[F].mean(axis=1), sp.reconstruct(C, Sc))[1])))
"""


def make_map(name, folder):
    sys.path.insert(0, str(ROOT / "addon"))
    import spharm_tools.core as sp
    if name == "cohort_10k":
        sys.path.insert(0, str(ROOT / "bench"))
        from bench_cohort import blob
        from spharm_tools.population import synthetic
        V, F = blob(10242)
        coh = synthetic.make_cohort(V, F, folder / "cohort", 1, amplitude=0.1, seed=1)
        V, F = sp.load_mesh(coh.manifest.parent / "s00.ply")
    else:
        V, F = sp.load_mesh(DATA / "meshes" / f"{name}.ply")
    S = sp.parameterize(V, F)
    path = folder / f"{name}.npz"
    np.savez(path, V=V, F=F, S=S)
    return path, len(V)


def fit(addon, npz, L):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", FIT, str(addon), str(npz), str(L)], env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", required=True, help="checkout whose addon/ holds the baseline module")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--cases", nargs="+", default=["cohort_10k:85", "camel_10k:85", "bull_6k:77", "spot_2930:53"])
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "expand_regularised.md"))
    args = ap.parse_args()
    builds = {"baseline": Path(args.baseline) / "addon", "this build": ROOT / "addon"}
    commits = {k: subprocess.run(["git", "-C", str(p.parent), "rev-parse", "--short", "HEAD"], capture_output=True,
                                 text=True).stdout.strip() for k, p in builds.items()}
    tmp = Path(tempfile.mkdtemp(prefix="bench_reg_"))
    cases = []
    for c in args.cases:
        name, L = c.split(":")
        path, n = make_map(name, tmp)
        cases.append((name, int(L), path, n))
    load0 = os.getloadavg()
    t0 = time.strftime("%H:%M", time.gmtime())
    runs = {(c[0], b): [] for c in cases for b in builds}
    for _ in range(args.repeat):
        for name, L, path, _n in cases:
            for b, addon in builds.items():
                runs[name, b].append(fit(addon, path, L))
                print(name, b, runs[name, b][-1], f"load {os.getloadavg()[0]:.1f}", flush=True)
    load1 = os.getloadavg()
    t1 = time.strftime("%H:%M", time.gmtime())
    lines = [
        "# lsf where the fit needs regularisation: one factorisation instead of a ladder", "",
        f"Command: `python3 bench/bench_expand_regularised.py --baseline {args.baseline} --repeat {args.repeat} "
        f"--cases {' '.join(args.cases)}`", "",
        f"{time.strftime('%Y-%m-%d')} {t0}-{t1} UTC, {os.cpu_count()} cores, every fit on one thread "
        f"(OMP_NUM_THREADS=1) in its own process, the builds alternating. Load average (1 min) "
        f"{load0[0]:.1f} at the start, {load1[0]:.1f} at the end (5 min: {load0[1]:.1f}, {load1[1]:.1f}); "
        "the machine was shared with other work, so both columns are slowed alike. Baseline "
        f"{commits['baseline']}, this build {commits['this build']}.", "",
        "| case | N | L | build | time s, median (min-max) | regularization | E_a at the points | E_a held out |",
        "|---|---|---|---|---|---|---|---|"]
    for name, L, _path, n in cases:
        for b in builds:
            r = runs[name, b]
            t = np.array([x["seconds"] for x in r])
            lines.append(f"| {name} | {n} | {L} | {b} | {np.median(t):.2f} ({t.min():.2f}-{t.max():.2f}) | "
                         f"{r[0]['regularization']:g} | {r[0]['ea']:.4e} | {r[0]['ea_held_out']:.4e} |")
    text = "\n".join(lines) + "\n"
    print(text)
    Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
