"""The landmark chain keeps the refinement (issue 22): a generated cohort with landmarks and a
planted bump (synthetic.planted_bump_cohort, landmarks carried through the vertex shuffle)
through run_cohort's default chain, R-HSTPS then the refinement with the landmarks held. The
group test finds the bump with nothing significant far from it, the study says which chain
ran, and every subject's landmarks stay within the stated tolerance after the refinement."""
import numpy as np
import pytest

import spharm_tools.core as sp
from spharm_tools.population.synthetic import planted_bump_cohort

pytestmark = pytest.mark.slow  # a cohort run; see the development loop in README

# the held landmarks' largest angle after the refinement (rad); correspondence.LANDMARK_WEIGHT
LANDMARK_TOLERANCE = 2e-3


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("landmark_chain")
    coh = planted_bump_cohort(tmp / "c", 8, level=3, landmarks=8, seed=16)
    sp.run_cohort(str(coh.manifest), str(tmp / "study"), template="s00", degree=12, level=3,
                  workers=0, progress=False, log=lambda m: None)
    return coh, sp.Study(str(tmp / "study"))


def test_landmark_chain_finds_the_bump_and_nothing_far(cohort):
    coh, study = cohort
    t = study.table()
    assert set(t["method"]) == {"r-hstps+refine"}
    assert np.all(t["landmark_residual"] < LANDMARK_TOLERANCE)
    assert np.all(t["refine_rms_after"] < t["refine_rms_before"])
    _, where, _ = coh.truth(study)
    res = study.group_test("group", "a", "b", n_perm=1000)
    n, dice, far = coh.score(where, res.p_fwe < 0.05)
    assert far == 0
    assert dice >= 0.7
