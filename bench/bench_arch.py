"""Native module built for this CPU (-march=native: AVX-512 here) against the portable
release build (-march=x86-64-v2, the wheels of the Blender extension), on the same calls.

    python3 bench/bench_arch.py --module native=addon/spharm_tools/_native.cpython-311-x86_64-linux-gnu.so \
        --module portable=build-extension/unpacked/cp311 [--repeats 5] [--out bench/results/arch.md]

A --module is LABEL=PATH: a _native*.so file (copied beside a copy of the package's Python
files) or a folder holding an unpacked spharm_native wheel (put on sys.path). Each call runs
in a fresh subprocess, the builds alternating, one thread (OMP_NUM_THREADS=1) so that the
instruction set, not the scheduling, is what differs. Cases: the spherical map of a shared
mesh, the expansion (lsf: Gram assembly and dense Cholesky; cg: matrix-free passes) and the
reconstruction at a high degree.
"""
import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data"

CHILD = r"""
import json, sys, time
import numpy as np
for p in sys.argv[1].split(":"):
    sys.path.insert(0, p)
import spharm_tools.core as sp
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
print(json.dumps({"seconds": time.perf_counter() - t, "module": _native.__file__}))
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


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--module", action="append", required=True, help="LABEL=PATH (see above)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "arch.md"))
    args = ap.parse_args()
    builds = dict(m.split("=", 1) for m in args.module)
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    times = {(c, b): [] for c in CASES for b in builds}
    with tempfile.TemporaryDirectory() as tmp:
        paths = {b: ":".join(prepare(b, p, tmp)) for b, p in builds.items()}
        for case in CASES:
            for _ in range(args.repeats):
                for b in builds:  # alternating, so load changes hit both alike
                    run = subprocess.run([sys.executable, "-c", CHILD, paths[b], case, str(DATA)],
                                         capture_output=True, text=True, env=env, check=True)
                    times[case, b].append(json.loads(run.stdout.splitlines()[-1])["seconds"])
                    print(case, b, f"{times[case, b][-1]:.3f} s", flush=True)
    load = os.getloadavg()
    lines = ["# Native (-march=native) against portable (-march=x86-64-v2) builds", "",
             f"Command: `python3 bench/bench_arch.py {' '.join('--module ' + m for m in args.module)} "
             f"--repeats {args.repeats}`", "",
             f"One thread (OMP_NUM_THREADS=1), {args.repeats} runs a case and build, builds alternating; "
             f"load average at the end {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} on {os.cpu_count()} cores "
             "(shared machine: compare the builds within a row, the minimum first).", "",
             "| case | " + " | ".join(f"{b} median (min-max) s" for b in builds) + " | "
             + " / ".join(builds) + " (min) |",
             "|---|" + "---|" * (len(builds) + 1)]
    for case in CASES:
        cells = [f"{statistics.median(times[case, b]):.3f} ({min(times[case, b]):.3f}-{max(times[case, b]):.3f})"
                 for b in builds]
        mins = [min(times[case, b]) for b in builds]
        ratio = " / ".join(f"{m / mins[0]:.2f}" for m in mins)
        lines.append(f"| {case} | " + " | ".join(cells) + f" | {ratio} |")
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
