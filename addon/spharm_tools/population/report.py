"""A study's statistics report: one HTML page with the scree plot, the score scatter of modes
1 and 2 coloured by group, the group test's figures (the maximum statistic's permutation
distribution, a significance map drawn by matplotlib) and the Blender renders of the mean,
of modes 1-3 at -2, 0 and +2 sigma and of the significance map.

The renders come from Debian's Blender, run headless on the add-on's batch.py:

    blender -b --python-exit-code 1 --python <addon>/spharm_tools/batch.py -- \\
        --study STUDY --stats COLUMN:A:B --n-perm N --renders DIR

which writes mean.png, mode{k}_m2.png, mode{k}_0.png, mode{k}_p2.png (k = 1, 2, 3),
significance.png and significance_legend.png into DIR. Without Blender (or a batch.py that
lacks the option) the page says so and carries everything else.
"""
import html
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from ..errors import SpharmError
from .glm import numeric_column
from .inference import ALPHA, N_PERM
from .shape_model import SHAPE_PROCRUSTES
from .store import Study
from .view import RENDER_PERCENTILES

RENDER_MODES = 3
SIGMAS = (("m2", -2), ("0", 0), ("p2", 2))
BATCH = Path(__file__).resolve().parents[1] / "batch.py"


def render_names(n_modes=RENDER_MODES, regress=False):
    """The file names batch.py --renders writes, in page order (regress: with --regress)."""
    names = ["mean.png"]
    names += [f"mode{k}_{tag}.png" for k in range(1, n_modes + 1) for tag, _ in SIGMAS]
    names += ["significance.png", "significance_legend.png"]
    return names + (regress_render_names() if regress else [])


def regress_render_names():
    return [f"regress_p{q}.png" for q in RENDER_PERCENTILES]


def blender_command(blender, study_path, column, a, b, test, covariates, alpha, render_dir,
                    regress=None):
    """The headless Blender command line that renders a study's figures, its significance
    map from the same group test as the report's: `test` (the report's GroupTest) gives the
    statistic, relabelings, seed, alignment and shrinkage; covariates (table columns) and
    alpha are the report's."""
    cmd = [blender, "-b", "--python-exit-code", "1", "--python", str(BATCH), "--",
           "--study", str(study_path), "--stats", f"{column}:{a}:{b}", "--statistic", test.test,
           "--n-perm", str(test.n_perm), "--seed", str(test.seed), "--alpha", repr(float(alpha)),
           "--test-procrustes", test.procrustes, "--shrinkage", repr(float(test.shrinkage))]
    if covariates:
        cmd += ["--covariates", ",".join(covariates)]
    if regress:
        cmd += ["--regress", regress]
    return cmd + ["--renders", str(render_dir)]


def blender_env():
    """The environment for a Blender child: this one without the running interpreter's
    folder on PATH. Blender's embedded Python looks for its home along PATH, so launched
    from a pyenv or other non-system Python it took that Python's standard library and lost
    its own site-packages (numpy)."""
    env = dict(os.environ)
    here = os.path.dirname(os.path.realpath(sys.executable))
    keep = [d for d in env.get("PATH", "").split(os.pathsep)
            if d and os.path.realpath(d) != here and Path(d, "python3").resolve().parent != Path(here)]
    env["PATH"] = os.pathsep.join(keep)
    return env


def _open_study(study):
    if hasattr(study, "points") and hasattr(study, "table"):
        return study, getattr(study, "path", None)
    return Study(str(study)), Path(study)


def _groups(table, column, a, b):
    if column not in table:
        raise SpharmError(f"the study's table has no column {column!r}; its columns are "
                          f"{', '.join(map(repr, table))}")
    present = list(dict.fromkeys(np.asarray(table[column]).tolist()))
    if a is None and b is None:
        if len(present) != 2:
            raise SpharmError(f"column {column!r} holds {len(present)} values "
                              f"({', '.join(map(repr, present))}); name the two groups to "
                              "compare with a= and b=")
        a, b = sorted(present, key=str)
    elif a is None or b is None:
        raise SpharmError("give both groups a= and b=, or neither (a column of two values)")
    return a, b, present


