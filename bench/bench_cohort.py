"""Cohort throughput: subjects per minute through run_cohort (issue 10's benchmark).

    python3 bench/bench_cohort.py [--vertices 10242 40962] [--degrees 40 85] [--workers 1 2]
                                  [--subjects 50] [--out bench/results/cohort_grid.md]
    python3 bench/bench_cohort.py --hippo ../shared/data/cohorts/spharmmat_hippo \
                                  [--out bench/results/cohort_hippo.md]

For each vertex count a generated cohort (synthetic.make_cohort: smooth deformations of a
blob made from an icosphere, vertex order shuffled, rotated) of --subjects subjects is run
end to end (load, check, parameterize, expand, FOE + the landmark-free steps this build
has, reconstruction on the level-4 sampling, store writes) with each degree and worker
count, template = the first subject (the template rule's extra candidates are not timed).
Reported: wall time from the call to the summary (includes the Dask cluster's start),
subjects per minute, parallel efficiency rate(w) / (w rate(1)), peak resident memory per
worker process (ru_maxrss, so it includes Python, numpy, dask), and a projection to 1000
subjects on a 16-worker cluster assuming the measured per-worker rate and efficiency hold.

--hippo: SPHARM-MAT's two-group hippocampus cohort (des/*.mat) through run_cohort at degree
15 (template by the default rule), side by side with SPHARM-MAT's own correspondence: its
CALD+LSF degree-15 coefficients (fvec) reconstructed on the same level-4 icosphere, as
stored ("CALD") and FOE-normalised on its own CALD map ("CALD+FOE", what SPHARM-MAT's
alignment step starts from). Each set of correspondence points is aligned by generalised
Procrustes (similarity, shape_model.procrustes) and scored: total variance (compactness: the
same surfaces, so less is better), per-point RMS distance to the mean, variance explained
by the first modes, and leave-one-out generalisation error (the left-out shape's RMS
residual after projection on the other subjects' first k modes).
"""
import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "addon"))
import spharm_tools.core as sp  # noqa: E402
from spharm_tools.population import synthetic  # noqa: E402


def blob(n_vertices):
    """A smooth genus-0 blob with about n_vertices vertices (an icosphere pushed out)."""
    level = int(round(np.log((n_vertices - 2) / 10) / np.log(4)))
    V, F = sp.icosphere(level)
    r = 1 + 0.3 * V[:, 2] ** 2 + 0.15 * V[:, 0] * V[:, 1] + 0.1 * np.sin(3 * V[:, 0])
    return V * r[:, None] * np.array([2.0, 1.0, 0.7]), F


def _maxrss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_dask(manifest, out, degree, workers):
    """run_cohort on a local Dask cluster of `workers` processes; returns (wall seconds,
    summary, {worker: peak resident MB}) with the peaks read before the cluster closes."""
    from spharm_tools.population import engine
    peaks = {}
    orig = engine._Dask.close

    def close(self):
        peaks.update(self.client.run(_maxrss_mb))
        orig(self)

    engine._Dask.close = close
    try:
        t0 = time.perf_counter()
        summ = sp.run_cohort(manifest, out, workers=workers, template="s00", degree=degree,
                             progress=False, log=lambda s: None)
        wall = time.perf_counter() - t0
    finally:
        engine._Dask.close = orig
    return wall, summ, peaks


def correspondence_scores(X, ks=(1, 2, 3)):
    """Compactness and generalisation of corresponding points X (n, P, 3) (docstring)."""
    from spharm_tools.population.shape_model import pca, procrustes
    Y = procrustes(X, "similarity")
    n = len(Y)
    mean = Y.mean(axis=0)
    res = dict(total_var=float(((Y - mean) ** 2).sum() / (n - 1)),
               rms_to_mean=float(np.sqrt(((Y - mean) ** 2).sum(axis=2).mean())))
    res["explained"] = pca(Y, procrustes="none").explained
    for k in ks:
        errs = []
        for i in range(n):
            others = np.delete(Y, i, axis=0)
            m = pca(others, k=min(k, n - 2), procrustes="none")
            d = (Y[i] - m.mean).reshape(-1)
            B = m.modes.reshape(len(m.modes), -1)
            r = d - B.T @ np.linalg.lstsq(B.T, d, rcond=None)[0]
            errs.append(np.sqrt((r ** 2).reshape(-1, 3).sum(axis=1).mean()))
        res[f"loo_{k}"] = float(np.mean(errs))
    return res


