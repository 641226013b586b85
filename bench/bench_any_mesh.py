"""Issue 23's target: a multi-million-vertex sculpt morphed on its own topology, per stage, wall
time and peak memory (2 million vertices in at most 60 s and 4 GB on the shared machine).

    python3 bench/bench_any_mesh.py [--millions 0.5 2 5] [--degree 15] [--no-blender]

Each size runs in its own process (peak memory = that process's high-water mark, ru_maxrss,
read after each stage). The sculpt: a lat-long sphere (n_theta x 2 n_theta) displaced into an
elongated, bumpy blob with fine ridges, a clean genus-0 mesh above sphere_map's size limit,
so "auto" maps a decimated proxy and transfers the map. The individual: a smooth blob on
icosphere(4) (2562 vertices), mapped directly. Stages, from the original mesh to shape
keys on it:
  proxy      sp.genus0_proxy (winding number, voxel fix, surface, decimation, distances)
  map proxy  sp.parameterize of the proxy (certified)
  transfer   sp.transfer_map to every original vertex
  expand     sp.expand of the original on the transferred map (degree --degree)
  individual its map and expansion
  align      landmark-free registration of the individual (the add-on's LandmarkFreeJob chain:
             population.pipeline.align, FOE + SHREC + refinement)
  keys       the morph's last key on the original's vertices (sp.morph at the original's map
             plus the template's residual)
  blender    (with bpy) the shape keys written on a bpy mesh of the original; and Blender's own
             Surface Deform bind of the sculpt to the individual, side by side
Writes bench/results/any_mesh.md (appends one table per run).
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "addon"))


def cpu_s():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def peak_gb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20


def sculpt(n_vertices):
    import spharm_tools.core as sp

    nt = int(round(np.sqrt(n_vertices / 2)))
    S, F = sp.latlong_grid(nt, 2 * nt)
    x, y, z = S.T
    r = (1 + 0.4 * x ** 2 + 0.15 * np.sin(5 * x) * np.cos(4 * y) + 0.02 * np.sin(40 * z) * np.sin(30 * x))
    return S * r[:, None] * [1.6, 1.0, 0.8], F


def one_size(n, degree, blender):
    import spharm_tools.core as sp
    from spharm_tools.population import pipeline

    rows = []
    t_all = time.perf_counter()

    def stage(name, fn):
        t, c = time.perf_counter(), cpu_s()
        out = fn()
        rows.append((name, time.perf_counter() - t, cpu_s() - c, peak_gb()))
        return out

    V, F = stage("generate", lambda: sculpt(n))
    p = stage("proxy", lambda: sp.genus0_proxy(V, F))
    Sp = stage("map proxy", lambda: sp.parameterize(p.V, p.F))
    S = stage("transfer", lambda: sp.transfer_map(V, F, p.V, p.F, Sp))
    C = stage("expand", lambda: sp.expand(V, S, degree))
    Si, Fi = sp.icosphere(4)
    Vi = Si * (1 + 0.3 * Si[:, [0]] ** 2 + 0.2 * Si[:, [2]])

    def individual():
        Sm = sp.parameterize(Vi, Fi)
        return Sm, sp.expand(Vi, Sm, degree)
    Sm, Ci = stage("individual", individual)

    def align():
        settings = pipeline.resolve_settings(register="landmark-free", degree=degree)
        tst = dict(V=V, S=S, C=C, figures={}, landmarks=None)
        template = dict(coefficients=pipeline._foe(tst, degree))
        st = dict(V=Vi, S=Sm, C=Ci, figures={}, landmarks=None)
        Vs, Fs = pipeline.sampling_mesh(settings["level"])

        class Where:
            def where(self, col):
                return col
        return pipeline.align(st, Where(), template, settings, Vs, Fs), tst["foe"]
    Creg, foe = stage("align", align)

    def keys():
        from spharm_tools.sh_rotation import rotate_coefficients
        R, Q, c = (np.asarray(foe[k]) for k in ("R", "Q", "center"))
        Cr = rotate_coefficients(Creg, Q.T) @ R
        Cr[0] += c * np.sqrt(4 * np.pi)
        m = sp.morph(C, Cr, S, degree)
        return m.stages[-1] + (V - m.basis)
    K = stage("keys", keys)
    core_total = time.perf_counter() - t_all
    extra = {}
    if blender:
        extra = blender_stages(V, F, K, Vi, Fi, rows)
    return dict(n=len(V), faces=len(F), rows=rows, core_total=core_total,
                proxy={k: v for k, v in p.report.items() if not isinstance(v, list)}, **extra)


def blender_stages(V, F, K, Vi, Fi, rows):
    try:
        import bpy
    except ImportError:
        return {"blender": "no bpy module"}
    from spharm_tools.blender import mesh_io, morph

    bpy.ops.wm.read_homefile(use_empty=True)

    def write_keys():
        obj = mesh_io.new_mesh_object("sculpt", V, F)
        morph.add_keys(obj, [("L", K)], 1, 60)
        return obj
    t, c = time.perf_counter(), cpu_s()
    obj = write_keys()
    rows.append(("shape keys (bpy)", time.perf_counter() - t, cpu_s() - c, peak_gb()))
    target = mesh_io.new_mesh_object("individual", Vi, Fi)
    obj.shape_key_clear()
    mod = obj.modifiers.new("bind", 'SURFACE_DEFORM')
    mod.target = target
    bpy.context.view_layer.objects.active = obj
    t, c = time.perf_counter(), cpu_s()
    try:
        bpy.ops.object.surfacedeform_bind(modifier=mod.name)
        bound = bool(mod.is_bound)
        msg = "bound" if bound else "not bound"
    except RuntimeError as e:
        bound, msg = False, f"refused: {e}"
    rows.append(("Surface Deform bind (Blender, side by side)", time.perf_counter() - t, cpu_s() - c,
                 peak_gb()))
    return {"surface_deform": msg}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--millions", type=float, nargs="+", default=[0.5, 2, 5])
    ap.add_argument("--degree", type=int, default=15)
    ap.add_argument("--no-blender", action="store_true")
    ap.add_argument("--one", type=float, help=argparse.SUPPRESS)  # the child process
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "any_mesh.md"))
    args = ap.parse_args()
    if args.one is not None:
        print(json.dumps(one_size(int(args.one * 1e6), args.degree, not args.no_blender)))
        return
    load0 = os.getloadavg()
    results = []
    for m in args.millions:
        cmd = [sys.executable, __file__, "--one", str(m), "--degree", str(args.degree)]
        cmd += ["--no-blender"] if args.no_blender else []
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            results.append(dict(n=int(m * 1e6), error=(r.stderr.strip().splitlines() or ["?"])[-1]))
        else:
            results.append(json.loads(r.stdout.strip().splitlines()[-1]))
        print(json.dumps(results[-1])[:400], flush=True)
    write(args, results, load0, os.getloadavg())


def write(args, results, load0, load1):
    lines = [f"\n## {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}\n",
             f"Command: `python3 bench/bench_any_mesh.py --millions {' '.join(map(str, args.millions))} "
             f"--degree {args.degree}{' --no-blender' if args.no_blender else ''}`  ",
             f"Machine: {os.cpu_count()} cores, load average {load0[0]:.2f} before, {load1[0]:.2f} after "
             f"(shared with other sessions); OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}\n"]
    for r in results:
        if "error" in r:
            lines.append(f"\n### {r['n']:,} vertices: failed: {r['error']}\n")
            continue
        core = [row for row in r["rows"] if row[0] != "generate" and "bpy" not in row[0]
                and "Blender" not in row[0]]
        lines.append(f"\n### {r['n']:,} vertices, {r['faces']:,} faces: core stages {sum(x[1] for x in core):.1f} s "
                     f"wall, {sum(x[2] for x in core):.1f} s CPU\n")
        lines.append("| stage | wall s | CPU s (all threads) | peak memory so far (GB) |\n|---|---:|---:|---:|")
        lines += [f"| {name} | {t:.2f} | {c:.2f} | {m:.2f} |" for name, t, c, m in r["rows"]]
        pr = r["proxy"]
        lines.append(f"\nProxy: {pr['vertices']} vertices, voxel {pr['voxel_size']:.4g}, distance to the "
                     f"original mean {pr['distance_mean']:.4g}, p95 {pr['distance_p95']:.4g}, max "
                     f"{pr['distance_max']:.4g} (the sculpt is about 3.5 wide).")
        if "surface_deform" in r:
            lines.append(f"Surface Deform: {r['surface_deform']}.")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "a") as fh:
        fh.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