def _scree(pca, path, plt):
    fig, ax = plt.subplots(figsize=(5, 3.4))
    k = np.arange(1, len(pca.explained) + 1)
    ax.bar(k, 100 * pca.explained, color="#4477aa", label="mode")
    ax.plot(k, 100 * np.cumsum(pca.explained), "o-", color="#cc6677", ms=3,
            label="cumulative")
    ax.set_xlabel("mode")
    ax.set_ylabel("variance explained (%)")
    ax.set_ylim(0, 100)
    ax.legend(frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _scatter(pca, labels, present, path, plt):
    fig, ax = plt.subplots(figsize=(4.6, 4))
    if pca.scores.shape[1] < 2:
        ax.text(0.5, 0.5, "fewer than two modes", ha="center", transform=ax.transAxes)
    else:
        colours = plt.get_cmap("tab10")
        for j, value in enumerate(present):
            sel = labels == value
            ax.scatter(pca.scores[sel, 0] / pca.sigma[0], pca.scores[sel, 1] / pca.sigma[1],
                       s=24, color=colours(j % 10), label=str(value))
        ax.axhline(0, color="0.8", lw=0.8, zorder=0)
        ax.axvline(0, color="0.8", lw=0.8, zorder=0)
        ax.legend(frameon=False, title="group")
    ax.set_xlabel(f"mode 1 score (sigma; {100 * pca.explained[0]:.1f}%)")
    if len(pca.explained) > 1:
        ax.set_ylabel(f"mode 2 score (sigma; {100 * pca.explained[1]:.1f}%)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _null(test, path, plt):
    fig, ax = plt.subplots(figsize=(5, 3.4))
    name = "T^2" if test.test == "hotelling" else "|t|"
    ax.hist(test.max_null, bins=60, color="0.6")
    threshold = np.quantile(test.max_null, 0.95)
    observed = np.abs(test.statistic).max()
    ax.axvline(threshold, color="#4477aa", label=f"FWE 5% threshold {threshold:.3g}")
    ax.axvline(observed, color="#cc3311", label=f"observed max {observed:.3g}")
    ax.set_xlabel(f"maximum of {name} over the surface, under relabeling")
    ax.set_ylabel("relabelings")
    ax.legend(frameon=False, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def draw_surface(ax, V, F, colour=(0.75, 0.75, 0.75, 1.0), elev=25, azim=-60):
    """Draws the triangle mesh (V, F) on the matplotlib 3-D axes ax, Lambert-shaded from the
    viewing direction; colour is one RGBA or one per face (M, 4)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # matplotlib: only reports need it

    tri = V[F]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    e, a = np.radians(elev), np.radians(azim)
    view = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    shade = 0.45 + 0.55 * np.abs(normal @ view)
    rgba = np.broadcast_to(np.asarray(colour, dtype=float), (len(F), 4)).copy()
    rgba[:, :3] *= shade[:, None]
    ax.add_collection3d(Poly3DCollection(tri, facecolors=rgba, edgecolor="none"))
    lo, hi = V.min(axis=0), V.max(axis=0)
    mid, half = (lo + hi) / 2, (hi - lo).max() / 2
    for setter, m in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid):
        setter(m - half, m + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev, azim)
    ax.set_axis_off()


def significance_colours(p, F, alpha, n_perm, plt):
    """Per-face RGBA: -log10 p on a ramp where p < alpha (a face takes its most significant
    vertex), grey elsewhere; and the ramp's (cmap, low, top) for a colour bar."""
    value = -np.log10(np.clip(p, 1e-300, 1))
    low, top = -np.log10(alpha), max(-np.log10(alpha) + 0.5, -np.log10(1 / (n_perm + 1)))
    cmap = plt.get_cmap("YlOrRd")
    face = value[F].max(axis=1)
    colour = np.where((face >= low)[:, None],
                      cmap(0.25 + 0.75 * np.clip((face - low) / (top - low), 0, 1)),
                      np.array([0.75, 0.75, 0.75, 1.0]))
    return colour, (cmap, low, top)


def _significance_map(mean, faces, test, alpha, path, plt):
    """Two opposite views of the mean surface coloured by -log10 p_fwe (matplotlib)."""
    colour, (cmap, low, top) = significance_colours(test.p_fwe, faces, alpha, test.n_perm, plt)
    fig = plt.figure(figsize=(9, 4))
    for j, azim in enumerate((-60, 120)):
        draw_surface(fig.add_axes([0.43 * j, 0.0, 0.43, 1.0], projection="3d"), mean, faces,
                     colour, azim=azim)
    cax = fig.add_axes([0.89, 0.2, 0.02, 0.6])
    fig.colorbar(plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(low, top)), cax=cax,
                 label=f"-log10 p_fwe (grey: p_fwe >= {alpha})")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _render(blender, study_path, column, a, b, test, covariates, alpha, render_dir, timeout,
            regress=None):
    """Runs Blender; returns (files found, note or None)."""
    if study_path is None:
        return [], "no renders: the study was given as an object, not a folder Blender can open"
    exe = shutil.which(blender)
    if exe is None:
        return [], f"no renders: Blender ({blender!r}) is not on this machine"
    render_dir.mkdir(parents=True, exist_ok=True)
    for name in render_names(regress=True):  # an earlier run's renders must not pass for this run's
        (render_dir / name).unlink(missing_ok=True)
    cmd = blender_command(exe, study_path, column, a, b, test, covariates, alpha, render_dir, regress)
    try:
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=blender_env())
    except subprocess.TimeoutExpired:
        return [], f"no renders: Blender took longer than {timeout} s"
    found = [name for name in render_names(regress=bool(regress)) if (render_dir / name).is_file()]
    if run.returncode != 0:
        tail = "\n".join((run.stdout + run.stderr).strip().splitlines()[-6:])
        return found, (f"Blender failed (exit {run.returncode}); if batch.py lacks --study / "
                       f"--stats / --renders, this build has no population renders yet:\n"
                       f"{tail}")
    missing = [name for name in render_names(regress=bool(regress)) if name not in found]
    return found, (f"Blender wrote no {', '.join(missing)}" if missing else None)


def _evaluation(study, path, plt):
    """The shape model's quality curves (Study.evaluate) into path; returns the numbers
    for report.json (lists over k = 1..k_max), the chains that ran and the largest landmark
    residual, or None when the study has too few subjects."""
    try:
        q = study.evaluate()
    except SpharmError:
        return None
    k = np.arange(1, len(q["compactness"]) + 1)
    fig, ax = plt.subplots(1, 3, figsize=(11, 3.2))
    ax[0].plot(k, q["compactness"], "o-", ms=3, color="#4477aa")
    ax[0].set_ylabel("compactness (cumulative variance)")
    for j, name in ((1, "generalization"), (2, "specificity")):
        ax[j].plot(k, q[name], "o-", ms=3, color="#4477aa", label="point to point")
        ax[j].plot(k, q[name + "_surface"], "s-", ms=3, color="#cc6677", label="point to surface")
        ax[j].set_ylabel(f"{name} (unit RMS radius)")
        ax[j].legend(frameon=False, fontsize=8)
    for a in ax:
        a.set_xlabel("modes")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    table = study.table()
    out = {key: [float(x) for x in v] for key, v in q.items()}
    out["methods"] = sorted(set(str(m) for m in table.get("method", [])))
    lr = table.get("landmark_residual")
    out["landmark_residual_max"] = float(np.nanmax(lr)) if lr is not None and np.isfinite(lr).any() else None
    return out


def make_report(study_path, out_dir, *, column="group", a=None, b=None, modes=RENDER_MODES,
                procrustes=SHAPE_PROCRUSTES, statistic="hotelling", n_perm=N_PERM,
                covariates=(), seed=0, alpha=ALPHA, test_procrustes=None, shrinkage=None,
                client=None, blender="blender", renders=True, timeout=3600, regress=None,
                glm=None, tfce=False, classify=None, mixed=None):
    """Writes the statistics report of a study into out_dir and returns its facts.

    study_path: a study folder (opened with spharm_tools.core.Study), or an object with the
    Study interface. column, a, b: the grouping column and the two groups compared (default:
    the column's two values, sorted). modes: how many modes the page tabulates. procrustes:
    alignment of mean and PCA; statistic, n_perm, covariates, seed, test_procrustes,
    shrinkage, client: the group test's settings (see inference.group_test; test_procrustes
    and shrinkage None: the study's test_procrustes() and test_shrinkage()); the renders'
    significance map comes from the same settings; alpha: the significance level
    shown. blender: the Blender executable for the renders (renders=False skips them).
    Writes scree.png, scores.png, null_max.png, significance_map.png, renders/*.png (from
    Blender), report.json and index.html. Returns a dict: html (path), figures, renders,
    notes, and the summary numbers also written to report.json.
    Analyses, each a section of its own (and a key of report.json's "analyses"):
    regress=COLUMN the fitted shapes at the column's 10th, 50th and 90th percentile (drawn,
    and rendered by Blender); glm=COLUMN the per-point GLM of the column (tfce=True: TFCE's
    FWE); classify=METHOD the cross-validated classification of a against b (leave one
    out, permutation p-value); mixed=(COLUMN, SUBJECT) the repeated-measures test. Their
    covariates, statistic, n_perm and seed are the group test's (classify: at most 1000
    permutations).
    """
    import matplotlib  # optional (reports only); the Agg backend before pyplot is imported

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    study, path = _open_study(study_path)
    table = study.table()
    a, b, present = _groups(table, column, a, b)
    labels = np.asarray(table[column])

    pca = study.pca(procrustes=procrustes)
    if test_procrustes is None:
        test_procrustes = study.test_procrustes()
    test = study.group_test(column, a, b, statistic=statistic, n_perm=n_perm,
                            covariates=covariates, seed=seed, client=client,
                            procrustes=test_procrustes, shrinkage=shrinkage)
    mean = study.mean(procrustes=test_procrustes)
    faces = np.asarray(study.sampling[1])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = {"scree": "scree.png", "scores": "scores.png", "null": "null_max.png",
               "map": "significance_map.png"}
    _scree(pca, out / figures["scree"], plt)
    _scatter(pca, labels, present, out / figures["scores"], plt)
    _null(test, out / figures["null"], plt)
    _significance_map(mean, faces, test, alpha, out / figures["map"], plt)
    quality = _evaluation(study, out / "evaluation.png", plt) if hasattr(study, "evaluate") else None
    if quality is not None:
        figures["evaluation"] = "evaluation.png"

    notes, found = [], []
    status = list(study.status().values()) if hasattr(study, "status") else []
    left = [v for v in status if v != "done"]
    if left:
        failed = sum(v.startswith("failed") for v in left)
        notes.append(f"{len(left)} of {len(status)} subjects of the study are not in this report: "
                     f"{failed} failed, {len(left) - failed} pending (Study.status() says why)")
    if renders:
        found, note = _render(blender, path, column, a, b, test, covariates, alpha, out / "renders",
                              timeout, regress)
        if note:
            notes.append(note)
    else:
        notes.append("renders skipped (renders=False)")

    k = min(modes, len(pca.variance))
    summary = {
        "subjects": int(len(labels)), "not_done": len(left), "groups": {str(a): test.n_a, str(b): test.n_b},
        "column": column, "a": str(a), "b": str(b),
        "procrustes": procrustes, "test_procrustes": test_procrustes, "shrinkage": test.shrinkage,
        "statistic": statistic, "n_perm": test.n_perm, "exact": test.exact,
        "covariates": list(test.covariates), "seed": seed, "alpha": alpha, "dof": test.dof,
        "modes": [{"mode": j + 1, "variance": float(pca.variance[j]),
                   "sigma": float(pca.sigma[j]), "explained": float(pca.explained[j])}
                  for j in range(k)],
        "points": int(len(test.p)),
        "significant_fwe": int(np.sum(test.p_fwe < alpha)),
        "significant_fdr": int(np.sum(test.p_fdr < alpha)),
        "significant_uncorrected": int(np.sum(test.p < alpha)),
        "min_p_fwe": float(test.p_fwe.min()), "min_p_fdr": float(test.p_fdr.min()),
        "max_statistic": float(np.abs(test.statistic).max()),
        "max_effect": float(np.linalg.norm(test.effect, axis=1).max()),
        "correspondence_quality": quality,
    }
    sections = []
    settings = dict(covariates=covariates, statistic=statistic, n_perm=n_perm, seed=seed)
    if regress:
        sections.append(regression_section(study, out, regress, covariates, found, plt))
    if glm:
        sections.append(glm_section(study, out, glm, settings, tfce, alpha, plt))
    if mixed:
        sections.append(mixed_section(study, out, *mixed, settings, alpha, plt))
    if classify:
        sections.append(classification_section(study, out, column, a, b, classify,
                                               min(n_perm, 1000), seed, plt))
    summary["analyses"] = {name: facts for name, facts, _ in sections}
    (out / "report.json").write_text(json.dumps(summary, indent=1))
    page = out / "index.html"
    page.write_text(_html(summary, figures, found, notes, study_path, [h for _, _, h in sections]))
    return {"html": page, "figures": {key: out / name for key, name in figures.items()},
            "renders": [out / "renders" / name for name in found], "notes": notes,
            **summary}


def _html(s, figures, found, notes, study_path, sections=()):
    esc = lambda x: html.escape(str(x))
    img = lambda src, alt: f'<img src="{esc(src)}" alt="{esc(alt)}">'
    rows = "".join(f"<tr><td>{m['mode']}</td><td>{m['variance']:.4g}</td>"
                   f"<td>{m['sigma']:.4g}</td><td>{100 * m['explained']:.1f}%</td></tr>"
                   for m in s["modes"])
    name = "Hotelling T&sup2;" if s["statistic"] == "hotelling" else "t along the normal"
    cov = ", ".join(s["covariates"]) or "none"
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>spharm-tools report: {esc(study_path)}</title><style>",
        "body{font-family:sans-serif;max-width:1100px;margin:1em auto;padding:0 1em}",
        "img{max-width:100%;height:auto}table{border-collapse:collapse}",
        "td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}",
        ".grid{display:grid;grid-template-columns:repeat(4,1fr);gap:6px;align-items:center}",
        ".note{background:#fff3cd;padding:6px;white-space:pre-wrap}</style></head><body>",
        f"<h1>Study {esc(study_path)}</h1>",
        f"<p>{s['subjects']} subjects; groups {esc(s['a'])} ({s['groups'][s['a']]}) and "
        f"{esc(s['b'])} ({s['groups'][s['b']]}) of column <code>{esc(s['column'])}</code>. "
        f"Mean and modes after {esc(s['procrustes'])} Procrustes; the test after "
        f"{esc(s['test_procrustes'])} Procrustes"
        + (f", Hotelling's covariance with a ridge of {s['shrinkage']:g} times its mean variance" if s["shrinkage"] else "")
        + ".</p>",
    ]
    parts += [f"<p class='note'>{esc(n)}</p>" for n in notes]
    parts += [
        "<h2>Modes of variation</h2>",
        f"<table><tr><th>mode</th><th>variance</th><th>sigma</th><th>explained</th></tr>"
        f"{rows}</table>",
        "<div class='grid' style='grid-template-columns:1fr 1fr'>",
        img(figures["scree"], "scree plot"), img(figures["scores"], "scores of modes 1, 2"),
        "</div>",
    ]
    if found:
        parts.append("<h3>Renders (Blender)</h3><div class='grid'>")
        if "mean.png" in found:
            parts.append(f"<div>mean</div>{img('renders/mean.png', 'mean shape')}<div></div>"
                         "<div></div>")
        for k in range(1, RENDER_MODES + 1):
            cells = [f"<div>mode {k}<br>-2, 0, +2 sigma</div>"]
            for tag, sigma in SIGMAS:
                f = f"mode{k}_{tag}.png"
                cells.append(img(f"renders/{f}", f"mode {k} at {sigma} sigma")
                             if f in found else "<div>(missing)</div>")
            parts.extend(cells)
        parts.append("</div>")
    parts += [
        "<h2>Group difference</h2>",
        f"<p>{name} per point, {s['n_perm']} {'(all) ' if s['exact'] else ''}relabelings "
        f"(Freedman-Lane), seed {s['seed']}, covariates: {esc(cov)}; residual degrees of "
        f"freedom {s['dof']}.</p>",
        "<table>",
        f"<tr><td>points</td><td>{s['points']}</td></tr>",
        f"<tr><td>p_fwe &lt; {s['alpha']}</td><td>{s['significant_fwe']}</td></tr>",
        f"<tr><td>p_fdr &lt; {s['alpha']}</td><td>{s['significant_fdr']}</td></tr>",
        f"<tr><td>uncorrected p &lt; {s['alpha']}</td>"
        f"<td>{s['significant_uncorrected']}</td></tr>",
        f"<tr><td>min p_fwe</td><td>{s['min_p_fwe']:.4g}</td></tr>",
        f"<tr><td>min p_fdr</td><td>{s['min_p_fdr']:.4g}</td></tr>",
        f"<tr><td>max statistic</td><td>{s['max_statistic']:.4g}</td></tr>",
        f"<tr><td>max |effect| ({esc(s['a'])} - {esc(s['b'])})</td>"
        f"<td>{s['max_effect']:.4g}</td></tr></table>",
    ]
    if "significance.png" in found:
        parts.append("<h3>Significance map (Blender)</h3><div class='grid' "
                     "style='grid-template-columns:3fr 1fr'>"
                     + img("renders/significance.png", "significance map")
                     + (img("renders/significance_legend.png", "legend")
                        if "significance_legend.png" in found else "<div></div>")
                     + "</div>")
    q = s.get("correspondence_quality")
    if q:
        k = min(3, len(q["generalization"])) - 1
        lr = q["landmark_residual_max"]
        parts += [
            "<h2>Correspondence quality</h2>",
            f"<p>Chain: {esc(', '.join(q['methods']))}"
            + (f"; largest landmark residual after the refinement {lr:.2g} rad" if lr is not None else "")
            + f". With {k + 1} modes, at unit RMS radius: generalization {q['generalization_surface'][k]:.4g} "
            f"point to surface ({q['generalization'][k]:.4g} point to point), specificity "
            f"{q['specificity_surface'][k]:.4g} ({q['specificity'][k]:.4g}); compactness "
            f"{q['compactness'][k]:.3f}.</p>",
            img(figures["evaluation"], "compactness, generalization and specificity"),
        ]
    parts += [
        "<h3>Test figures</h3><div class='grid' style='grid-template-columns:1fr 1.6fr'>",
        img(figures["null"], "max-statistic null distribution"),
        img(figures["map"], "significance map (matplotlib)"), "</div>",
        *sections,
        "<p>Made by spharm_tools.population.report.make_report; numbers in report.json.</p>",
        "</body></html>",
    ]
    return "\n".join(parts)


