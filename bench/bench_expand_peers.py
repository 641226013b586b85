"""Expansion against its fastest peer, side by side (issue 26).

    python3 bench/bench_expand_peers.py [--degree 85] [--repeats 3] [--threads 1 2]
        [--methods auto lsf cg] [--cases random_134k horse_48k ...] [--maps moai_48k ...]
        [--baseline-pkg DIR --baseline-label main]

spharm-tools' expand (each method asked for) against ducc0's LSMR fit of scattered points,
ducc0.sht.pseudo_analysis_general (epsilon 1e-6, at most 200 iterations, one LSMR per
coordinate; --ducc-maxiter 200 1000 3000 adds a contender per cap, to see how many iterations
ducc0 needs to reach the optimum where 200 stop short of it): ducc0 is installed in the benchmark's environment only (pip install ducc0), it
is no dependency of the package. Per case and thread count one child process (OMP_NUM_THREADS
and ducc0's nthreads set alike) runs the contenders in turn, --repeats rounds, so that the
load of the shared machine falls on all alike; the table gives the median and min-max time.

Beside each time the RMS residual sqrt(sum_i |v_i - v^_i|^2 / N) of the fit, both
reconstructed by spharm-tools' exact reconstruct (ducc0's complex a_lm, m >= 0, converted to
the full complex Condon-Shortley layout), and its excess over lsf's, the least-squares optimum.

Cases: random_134k, 134,000 uniform random sphere points carrying a random surface of degree
85 (coefficients decaying as 1/sqrt(1 + index)) plus Gaussian noise of 0.0173 per
coordinate; every pair of the shared meshes/ and spheres/ with at least (L+1)^2 vertices; and
with --maps, shared meshes on spharm-tools' own map (sp.parameterize, computed once before the
timings and kept in --map-cache). With --baseline-pkg (the addon/ folder of another build, e.g. a
checkout of main), each case's child runs also on that build, right before this one's, its
spharm-tools rows labelled with --baseline-label: before and after side by side at one load.
Writes bench/results/expand_peers.md.
"""
import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data"
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_expand import PAIRS as TABLE1_PAIRS  # noqa: E402 (the shared pairs of bench_expand.py)

PAIRS = TABLE1_PAIRS + [("fsaverage5_white_lh", "fsaverage5_white_lh_sphere_praunhoppe"),
                        ("armadillo_43k", "armadillo_43k_sphere_praunhoppe")]

CHILD = r"""
import json, os, sys, time
import numpy as np
sys.path.insert(0, sys.argv[1])
import spharm_tools.core as sp
from spharm_tools import _native
args = json.loads(sys.argv[2])
L, threads, case = args["L"], args["threads"], args["case"]
if case == "random_134k":
    rng = np.random.default_rng(0)
    S = rng.normal(size=(134000, 3)); S /= np.linalg.norm(S, axis=1, keepdims=True)
    a = rng.normal(size=((L + 1) ** 2, 3)) / (1 + np.arange((L + 1) ** 2)[:, None]) ** 0.5
    V = sp.reconstruct(_native.real_to_complex(a), S) + rng.normal(scale=0.0173, size=S.shape)
else:
    V, _ = sp.load_mesh(args["surface"])
    S, _ = sp.load_mesh(args["sphere"]) if args["sphere"].endswith(".ply") else (np.load(args["sphere"]), None)
    S = S / np.linalg.norm(S, axis=1, keepdims=True)

def rms(C):
    return float(np.sqrt(((V - sp.reconstruct(C, S)) ** 2).sum() / len(V)))

def ducc_fit(maxiter):
    import ducc0
    theta, phi = sp.sphere_angles(S)
    loc = np.ascontiguousarray(np.stack([theta, phi], 1))
    C = np.zeros(((L + 1) ** 2, 3), complex)
    l_of = np.concatenate([np.arange(m, L + 1) for m in range(L + 1)])
    m_of = np.concatenate([np.full(L + 1 - m, m) for m in range(L + 1)])
    its = []
    for k in range(3):
        alm, stop, it, *_ = ducc0.sht.pseudo_analysis_general(
            lmax=L, map=np.ascontiguousarray(V[:, k][None]), loc=loc, spin=0, nthreads=threads,
            maxiter=maxiter, epsilon=1e-6)
        a = alm[0]
        C[l_of * l_of + l_of + m_of, k] = a
        neg = m_of > 0
        C[l_of[neg] * l_of[neg] + l_of[neg] - m_of[neg], k] = (-1.0) ** m_of[neg] * np.conj(a[neg])
        its.append(int(it))
    return C, dict(used="ducc0 LSMR", iterations="/".join(map(str, its)))

def ours(method):
    C, info = sp.expand(V, S, L, method, return_info=True)
    return C, dict(used=info["method"], iterations=str(info["iterations"]))

caps = args["ducc_maxiter"]
contenders = {} if args.get("label") else {
    "ducc0" + ("" if cap == 200 else f" ({cap} it.)"): (lambda cap: lambda: ducc_fit(cap))(cap) for cap in caps}
for m in args["methods"]:
    name = "spharm " + m + (f" [{args['label']}]" if args.get("label") else "")
    contenders[name] = (lambda m: lambda: ours(m))(m)
res = {k: dict(times=[]) for k in contenders}
for r in range(args["repeats"]):
    for name, fn in contenders.items():
        t = time.perf_counter()
        C, info = fn()
        res[name]["times"].append(time.perf_counter() - t)
        if r == 0:
            res[name].update(info, rms=rms(C))
print(json.dumps(dict(n=len(V), results=res)))
"""


