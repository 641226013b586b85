"""The report's HTML: the page (report_page.html beside this file, filled by string.Template)
and the analyses' sections. The template holds the page's fixed text; what repeats or
appears only sometimes (notes, rows, renders, sections) is built here, each piece ending
in its own line break."""
import html
import string
from pathlib import Path

from .report_renders import RENDER_MODES, SIGMAS

TEMPLATE = Path(__file__).with_name("report_page.html")


def _esc(x):
    return html.escape(str(x))


def _img(src, alt):
    return f'<img src="{_esc(src)}" alt="{_esc(alt)}">'


def _lines(parts):
    return "".join(p + "\n" for p in parts)


def _statistic_name(statistic):
    return "Hotelling T&sup2;" if statistic == "hotelling" else "t along the normal"


def page(s, figures, found, notes, study_path, sections=()):
    """The page of the summary s (report.json's numbers), its figures (key: file name),
    the renders found (file names under renders/), notes and the analyses' sections."""
    template = string.Template(TEMPLATE.read_text(encoding="utf-8").rstrip("\n"))
    rows = "".join(f"<tr><td>{m['mode']}</td><td>{m['variance']:.4g}</td>"
                   f"<td>{m['sigma']:.4g}</td><td>{100 * m['explained']:.1f}%</td></tr>"
                   for m in s["modes"])
    ridge = (f", Hotelling's covariance with a ridge of {s['shrinkage']:g} times its mean variance"
             if s["shrinkage"] else "")
    return template.substitute(
        study=_esc(study_path), subjects=s["subjects"], a=_esc(s["a"]), b=_esc(s["b"]),
        n_a=s["groups"][s["a"]], n_b=s["groups"][s["b"]], column=_esc(s["column"]),
        procrustes=_esc(s["procrustes"]), test_procrustes=_esc(s["test_procrustes"]), ridge=ridge,
        notes=_lines(f"<p class='note'>{_esc(n)}</p>" for n in notes), mode_rows=rows,
        scree=_img(figures["scree"], "scree plot"),
        scores=_img(figures["scores"], "scores of modes 1, 2"),
        renders=_renders(found), statistic=_statistic_name(s["statistic"]), n_perm=s["n_perm"],
        exact="(all) " if s["exact"] else "", seed=s["seed"],
        covariates=_esc(", ".join(s["covariates"]) or "none"), dof=s["dof"], points=s["points"],
        alpha=s["alpha"], significant_fwe=s["significant_fwe"], significant_fdr=s["significant_fdr"],
        significant_uncorrected=s["significant_uncorrected"], min_p_fwe=f"{s['min_p_fwe']:.4g}",
        min_p_fdr=f"{s['min_p_fdr']:.4g}", max_statistic=f"{s['max_statistic']:.4g}",
        max_effect=f"{s['max_effect']:.4g}", significance=_significance(found),
        quality=_quality(s.get("correspondence_quality"), figures),
        null=_img(figures["null"], "max-statistic null distribution"),
        map=_img(figures["map"], "significance map (matplotlib)"), sections=_lines(sections))


def _renders(found):
    if not found:
        return ""
    parts = ["<h3>Renders (Blender)</h3><div class='grid'>"]
    if "mean.png" in found:
        parts.append(f"<div>mean</div>{_img('renders/mean.png', 'mean shape')}<div></div><div></div>")
    for k in range(1, RENDER_MODES + 1):
        parts.append(f"<div>mode {k}<br>-2, 0, +2 sigma</div>")
        for tag, sigma in SIGMAS:
            f = f"mode{k}_{tag}.png"
            parts.append(_img(f"renders/{f}", f"mode {k} at {sigma} sigma")
                         if f in found else "<div>(missing)</div>")
    return _lines(parts + ["</div>"])


def _significance(found):
    if "significance.png" not in found:
        return ""
    legend = (_img("renders/significance_legend.png", "legend")
              if "significance_legend.png" in found else "<div></div>")
    return _lines(["<h3>Significance map (Blender)</h3><div class='grid' "
                   "style='grid-template-columns:3fr 1fr'>"
                   + _img("renders/significance.png", "significance map") + legend + "</div>"])


