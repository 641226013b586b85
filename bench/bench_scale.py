"""Study scale (issue 25): wall time, throughput, memory and read costs from 10 to 20,000
subjects through run_cohort on a local Dask cluster.

    python3 bench/bench_scale.py [--n 10 100 1000 2000] [--vertices 642] [--degree 8]
                                 [--workers 2] [--stats-max 2000] [--rss-every K]
                                 [--out bench/results/scale.md]

Subjects: a smooth blob on the icosphere of ~--vertices vertices, each deformed by random
smooth radial bumps, rotated and shifted, written as binary PLY with its map given (the
`sphere` column: the icosphere itself, the same vertex order), so the per-subject work is
load, check, expansion to --degree, first-order-ellipsoid alignment (--landmark-free foe),
reconstruction on the sampling icosphere of the same level and the store's writes: what
the engine and the store cost per subject, without the map and the refinement (their cost
per subject is in bench/results/cohort_subject.md). Each N runs in a fresh process (its peak
memory is its own). Reported per N: wall time of run_cohort (cluster start included),
subjects per minute, peak resident memory of the client (this process, ru_maxrss) and of
each worker, the store's size on disk, and the times of Study(path), status(), table(),
one subject's points, points() (numpy, all subjects) and points_dask().sum() (streamed in
blocks of 256 subjects), then, up to --stats-max subjects, pca() and a 5,000-permutation
Hotelling group test; with --rss-every K, the client's resident memory now (not its peak)
after every K subjects written, to tell a leak from the allocator's high-water mark.

The out-of-core statistics (population/streaming.py) on an existing study:

    python3 bench/bench_scale.py --stats-only STORE [--memory BYTES] [--k 20]
                                 [--method gram|randomized] [--n-perm 5000] [--in-memory]
                                 [--trace] [--mmap-threshold BYTES]

time pca(k) and a --n-perm Hotelling group test of the column group, a against b, with the
covariate age, each in a fresh process, out of core under the budget --memory (default
streaming.MEMORY_BUDGET; --in-memory: the in-memory functions instead, for comparison),
with the peak resident memory of that process (ru_maxrss), its resident memory before
the statistics (interpreter, packages, the opened study) and, with --trace, the peak of
the arrays allocated (tracemalloc). glibc keeps freed blocks of up to 32 MB in its heaps (its mmap
threshold grows as they are freed), so ru_maxrss can exceed what is allocated; with
--mmap-threshold 131072 the task runs with that threshold fixed. A study to run it on, written
directly (no pipeline: points of smooth random shapes on the icosphere of ~--vertices
points, groups a and b, b with a bump, and an age), about 10 s a thousand subjects:

    python3 bench/bench_scale.py --make-store STORE --n 2000 --vertices 2562
"""
import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "addon"))
import spharm_tools.core as sp  # noqa: E402


def _maxrss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _rss_mb():
    """This process's resident memory now (Linux), in MB."""
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS")) / 1024


def make_subjects(folder, n, vertices, seed=0):
    """n subjects (mesh + shared sphere) and manifest.csv in folder; returns the manifest."""
    level = int(round(np.log((vertices - 2) / 10) / np.log(4)))
    S, F = sp.icosphere(level)
    sp.save_mesh(folder / "sphere.ply", S, F)
    rng = np.random.default_rng(seed)
    base = np.array([2.0, 1.0, 0.7])
    lines = ["id,mesh,sphere,group,age"]
    for k in range(n):
        c = rng.normal(size=(4, 3))
        c /= np.linalg.norm(c, axis=1, keepdims=True)
        r = 1 + 0.3 * S[:, 2] ** 2 + 0.1 * np.exp(3 * (S @ c.T - 1)) @ rng.uniform(0.5, 1.5, 4)
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        X = (S * r[:, None] * base) @ q.T + rng.normal(size=3)
        sid = f"s{k:05d}"
        sp.save_mesh(folder / f"{sid}.ply", X, F)
        lines.append(f"{sid},{sid}.ply,sphere.ply,{'ab'[k % 2]},{20 + k % 50}")
    (folder / "manifest.csv").write_text("\n".join(lines) + "\n")
    return folder / "manifest.csv"


def _rss_mb():
    """This process' resident memory now (MB), from /proc."""
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


