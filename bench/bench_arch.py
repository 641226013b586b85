"""The instruction-set levels of the packaged native module, side by side on the same calls:
the wheel's v2/ (portable baseline, SSE4.2), v3/ (AVX2, FMA) and v4/ (AVX-512), each forced
with SPHARM_ISA as the add-on's loader would pick it, and optionally other builds (e.g. the
in-tree -march=native module).

    python3 bench/bench_arch.py --wheel build-extension/wheels/spharm_native-0.1.0-cp311-cp311-manylinux_2_35_x86_64.whl \
        [--levels v2,v3] [--module native=addon/spharm_tools/_native.cpython-311-x86_64-linux-gnu.so] \
        [--repeats 5] [--out bench/results/arch.md]

A --module is LABEL=PATH: a _native*.so file (copied beside a copy of the package's Python
files) or a folder holding an unpacked spharm_native wheel (put on sys.path). Each call runs
in a fresh subprocess, the builds alternating, one thread (OMP_NUM_THREADS=1) so that the
instruction set, not the scheduling, is what differs; each child reports the level it loaded.
Cases: the spherical map of a shared mesh, the expansion (lsf: Gram assembly and dense
Cholesky; cg: matrix-free passes) and the reconstruction at a high degree.
"""
import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data"

CHILD = r"""
import json, sys, time
import numpy as np
for p in sys.argv[1].split(":"):
    sys.path.insert(0, p)
import spharm_tools, spharm_tools.core as sp
from spharm_tools import _native
case, data = sys.argv[2], sys.argv[3]
V, F = sp.load_mesh(data + "/meshes/fsaverage5_white_lh.ply")
S, _ = sp.load_mesh(data + "/spheres/fsaverage5_sphere_lh.ply")
S = S / np.linalg.norm(S, axis=1, keepdims=True)
t = time.perf_counter()
if case == "parameterize bunny_3k":
    Vb, Fb = sp.load_mesh(data + "/meshes/bunny_3k.ply")
    t = time.perf_counter()
    sp.parameterize(Vb, Fb)
elif case.startswith("expand"):
    _, method, L = case.split()
    sp.expand(V, S, int(L[2:]), method)
elif case == "reconstruct L=85 at 134K points":
    C = sp.expand(V, S, 20)
    C = np.vstack([C, np.zeros((86 ** 2 - len(C), 3))])
    rng = np.random.default_rng(0)
    P = rng.normal(size=(134000, 3)); P /= np.linalg.norm(P, axis=1, keepdims=True)
    t = time.perf_counter()
    sp.reconstruct(C, P)
print(json.dumps({"seconds": time.perf_counter() - t, "module": _native.__file__,
                  "isa": spharm_tools.native_isa()}))
"""

CASES = ["parameterize bunny_3k", "expand lsf L=40", "expand cg L=40", "reconstruct L=85 at 134K points"]


def prepare(label, path, tmp):
    """sys.path entries that import spharm_tools with this build's native module."""
    pkg = Path(tmp) / label / "spharm_tools"
    shutil.copytree(ROOT / "addon" / "spharm_tools", pkg,
                    ignore=shutil.ignore_patterns("*.so", "__pycache__", "_wheels"))
    path = Path(path).resolve()
    if path.is_file():
        shutil.copy(path, pkg / path.name)
        return [str(pkg.parent)]
    return [str(path), str(pkg.parent)]


def builds_of(args, tmp):
    """{label: (sys.path entries, environment additions)} of the builds to compare."""
    out = {}
    if args.wheel:
        site = Path(tmp) / "wheel"
        zipfile.ZipFile(args.wheel).extractall(site)
        levels = args.levels.split(",") if args.levels else sorted(
            d.name for d in (site / "spharm_native").iterdir() if any(d.glob("_native*.so")))
        for level in levels:
            out[level] = (prepare(level, site, tmp), {"SPHARM_ISA": level})
    for m in args.module or ():
        label, path = m.split("=", 1)
        out[label] = (prepare(label, path, tmp), {})
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--wheel", help="a spharm_native wheel: each of --levels of it is a build")
    ap.add_argument("--levels", help="comma-separated, e.g. v2,v3 (default: every level of the wheel)")
    ap.add_argument("--module", action="append", help="LABEL=PATH, another build (see above)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "arch.md"))
    args = ap.parse_args()
    if not args.wheel and not args.module:
        ap.error("give --wheel and/or --module")
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    env.pop("PYTHONPATH", None)
    loads = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory() as tmp:
        builds = builds_of(args, tmp)
        times = {(c, b): [] for c in CASES for b in builds}
        loaded = {}
        for case in CASES:
            for _ in range(args.repeats):
                for b, (path, extra) in builds.items():  # alternating, so load changes hit all alike
                    run = subprocess.run([sys.executable, "-c", CHILD, ":".join(path), case, str(DATA)],
                                         capture_output=True, text=True, env=dict(env, **extra), check=True)
                    seen = json.loads(run.stdout.splitlines()[-1])
                    times[case, b].append(seen["seconds"])
                    loaded[b] = seen["isa"]
                    loads.append(os.getloadavg()[0])
                    print(case, b, seen["isa"], f"{times[case, b][-1]:.3f} s", flush=True)
    base = next(iter(builds))
    cmd = " ".join(sys.argv[1:])
    lines = ["# The native module's instruction-set levels, side by side", "",
             f"Command: `python3 bench/bench_arch.py {cmd}`", "",
             f"One thread (OMP_NUM_THREADS=1), {args.repeats} runs a case and build, builds alternating, "
             f"each in a fresh process; {os.cpu_count()} cores, 1-minute load average "
             f"{min(loads):.2f}-{max(loads):.2f} during the runs (sampled after each). Loaded: "
             + ", ".join(f"{b} = {loaded[b]}" for b in builds) + ".", "",
             "| case | " + " | ".join(f"{b} median (min-max) s" for b in builds) + " | "
             + " / ".join(builds) + f" (median, {base} = 1) |",
             "|---|" + "---|" * (len(builds) + 1)]
    for case in CASES:
        cells = [f"{statistics.median(times[case, b]):.3f} ({min(times[case, b]):.3f}-{max(times[case, b]):.3f})"
                 for b in builds]
        meds = [statistics.median(times[case, b]) for b in builds]
        ratio = " / ".join(f"{m / meds[0]:.2f}" for m in meds)
        lines.append(f"| {case} | " + " | ".join(cells) + f" | {ratio} |")
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
