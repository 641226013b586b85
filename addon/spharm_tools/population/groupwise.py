"""Group-wise correspondence: the refinement against the study's mean, not one subject.

Refining every subject against a template that is one subject pulls the correspondence
towards that subject: its own shape differences (noise, a bump) become the reference that
every other subject is warped to match. The group-wise pass (run_cohort's last step when
settings["groupwise"]) removes that pull by iterating, from the template-refined study:

    target = mean of the registered coefficients (the template's frame)
    every subject: refine its registered coefficients (after the template's refinement)
                   against target by a warp of degree WARP_DEGREE, its landmarks held
                   where the first refinement put them
    until the target moves by less than TOL (RMS over the sphere, in units of the
    template's RMS radius) or MAX_ITER passes ran

The mean of shapes that correspond is a template-free atlas; a subject's correspondence then
depends on the cohort, not on which subject came first (tests/core/test_groupwise.py).
Subjects whose chain did not end with the refinement (no "aligned" array) are left as they
are. Each rewritten subject gets the figures groupwise_iterations, groupwise_change (the
target's last move) and groupwise_converged, and "+groupwise" after its method.
"""
import numpy as np

from ..reconstruction import reconstruct
from . import pipeline
from .store import Study

TOL = 2.5e-3
MAX_ITER = 4
# The passes refine the template-refined subjects further by a low-degree warp: the pull
# towards one subject is global (the whole map slides), and a warp that cannot bend locally
# cannot chase the local differences that the mean, half of one group's, has in it
# (degrees 2, 4 and 10, and restarting from the coefficients before the first refinement,
# measured in bench/results/correspondence.md).
WARP_DEGREE = 2


def _refine_one(item, target, settings, Vs, Fs):
    registered, held = item
    return pipeline.refine(registered, target, settings, Vs, Fs, held, warp_degree=WARP_DEGREE)


def _rms(C):
    """RMS over the sphere of the surface C (Parseval), the constant term left out."""
    return float(np.sqrt(np.sum(np.abs(C[1:]) ** 2) / (4 * np.pi)))


def run(writer, settings, Vs, Fs, mapper, log):
    """The group-wise pass over the done subjects of the study writer.path (module
    docstring); mapper(fn, items, *args) runs fn over items (the run's executor).
    Returns the number of passes run (0: nothing to do)."""
    study = Study(writer.path)
    ids, items, kept = [], [], []
    for sid in study.done:
        g = study._subject(sid)
        if "aligned" not in g:
            continue
        ids.append(sid)
        # the arrays the rewrite keeps, read once here
        k = {name: g[name][...] for name in ("coefficients", "aligned", "held") if name in g}
        kept.append(k)
        # the first refinement held landmark j at the template's p_j of the registered map
        held = (k["held"][0], k["held"][0]) if "held" in k else None
        items.append((g["registered"][...], held))
    if len(ids) < 2:
        return 0
    registered = [C for C, _ in items]
    scale = _rms(np.asarray(study._root["template"]["coefficients"][...]))
    target = np.mean(registered, axis=0)
    figs, change, it = None, np.inf, 0
    for it in range(1, MAX_ITER + 1):
        out = mapper(_refine_one, items, target, settings, Vs, Fs)
        registered = [C for C, _ in out]
        figs = [f for _, f in out]
        new = np.mean(registered, axis=0)
        change = _rms(new - target) / scale
        target = new
        log(f"cohort: group-wise pass {it}: the mean moved {change:.2e} (of the template's RMS radius)")
        if change < TOL:
            break
    for sid, res, Creg, f in zip(ids, kept, registered, figs):
        old = study.figures(sid)
        old.update(f, groupwise_iterations=it, groupwise_change=change,
                   groupwise_converged=float(change < TOL))
        if not str(old.get("method", "")).endswith("+groupwise"):
            old["method"] = str(old.get("method", "")) + "+groupwise"
        res.update(status="done", registered=Creg, points=reconstruct(Creg, Vs),
                   figures=old)
        writer.write_subject(sid, res)
    return it
