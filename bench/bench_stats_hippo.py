"""Statistics of SPHARM-MAT's hippocampus cohort (groups a and b, 5 + 5), side by side:
  * "SPHARM-MAT": its own CALD maps (des/*.mat sph_verts) at degree 15, i.e. its fvec
    (NOTES section 10: sp.expand on those maps reproduces it), FOE-aligned with
    sp.align_foe and reconstructed with sp.reconstruct on the study's icosphere;
  * "spharm-tools": the cohort runner on the same meshes (sp.run_cohort, degree 15).
Mean (similarity Procrustes), PCA (similarity), and the group test (rigid Procrustes,
Hotelling T^2 and the normal t, all 252 relabelings) on the same sampling.

    python3 bench/bench_stats_hippo.py ../shared/data/cohorts/spharmmat_hippo --out bench/results

writes stats_hippo.md and stats_hippo.png into --out.
"""
import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "addon"))
import spharm_tools.core as sp  # noqa: E402
from spharm_tools.population import inference, report_figures, shape_model  # noqa: E402

DEGREE, LEVEL = 15, 4


def spharmmat_points(des, Vs):
    """(n, P, 3) points of SPHARM-MAT's own maps, FOE-aligned, and the subject ids."""
    import scipy.io

    ids, pts = [], []
    for f in sorted(des.glob("*_des.mat")):
        m = scipy.io.loadmat(str(f))
        V = m["vertices"].astype(np.float64)
        S = m["sph_verts"] / np.linalg.norm(m["sph_verts"], axis=1, keepdims=True)
        C = sp.align_foe(V, S, DEGREE)
        pts.append(np.asarray(sp.reconstruct(C, Vs)))
        ids.append(f.name.split("_")[0])
    return ids, np.stack(pts)


def study_points(des, work):
    """The cohort runner on the des meshes: (ids, points, Study)."""
    rows = ["id,mesh,group"]
    for f in sorted(des.glob("*_des.mat")):
        sid = f.name.split("_")[0]
        rows.append(f"{sid},{f.resolve()},{sid[0]}")
    manifest = work / "hippo.csv"
    manifest.write_text("\n".join(rows) + "\n")
    sp.run_cohort(str(manifest), str(work / "study"), degree=DEGREE, level=LEVEL, workers=0,
                  progress=False)
    study = sp.Study(str(work / "study"))
    return list(study.done), study.points(), study


def analyse(X, labels):
    pca = shape_model.pca(X)
    mean = shape_model.mean_shape(X)
    hot = inference.group_test(X, labels, "a", "b")
    faces = sp.icosphere(LEVEL)[1]
    nt = inference.group_test(X, labels, "a", "b", "normal_t", faces=np.asarray(faces))
    return pca, mean, hot, nt


