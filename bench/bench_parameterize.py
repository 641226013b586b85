"""Benchmark of the spherical parameterization (issue 3) on the shared meshes.

For every mesh of ../shared/data/meshes with at least --min-vertices vertices: wall and CPU
time of sp.parameterize, peak memory, flipped faces, ADC/LDC avg and worst (the paper's eqs.
7-10), and E_a (RMS reconstruction error, the paper's Table 1 measure) after expansion at the
given degrees; each reference sphere of ../shared/data/spheres beside its surface. Each mesh
runs in its own process (its peak memory is its own). Prints a Markdown table and writes it,
with the command that made it, to bench/results/parameterize.md.

    python3 bench/bench_parameterize.py                       # all meshes >= 10K vertices
    python3 bench/bench_parameterize.py --meshes horse_48k bunny_closed_37k --degrees 10 40 85

Degree 85 is costly on every mesh (minutes each on a shared 2-core machine): by default E_a
is computed at 10 and 40 everywhere and at 85 on --l85-meshes (the paper's Table 1 models).
"""
import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data"
sys.path.append(str(ROOT / "addon"))  # after PYTHONPATH: a private build can be measured

# Reference maps shipped with the data: surface -> spheres with the same faces.
REFERENCES = {
    "spharmpdm_surf43k": ["spharmpdm_para43k"],
    "fsaverage5_white_lh": ["fsaverage5_sphere_lh", "fsaverage5_white_lh_sphere_praunhoppe"],
    "fsaverage5_pial_lh": ["fsaverage5_sphere_lh"],
    "fsaverage5_infl_lh": ["fsaverage5_sphere_lh"],
    "conte69_32k_lh": ["conte69_32k_lh_sphere"],
    "bunny_closed_37k": ["bunny_closed_37k_sphere_praunhoppe"],
    "horse_48k": ["horse_48k_sphere_praunhoppe"],
    "armadillo_43k": ["armadillo_43k_sphere_praunhoppe"],
    "spot_2930": ["spot_2930_sphere_praunhoppe"],
}


def measure(V, F, S, degrees):
    import numpy as np
    import spharm_tools.core as sp
    q = sp.parameterization_quality(V, F, S)
    Su = S / np.linalg.norm(S, axis=1, keepdims=True)
    ea = {}
    for L in degrees:
        if (L + 1) ** 2 > len(V):
            continue
        try:
            C = sp.expand(V, Su, L)
        except ValueError:  # the sampling cannot determine degree L (too sparse somewhere)
            ea[L] = "rank"
            continue
        ea[L] = float(sp.reconstruction_error(V, sp.reconstruct(C, Su))[1])
    return {k: q[k] for k in ("flipped", "adc_avg", "adc_worst", "ldc_avg", "ldc_worst", "bijective")} | {"ea": ea}


def run_one(name, degrees, options):
    """Child process: one mesh, our map then its reference spheres; prints JSON lines."""
    import spharm_tools.core as sp
    V, F = sp.load_mesh(DATA / "meshes" / f"{name}.ply")
    t0, c0 = time.perf_counter(), time.process_time()
    S = sp.parameterize(V, F, **options)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # MB (Linux: KB)
    row = {"mesh": name, "map": "ours", "n": len(V), "time": wall, "cpu": cpu, "peak_mb": peak}
    print(json.dumps(row | measure(V, F, S, degrees)), flush=True)
    for ref in REFERENCES.get(name, []):
        Sr, Fr = sp.load_mesh(DATA / "spheres" / f"{ref}.ply")
        if Sr.shape != V.shape or not (Fr == F).all():
            continue
        print(json.dumps({"mesh": name, "map": ref, "n": len(V)} | measure(V, F, Sr, degrees)), flush=True)


def fmt(x, spec):
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if isinstance(x, float) and x == float("inf"):
        return "inf"
    return format(x, spec)


