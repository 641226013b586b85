"""Speed and scale: time and peak memory of each stage against vertex count and degree, with
a well-known peer for the same least-squares job in the same run.

    python3 bench/bench_scaling.py [--quick] [--timeout 240] [--series vertices degrees]

Stages: sp.parameterize (our spherical map), sp.expand with method auto (the default),
lsf (exact normal equations), irf (the paper's IRF as published: one sweep, irf_passes=1) and
irf converged (sweeps until the residual stalls, the method's default), sp.reconstruct (at the
same points), and the peer pyshtools.expand.SHExpandLSQ (PyPI; LAPACK dgels on the dense
N x (L+1)^2 real design matrix, one call per coordinate) on the very same points and degree.
Every run is a fresh subprocess, so its peak resident memory (ru_maxrss) is its own; a run
past --timeout seconds is stopped and reported as such, and that stage is not run on the
larger sizes (degrees) of its series.

Series (maps: Praun-Hoppe / FreeSurfer / Conte69 reference spheres where shipped, ours from
sp.parameterize otherwise; "xK" rows are midpoint subdivisions done here in numpy, the sphere
map subdivided the same way and renormalised):
  vertices: 5K to 134K real meshes and conte69_32k_lh subdivided twice (520K), at degree 85
            (--vertex-meshes picks others from MESHES, e.g. spot_2930, "conte69_32k_lh x1").
  degrees:  conte69_32k_lh on its Conte69 sphere at degrees 10 to 200 (--degree-mesh).
The peer is run while its dense matrix stays under --peer-gb (default 1.5 GB) and N >= (L+1)^2
(beyond that the least squares is underdetermined); where it stops is said in the table.

Writes bench/results/scaling.md and bench/results/scaling.json (plot: bench/plot_scaling.py).
Needs ../shared (skips with a message when absent).
"""
import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data"
RESULTS = ROOT / "bench" / "results"
CACHE = Path(tempfile.gettempdir()) / "spharm-bench-maps"  # our maps, computed once per run

# name -> (surface, sphere file or None for sp.parameterize, midpoint subdivisions)
MESHES = {
    "spot_2930": ("spot_2930", "spot_2930_sphere_praunhoppe", 0),
    "conte69_5k_lh": ("conte69_5k_lh", None, 0),
    "fsaverage5_white_lh": ("fsaverage5_white_lh", "fsaverage5_sphere_lh", 0),
    "conte69_32k_lh": ("conte69_32k_lh", "conte69_32k_lh_sphere", 0),
    "horse_48k": ("horse_48k", "horse_48k_sphere_praunhoppe", 0),
    "conte69_32k_lh x1": ("conte69_32k_lh", "conte69_32k_lh_sphere", 1),
    "igea_134k": ("igea_134k", None, 0),
    "conte69_32k_lh x2": ("conte69_32k_lh", "conte69_32k_lh_sphere", 2),
}
VERTEX_SERIES = ["conte69_5k_lh", "fsaverage5_white_lh", "conte69_32k_lh", "horse_48k", "igea_134k",
                 "conte69_32k_lh x2"]  # spot_2930 and the x1 subdivision: --vertex-meshes
VERTEX_DEGREE = 85
DEGREE_MESH = "conte69_32k_lh"  # a quasi-uniform map: the cost of the degree, not of the map
DEGREES = [10, 20, 40, 60, 85, 120, 160, 200]
STAGES = ["parameterize", "auto", "lsf", "irf x1", "irf", "reconstruct", "pyshtools"]
# IRF swept to convergence takes many sweeps at high degree (minutes at L=85 on 37K points):
# measured against degree only, where it is stopped at the first timeout.
# Stages whose work does not depend on the sampling: once one runs out of time in the vertex
# series, the larger sizes are not tried (auto and irf depend on the map). In the degree series
# (one mesh and map) every stage stops at its first timeout.
MONOTONE = {"parameterize", "lsf", "irf x1", "reconstruct", "pyshtools"}
SERIES_STAGES = {"vertices": [s for s in STAGES if s != "irf"],
                 "degrees": [s for s in STAGES if s != "parameterize"]}
