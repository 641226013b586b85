"""Plot bench/results/scaling_quiet_vertices.json and scaling_pyshtools.json (written by
bench/bench_scaling.py; each series is taken from the file that has it): stage time and peak
memory against vertex count and against degree, ours next to pyshtools' SHExpandLSQ.

    python3 bench/plot_scaling.py        # writes bench/figures/out/scaling.png
"""
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "bench" / "results" / "scaling_quiet_vertices.json"
SRC_DEGREES = ROOT / "bench" / "results" / "scaling_pyshtools.json"
OUT = ROOT / "bench" / "figures" / "out" / "scaling.png"
STYLE = {"parameterize": ("tab:purple", "s"), "auto": ("tab:blue", "o"), "lsf": ("tab:green", "^"),
         "irf x1": ("tab:orange", "v"), "irf": ("tab:brown", "<"), "reconstruct": ("tab:gray", "x"),
         "pyshtools": ("tab:red", "D")}


def series(rows, xs):
    """{stage: ([x], [seconds], [peak MB])} over the runs that finished."""
    out = {}
    for x, row in zip(xs, rows):
        for stage, r in row.items():
            if "seconds" in r and "error" not in r:
                s = out.setdefault(stage, ([], [], []))
                s[0].append(x)
                s[1].append(r["seconds"])
                s[2].append(r["peak_mb"])
    return out


def main():
    if not SRC.exists():
        print(f"skipped: {SRC} is absent (run python3 bench/bench_scaling.py first)")
        return 0
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    d = json.loads(SRC.read_text())
    if SRC_DEGREES.exists():  # the degree series from its own run
        e = json.loads(SRC_DEGREES.read_text())
        d.update(degrees=e["degrees"], degree_mesh=e["degree_mesh"])
        d["sizes"].update(e["sizes"])
        d["sizes"].update(e["sizes"])
    names = list(d["vertices"])
    nv = [d["sizes"].get(n) for n in names]
    keep = [i for i, n in enumerate(nv) if n]
    by_n = series([d["vertices"][names[i]] for i in keep], [nv[i] for i in keep])
    degs = sorted(d["degrees"], key=int)
    by_L = series([d["degrees"][L] for L in degs], [int(L) for L in degs])
    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    for col, (data, xlabel) in enumerate(((by_n, f"vertices (degree {d['vertex_degree']})"),
                                          (by_L, f"degree ({d['degree_mesh']})"))):
        for stage, (x, t, m) in data.items():
            c, mk = STYLE.get(stage, ("k", "."))
            ax[0, col].plot(x, t, marker=mk, color=c, label=stage)
            ax[1, col].plot(x, m, marker=mk, color=c, label=stage)
        for row, ylabel in ((0, "wall time (s)"), (1, "peak resident memory (MB)")):
            a = ax[row, col]
            a.set_xscale("log")
            a.set_yscale("log")
            a.set_xlabel(xlabel)
            a.set_ylabel(ylabel)
            a.grid(True, which="both", alpha=0.3)
    ax[0, 0].axhspan(300, 2100, color="tab:red", alpha=0.08)
    ax[0, 0].text(0.02, 0.93, "paper: 5-35 min (Matlab 7.2, IRF, L=85, 35K-140K vertices)", fontsize=8,
                  color="tab:red", transform=ax[0, 0].transAxes)
    ax[0, 0].legend(fontsize=8)
    ax[0, 1].legend(fontsize=8)
    loads = [r["load"] for part in ("vertices", "degrees") for row in d[part].values()
             for r in row.values() if "load" in r]
    fig.suptitle(f"spharm-tools stage cost on {d['machine'].split(',')[0]}, 2 cores, shared: 1-minute "
                 f"load average {min(loads):.1f} to {max(loads):.1f} while the runs finished", fontsize=9)
    fig.tight_layout()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=90)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