# ----------------------------------------------------------------------------- analyses
# Each returns (name, facts for report.json, html) and writes its figures into out.
def _facts_table(rows):
    return "<table>" + "".join(f"<tr><td>{html.escape(str(k))}</td><td>{html.escape(str(v))}</td></tr>"
                               for k, v in rows) + "</table>"


def regression_section(study, out, column, covariates, found, plt):
    """The fitted shapes at the column's 10th, 50th and 90th percentile: drawn by matplotlib
    (regression.png) and, when Blender rendered them, its renders."""
    table = study.table()
    # the table's own length: study.regress reads the points (and checks them) once, below
    x = numeric_column(table, column, len(table.get(column, ())))
    if x is None:
        raise SpharmError(f"regress={column!r}: the column is not numeric")
    at = np.nanpercentile(x, RENDER_PERCENTILES)
    shapes = study.regress(column, at, covariates)
    faces = np.asarray(study.sampling[1])
    fig = plt.figure(figsize=(3.2 * len(at), 3.4))
    for j, (value, S) in enumerate(zip(at, shapes)):
        ax = fig.add_subplot(1, len(at), j + 1, projection="3d")
        draw_surface(ax, S, faces)
        ax.set_title(f"{column} = {value:.4g} (p{RENDER_PERCENTILES[j]})", fontsize=9)
    fig.savefig(out / "regression.png", dpi=110)
    plt.close(fig)
    change = float(np.linalg.norm(shapes[-1] - shapes[0], axis=1).max())
    facts = {"column": column, "percentiles": list(RENDER_PERCENTILES),
             "values": [float(v) for v in at], "covariates": list(covariates),
             "max_displacement_p10_p90": change}
    renders = [n for n in regress_render_names() if n in found]
    parts = [f"<h2>Shape against {html.escape(column)}</h2>",
             f"<p>The fitted shapes (least squares per point, covariates: "
             f"{html.escape(', '.join(covariates) or 'none')}, held at their means) at the 10th, 50th "
             f"and 90th percentile of <code>{html.escape(column)}</code>; the largest point "
             f"displacement between the first and the last is {change:.4g}.</p>",
             "<img src='regression.png' alt='fitted shapes'>"]
    if renders:
        parts.append("<div class='grid' style='grid-template-columns:repeat(3,1fr)'>"
                     + "".join(f"<img src='renders/{n}' alt='{n}'>" for n in renders) + "</div>")
    return f"regress {column}", facts, "\n".join(parts)