PAPER_ANCHOR = ("The paper (Matlab 7.2, 2009 workstation): 5 to 35 minutes for IRF at degree 85 "
                "on 35K to 140K vertices.")


# ------------------------------------------------------------------ meshes (parent and child)

def unit(X):
    return X / np.linalg.norm(X, axis=1, keepdims=True)


def subdivide(V, F, S):
    """One midpoint subdivision: a vertex at each edge's midpoint (on the sphere, the chord
    midpoint renormalised), each triangle split in four with the same orientation."""
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    E.sort(axis=1)
    edges, inv = np.unique(E, axis=0, return_inverse=True)
    inv = inv.ravel()
    n, m = len(V), len(F)
    mid = n + inv.reshape(3, m).T  # new vertex of edges (0,1), (1,2), (2,0) of each face
    a, b, c = F.T
    ab, bc, ca = mid.T
    F2 = np.concatenate([np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1),
                         np.stack([ca, bc, c], 1), np.stack([ab, bc, ca], 1)])
    V2 = np.concatenate([V, V[edges].mean(axis=1)])
    S2 = np.concatenate([S, unit(S[edges].mean(axis=1))])
    return V2, F2, S2


def load(name):
    """(V, F, S, map label) of a series entry; S None when our map is not cached yet."""
    import spharm_tools.core as sp
    surface, sphere, levels = MESHES[name]
    V, F = sp.load_mesh(DATA / "meshes" / f"{surface}.ply")
    V, F = np.asarray(V, float), np.asarray(F, dtype=np.int64)
    S = None
    if sphere is None and (CACHE / f"{surface}.npy").exists():
        S = np.load(CACHE / f"{surface}.npy")
    elif sphere is not None:
        S = unit(np.asarray(sp.load_mesh(DATA / "spheres" / f"{sphere}.ply")[0], float))
    for _ in range(levels):
        V, F, S = subdivide(V, F, S)
    return V, F.astype(np.int32), S, map_label(name)


# ------------------------------------------------------------------ one measurement (child)

def peer_expand(V, S, L):
    """pyshtools' least squares, one coordinate at a time (it fits scalar data); orthonormal
    real harmonics with the Condon-Shortley phase (norm=4, csphase=-1) span the same space as
    our complex basis, so the residual, hence E_a, must agree with our exact fit."""
    import pyshtools  # imported by child() before the clock starts
    lat = 90.0 - np.degrees(np.arccos(np.clip(S[:, 2], -1, 1)))
    lon = np.degrees(np.arctan2(S[:, 1], S[:, 0]))
    chi2 = 0.0
    for k in range(3):
        _, c2 = pyshtools.expand.SHExpandLSQ(np.ascontiguousarray(V[:, k]), lat, lon, L,
                                             norm=4, csphase=-1)
        chi2 += c2
    return chi2


def child(spec):
    import resource
    import spharm_tools.core as sp
    if spec["stage"] == "pyshtools":
        import pyshtools  # noqa: F401  (import time is not the peer's speed)
    name, stage, L = spec["mesh"], spec["stage"], spec["L"]
    V, F, S, _ = load(name)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    out = dict(n=len(V))
    t = time.perf_counter()
    if stage == "parameterize":
        S2 = sp.parameterize(V, F)
        dt = time.perf_counter() - t
        q = sp.parameterization_quality(V, F, S2)
        out.update(flipped=q["flipped"], adc_avg=q["adc_avg"], adc_worst=q["adc_worst"])
    elif stage == "pyshtools":
        chi2 = peer_expand(V, S, L)
        dt = time.perf_counter() - t
        out["Ea"] = float(np.sqrt(chi2 / len(V)) / np.ptp(V, axis=0).max())
    elif stage == "reconstruct":
        # any coefficients cost the same to evaluate: the paper's cheap single IRF sweep
        C = sp.expand(V, S, L, method="irf", irf_passes=1)
        t = time.perf_counter()
        R = sp.reconstruct(C, S)
        dt = time.perf_counter() - t
        out["Ea"] = float(sp.reconstruction_error(V, R)[1])
    else:
        kw = {"auto": dict(method="auto"), "lsf": dict(method="lsf"), "irf": dict(method="irf"),
              "irf x1": dict(method="irf", irf_passes=1)}[stage]
        C, info = sp.expand(V, S, L, return_info=True, **kw)
        dt = time.perf_counter() - t
        out["Ea"] = float(sp.reconstruction_error(V, sp.reconstruct(C, S))[1])
        out.update(used=info["method"], iterations=int(info["iterations"]))
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    out.update(seconds=dt, peak_mb=rss / 1024, extra_mb=(rss - rss0) / 1024)
    print("RESULT " + json.dumps(out), flush=True)


