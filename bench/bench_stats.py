"""Population statistics at scale: generalised Procrustes + PCA and the permutation Hotelling
T^2 test on a generated cohort (subjects x icosphere points), against the per-point loop the
peers use (SlicerSALT's shapeAnalysisMANCOVA, SPHARM-MAT's MATLAB: one point at a time),
timed on a subset and scaled to the whole surface.

    python3 bench/bench_stats.py --subjects 1000 --points 10242 --perms 10000 --out bench/results/stats.md

Memory is the peak of Python's traced allocations (numpy's arrays included) during the call,
beyond the input array; the machine's load average is recorded beside each figure.
"""
import argparse
import os
import resource
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "addon"))
from spharm_tools.population import inference, shape_model  # noqa: E402


def sphere_points(P):
    """P near-uniform unit vectors (golden-angle spiral): the statistics need points only."""
    z = 1 - (2 * np.arange(P) + 1) / P
    phi = np.arange(P) * np.pi * (3 - np.sqrt(5))
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def cohort(n, P, seed=0):
    """n subjects on P sphere points: an ellipsoid with smooth random deformations (degree
    <= 3 polynomial fields) and noise, group b with a local bump."""
    rng = np.random.default_rng(seed)
    S = sphere_points(P)
    x, y, z = S.T
    basis = np.stack([x, y, z, x * y, y * z, z * x, x * x - y * y, 3 * z * z - 1, x * y * z],
                     axis=1)
    base = S * np.array([2.0, 1.3, 0.9])
    X = np.empty((n, len(S), 3))
    for i0 in range(0, n, 100):            # in blocks: no (n, P, 9, 3) temporary
        i1 = min(n, i0 + 100)
        coef = rng.normal(scale=0.05, size=(i1 - i0, basis.shape[1], 3))
        X[i0:i1] = base + np.einsum("pj,njd->npd", basis, coef)
    X += rng.normal(scale=0.01, size=X.shape)
    labels = np.array(["a"] * (n // 2) + ["b"] * (n - n // 2))
    centre = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
    X[labels == "b"] += 0.05 * np.clip(1 - np.arccos(np.clip(S @ centre, -1, 1)) / 0.3, 0,
                                       None)[:, None] * S
    return X, labels


CPU = []   # process CPU seconds (all threads) of each measured call, in order


def measure(fn, repeat):
    """(result, seconds list, peak traced bytes, load averages before/after)."""
    times, peak, loads = [], 0, [os.getloadavg()[0]]
    out = None
    for _ in range(repeat):
        tracemalloc.start()
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
        CPU.append(time.process_time() - c0)
        peak = max(peak, tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
        loads.append(os.getloadavg()[0])
    return out, times, peak, loads


def per_point_loop(X, labels, n_points, n_perm, seed=0):
    """The peers' way: for each point, for each relabeling, the two-sample T^2 of that point."""
    rng = np.random.default_rng(seed)
    in_a = labels == labels[0]
    n_a = in_a.sum()
    t0 = time.perf_counter()
    for p in range(n_points):
        Y = X[:, p]
        for _ in range(n_perm):
            perm = rng.permutation(len(Y))
            A, B = Y[perm[:n_a]], Y[perm[n_a:]]
            D = A.mean(0) - B.mean(0)
            S = (np.cov(A, rowvar=False) * (len(A) - 1) + np.cov(B, rowvar=False) *
                 (len(B) - 1)) / (len(Y) - 2)
            D @ np.linalg.solve(S, D)
    return time.perf_counter() - t0


def blas_name():
    try:
        return np.show_config(mode="dicts")["Build Dependencies"]["blas"]["name"]
    except (TypeError, KeyError):
        return "its BLAS"


def row(name, times, peak, loads, extra=""):
    cpu = statistics.median(CPU[-len(times):])
    return (f"| {name} | {statistics.median(times):.2f} | {min(times):.2f} | {max(times):.2f} "
            f"| {cpu:.2f} | {len(times)} | {peak / 2**20:.0f} | {min(loads):.1f}-{max(loads):.1f} "
            f"| {extra} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--subjects", type=int, default=1000)
    ap.add_argument("--points", type=int, default=10242, help="points per subject (10,242: "
                    "an icosphere of level 5)")
    ap.add_argument("--perms", type=int, default=10000)
    ap.add_argument("--repeat", type=int, default=3, help="runs of the PCA (the test runs once "
                    "per engine)")
    ap.add_argument("--workers", type=int, default=2, help="dask LocalCluster processes "
                    "(0: skip the dask run)")
    ap.add_argument("--loop-points", type=int, default=20,
                    help="points the per-point loop is timed on")
    ap.add_argument("--loop-perms", type=int, default=100)
    ap.add_argument("--skip-pca", action="store_true", help="time the group test only")
    ap.add_argument("--out", help="markdown file to write (default: print)")
    args = ap.parse_args()

    t0 = time.perf_counter()
    X, labels = cohort(args.subjects, args.points)
    n, P, _ = X.shape
    made = time.perf_counter() - t0
    lines = [f"# Population statistics: {n} subjects x {P} points, {args.perms} permutations",
             "", "Command: `python3 " + " ".join([sys.argv[0]] + sys.argv[1:]) + "`", "",
             f"Machine: {os.cpu_count()} cores, numpy {np.__version__} with {blas_name()} "
             f"(OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}); input "
             f"{X.nbytes / 2**20:.0f} MiB float64, generated in {made:.1f} s.", "",
             "Memory: peak traced allocation during the call beyond the input (numpy arrays "
             "included); CPU s: the process's CPU time over all its threads (the in-process "
             "work only, not dask workers'); load: 1-minute load average before and after the "
             "runs.", "",
             "| step | median s | min s | max s | CPU s (median) | runs | peak MiB | load | notes |",
             "|---|---|---|---|---|---|---|---|---|"]

    def emit(line):
        lines.append(line)
        print(line, flush=True)
        if args.out:
            Path(args.out).write_text("\n".join(lines) + "\n")

    for line in lines:
        print(line, flush=True)
    if not args.skip_pca:
        res, times, peak, loads = measure(lambda: shape_model.pca(X, procrustes="none"), args.repeat)
        emit(row("PCA, SVD of the n x 3P matrix (all modes)", times, peak, loads,
                         f"{len(res.variance)} modes"))
        _, times, peak, loads = measure(lambda: shape_model.procrustes(X, "similarity"), args.repeat)
        emit(row("generalised Procrustes (similarity)", times, peak, loads))
        res, times, peak, loads = measure(lambda: shape_model.pca(X, procrustes="similarity"),
                                          args.repeat)
        emit(row("PCA with similarity Procrustes (`pca` default)", times, peak, loads))

    test, times, peak, loads = measure(
        lambda: inference.group_test(X, labels, "a", "b", n_perm=args.perms, seed=0), 1)
    emit(row(f"Hotelling T^2, {args.perms} permutations, in process", times, peak,
                     loads, f"{int((test.p_fwe < 0.05).sum())} points p_fwe < 0.05"))
    serial_p = test.p
    if args.workers:
        import distributed

        with distributed.LocalCluster(n_workers=args.workers, threads_per_worker=1,
                                      processes=True, dashboard_address=None) as cluster, \
                distributed.Client(cluster) as client:
            par, times, peak, loads = measure(
                lambda: inference.group_test(X, labels, "a", "b", n_perm=args.perms, seed=0,
                                      client=client), 1)
        same = "same p as in process" if np.array_equal(par.p, serial_p) else "p DIFFER"
        emit(row(f"Hotelling T^2, {args.perms} permutations, dask {args.workers} "
                         "processes x 1 thread", times, peak, loads,
                         f"{same}; peak is the client's"))

    loop = per_point_loop(X, labels, args.loop_points, args.loop_perms)
    scaled = loop * (P / max(1, args.loop_points)) * (args.perms / args.loop_perms)
    looped = ["", f"Per-point loop (the peers' scheme, numpy per point and relabeling): "
              f"{loop:.2f} s for {args.loop_points} points x {args.loop_perms} relabelings, "
              f"so about {scaled / 3600:.1f} h for {P} points x {args.perms}."]
    for line in (looped if args.loop_points else []) + [
            "", f"Peak resident set of the process: "
            f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**10:.0f} MiB."]:
        emit(line)


if __name__ == "__main__":
    main()