def _test_facts(test, alpha):
    return {"statistic": test.test, "n_perm": int(test.n_perm), "dof": int(test.dof),
            "covariates": list(test.covariates), "tfce": test.tfce is not None,
            "significant_fwe": int(np.sum(test.p_fwe < alpha)),
            "significant_fdr": int(np.sum(test.p_fdr < alpha)),
            "min_p_fwe": float(test.p_fwe.min()),
            "max_abs_effect_size": float(np.nanmax(np.abs(test.effect_size))),
            "max_effect": float(np.linalg.norm(test.effect, axis=1).max())}


def _test_html(title, what, facts, alpha):
    rows = [("points p_fwe < %g" % alpha, facts["significant_fwe"]),
            ("points p_fdr < %g" % alpha, facts["significant_fdr"]),
            ("min p_fwe", f"{facts['min_p_fwe']:.4g}"),
            ("max |effect| per unit", f"{facts['max_effect']:.4g}"),
            ("max |standardised effect|", f"{facts['max_abs_effect_size']:.4g}")]
    return f"<h2>{html.escape(title)}</h2><p>{what}</p>" + _facts_table(rows)


def glm_section(study, out, column, settings, tfce, alpha, plt):
    """The per-point GLM of a column (Study.glm) with the group test's settings."""
    test = study.glm(column, tfce=tfce, **settings)
    facts = {"column": column, **_test_facts(test, alpha)}
    what = (f"{'Hotelling T&sup2;' if test.test == 'hotelling' else 't along the normal'} of "
            f"<code>{html.escape(column)}</code> per point, {test.n_perm} Freedman-Lane "
            f"permutations, family-wise p by {'TFCE (E = 1, H = 2)' if tfce else 'the maximum statistic'}"
            f"; covariates: {html.escape(', '.join(test.covariates) or 'none')}.")
    return f"glm {column}", facts, _test_html(f"GLM: {column}", what, facts, alpha)