def hippo(folder, out_md, cmd):
    """The --hippo comparison (module docstring)."""
    import scipy.io
    folder = Path(folder).resolve()
    files = sorted((folder / "des").glob("*_des.mat"))
    tmp = Path(tempfile.mkdtemp(prefix="bench_cohort_hippo_"))
    try:
        lines = ["id,mesh,group"] + [f"{f.name[:3]},{f},{f.name[0]}" for f in files]
        (tmp / "manifest.csv").write_text("\n".join(lines) + "\n")
        t0 = time.perf_counter()
        summ = sp.run_cohort(tmp / "manifest.csv", tmp / "study", degree=15, level=4, progress=False)
        wall = time.perf_counter() - t0
        st = sp.Study(tmp / "study")
        Vs, _ = st.sampling
        cald, cald_foe = [], []
        for f in files:
            d = scipy.io.loadmat(f)
            cald.append(sp.reconstruct(d["fvec"], Vs))
            S = d["sph_verts"] / np.linalg.norm(d["sph_verts"], axis=1, keepdims=True)
            cald_foe.append(sp.reconstruct(sp.align_foe(d["vertices"].astype(float), S, 15), Vs))
        sets = {"SPHARM-MAT CALD+LSF fvec (as stored)": np.stack(cald),
                "SPHARM-MAT CALD map + FOE": np.stack(cald_foe),
                f"spharm-tools cohort ({st.settings['landmark_free']})": st.points()}
        tpl = st.template()["source"]
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    rows = ["| correspondence | total variance (voxel^2) | RMS to mean (voxel) | explained by modes 1, 2, 3 "
            "| generalisation, LOO RMS with 1 / 2 / 3 modes (voxel) |", "|---|---|---|---|---|"]
    for name, X in sets.items():
        r = correspondence_scores(X)
        ex = ", ".join(f"{v:.2f}" for v in r["explained"][:3])
        rows.append(f"| {name} | {r['total_var']:.1f} | {r['rms_to_mean']:.3f} | {ex} | "
                    f"{r['loo_1']:.3f} / {r['loo_2']:.3f} / {r['loo_3']:.3f} |")
    text = "\n".join([f"Command: `{cmd}`", "",
                       f"{len(files)} subjects, degree 15, sampling icosphere level 4 ({len(Vs)} points); "
                       f"our template by the default rule: {tpl}; run_cohort wall {wall:.1f} s, "
                       f"{len(summ['done'])} done, {len(summ['failed'])} failed; load average "
                       f"{os.getloadavg()[0]:.1f}.", "", *rows]) + "\n"
    shutil.rmtree(tmp, ignore_errors=True)
    print(text)
    if out_md:
        Path(out_md).write_text("# Cohort correspondence on SPHARM-MAT's hippocampi\n\n" + text)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--vertices", type=int, nargs="+", default=[10242, 40962])
    p.add_argument("--degrees", type=int, nargs="+", default=[40, 85])
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--subjects", type=int, default=50)
    p.add_argument("--project", type=int, nargs=2, default=[1000, 16], metavar=("SUBJECTS", "WORKERS"))
    p.add_argument("--out", default=None, help="markdown file to write (default: print only)")
    p.add_argument("--hippo", help="SPHARM-MAT's hippocampus cohort folder: the correspondence comparison")
    args = p.parse_args(argv)
    cmd = "python3 bench/bench_cohort.py " + " ".join(sys.argv[1:] if argv is None else argv)
    if args.hippo:
        return hippo(args.hippo, args.out, cmd)
    tmp = Path(tempfile.mkdtemp(prefix="bench_cohort_"))
    rows = []
    try:
        for nv in args.vertices:
            V, F = blob(nv)
            coh = synthetic.make_cohort(V, F, tmp / f"c{nv}", args.subjects, amplitude=0.1, seed=1)
            for L in args.degrees:
                base = None
                for w in args.workers:
                    out = tmp / f"s{nv}_{L}_{w}"
                    wall, summ, peaks = run_dask(coh.manifest, out, L, w)
                    n = len(summ["done"])
                    rate = 60 * n / wall
                    base = rate if w == 1 else base
                    eff = rate / (w * base) if base else float("nan")
                    load = os.getloadavg()[0]
                    tab = sp.Study(out).table()
                    stage = {k: float(np.nanmedian(tab[k])) for k in ("seconds_map", "seconds_expand", "seconds")}
                    rows.append(dict(V=len(V), L=L, w=w, n=n, failed=len(summ["failed"]), wall=wall,
                                     rate=rate, eff=eff, peak=max(peaks.values()) if peaks else float("nan"),
                                     load=load, **stage))
                    r = rows[-1]
                    print(f"{r['V']} vertices, L={L}, {w} workers: {n} done ({r['failed']} failed) in "
                          f"{wall:.1f} s = {rate:.1f} subjects/min, efficiency {eff:.2f}, peak "
                          f"{r['peak']:.0f} MB/worker, load {load:.1f}", flush=True)
                    shutil.rmtree(out, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    ns, nw = args.project
    lines = [f"Command: `{cmd}`", "",
             f"Machine: {os.cpu_count()} cores; `uptime` load average (1 min) after each run in "
             "the last column.", "",
             f"| vertices | L | workers | subjects done | wall (s) | subjects/min | efficiency | "
             f"peak MB per worker | {ns} subjects on {nw} workers (min) | median s per subject: "
             "load+check+map / expand / align and the rest | load |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        per_worker = r["rate"] / r["w"]
        eff = r["eff"] if np.isfinite(r["eff"]) else 1.0
        proj = ns / (per_worker * nw * min(eff, 1.0))
        lines.append(f"| {r['V']} | {r['L']} | {r['w']} | {r['n']} | {r['wall']:.1f} | {r['rate']:.1f} | "
                     f"{r['eff']:.2f} | {r['peak']:.0f} | {proj:.1f} | {r['seconds_map']:.2f} / "
                     f"{r['seconds_expand']:.2f} / {r['seconds'] - r['seconds_map'] - r['seconds_expand']:.2f} | "
                     f"{r['load']:.1f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text("# Cohort throughput\n\n" + text)


if __name__ == "__main__":
    main()