# ------------------------------------------------------------------ the runs (parent)

def measure(mesh, stage, L, timeout):
    spec = json.dumps(dict(mesh=mesh, stage=stage, L=L))
    t = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, __file__, "--child", spec], capture_output=True,
                           text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return dict(error=f"stopped after {timeout:.0f} s")
    for line in p.stdout.splitlines():
        if line.startswith("RESULT "):
            r = json.loads(line[7:])
            r["load"] = os.getloadavg()[0]
            return r
    err = (p.stderr.strip().splitlines() or ["no output"])[-1]
    return dict(error=err[:160], seconds=time.perf_counter() - t)


def peer_skip(n, L, peer_gb):
    K = (L + 1) ** 2
    if n < K:
        return f"underdetermined (N {n} < (L+1)^2 {K})"
    if n * K * 8 > peer_gb * 1e9:
        return f"dense matrix {n * K * 8 / 1e9:.1f} GB > {peer_gb:g} GB"
    return None


def ensure_maps(names, timeout):
    """Compute (once) and cache our sphere maps for the entries that need sp.parameterize."""
    import spharm_tools.core as sp
    CACHE.mkdir(exist_ok=True)
    status = {}
    for name in names:
        surface, sphere, _ = MESHES[name]
        if sphere is not None or (CACHE / f"{surface}.npy").exists():
            continue
        print(f"  map for {surface} by sp.parameterize (cached in {CACHE}) ...", flush=True)
        code = ("import sys, numpy as np; sys.path.append(sys.argv[3]); import spharm_tools.core as sp; "
                "V, F = sp.load_mesh(sys.argv[1]); np.save(sys.argv[2], sp.parameterize(V, F))")
        try:
            p = subprocess.run([sys.executable, "-c", code, str(DATA / "meshes" / f"{surface}.ply"),
                                str(CACHE / f"{surface}.npy"), str(ROOT / "addon")],
                               capture_output=True, text=True, timeout=timeout)
            if p.returncode:
                status[name] = "sp.parameterize failed: " + (p.stderr.strip().splitlines() or ["?"])[-1]
        except subprocess.TimeoutExpired:
            status[name] = f"sp.parameterize took over {timeout:.0f} s"
    del sp
    return status


def fmt_cell(r):
    if r is None:
        return "-"
    if "error" in r:
        e = r["error"]
        if "coefficients per coordinate but only" in e:
            return "refused: N < (L+1)^2"
        if "for its Gram matrix" in e:  # the library's own refusal, before any work
            return "refused: Gram " + e.split("needs ")[1].split(" for")[0] + " > 4 GB"
        return e
    return f"{r['seconds']:.2f} s / {r['peak_mb']:.0f} MB"


def table(title, key_label, keys, results, lines, ea_ref, stages):
    lines += [f"### {title}", "",
              f"| {key_label} | " + " | ".join(stages) + " | E_a exact | E_a pyshtools | load |",
              "|---|" + "---|" * (len(stages) + 3)]
    for k in keys:
        row = results.get(k, {})
        ea = row.get("auto", {}).get("Ea")
        ep = row.get("pyshtools", {}).get("Ea")
        loads = [r["load"] for r in row.values() if "load" in r]
        tail = [f"{ea:.3e}" if ea is not None else "-", f"{ep:.3e}" if ep is not None else "-",
                f"{min(loads):.1f}-{max(loads):.1f}" if loads else "-"]
        lines.append(f"| {ea_ref(k)} | " + " | ".join([fmt_cell(row.get(s)) for s in stages] + tail) + " |")
    lines.append("")