def figure(results, F, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = ["mean", "mode 1, -2 sigma", "mode 1, +2 sigma", "Hotelling p (uncorrected)",
            "normal t"]
    fig = plt.figure(figsize=(3.0 * len(cols), 3.0 * len(results)))
    for r, (name, (pca, mean, hot, nt)) in enumerate(results.items()):
        shapes = [mean, pca.shape(0, -2), pca.shape(0, 2)]
        for c in range(len(cols)):
            ax = fig.add_subplot(len(results), len(cols), r * len(cols) + c + 1,
                                 projection="3d")
            if c < 3:
                report_figures.draw_surface(ax, shapes[c], F)
            elif c == 3:
                colour, _ = report_figures.significance_colours(hot.p, F, 0.05, hot.n_perm, plt)
                report_figures.draw_surface(ax, mean, F, colour)
            else:
                lim = np.abs(nt.statistic).max()
                face = nt.statistic[F].mean(axis=1)
                report_figures.draw_surface(ax, mean, F, plt.get_cmap("RdBu_r")(0.5 + face / (2 * lim)))
            ax.set_title(f"{name}: {cols[c]}" if c == 0 else cols[c], fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("cohort", type=Path, help="the spharmmat_hippo folder")
    ap.add_argument("--out", type=Path, default=Path("bench/results"))
    args = ap.parse_args()
    des = args.cohort / "des"
    Vs, F = (np.asarray(a) for a in sp.icosphere(LEVEL))
    t0 = time.perf_counter()
    ids_m, X_m = spharmmat_points(des, Vs)
    with tempfile.TemporaryDirectory() as work:
        t1 = time.perf_counter()
        ids_s, X_s, study = study_points(des, Path(work))
        t2 = time.perf_counter()
        steps = study.settings["landmark_free"]
    results, subjects = {}, {}
    for name, ids, X in (("SPHARM-MAT", ids_m, X_m), ("spharm-tools", ids_s, X_s)):
        labels = np.array([i[0] for i in ids])
        results[name] = analyse(X, labels)
        subjects[name] = ids
    args.out.mkdir(parents=True, exist_ok=True)
    figure(results, F, args.out / "stats_hippo.png")

    lines = ["# Statistics on SPHARM-MAT's hippocampus cohort (a vs b, 5 + 5)", "",
             "Command: `python3 " + " ".join([sys.argv[0]] + sys.argv[1:]) + "`", "",
             f"Degree {DEGREE}, icosphere level {LEVEL} ({len(Vs)} points). SPHARM-MAT: its CALD "
             f"maps + FOE ({t1 - t0:.1f} s); spharm-tools: `sp.run_cohort` (landmark-free "
             f"steps {steps!r}, {t2 - t1:.1f} s). Mean and PCA after similarity Procrustes; "
             "tests after rigid Procrustes, every one of the 252 relabelings (exact).", "",
             "| | " + " | ".join(results) + " |", "|---|" + "---|" * len(results)]

    def add(label, fn):
        lines.append(f"| {label} | " + " | ".join(fn(*r) for r in results.values()) + " |")

    def outlier(name):
        p = results[name][0]
        z = p.scores[:, 0] / p.sigma[0]
        j = int(np.abs(z).argmax())
        return f"{z[j]:+.2f} ({subjects[name][j]})"


    add("modes 1-3 explained (%)", lambda p, m, h, n: ", ".join(
        f"{100 * e:.1f}" for e in p.explained[:3]))
    add("modes to 90% of the variance", lambda p, m, h, n: str(
        int(np.searchsorted(np.cumsum(p.explained), 0.9) + 1)))
    lines.append("| largest mode-1 score (sigma, subject) | "
                 + " | ".join(outlier(name) for name in results) + " |")
    add("total variance after Procrustes (voxel^2, sum over points)",
        lambda p, m, h, n: f"{p.variance.sum():.4g}")
    add("mean shape: centroid size (voxels)", lambda p, m, h, n: f"{np.sqrt(((m - m.mean(0)) ** 2).sum(1).mean()):.3g}")
    add("Hotelling: points p < 0.05 (uncorrected)", lambda p, m, h, n: f"{int((h.p < 0.05).sum())} ({100 * (h.p < 0.05).mean():.1f}%)")
    add("Hotelling: points p_fdr < 0.05", lambda p, m, h, n: str(int((h.p_fdr < 0.05).sum())))
    add("Hotelling: points p_fwe < 0.05", lambda p, m, h, n: str(int((h.p_fwe < 0.05).sum())))
    add("Hotelling: min p, min p_fwe", lambda p, m, h, n: f"{h.p.min():.3g}, {h.p_fwe.min():.3g}")
    add("normal t: points p < 0.05 (uncorrected)", lambda p, m, h, n: f"{int((n.p < 0.05).sum())} ({100 * (n.p < 0.05).mean():.1f}%)")
    add("normal t: points p_fwe < 0.05", lambda p, m, h, n: str(int((n.p_fwe < 0.05).sum())))
    add("normal t: min p_fwe; max abs t", lambda p, m, h, n: f"{n.p_fwe.min():.3g}; {np.abs(n.statistic).max():.3g}")
    add("max norm of the effect a - b (voxels)", lambda p, m, h, n: f"{np.linalg.norm(h.effect, axis=1).max():.3g}")
    lines += ["", "The two columns' correspondences differ (their maps differ), so point p is "
              "not the same anatomy in both: the maps compare by where on the shape they "
              "light up, not point by point.", "",
              "![mean, mode 1, significance](stats_hippo.png)"]
    text = "\n".join(lines) + "\n"
    (args.out / "stats_hippo.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
