"""Expansion benchmark (issue: time and peak memory of the SPHARM expansion).

    python3 bench/bench_expand.py [--degrees 10 40 85] [--methods auto lsf irf]
        [--repeats 5] [--baseline FOLDER]

With --baseline (a folder holding another build's spharm_tools, e.g. the main branch's), each
case runs alternately on that build and on this one, --repeats times each, in one run at the
same load: the table gives the median and the min-max of both.

Per case (surface + sphere map, degree, method) one fresh subprocess, so that its peak
resident memory is its own. Cases: the shared reference-sphere pairs (FreeSurfer fsaverage5,
Conte69, SPHARM-PDM, Praun-Hoppe maps), 100K quasi-uniform (Fibonacci) sphere points and
134K scattered (uniform random) sphere points, the last two carrying a band-limited surface of
degree 85. Writes bench/results/expand.md.
"""
import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data"
PAIRS = [
    ("fsaverage5_white_lh", "fsaverage5_sphere_lh"),
    ("conte69_32k_lh", "conte69_32k_lh_sphere"),
    ("spharmpdm_surf43k", "spharmpdm_para43k"),
    ("bunny_closed_37k", "bunny_closed_37k_sphere_praunhoppe"),
    ("horse_48k", "horse_48k_sphere_praunhoppe"),
]
SCATTERED = ["fibonacci_100k", "scattered_134k"]

CHILD = r"""
import json, resource, sys, time
import numpy as np
sys.path.insert(0, sys.argv[1])
import spharm_tools.core as sp
case, L, method = sys.argv[2], int(sys.argv[3]), sys.argv[4]
if case in ("scattered_134k", "fibonacci_100k"):
    rng = np.random.default_rng(0)
    if case == "scattered_134k":
        S = rng.normal(size=(134000, 3)); S /= np.linalg.norm(S, axis=1, keepdims=True)
    else:
        i = np.arange(100000) + 0.5; z = 1 - 2 * i / 100000; ph = np.pi * (1 + 5 ** 0.5) * i
        S = np.stack([np.sqrt(1 - z * z) * np.cos(ph), np.sqrt(1 - z * z) * np.sin(ph), z], 1)
    a = rng.normal(size=(86 ** 2, 3)) / (1 + np.arange(86 ** 2)[:, None]) ** 0.5
    from spharm_tools import _native
    V = sp.reconstruct(_native.real_to_complex(a), S)
else:
    surf, sph = case.split("|")
    V, F = sp.load_mesh(sys.argv[5] + "/meshes/" + surf + ".ply")
    S, _ = sp.load_mesh(sys.argv[5] + "/spheres/" + sph + ".ply")
    S /= np.linalg.norm(S, axis=1, keepdims=True)
rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t = time.perf_counter()
C, info = sp.expand(V, S, L, method, return_info=True)
dt = time.perf_counter() - t
Em, Ea = sp.reconstruction_error(V, sp.reconstruct(C, S))
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps(dict(n=len(V), seconds=dt, peak_mb=rss / 1024, before_mb=rss0 / 1024,
                      Ea=Ea, Em=Em, used=info["method"], iterations=info["iterations"],
                      regularization=info.get("regularization", 0))))
"""


def run(case, L, method, pkg):
    out = subprocess.run([sys.executable, "-c", CHILD, str(pkg), case, str(L), method, str(DATA)],
                         capture_output=True, text=True)
    if out.returncode != 0:
        return dict(error=out.stderr.strip().splitlines()[-1])
    return json.loads(out.stdout.strip().splitlines()[-1])