def machine():
    try:
        cpu = [l.split(":", 1)[1].strip() for l in subprocess.run(
            ["lscpu"], capture_output=True, text=True).stdout.splitlines() if l.startswith("Model name")][0]
    except Exception:
        cpu = platform.processor()
    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2 ** 30
    return f"{cpu}, {os.cpu_count()} cores, {mem:.0f} GiB RAM, {platform.platform()}, Python {platform.python_version()}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--series", nargs="+", default=["vertices", "degrees"], choices=["vertices", "degrees"])
    ap.add_argument("--stages", nargs="+", default=STAGES, choices=STAGES)
    ap.add_argument("--timeout", type=float, default=240, help="seconds per run (default 240)")
    ap.add_argument("--peer-gb", type=float, default=1.5, help="largest dense matrix for the peer (GB)")
    ap.add_argument("--vertex-meshes", nargs="+", choices=list(MESHES), help="the vertex-count series")
    ap.add_argument("--vertex-degree", type=int, default=VERTEX_DEGREE,
                    help=f"degree of the vertex-count series (default {VERTEX_DEGREE})")
    ap.add_argument("--quick", action="store_true", help="small sizes and degrees only (a smoke run)")
    ap.add_argument("--degree-mesh", default=DEGREE_MESH, choices=list(MESHES))
    ap.add_argument("--degrees", type=int, nargs="+", default=DEGREES, help="the degree series")
    ap.add_argument("--resume", action="store_true",
                    help="keep the runs already in the --out JSON, measure only the missing ones")
    ap.add_argument("--out", default=str(RESULTS / "scaling.md"))
    args = ap.parse_args()
    sys.path.append(str(ROOT / "addon"))  # after PYTHONPATH
    if args.child:
        return child(json.loads(args.child))
    if not DATA.is_dir():
        print(f"skipped: {DATA} is absent (the shared meshes live beside the repository)")
        return 0
    vseries = args.vertex_meshes or (VERTEX_SERIES[:2] if args.quick else VERTEX_SERIES)
    degrees = DEGREES[:3] if args.quick else args.degrees
    dmesh = "fsaverage5_white_lh" if args.quick else args.degree_mesh
    vdeg = 20 if args.quick else args.vertex_degree
    load0 = os.getloadavg()
    t0 = time.time()
    map_status = ensure_maps(vseries if "vertices" in args.series else [dmesh], args.timeout)
    plan_meshes = (vseries if "vertices" in args.series else []) + ([dmesh] if "degrees" in args.series else [])
    sizes = {m: len(load(m)[0]) for m in dict.fromkeys(plan_meshes)}  # before any run: the peer's guard
    plan = []
    if "vertices" in args.series:
        plan += [("vertices", m, vdeg) for m in vseries]
    if "degrees" in args.series:
        plan += [("degrees", dmesh, L) for L in degrees]
    results = {"vertices": {}, "degrees": {}}
    old = Path(args.out).with_suffix(".json")
    if args.resume and old.exists():
        prev = json.loads(old.read_text())
        if prev.get("vertex_degree") == vdeg:
            results["vertices"] = prev["vertices"]
        if prev.get("degree_mesh") == dmesh:
            results["degrees"] = {int(k): v for k, v in prev["degrees"].items()}
    stopped = {}  # (series, stage) -> the size or degree where it first ran out of time
    for series, mesh, L in plan:
        key = mesh if series == "vertices" else L
        row = results[series].setdefault(key, {})
        for stage in [s for s in SERIES_STAGES[series] if s in args.stages]:
            done = row.get(stage, {})
            if "seconds" in done or done.get("error", "").startswith(("stopped", "refused", "not run: ")):
                if done.get("error", "").startswith("stopped") and (stage in MONOTONE or series == "degrees"):
                    stopped[series, stage] = key if series == "vertices" else f"L={key}"
                continue  # --resume: measured before
            if (series, stage) in stopped:  # the series grows: a larger run would time out too
                row[stage] = dict(error=f"not run (stopped at {stopped[series, stage]})")
                continue
            if mesh in map_status and stage != "parameterize":
                row[stage] = dict(error="no map: " + map_status[mesh])
                continue
            if stage == "pyshtools":
                why = peer_skip(sizes[mesh], L, args.peer_gb)
                if why:
                    row[stage] = dict(error="not run: " + why)
                    continue
            print(f"{series}: {mesh} L={L} {stage} ...", end=" ", flush=True)
            r = measure(mesh, stage, L, args.timeout)
            row[stage] = r
            if r.get("error", "").startswith("stopped") and (stage in MONOTONE or series == "degrees"):
                stopped[series, stage] = key if series == "vertices" else f"L={key}"
            print(fmt_cell(r) + (f", E_a {r['Ea']:.3e}" if "Ea" in r else ""), flush=True)
        report(args, vseries, degrees, dmesh, vdeg, sizes, results, load0, t0)
    return 0