def load():
    return "/".join(f"{x:.1f}" for x in os.getloadavg())


def run_case(case, surface, sphere, threads, args, pkg, label=""):
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    payload = json.dumps(dict(L=args.degree, threads=threads, case=case, surface=surface, sphere=sphere,
                              methods=args.methods, repeats=args.repeats, label=label,
                              ducc_maxiter=args.ducc_maxiter))
    l0 = load()
    out = subprocess.run([sys.executable, "-c", CHILD, pkg, payload], capture_output=True, text=True, env=env)
    if out.returncode != 0:
        return dict(error=out.stderr.strip().splitlines()[-1]), l0, load()
    return json.loads(out.stdout.strip().splitlines()[-1]), l0, load()


def own_map(name, cache):
    """spharm-tools' sphere map of a shared mesh, computed once (not timed)."""
    path = Path(cache) / f"{name}_sphere.npy"
    if not path.exists():
        sys.path.insert(0, str(ROOT / "addon"))
        import numpy as np
        import spharm_tools.core as sp
        V, F = sp.load_mesh(str(DATA / "meshes" / f"{name}.ply"))
        path.parent.mkdir(parents=True, exist_ok=True)
        np.save(path, sp.parameterize(V, F))
    return str(path)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--degree", type=int, default=85)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--methods", nargs="+", default=["auto", "lsf", "cg"])
    ap.add_argument("--cases", nargs="+", default=None, help="random_134k and/or shared surface names")
    ap.add_argument("--maps", nargs="+", default=[], help="shared meshes to fit on spharm-tools' own map")
    ap.add_argument("--map-cache", default="/tmp/spharm_bench_maps")
    ap.add_argument("--ducc-maxiter", type=int, nargs="+", default=[200],
                    help="ducc0's iteration caps, one contender each (200: the issue's)")
    ap.add_argument("--pkg", default=str(ROOT / "addon"))
    ap.add_argument("--baseline-pkg", default=None, help="addon/ folder of another build to run alongside")
    ap.add_argument("--baseline-label", default="baseline")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "expand_peers.md"))
    args = ap.parse_args()
    K = (args.degree + 1) ** 2
    cases = [("random_134k", "", "", args.threads)]
    for surf, sph in PAIRS:
        cases.append((f"{surf} / {sph}", str(DATA / "meshes" / f"{surf}.ply"),
                      str(DATA / "spheres" / f"{sph}.ply"), [max(args.threads)]))
    for name in args.maps:
        cases.append((f"{name} / own map", str(DATA / "meshes" / f"{name}.ply"), own_map(name, args.map_cache),
                      [max(args.threads)]))
    if args.cases:
        cases = [c for c in cases if c[0].split(" / ")[0] in args.cases]
    start = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    l_start = load()
    rows = []
    for case, surface, sphere, thread_list in cases:
        for threads in thread_list:
            runs = [(args.baseline_pkg, args.baseline_label)] if args.baseline_pkg else []
            results, n = {}, None
            for pkg, label in runs + [(args.pkg, "")]:
                r, l0, l1 = run_case(case, surface, sphere, threads, args, pkg, label)
                if "error" in r:
                    print(f"{case} {threads} threads {label}: {r['error']}", flush=True)
                    continue
                n = r["n"]
                results.update({k: dict(v, load=f"{l0} -> {l1}") for k, v in r["results"].items()})
            if n is None or n < K:
                continue
            best = results.get("spharm lsf", {}).get("rms")
            for name, x in sorted(results.items(), key=lambda kv: not kv[0].startswith("ducc0")):
                t = x["times"]
                excess = "" if best is None else f"{x['rms'] ** 2 / best ** 2 - 1:.1e}"
                row = (case, n, threads, name, f"{statistics.median(t):.2f} ({min(t):.2f}-{max(t):.2f})",
                       f"{x['rms']:.6e}", excess, x["used"], x["iterations"], x["load"])
                rows.append(row)
                print(" | ".join(map(str, row)), flush=True)
    lines = ["# Expansion against ducc0, side by side", "",
             f"Command: `python3 bench/bench_expand_peers.py {' '.join(sys.argv[1:])}`",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores, shared with other sessions; started {start}, "
             f"load average (1/5/15 min) {l_start} at the start, {load()} at the end. Degree {args.degree}. "
             f"Times: median (min-max) of {args.repeats} rounds, the contenders alternating within each round.",
             "", "RMS residual: sqrt(sum |v - v^|^2 / N), both reconstructed by spharm-tools. Excess: "
             "(RMS / RMS of lsf)^2 - 1, the relative excess of the squared residual over the least-squares optimum.",
             "",
             "| surface / map | N | threads | contender | time (s) | RMS residual | excess over lsf | ran | iterations | load |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    lines += ["| " + " | ".join(map(str, row)) + " |" for row in rows]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("wrote", args.out)


if __name__ == "__main__":
    main()
