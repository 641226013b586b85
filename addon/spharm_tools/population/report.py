"""A study's statistics report: one HTML page with the scree plot, the score scatter of modes
1 and 2 coloured by group, the group test's figures (the maximum statistic's permutation
distribution, a significance map drawn by matplotlib) and the Blender renders of the mean,
of modes 1-3 at -2, 0 and +2 sigma and of the significance map.

make_report composes three parts: report_figures (the matplotlib figures), report_renders
(the headless Blender child that renders, and its command line) and report_page (the HTML,
filled into the template report_page.html).
"""
import json
from pathlib import Path

import numpy as np

from ..errors import SpharmError
from . import report_figures, report_page
from .glm import numeric_column
from .inference import ALPHA, N_PERM
from .report_renders import RENDER_MODES, regress_render_names, render, render_names
from .shape_model import SHAPE_PROCRUSTES
from .store import Study
from .view import RENDER_PERCENTILES

__all__ = ["make_report", "regression_section", "glm_section", "mixed_section",
           "classification_section"]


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


def _evaluation(study, path, plt):
    """The shape model's quality curves (Study.evaluate) into path; returns the numbers
    for report.json (lists over k = 1..k_max), the chains that ran and the largest landmark
    residual, or None when the study has too few subjects."""
    try:
        q = study.evaluate()
    except SpharmError:
        return None
    report_figures.evaluation(q, path, plt)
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
    plt = report_figures.pyplot()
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
    report_figures.scree(pca, out / figures["scree"], plt)
    report_figures.scores(pca, labels, present, out / figures["scores"], plt)
    report_figures.null_max(test, out / figures["null"], plt)
    report_figures.significance_map(mean, faces, test, alpha, out / figures["map"], plt)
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
        found, note = render(blender, path, column, a, b, test, covariates, alpha, out / "renders",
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
    page.write_text(report_page.page(summary, figures, found, notes, study_path, [h for _, _, h in sections]))
    return {"html": page, "figures": {key: out / name for key, name in figures.items()},
            "renders": [out / "renders" / name for name in found], "notes": notes,
            **summary}


# ----------------------------------------------------------------------------- analyses
# Each returns (name, facts for report.json, html) and writes its figures into out.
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
    report_figures.regression(shapes, faces, column, at, RENDER_PERCENTILES,
                              out / "regression.png", plt)
    change = float(np.linalg.norm(shapes[-1] - shapes[0], axis=1).max())
    facts = {"column": column, "percentiles": list(RENDER_PERCENTILES),
             "values": [float(v) for v in at], "covariates": list(covariates),
             "max_displacement_p10_p90": change}
    renders = [n for n in regress_render_names() if n in found]
    return (f"regress {column}", facts,
            report_page.regression_section(column, covariates, change, renders))


def _test_facts(test, alpha):
    return {"statistic": test.test, "n_perm": int(test.n_perm), "dof": int(test.dof),
            "covariates": list(test.covariates), "tfce": test.tfce is not None,
            "significant_fwe": int(np.sum(test.p_fwe < alpha)),
            "significant_fdr": int(np.sum(test.p_fdr < alpha)),
            "min_p_fwe": float(test.p_fwe.min()),
            "max_abs_effect_size": float(np.nanmax(np.abs(test.effect_size))),
            "max_effect": float(np.linalg.norm(test.effect, axis=1).max())}


def glm_section(study, out, column, settings, tfce, alpha, plt):
    """The per-point GLM of a column (Study.glm) with the group test's settings."""
    test = study.glm(column, tfce=tfce, **settings)
    facts = {"column": column, **_test_facts(test, alpha)}
    return f"glm {column}", facts, report_page.glm_section(column, test, tfce, facts, alpha)


def mixed_section(study, out, column, subject, settings, alpha, plt):
    """The repeated-measures test (Study.mixed) of a column, scans grouped by `subject`."""
    test = study.mixed(column, subject=subject, **settings)
    facts = {"column": column, "subject": subject, "permutation": test.permutation,
             "median_variance_ratio": float(np.median(test.variance_ratio)),
             **_test_facts(test, alpha)}
    return f"mixed {column}", facts, report_page.mixed_section(column, subject, test, facts, alpha)


def classification_section(study, out, column, a, b, method, n_perm, seed, plt):
    """Leave-one-out classification of a against b (Study.classify): accuracy, permutation
    p-value, the permuted accuracies and the per-subject scores (classification.png)."""
    res = study.classify(column, a, b, method=method, cv="loo", n_perm=n_perm, seed=seed)
    groups = np.asarray(study.table()[column]).astype(str)
    groups = groups[(groups == str(a)) | (groups == str(b))]
    report_figures.classification(res, groups, a, b, method, out / "classification.png", plt)
    facts = {"column": column, "a": str(a), "b": str(b), "method": method, "cv": "loo",
             "accuracy": res.accuracy, "p_value": res.p_value, "n_perm": res.n_perm,
             "chance": res.chance, "scores": {str(i): float(v) for i, v in
                                              zip(res.ids if res.ids is not None else range(len(res.scores)), res.scores)}}
    return f"classify {column}", facts, report_page.classification_section(a, b, method, res)