def make_store(out, n, vertices, seed=0):
    """A study at out of n subjects' points (no pipeline; module docstring)."""
    from spharm_tools.population.engine import fingerprint
    from spharm_tools.population.manifest import read_manifest
    from spharm_tools.population.store import StudyWriter
    level = int(round(np.log((vertices - 2) / 10) / np.log(4)))
    S, F = (np.asarray(a) for a in sp.icosphere(level))
    out = Path(out)
    out.mkdir(parents=True)
    rng = np.random.default_rng(seed)
    groups = np.array(["a", "b"])[np.arange(n) % 2]
    age = rng.uniform(20, 80, n)
    (out / "manifest.csv").write_text("id,mesh,group,age\n" + "".join(
        f"s{k:05d},s{k:05d}.ply,{groups[k]},{age[k]:.2f}\n" for k in range(n)))
    settings = {"degree": 8, "level": level, "register": "none", "synthetic": "bench_scale"}
    w = StudyWriter(out / "study", settings, fingerprint(settings))
    try:
        w.write_manifest(read_manifest(out / "manifest.csv", check_files=False))
        w.write_template({"coefficients": np.zeros((81, 3), complex), "points": S, "source": "sphere",
                          "frame_rotation": np.eye(3).tolist(), "frame_center": [0.0, 0.0, 0.0]},
                         S, F, level)
        bump = np.exp(8 * (S @ np.array([0.0, 0.0, 1.0]) - 1))
        base = np.array([2.0, 1.0, 0.7])
        for k in range(n):
            c = rng.normal(size=(4, 3))
            c /= np.linalg.norm(c, axis=1, keepdims=True)
            r = 1 + 0.3 * S[:, 2] ** 2 + 0.1 * np.exp(3 * (S @ c.T - 1)) @ rng.uniform(0.5, 1.5, 4) \
                + 0.002 * (age[k] - 50) + 0.05 * (groups[k] == "b") * bump
            X = S * r[:, None] * base + rng.normal(scale=0.005, size=S.shape)
            w.write_subject(f"s{k:05d}", {"status": "done", "figures": {}, "points": X})
    finally:
        w.close()
    return out / "study"


def stats_task(task, store, memory, k, method, n_perm, in_memory, trace):
    """One statistic on the study in this process: its seconds, peak and prior memory."""
    import tracemalloc
    import scipy.linalg, scipy.stats, zarr  # noqa: F401 (the statistics' packages, loaded before `before`)
    st = sp.Study(store)
    X = st.points_dask()
    before = _rss_mb()
    if trace:
        tracemalloc.start()   # numpy reports its arrays to it: the peak of what is allocated
    ooc = not in_memory
    if task == "pca":
        seconds, res = _timed(lambda: st.pca(k, memory=memory, out_of_core=ooc, method=method))
        extra = {"variance_1": float(res.variance[0]), "explained_k": float(res.explained.sum())}
    else:
        seconds, res = _timed(lambda: st.group_test("group", "a", "b", n_perm=n_perm, covariates=("age",),
                                                    memory=memory, out_of_core=ooc))
        extra = {"fwe_points": int((res.p_fwe < 0.05).sum()), "n_perm": res.n_perm}
    return dict(task=task, n=X.shape[0], P=X.shape[1], memory=memory, in_memory=in_memory, k=k,
                method=method, seconds=seconds, rss_before_mb=before, peak_mb=_maxrss_mb(),
                traced_mb=tracemalloc.get_traced_memory()[1] / 2 ** 20 if trace else None, **extra)