def write_table(rows, all_degrees, args, final):
    """The Markdown table of the rows so far, written to args.out (after every mesh, so a
    long run that is interrupted still leaves its results)."""
    head = ["mesh", "map", "N", "time s", "cpu s", "peak MB", "flipped", "ADC avg", "ADC worst",
            "LDC avg", "LDC worst"] + [f"E_a L={L}" for L in all_degrees]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for x in rows:
        if "error" in x:
            lines.append(f"| {x['mesh']} | ours | FAILED: {x['error']} |")
            continue
        cells = [x["mesh"], x["map"], str(x["n"]), fmt(x.get("time"), ".1f"), fmt(x.get("cpu"), ".1f"),
                 fmt(x.get("peak_mb"), ".0f"), str(x["flipped"]), f"{x['adc_avg']:.4f}",
                 fmt(x["adc_worst"], ".2f"), f"{x['ldc_avg']:.3f}", fmt(x["ldc_worst"], ".2f")]
        cells += [fmt(x["ea"].get(str(L), x["ea"].get(L)), ".3e") for L in all_degrees]
        lines.append("| " + " | ".join(cells) + " |")
    table = "\n".join(lines)
    if final:
        print(table)
    cmd = "python3 bench/bench_parameterize.py " + " ".join(sys.argv[1:])
    load = os.getloadavg()
    text = (f"# Spherical parameterization benchmark\n\nCommand: `{cmd.strip()}`\n\n"
            f"Machine: {platform.machine()}, {os.cpu_count()} cores, load average at the end "
            f"{load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}, OMP_NUM_THREADS="
            f"{os.environ.get('OMP_NUM_THREADS', 'unset')} (other work shares the machine: wall "
            f"times are noisy, CPU time is the process's). Our map: method={args.method!r}, "
            f"default options. Costs by sp.parameterization_quality (chord-triangle areas, "
            f"eqs. 7-10), E_a by sp.expand + sp.reconstruct + sp.reconstruction_error.\n\n"
            f"{table}\n" + ("" if final else "\n(partial: the run was still going)\n"))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--meshes", nargs="*", help="mesh names (default: all with >= --min-vertices)")
    ap.add_argument("--min-vertices", type=int, default=10000)
    ap.add_argument("--degrees", nargs="*", type=int, default=[10, 40])
    ap.add_argument("--l85-meshes", nargs="*", default=["bunny_closed_37k", "horse_48k"],
                    help="meshes that also get E_a at degree 85")
    ap.add_argument("--method", default="equal_area")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "parameterize.md"))
    ap.add_argument("--one", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        run_one(args.one, args.degrees, {"method": args.method})
        return
    if not DATA.is_dir():
        sys.exit(f"no shared data at {DATA}")
    names = args.meshes
    if not names:
        import spharm_tools.core as sp
        names = []
        for p in sorted((DATA / "meshes").glob("*.ply")):
            with open(p, "rb") as fh:  # vertex count from the PLY header, without loading
                head = fh.read(2048).split(b"end_header")[0].decode("ascii", "replace")
            n = int(head.split("element vertex")[1].split()[0])
            if n >= args.min_vertices:
                names.append(p.stem)
        # Meshes with reference spheres first.
        names.sort(key=lambda m: (m not in REFERENCES, m))
    rows = []
    all_degrees = sorted(set(args.degrees) | ({85} if args.l85_meshes else set()))
    for name in names:
        degrees = sorted(set(args.degrees) | ({85} if name in args.l85_meshes else set()))
        cmd = [sys.executable, __file__, "--one", name, "--method", args.method, "--degrees",
               *map(str, degrees)]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            rows.append({"mesh": name, "map": "ours", "error": r.stderr.strip().splitlines()[-1]})
            print(f"{name}: FAILED {rows[-1]['error']}", flush=True)
            continue
        for line in r.stdout.splitlines():
            rows.append(json.loads(line))
            x = rows[-1]
            print(f"{name:22s} {x['map']:38s} t={fmt(x.get('time'), '.1f')} s flipped={x['flipped']} "
                  f"ADC {x['adc_avg']:.4f}/{fmt(x['adc_worst'], '.2f')} LDC {x['ldc_avg']:.3f}/"
                  f"{fmt(x['ldc_worst'], '.2f')} E_a {x['ea']}", flush=True)
        write_table(rows, all_degrees, args, final=False)
    write_table(rows, all_degrees, args, final=True)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
