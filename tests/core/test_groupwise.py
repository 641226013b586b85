"""The group-wise pass (population.groupwise, run_cohort(groupwise=True)): it refines every
subject against the study's mean, so its result does not depend on the order of the
manifest: the manifest permuted (the other group listed first), the template chosen by the
rule, the points agree to rounding (TOLERANCE of the RMS radius). The study says the chain
that ran and how far the mean moved in the last pass."""
import numpy as np
import pytest

import spharm_tools.core as sp
from spharm_tools.population import groupwise
from spharm_tools.population.synthetic import planted_bump_cohort

pytestmark = pytest.mark.slow  # a cohort run; see the development loop in README

TOLERANCE = 1e-6


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("groupwise")
    coh = planted_bump_cohort(tmp / "c", 5, level=3, seed=17)
    rows = coh.manifest.read_text().splitlines()
    (tmp / "c" / "permuted.csv").write_text("\n".join([rows[0]] + rows[:0:-1]) + "\n")
    out = {}
    for name, manifest in (("listed", coh.manifest), ("permuted", tmp / "c" / "permuted.csv")):
        sp.run_cohort(str(manifest), str(tmp / name), degree=10, level=2, workers=0,
                      progress=False, log=lambda m: None, groupwise=True)
        out[name] = sp.Study(str(tmp / name))
    sp.run_cohort(str(coh.manifest), str(tmp / "template"), degree=10, level=2, workers=0,
                  progress=False, log=lambda m: None)
    out["template"] = sp.Study(str(tmp / "template"))
    return out


def test_groupwise_does_not_depend_on_the_manifest_order(runs):
    a, b = runs["listed"], runs["permuted"]
    assert a.template()["source"] == b.template()["source"]
    ids = a.done
    assert sorted(ids) == sorted(b.done) and ids != b.done
    Pa = a.points()
    Pb = dict(zip(b.done, b.points()))
    Pb = np.stack([Pb[i] for i in ids])
    radius = np.sqrt(np.mean(np.sum((Pa - Pa.mean(axis=1, keepdims=True)) ** 2, axis=2)))
    assert np.abs(Pa - Pb).max() < TOLERANCE * radius


def test_groupwise_moves_the_points_and_says_so(runs):
    a, t = runs["listed"], runs["template"]
    tab = a.table()
    assert all(m.endswith("+refine+groupwise") for m in tab["method"])
    assert np.all(tab["groupwise_iterations"] >= 1)
    assert np.all(tab["groupwise_iterations"] <= groupwise.MAX_ITER)
    assert np.all(tab["groupwise_change"] > 0)
    assert np.all((tab["groupwise_converged"] == 1) == (tab["groupwise_change"] < groupwise.TOL))
    # the pass changed the correspondence (towards the mean: nearer it than before)
    Pg, Pt = a.points(), t.points()
    assert np.abs(Pg - Pt).max() > 1e-4
    spread = lambda P: np.mean(np.sum((P - P.mean(axis=0)) ** 2, axis=2))
    assert spread(Pg) < spread(Pt)