def shown_args():
    """The command line as a reader would type it: without --pkg/--out, which only say where
    this run found the package and put its table."""
    args, skip = [], False
    for a in sys.argv[1:]:
        if skip:
            skip = False
        elif a in ("--pkg", "--out", "--baseline"):
            skip = True
        else:
            args.append(a)
    return args


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--degrees", type=int, nargs="+", default=[10, 40, 85])
    ap.add_argument("--methods", nargs="+", default=["auto", "lsf", "irf"])
    ap.add_argument("--cases", nargs="+", default=None,
                    help="surface names, fibonacci_100k or scattered_134k")
    ap.add_argument("--pkg", default=str(ROOT / "addon"), help="folder holding spharm_tools")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "expand.md"))
    ap.add_argument("--repeats", type=int, default=1, help="runs per case (median, min, max)")
    ap.add_argument("--baseline", default=None, help="folder holding the baseline build's spharm_tools")
    args = ap.parse_args()
    if args.baseline or args.repeats > 1:
        return compare(args)
    cases = [f"{s}|{p}" for s, p in PAIRS] + SCATTERED
    if args.cases:
        cases = [c for c in cases if c.split("|")[0] in args.cases]
    rows = []
    for case in cases:
        for L in args.degrees:
            for method in args.methods:
                r = run(case, L, method, args.pkg)
                name = case.split("|")[0] + (" / " + case.split("|")[1] if "|" in case else "")
                rows.append((name, L, method, r))
                if "error" in r:
                    line = f"{name} L={L} {method}: {r['error']}"
                else:
                    line = (f"{name} L={L} {method}: {r['seconds']:.2f} s, peak {r['peak_mb']:.0f} MB, "
                            f"E_a {r['Ea']:.4e} ({r['used']}, {r['iterations']} it)")
                print(line, flush=True)
    lines = ["# Expansion benchmark", "",
             "Command: `" + " ".join(["python3 bench/bench_expand.py"] + shown_args()) + "`",
             f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
             f"{time.strftime('%Y-%m-%d')}; load average at the end {os.getloadavg()[0]:.1f} "
             "(other work on the 2 cores slows every timing by about that factor over 2); peak = "
             "the process's max resident memory (includes Python, numpy and the mesh).", "",
             "The paper (Matlab 7.2, 35K-140K vertices, degree 85): 5 to 35 minutes per expansion.", "",
             "| surface / map | N | L | method | used | iterations | time (s) | peak MB | E_a | paper-time ratio |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, L, method, r in rows:
        if "error" in r:
            lines.append(f"| {name} | | {L} | {method} | error: {r['error']} | | | | | |")
            continue
        ratio = f"{300 / r['seconds']:.0f}x-{2100 / r['seconds']:.0f}x" if L == 85 else ""
        lines.append(f"| {name} | {r['n']} | {L} | {method} | {r['used']} | {r['iterations']} | "
                     f"{r['seconds']:.2f} | {r['peak_mb']:.0f} | {r['Ea']:.4e} | {ratio} |")
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("wrote", args.out)


def stats(xs):
    xs = sorted(xs)
    return f"{xs[len(xs) // 2]:.2f} ({xs[0]:.2f}-{xs[-1]:.2f})"


def compare(args):
    """Baseline and this build interleaved, `repeats` runs each per case."""
    cases = [f"{s}|{p}" for s, p in PAIRS] + SCATTERED
    if args.cases:
        cases = [c for c in cases if c.split("|")[0] in args.cases]
    builds = [("this", args.pkg)] + ([("baseline", args.baseline)] if args.baseline else [])
    load0 = os.getloadavg()
    rows = []
    for case in cases:
        for L in args.degrees:
            for method in args.methods:
                res = {b: [] for b, _ in builds}
                loads = []
                for _ in range(args.repeats):
                    for b, pkg in builds:
                        res[b].append(run(case, L, method, pkg))
                        loads.append(os.getloadavg()[0])
                name = case.split("|")[0] + (" / " + case.split("|")[1] if "|" in case else "")
                rows.append((name, L, method, res, (min(loads), max(loads))))
                print(name, L, method, {b: [r.get("seconds", r.get("error")) for r in v] for b, v in res.items()},
                      flush=True)
    load1 = os.getloadavg()
    lines = ["# Expansion benchmark: this build against a baseline, interleaved", "",
             "Command: `" + " ".join(["python3 bench/bench_expand.py"] + shown_args()) + "`",
             f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
             f"{time.strftime('%Y-%m-%d %H:%M')}; load average (1, 5, 15 min) at the start "
             f"{load0[0]:.1f} / {load0[1]:.1f} / {load0[2]:.1f}, at the end {load1[0]:.1f} / {load1[1]:.1f} / "
             f"{load1[2]:.1f}. Times: median (min-max) of the runs, in seconds.", "",
             "| surface / map | N | L | method | " + " | ".join(f"{b}: time (s) | {b}: E_a | {b}: used" for b, _ in builds)
             + " | load |",
             "|---|---|---|---|" + "---|---|---|" * len(builds) + "---|"]
    for name, L, method, res, (lo, hi) in rows:
        cells = []
        n = ""
        for b, _ in builds:
            ok = [r for r in res[b] if "error" not in r]
            if not ok:
                cells += [f"error: {res[b][0]['error']}", "", ""]
                continue
            n = ok[0]["n"]
            extra = f" reg {ok[0]['regularization']:g}" if ok[0].get("regularization") else ""
            cells += [stats([r["seconds"] for r in ok]), f"{ok[0]['Ea']:.4e}", ok[0]["used"] + extra]
        lines.append(f"| {name} | {n} | {L} | {method} | " + " | ".join(cells) + f" | {lo:.1f}-{hi:.1f} |")
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("wrote", args.out)


if __name__ == "__main__":
    main()
