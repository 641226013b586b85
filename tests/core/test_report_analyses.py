"""The report's analysis sections (population.report): regression, GLM, mixed model and
classification each get a section, a figure and facts in report.json equal to the Study
methods' own results; Blender is asked for the regression's renders."""
import json
import sys

import numpy as np
import pytest

import spharm_tools.core as sp
from spharm_tools.population import report
from study_stub import ArrayStudy
from spharm_tools.population.view import RENDER_PERCENTILES


def aging_study():
    """16 subjects on icosphere level 2 scaled by age, a bump in group pat, two per subject."""
    V, F = (np.asarray(a) for a in sp.icosphere(2))
    rng = np.random.default_rng(0)
    n = 16
    age = rng.uniform(55, 85, n)
    X = V * np.array([2.0, 1.2, 0.8]) * (1 + 0.01 * (age - 70))[:, None, None]
    X = X + rng.normal(scale=0.02, size=(n, len(V), 3))
    X[8:] += 0.3 * np.clip(V[:, 2] - 0.6, 0, None)[:, None] * V
    study = ArrayStudy(X, {"id": np.array([f"s{i}" for i in range(n)]),
                           "group": np.array(["ctl"] * 8 + ["pat"] * 8), "age": age,
                           "subject": np.array([f"p{i // 2}" for i in range(n)])}, F)
    study.sampling = (V, F)
    return study


@pytest.mark.slow  # see the development loop in README
def test_analysis_sections(tmp_path):
    pytest.importorskip("sklearn")
    study = aging_study()
    study.path = tmp_path / "study"
    exe = tmp_path / "fake-blender"
    log = tmp_path / "argv.json"
    exe.write_text(f"#!{sys.executable}\nimport json, sys\njson.dump(sys.argv[1:], open({str(log)!r}, 'w'))\n")
    exe.chmod(0o755)
    res = report.make_report(study, tmp_path / "r", n_perm=20, blender=str(exe), regress="age",
                             glm="age", classify="lda", mixed=("age", "subject"))
    argv = json.loads(log.read_text())
    assert argv[argv.index("--regress") + 1] == "age"
    facts = json.loads((tmp_path / "r" / "report.json").read_text())["analyses"]
    assert set(facts) == {"regress age", "glm age", "mixed age", "classify group"}
    at = np.percentile(study.table()["age"], RENDER_PERCENTILES)
    assert facts["regress age"]["values"] == pytest.approx(list(at))
    shapes = study.regress("age", at)
    assert facts["regress age"]["max_displacement_p10_p90"] == pytest.approx(
        np.linalg.norm(shapes[-1] - shapes[0], axis=1).max())
    glm = study.glm("age", n_perm=20)
    assert facts["glm age"]["significant_fwe"] == int((glm.p_fwe < 0.05).sum())
    cl = study.classify("group", "ctl", "pat", n_perm=20)
    assert facts["classify group"]["accuracy"] == cl.accuracy
    assert facts["classify group"]["p_value"] == cl.p_value
    page = res["html"].read_text()
    for text in ("Shape against age", "GLM: age", "Repeated measures: age", "Classification: ctl vs pat"):
        assert text in page
    for fig in ("regression.png", "classification.png"):
        assert (tmp_path / "r" / fig).stat().st_size > 0
    assert "Blender wrote no" in " ".join(res["notes"])       # the stand-in rendered nothing
