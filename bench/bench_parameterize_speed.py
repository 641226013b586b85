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
t0, c0 = time.perf_counter(), time.process_time()
S = sp.parameterize(V, F)
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
q = sp.parameterization_quality(V, F, S)
ea = None
L = int(sys.argv[2])
if L > 0 and (L + 1) ** 2 <= len(V):
    Su = S / np.linalg.norm(S, axis=1, keepdims=True)
    try:
        ea = float(sp.reconstruction_error(V, sp.reconstruct(sp.expand(V, Su, L), Su))[1])
    except ValueError:
        ea = None
print(json.dumps({"wall": wall, "cpu": cpu, "flipped": int(q["flipped"]), "ea": ea,
                  "bijective": bool(q["bijective"]), "adc_avg": float(q["adc_avg"]),
                  "adc_worst": float(q["adc_worst"]),
                  "hash": hashlib.sha1(np.ascontiguousarray(S).tobytes()).hexdigest()[:12],
                  "module": sp.__file__}))
"""


def load():
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", action="append", required=True, help="name=addon folder")
    ap.add_argument("--meshes", nargs="+", default=ap_default_meshes)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--quality", action="store_true")
    ap.add_argument("--degree", type=int, default=10)
    a = ap.parse_args()
    if a.quality:
        return quality(a)
    builds = [b.split("=", 1) for b in a.build]
    lines = [f"load average before: {load()}"]
    print(lines[0], flush=True)
    res = {}
    for mesh in a.meshes:
        path = DATA / "meshes" / f"{mesh}.ply"
        for r in range(a.runs):
            for name, folder in builds:
                env = dict(os.environ, PYTHONPATH=str(Path(folder).resolve()))
                out = subprocess.run([sys.executable, "-c", CHILD, str(path), "0"], env=env,
                                     capture_output=True, text=True, check=True).stdout
                row = json.loads(out.strip().splitlines()[-1])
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
    builds = [b.split("=", 1) for b in a.build]
    names = [n for n, _ in builds]
    head = ["mesh", "V"] + [f"{c} {n}" for c in ("flipped", "ADC avg", "ADC worst", f"E_a L={a.degree}", "wall s")
                            for n in names] + ["same map"]
    lines = [f"load average before: {load()}", "", "| " + " | ".join(head) + " |",
             "|" + "---|" * len(head)]
    res = {}
    for mesh in meshes:
        path = DATA / "meshes" / f"{mesh}.ply"
        for name, folder in builds:
            env = dict(os.environ, PYTHONPATH=str(Path(folder).resolve()))
            p = subprocess.run([sys.executable, "-c", CHILD, str(path), str(a.degree)], env=env,
                               capture_output=True, text=True)
            if p.returncode != 0:
                res[mesh, name] = {"error": p.stderr.strip().splitlines()[-1]}
            else:
                res[mesh, name] = json.loads(p.stdout.strip().splitlines()[-1])
            print(mesh, name, json.dumps(res[mesh, name]), flush=True)
        cells = [mesh, str(sizes.get(mesh, "?"))]
        for key, spec in (("flipped", "d"), ("adc_avg", ".4f"), ("adc_worst", ".2f"), ("ea", ".3e"), ("wall", ".1f")):
            for name in names:
                v = res[mesh, name].get(key)
                cells.append("error" if "error" in res[mesh, name] else ("-" if v is None else format(v, spec)))
        hashes = {res[mesh, name].get("hash") for name in names}
        cells.append("yes" if len(hashes) == 1 and None not in hashes else "no")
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