def mixed_section(study, out, column, subject, settings, alpha, plt):
    """The repeated-measures test (Study.mixed) of a column, scans grouped by `subject`."""
    test = study.mixed(column, subject=subject, **settings)
    facts = {"column": column, "subject": subject, "permutation": test.permutation,
             "median_variance_ratio": float(np.median(test.variance_ratio)),
             **_test_facts(test, alpha)}
    what = (f"Random intercept per <code>{html.escape(subject)}</code> (REML per point, median "
            f"variance ratio {facts['median_variance_ratio']:.3g}), {test.permutation} "
            f"permutations ({test.n_perm}); the effect is the rate of change per unit of "
            f"<code>{html.escape(column)}</code>.")
    return f"mixed {column}", facts, _test_html(f"Repeated measures: {column}", what, facts, alpha)


def classification_section(study, out, column, a, b, method, n_perm, seed, plt):
    """Leave-one-out classification of a against b (Study.classify): accuracy, permutation
    p-value, the permuted accuracies and the per-subject scores (classification.png)."""
    res = study.classify(column, a, b, method=method, cv="loo", n_perm=n_perm, seed=seed)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.2))
    ax1.hist(res.null, bins=np.linspace(0, 1, 22), color="0.6")
    ax1.axvline(res.accuracy, color="#cc3311", label=f"observed {res.accuracy:.2f}")
    ax1.set_xlabel("accuracy under permuted labels")
    ax1.legend(frameon=False, fontsize=8)
    groups = np.asarray(study.table()[column]).astype(str)
    groups = groups[(groups == str(a)) | (groups == str(b))]
    for j, g in enumerate((str(a), str(b))):
        sel = groups == g
        ax2.scatter(res.scores[sel], np.full(sel.sum(), j), label=g, s=20)
    ax2.axvline(0, color="0.7")
    ax2.set_yticks([0, 1], [str(a), str(b)])
    ax2.set_xlabel(f"out-of-fold {method} score (positive: {a})")
    fig.tight_layout()
    fig.savefig(out / "classification.png", dpi=110)
    plt.close(fig)
    facts = {"column": column, "a": str(a), "b": str(b), "method": method, "cv": "loo",
             "accuracy": res.accuracy, "p_value": res.p_value, "n_perm": res.n_perm,
             "chance": res.chance, "scores": {str(i): float(v) for i, v in
                                              zip(res.ids if res.ids is not None else range(len(res.scores)), res.scores)}}
    rows = [("accuracy (leave one out)", f"{res.accuracy:.3f}"), ("permutation p", f"{res.p_value:.4g}"),
            ("permutations", res.n_perm), ("chance (larger group)", f"{res.chance:.3f}")]
    page = (f"<h2>Classification: {html.escape(str(a))} vs {html.escape(str(b))} ({html.escape(method)})</h2>"
            + _facts_table(rows) + "<img src='classification.png' alt='classification'>")
    return f"classify {column}", facts, page