def report(args, vseries, degrees, dmesh, vdeg, sizes, results, load0, t0):
    """Write the tables and the JSON (after every row, so that a stopped run still reports)."""
    load1 = os.getloadavg()

    labels = {m: f"{m} ({sizes.get(m, '?')} vertices, {map_label(m)})" for m in vseries}
    cmd = " ".join(["python3 bench/bench_scaling.py"] + sys.argv[1:])
    lines = ["# Speed and scale (stage time and peak memory)", "",
             f"Command: `{cmd}`" + ("" if args.resume else f" ({time.time() - t0:.0f} s in all)") + f". Machine: {machine()}. "
             f"OpenMP threads: {os.environ.get('OMP_NUM_THREADS', 'default (2)')}.", "",
             (f"Load average (1, 5, 15 min) at the start {load0[0]:.1f} / {load0[1]:.1f} / {load0[2]:.1f}, at the end "
              f"{load1[0]:.1f} / {load1[1]:.1f} / {load1[2]:.1f}" if not args.resume else
              "Resumed run (`--resume`: finished runs kept from earlier passes, their loads in the `load` column)")
             + "; the `load` column is the 1-minute load when each run finished. The machine was shared with other work: a load above 2 means the runs got only "
             "part of the 2 cores, so the times are upper bounds.", "",
             "Each cell: wall time of the stage / peak resident memory of its process (the mesh "
             "loaded, the stage run). auto = `sp.expand` default; lsf = exact normal equations; "
             "irf x1 = the paper's IRF (one sweep); irf = IRF swept to convergence (default); "
             "reconstruct = `sp.reconstruct` at the N points (of an IRF x1 fit); pyshtools = `SHExpandLSQ` x 3 "
             "coordinates on the same points. E_a exact is auto's error, E_a pyshtools the peer's "
             "(the same least-squares problem: they must agree).", "",
             PAPER_ANCHOR, ""]
    if "vertices" in args.series:
        table(f"Against vertex count (degree {vdeg})", "mesh", vseries, results["vertices"], lines,
              lambda k: labels[k], SERIES_STAGES["vertices"])
    if "degrees" in args.series:
        table(f"Against degree ({dmesh}, {sizes.get(dmesh, '?')} vertices, {map_label(dmesh)})",
              "degree", degrees, results["degrees"], lines, str, SERIES_STAGES["degrees"])
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines) + "\n")
    Path(args.out).with_suffix(".json").write_text(json.dumps(dict(
        vertex_degree=vdeg, degree_mesh=dmesh, sizes=sizes, machine=machine(), load=[load0, load1],

        vertices=results["vertices"], degrees={str(k): v for k, v in results["degrees"].items()}), indent=1))
    print(f"  (wrote {args.out} and its .json)", flush=True)


def map_label(name):
    surface, sphere, levels = MESHES[name]
    lab = "ours" if sphere is None else {"fsaverage5_sphere_lh": "FreeSurfer",
                                         "conte69_32k_lh_sphere": "Conte69"}.get(sphere, "Praun-Hoppe")
    return lab + (f" map subdivided x{levels}" if levels else " map")


if __name__ == "__main__":
    sys.exit(main())
