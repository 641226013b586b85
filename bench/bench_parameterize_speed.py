"""Side-by-side speed of sp.parameterize for two or more builds (issue 15).

Each build is an addon folder holding spharm_tools with its own _native module. Runs are
interleaved (build A, build B, A, B, ...) so every build sees the same machine load; each
run is a fresh process. Prints, per mesh and build, the median, min and max wall time, the
median CPU time, and the map's flips and ADC avg / worst (which must agree run to run for
a fixed thread count), with the load average before and after.

    OMP_NUM_THREADS=2 python3 bench/bench_parameterize_speed.py \\
        --build base=build-base/src/addon --build new=addon --meshes horse_48k igea_134k --runs 5

--quality: one run per build of every shared mesh (or --meshes), smallest first, and a table
of flips, ADC avg / worst and E_a at degree --degree (RMS reconstruction error of an exact
least-squares fit, vertices in the unit box as sp.reconstruction_error measures it) side by
side, and whether the builds gave bit-identical maps (1 thread is enough: OMP_NUM_THREADS=1).
With --reference, the same E_a of every reference map the shared set holds for a mesh
(FreeSurfer, Conte69, SPHARM-PDM, Praun-Hoppe). --jobs runs that many meshes at once.

A build may carry sp.parameterize options after its folder, to compare objectives:

    OMP_NUM_THREADS=1 python3 bench/bench_parameterize_speed.py --quality --degree 85 --reference \
        --build area=addon --build stretch=addon:method=low_stretch --jobs 2
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data"

CHILD = r"""
import json, sys, time, hashlib
import numpy as np
import spharm_tools.core as sp
V, F = sp.load_mesh(sys.argv[1])
options = json.loads(sys.argv[3]) if len(sys.argv) > 3 else {}
t0, c0 = time.perf_counter(), time.process_time()
S = sp.load_mesh(options.pop("sphere"))[0] if "sphere" in options else sp.parameterize(V, F, **options)
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
S = S / np.linalg.norm(S, axis=1, keepdims=True)
q = sp.parameterization_quality(V, F, S)
ea = None
L = int(sys.argv[2])
if L > 0 and (L + 1) ** 2 <= len(V):
    try:
        ea = float(sp.reconstruction_error(V, sp.reconstruct(sp.expand(V, S, L), S))[1])
    except ValueError:
        ea = None
print(json.dumps({"wall": wall, "cpu": cpu, "flipped": int(q["flipped"]), "ea": ea,
                  "bijective": bool(q["bijective"]), "adc_avg": float(q["adc_avg"]),
                  "adc_worst": float(q["adc_worst"]),
                  "hash": hashlib.sha1(np.ascontiguousarray(S).tobytes()).hexdigest()[:12],
                  "module": sp.__file__}))
