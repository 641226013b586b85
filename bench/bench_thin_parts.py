"""Issue 15's refusal a user cannot act on: degrees that the points support, fitted by lsf on
our own certified maps of shared meshes with thin parts (legs, horns, tails), where the
Gram matrix is too ill-conditioned for an exact solve.

    python3 bench/bench_thin_parts.py [--meshes camel_10k bull_6k spot_2930] [--degrees 70 80 85]

Per mesh: sp.parameterize's map (certificate checked), then sp.expand(method="lsf") at each
degree (a degree above what the N points determine is replaced by the highest one they do),
with E_a / E_m and info["regularization"] (0: the exact least squares; > 0: the weight of
the Laplace-Beltrami penalty of the stable regularised fit). Writes
bench/results/expand_thin_parts.md.
"""
import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "addon"))
import spharm_tools.core as sp  # noqa: E402

DATA = ROOT / ".." / "shared" / "data"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--meshes", nargs="+", default=["camel_10k", "bull_6k", "spot_2930"])
    ap.add_argument("--degrees", type=int, nargs="+", default=[70, 80, 85])
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "expand_thin_parts.md"))
    args = ap.parse_args()
    load0 = os.getloadavg()
    rows = []
    for name in args.meshes:
        V, F = sp.load_mesh(DATA / "meshes" / f"{name}.ply")
        t = time.perf_counter()
        S = sp.parameterize(V, F)
        tmap = time.perf_counter() - t
        q = sp.parameterization_quality(V, F, S)
        top = int(np.sqrt(len(V))) - 1
        for L in sorted({min(L, top) for L in args.degrees}):
            t = time.perf_counter()
            try:
                C, info = sp.expand(V, S, L, "lsf", return_info=True)
                Em, Ea = sp.reconstruction_error(V, sp.reconstruct(C, S))
                res = f"{Ea:.3e} | {Em:.3e} | {info['regularization']:g} | {time.perf_counter() - t:.1f}"
            except sp.SpharmError as e:
                res = f"refused: {e} | | | "
            row = (f"| {name} | {len(V)} | {tmap:.0f} | {q['bijective']} | {q['adc_avg']:.2f} / {q['adc_worst']:.1f} "
                   f"| {L} | {res} |")
            print(row, flush=True)
            rows.append(row)
    load1 = os.getloadavg()
    lines = ["# lsf on thin parts: the regularised fit instead of a refusal", "",
             "Command: `python3 bench/bench_thin_parts.py " + " ".join(sys.argv[1:]) + "`", "",
             f"{time.strftime('%Y-%m-%d %H:%M')}; load average (1 min) {load0[0]:.1f} at the start, "
             f"{load1[0]:.1f} at the end (2 cores shared with other work: times are upper bounds).", "",
             "| mesh | N | map (s) | certified | ADC avg / worst | L | E_a | E_m | regularization | lsf (s) |",
             "|---|---|---|---|---|---|---|---|---|---|"] + rows
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("wrote", args.out)


if __name__ == "__main__":
    main()
