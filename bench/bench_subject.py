"""One cohort subject end to end, stage by stage, for one or more builds side by side (issue 15).

    OMP_NUM_THREADS=1 python3 bench/bench_subject.py --build base=../wt-base/addon --build new=addon \\
        [--vertices 2562 10242] [--degrees 15 40] [--runs 5] [--out bench/results/cohort_subject.md]

A generated cohort (bench_cohort.blob deformed by synthetic.make_cohort: vertex order
shuffled, rotated) is written once per vertex count. Each build runs in a fresh process
that prepares the template (subject s00) and then, for each degree, the cohort pipeline's
process_subject on subjects s01.. (--runs of them, after one untimed warm-up subject, which
fills the per-process caches a cohort worker keeps): load and check, parameterize, expand,
FOE + SHREC + refinement, reconstruction on the level-4 sampling. Builds alternate per
(vertex count, degree), so both see the same load. One OpenMP thread is what a cohort
worker runs (run_cohort sets it); pass OMP_NUM_THREADS=2 to see a lone subject.
Reported per stage: median (min-max) seconds over the subjects.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys
from spharm_tools.population import manifest as mf, pipeline as pl
man = mf.read_manifest(sys.argv[1])
runs = int(sys.argv[3])
out = {}
for L in json.loads(sys.argv[2]):
    s = pl.resolve_settings(degree=L, level=4)
    Vs, Fs = pl.sampling_mesh(4)
    T = pl.prepare_template(man.subjects[0], s, Vs)
    rows = []
    for sub in man.subjects[1:runs + 2]:
        r = pl.process_subject(sub, T, s, Vs, Fs)
        if r["status"] != "done":
            sys.exit(r["status"])
        f = r["figures"]
        rows.append({"map": f["seconds_map"], "expand": f["seconds_expand"],
                     "align": f["seconds"] - f["seconds_map"] - f["seconds_expand"],
                     "total": f["seconds"]})
    out[L] = rows[1:]
print(json.dumps(out))
"""

STAGES = ("map", "expand", "align", "total")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", action="append", required=True, help="name=addon folder")
    ap.add_argument("--vertices", type=int, nargs="+", default=[2562, 10242])
    ap.add_argument("--degrees", type=int, nargs="+", default=[15, 40])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    sys.path.insert(0, str(ROOT / "bench"))
    sys.path.insert(0, str(ROOT / "addon"))
    from bench_cohort import blob
    from spharm_tools.population import synthetic
    builds = [b.split("=", 1) for b in a.build]
    load0 = os.getloadavg()
    res = {}
    with tempfile.TemporaryDirectory(prefix="bench_subject_") as tmp:
        for nv in a.vertices:
            V, F = blob(nv)
            coh = synthetic.make_cohort(V, F, Path(tmp) / f"c{nv}", a.runs + 2, amplitude=0.1, seed=1)
            for name, folder in builds:
                env = dict(os.environ, PYTHONPATH=str(Path(folder).resolve()))
                p = subprocess.run([sys.executable, "-c", CHILD, str(coh.manifest), json.dumps(a.degrees),
                                    str(a.runs)], env=env, capture_output=True, text=True)
                if p.returncode != 0:
                    sys.exit(f"{name}, {nv} vertices: {p.stderr.strip()[-400:]}")
                for L, rows in json.loads(p.stdout.strip().splitlines()[-1]).items():
                    res[len(V), int(L), name] = rows
                    print(len(V), L, name, json.dumps(rows[0]), flush=True)
    load1 = os.getloadavg()
    lines = [f"OpenMP threads: {os.environ.get('OMP_NUM_THREADS', 'default')}; load average "
             f"{load0[0]:.2f} before, {load1[0]:.2f} after; {a.runs} subjects each, median (min-max) s.", "",
             "| vertices | degree | build | " + " | ".join(STAGES) + " |", "|---|---|---|" + "---|" * len(STAGES)]
    for (nv, L, name), rows in sorted(res.items()):
        cells = []
        for k in STAGES:
            v = [r[k] for r in rows]
            cells.append(f"{statistics.median(v):.3f} ({min(v):.3f}-{max(v):.3f})")
        lines.append(f"| {nv} | {L} | {name} | " + " | ".join(cells) + " |")
    text = "\n".join(lines)
    print(text)
    if a.out:
        cmd = f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', '')} python3 " + " ".join(sys.argv)
        a.out.write_text(f"# One cohort subject end to end (issue 15)\n\nCommand: `{cmd}`\n\n{text}\n")


if __name__ == "__main__":
    main()