def _quality(q, figures):
    """The correspondence quality's paragraph at up to 3 modes, and its figure."""
    if not q:
        return ""
    k = min(3, len(q["generalization"])) - 1
    lr = q["landmark_residual_max"]
    residual = f"; largest landmark residual after the refinement {lr:.2g} rad" if lr is not None else ""
    return _lines([
        "<h2>Correspondence quality</h2>",
        f"<p>Chain: {_esc(', '.join(q['methods']))}{residual}. With {k + 1} modes, at unit RMS "
        f"radius: generalization {q['generalization_surface'][k]:.4g} point to surface "
        f"({q['generalization'][k]:.4g} point to point), specificity "
        f"{q['specificity_surface'][k]:.4g} ({q['specificity'][k]:.4g}); compactness "
        f"{q['compactness'][k]:.3f}.</p>",
        _img(figures["evaluation"], "compactness, generalization and specificity"),
    ])


# ----------------------------------------------------------------------------- analyses
def _facts_table(rows):
    return "<table>" + "".join(f"<tr><td>{_esc(k)}</td><td>{_esc(v)}</td></tr>"
                               for k, v in rows) + "</table>"


def regression_section(column, covariates, change, renders):
    """The regression's section: the fitted shapes' figure and the renders found of them."""
    parts = [f"<h2>Shape against {html.escape(column)}</h2>",
             f"<p>The fitted shapes (least squares per point, covariates: "
             f"{html.escape(', '.join(covariates) or 'none')}, held at their means) at the 10th, 50th "
             f"and 90th percentile of <code>{html.escape(column)}</code>; the largest point "
             f"displacement between the first and the last is {change:.4g}.</p>",
             "<img src='regression.png' alt='fitted shapes'>"]
    if renders:
        parts.append("<div class='grid' style='grid-template-columns:repeat(3,1fr)'>"
                     + "".join(f"<img src='renders/{n}' alt='{n}'>" for n in renders) + "</div>")
    return "\n".join(parts)


def _test_section(title, what, facts, alpha):
    rows = [("points p_fwe < %g" % alpha, facts["significant_fwe"]),
            ("points p_fdr < %g" % alpha, facts["significant_fdr"]),
            ("min p_fwe", f"{facts['min_p_fwe']:.4g}"),
            ("max |effect| per unit", f"{facts['max_effect']:.4g}"),
            ("max |standardised effect|", f"{facts['max_abs_effect_size']:.4g}")]
    return f"<h2>{html.escape(title)}</h2><p>{what}</p>" + _facts_table(rows)


def glm_section(column, test, tfce, facts, alpha):
    """The section of the per-point GLM `test` of a column (facts: its report.json entry)."""
    fwe = "TFCE (E = 1, H = 2)" if tfce else "the maximum statistic"
    covariates = html.escape(", ".join(test.covariates) or "none")
    what = (f"{_statistic_name(test.test)} of <code>{html.escape(column)}</code> per point, "
            f"{test.n_perm} Freedman-Lane permutations, family-wise p by {fwe}; covariates: "
            f"{covariates}.")
    return _test_section(f"GLM: {column}", what, facts, alpha)


def mixed_section(column, subject, test, facts, alpha):
    """The section of the repeated-measures `test` of a column, scans grouped by subject."""
    what = (f"Random intercept per <code>{html.escape(subject)}</code> (REML per point, median "
            f"variance ratio {facts['median_variance_ratio']:.3g}), {test.permutation} "
            f"permutations ({test.n_perm}); the effect is the rate of change per unit of "
            f"<code>{html.escape(column)}</code>.")
    return _test_section(f"Repeated measures: {column}", what, facts, alpha)


def classification_section(a, b, method, res):
    """The section of the classification `res` of a against b by `method`."""
    rows = [("accuracy (leave one out)", f"{res.accuracy:.3f}"), ("permutation p", f"{res.p_value:.4g}"),
            ("permutations", res.n_perm), ("chance (larger group)", f"{res.chance:.3f}")]
    return (f"<h2>Classification: {html.escape(str(a))} vs {html.escape(str(b))} ({html.escape(method)})</h2>"
            + _facts_table(rows) + "<img src='classification.png' alt='classification'>")