"""


# The reference maps of the shared set, by the mesh they map (same vertex order and faces).
REFERENCE = {
    "fsaverage5_white_lh": {"FreeSurfer": "fsaverage5_sphere_lh", "Praun-Hoppe": "fsaverage5_white_lh_sphere_praunhoppe"},
    "fsaverage5_pial_lh": {"FreeSurfer": "fsaverage5_sphere_lh"},
    "conte69_32k_lh": {"Conte69": "conte69_32k_lh_sphere"},
    "spharmpdm_surf43k": {"SPHARM-PDM": "spharmpdm_para43k"},
    "spot_2930": {"Praun-Hoppe": "spot_2930_sphere_praunhoppe"},
    "bunny_closed_37k": {"Praun-Hoppe": "bunny_closed_37k_sphere_praunhoppe"},
    "horse_48k": {"Praun-Hoppe": "horse_48k_sphere_praunhoppe"},
    "armadillo_43k": {"Praun-Hoppe": "armadillo_43k_sphere_praunhoppe"},
}


def load():
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def parse_build(spec):
    """name=folder[:key=value,...] -> (name, folder, sp.parameterize keywords)."""
    name, rest = spec.split("=", 1)
    folder, _, opts = rest.partition(":")
    options = {}
    for item in filter(None, opts.split(",")):
        key, value = item.split("=", 1)
        try:
            options[key] = float(value) if "." in value or "e" in value.lower() else int(value)
        except ValueError:
            options[key] = value
    return name, folder, options


def run_child(folder, mesh_path, degree, options):
    env = dict(os.environ, PYTHONPATH=str(Path(folder).resolve()))
    p = subprocess.run([sys.executable, "-c", CHILD, str(mesh_path), str(degree), json.dumps(options)],
                       env=env, capture_output=True, text=True)
    if p.returncode != 0:
        return {"error": (p.stderr.strip().splitlines() or ["no output"])[-1]}
    return json.loads(p.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", action="append", required=True,
                    help="name=addon folder[:option=value,...] (sp.parameterize keywords)")
    ap.add_argument("--meshes", nargs="+", default=ap_default_meshes)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--quality", action="store_true")
    ap.add_argument("--degree", type=int, default=10)
    ap.add_argument("--reference", action="store_true", help="--quality: also the shared reference maps")
    ap.add_argument("--jobs", type=int, default=1, help="--quality: meshes mapped at once")
    a = ap.parse_args()
    if a.quality:
        return quality(a)
    builds = [parse_build(b) for b in a.build]
    lines = [f"load average before: {load()}"]
    print(lines[0], flush=True)
    res = {}
    for mesh in a.meshes:
        path = DATA / "meshes" / f"{mesh}.ply"
        for r in range(a.runs):
            for name, folder, options in builds:
                row = run_child(folder, path, 0, options)
                if "error" in row:
                    sys.exit(f"{mesh} {name}: {row['error']}")
                res.setdefault((mesh, name), []).append(row)
                print(mesh, name, r, json.dumps(row), flush=True)
    lines.append(f"load average after: {load()}")
    lines.append("")
    lines.append("| mesh | build | runs | wall median s | wall min s | wall max s | cpu median s "
                 "| flipped | ADC avg | ADC worst | same map every run |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|---|")
    for (mesh, name), rows in res.items():
        w = [x["wall"] for x in rows]
        c = [x["cpu"] for x in rows]
        same = len({x["hash"] for x in rows}) == 1
        lines.append(f"| {mesh} | {name} | {len(rows)} | {statistics.median(w):.2f} | {min(w):.2f} | "
                     f"{max(w):.2f} | {statistics.median(c):.2f} | {rows[0]['flipped']} | "
                     f"{rows[0]['adc_avg']:.4f} | {rows[0]['adc_worst']:.2f} | {'yes' if same else 'no'} |")
    text = "\n".join(lines)
    print(text)
    if a.out:
        a.out.write_text(text + "\n")


def quality(a):
    import csv
    with open(DATA / "MANIFEST.tsv") as fh:
        rows = [r for r in csv.DictReader(fh, delimiter="\t") if r["file"].startswith("meshes/")]
    sizes = {Path(r["file"]).stem: int(r["V"]) for r in rows}
    meshes = a.meshes if a.meshes != ap_default_meshes else sorted(sizes, key=sizes.get)
    from concurrent.futures import ThreadPoolExecutor
    builds = [parse_build(b) for b in a.build]
    names = [n for n, _, _ in builds]
    head = ["mesh", "V"] + [f"{c} {n}" for c in ("flipped", "ADC avg", "ADC worst", f"E_a L={a.degree}", "wall s")
                            for n in names] + ["same map"]
    if a.reference:
        head.append(f"E_a L={a.degree} of the reference maps")
    lines = [f"load average before: {load()}", "", "| " + " | ".join(head) + " |",
             "|" + "---|" * len(head)]
    jobs = {}
    with ThreadPoolExecutor(max(1, a.jobs)) as pool:
        for mesh in meshes:
            path = DATA / "meshes" / f"{mesh}.ply"
            for name, folder, options in builds:
                jobs[mesh, name] = pool.submit(run_child, folder, path, a.degree, options)
            for ref, sphere in (REFERENCE.get(mesh, {}).items() if a.reference else ()):
                options = {"sphere": str(DATA / "spheres" / f"{sphere}.ply")}
                jobs[mesh, "ref " + ref] = pool.submit(run_child, builds[-1][1], path, a.degree, options)
    res = {key: job.result() for key, job in jobs.items()}
    for mesh in meshes:
        for name in names:
            print(mesh, name, json.dumps(res[mesh, name]), flush=True)
        cells = [mesh, str(sizes.get(mesh, "?"))]
        for key, spec in (("flipped", "d"), ("adc_avg", ".4f"), ("adc_worst", ".2f"), ("ea", ".3e"), ("wall", ".1f")):
            for name in names:
                v = res[mesh, name].get(key)
                cells.append("error" if "error" in res[mesh, name] else ("-" if v is None else format(v, spec)))
        hashes = {res[mesh, name].get("hash") for name in names}
        cells.append("yes" if len(hashes) == 1 and None not in hashes else "no")
        if a.reference:
            refs = [(k[1][4:], v) for k, v in res.items() if k[0] == mesh and k[1].startswith("ref ")]
            cells.append(", ".join(f"{r} {'error' if 'error' in v else format(v['ea'] or 0, '.3e')}"
                                   for r, v in refs) or "-")
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(f"load average after: {load()}")
    text = "\n".join(lines)
    print(text)
    if a.out:
        a.out.write_text(text + "\n")


ap_default_meshes = ["horse_48k", "igea_134k"]

if __name__ == "__main__":
    main()