def stats_only(a):
    """--stats-only: each task in a fresh process; prints one JSON line each and a table."""
    from spharm_tools.population import streaming
    memory = a.memory or streaming.MEMORY_BUDGET
    rows = []
    for task in ("pca", "test"):
        cmd = [sys.executable, __file__, "--stats-task", task, a.stats_only, "--memory", str(memory),
               "--k", str(a.k), "--n-perm", str(a.n_perm)] + (["--method", a.method] if a.method else []) \
            + (["--in-memory"] if a.in_memory else []) + (["--trace"] if a.trace else [])
        load = os.getloadavg()[0]
        env = dict(os.environ, OMP_NUM_THREADS="1")
        if a.mmap_threshold:
            env["MALLOC_MMAP_THRESHOLD_"] = str(a.mmap_threshold)
        r = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if r.returncode:
            sys.exit(r.stderr)
        rows.append(dict(json.loads(r.stdout.strip().splitlines()[-1]), load=load))
        print(json.dumps(rows[-1]), flush=True)
    f = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)
    lines = [f"# Out-of-core statistics: `python3 {' '.join(sys.argv)}`", "",
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {platform.node()}, {os.cpu_count()} cores; "
             f"{a.n_perm} relabelings, {a.k} modes; each task in a fresh process, 1 native thread", "",
             f"| task | n | P | {'in memory' if a.in_memory else 'memory budget MB'} | method | load | s "
             "| MB before | peak MB | peak - before MB | traced peak MB |", "|" + "---|" * 11]
    for r in rows:
        lines.append("| " + " | ".join([r["task"], str(r["n"]), str(r["P"]), "-" if a.in_memory else f(r["memory"] / 2 ** 20),
                                        str(r["method"] or "auto"), f(r["load"]), f(r["seconds"]), f(r["rss_before_mb"]),
                                        f(r["peak_mb"]), f(r["peak_mb"] - r["rss_before_mb"]), f(r["traced_mb"])]) + " |")
    print("\n" + "\n".join(lines))
    if a.out:
        Path(a.out).write_text("\n".join(lines) + "\n")


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def one(n, vertices, degree, workers, stats_max, work, rss_every=0):
    """One N in this process: returns a dict of figures (with rss_every, also the client's
    resident memory after every rss_every subjects written: rss_mb)."""
    from distributed import Client, LocalCluster
    folder = Path(work) / f"n{n}"
    folder.mkdir(parents=True)
    t_gen, manifest = _timed(lambda: make_subjects(folder, n, vertices))
    level = int(round(np.log((vertices - 2) / 10) / np.log(4)))
    out = folder / "study"
    samples, lines = [], [0]

    def log(line):  # one line a subject written (and a summary line at the end)
        lines[0] += 1
        if rss_every and lines[0] % rss_every == 0:
            samples.append(round(_rss_mb()))

    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=":0", env={"OMP_NUM_THREADS": "1"}, silence_logs=50) as cl, \
            Client(cl) as client:
        wall, summ = _timed(lambda: sp.run_cohort(
            manifest, out, scheduler=cl.scheduler_address, template="s00000", degree=degree,
            level=level, register="landmark-free", landmark_free="foe", progress=False,
            log=log))
        peaks = client.run(_maxrss_mb)
    client_run = _maxrss_mb()
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    files = sum(1 for f in out.rglob("*") if f.is_file())
    t_open, st = _timed(lambda: sp.Study(out))
    t_status, status = _timed(st.status)
    t_table, _ = _timed(st.table)
    t_one, _ = _timed(lambda: st.array(st.done[n // 2], "points"))
    t_points, X = _timed(st.points)
    del X
    t_dask, _ = _timed(lambda: float(st.points_dask().sum().compute(scheduler="threads")))
    fig = dict(n=n, vertices=vertices, degree=degree, workers=workers, done=len(summ["done"]),
               failed=len(summ["failed"]), gen_s=t_gen, wall_s=wall, per_min=60 * n / wall,
               client_mb=client_run, worker_mb=sorted(peaks.values()), store_mb=size / 2 ** 20,
               files=files, open_s=t_open, status_s=t_status, table_s=t_table, one_s=t_one,
               points_s=t_points, points_dask_s=t_dask, rss_mb=samples)
    if n <= stats_max:
        fig["pca_s"], _ = _timed(lambda: st.pca())
        fig["perm5000_s"], _ = _timed(lambda: st.group_test("group", "a", "b", n_perm=5000))
    fig["client_mb_end"] = _maxrss_mb()
    shutil.rmtree(folder)
    return fig


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[10, 100, 1000, 2000])
    ap.add_argument("--vertices", type=int, default=642)
    ap.add_argument("--degree", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--stats-max", type=int, default=2000)
    ap.add_argument("--out", default=None)
    ap.add_argument("--stats-only", metavar="STORE", help="time the out-of-core pca and group test on STORE")
    ap.add_argument("--memory", type=int, help="with --stats-only: the memory budget in bytes")
    ap.add_argument("--k", type=int, default=20, help="with --stats-only: PCA modes")
    ap.add_argument("--method", choices=("gram", "randomized"), help="with --stats-only: the PCA method")
    ap.add_argument("--n-perm", type=int, default=5000, help="with --stats-only: permutations")
    ap.add_argument("--in-memory", action="store_true", help="with --stats-only: the in-memory functions")
    ap.add_argument("--trace", action="store_true", help="with --stats-only: also the peak of the arrays "
                    "allocated (tracemalloc; slows the Python parts, so the times are not comparable)")
    ap.add_argument("--mmap-threshold", type=int, help="with --stats-only: glibc's MALLOC_MMAP_THRESHOLD_ "
                    "for the task (fixed: freed arrays go back to the system at once)")
    ap.add_argument("--make-store", metavar="OUT", help="write a study of --n[0] subjects' points at OUT")
    ap.add_argument("--rss-every", type=int, default=0,
                    help="also the client's resident memory after every this many subjects")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--work", help=argparse.SUPPRESS)
    ap.add_argument("--stats-task", nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.make_store:
        t, path = _timed(lambda: make_store(a.make_store, a.n[0], a.vertices))
        print(f"{path}: {a.n[0]} subjects in {t:.1f} s")
        return
    if a.stats_task:
        print(json.dumps(stats_task(a.stats_task[0], a.stats_task[1], a.memory, a.k, a.method,
                                    a.n_perm, a.in_memory, a.trace)))
        return
    if a.stats_only:
        stats_only(a)
        return
    if a.one:
        print(json.dumps(one(a.one, a.vertices, a.degree, a.workers, a.stats_max, a.work, a.rss_every)))
        return
    rows = []
    work = tempfile.mkdtemp(prefix="bench_scale_")
    try:
        for n in a.n:
            cmd = [sys.executable, __file__, "--one", str(n), "--work", work, "--vertices", str(a.vertices),
                   "--degree", str(a.degree), "--workers", str(a.workers), "--stats-max", str(a.stats_max),
                   "--rss-every", str(a.rss_every)]
            load = os.getloadavg()[0]
            r = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, OMP_NUM_THREADS="1"))
            if r.returncode:
                sys.exit(r.stderr)
            rows.append(dict(json.loads(r.stdout.strip().splitlines()[-1]), load=load))
            print(rows[-1], flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    text = table(rows, " ".join(sys.argv))
    print(text)
    if a.out:
        Path(a.out).write_text(text)


def table(rows, command):
    """The markdown table of the rows (one dict per N, as one() returns plus load)."""
    f = lambda v: "" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))
    lines = [f"# Study scale: `{command}`", "",
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {platform.node()}, "
             f"{os.cpu_count()} cores (shared with other sessions: the 1-minute load average before "
             "each N is in the table)", "",
             "| N | load | wall s | subjects/min | client MB: run / after reads | worker MB (each) | store MB | files "
             "| Study() s | status() s | table() s | one subject s | points() s | points_dask().sum() s "
             "| pca() s | 5,000-perm test s |",
             "|" + "---|" * 16]
    for r in rows:
        lines.append("| " + " | ".join([str(r["n"]), f(r["load"]), f(r["wall_s"]), f(r["per_min"]),
                                          f"{r['client_mb']:.0f} / {r['client_mb_end']:.0f}", ", ".join(f"{v:.0f}" for v in r["worker_mb"]),
                                          f(r["store_mb"]), str(r["files"]), f(r["open_s"]), f(r["status_s"]),
                                          f(r["table_s"]), f(r["one_s"]), f(r["points_s"]), f(r["points_dask_s"]),
                                          f(r.get("pca_s")), f(r.get("perm5000_s"))]) + " |")
    lines += ["", f"Subjects: {rows[0]['vertices']} vertices, degree {rows[0]['degree']}, map given, "
              f"FOE alignment; {rows[0]['workers']} worker processes x 1 native thread; every run: "
              "all subjects done, none failed" if all(r["failed"] == 0 and r["done"] == r["n"] for r in rows)
              else "SOME SUBJECTS FAILED: see the rows", ""]
    for r in rows:
        if r.get("rss_mb"):
            every = r["n"] // max(len(r["rss_mb"]), 1)
            lines += [f"N = {r['n']}: the client's resident memory (MB) after every {every} subjects written: "
                      + ", ".join(map(str, r["rss_mb"])), ""]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
