"""The statistics report (spharm_tools.population.report): plots and page without Blender, the
headless Blender command line it runs (checked with a stand-in executable that records its
arguments), and what the page says when Blender is missing or fails."""
import base64
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

import spharm_tools.core as sp
from spharm_tools.errors import SpharmError
from spharm_tools.population import analyses, report, report_renders
from study_stub import with_analyses

pytestmark = pytest.mark.slow  # see the development loop in README

# a 1 x 1 PNG, written by the stand-in Blender
PNG = base64.b64decode("iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8/5+hHgAHggJ/"
                       "PchI7wAAAABJRU5ErkJggg==")


@with_analyses
class PointStudy:
    """A study of 12 subjects on icosphere level 2, group b with a bump (points only)."""

    def __init__(self, path):
        self.path = path
        V, F = (np.asarray(a) for a in sp.icosphere(2))
        self.sampling = (V, F)
        rng = np.random.default_rng(0)
        X = V * np.array([2.0, 1.2, 0.8]) + rng.normal(scale=0.05, size=(12, len(V), 3))
        X[6:] += 0.4 * np.clip(V @ np.array([0.0, 0.0, 1.0]) - 0.6, 0, None)[:, None] * V
        self._X = X
        self._table = {"id": np.array([f"s{i}" for i in range(12)]),
                       "group": np.array(["ctl"] * 6 + ["pat"] * 6),
                       "site": np.array(["x", "y", "z"] * 4)}
        self.analyses = analyses.Analyses(self)

    def points(self):
        return self._X

    def coefficients(self, registered=True):
        raise AssertionError("the report works on points")

    def table(self):
        return self._table


def fake_blender(tmp_path, exit_code=0, write=True):
    """An executable standing in for Blender: records argv, writes the renders."""
    log = tmp_path / "argv.json"
    exe = tmp_path / "fake-blender"
    exe.write_text(f"""#!{sys.executable}
import json, sys, pathlib
json.dump(sys.argv[1:], open({str(log)!r}, "w"))
if {write!r}:
    out = pathlib.Path(sys.argv[sys.argv.index("--renders") + 1])
    for name in {report_renders.render_names()!r}:
        (out / name).write_bytes({PNG!r})
if {exit_code}:
    print("batch.py: error: unrecognized arguments: --study", file=sys.stderr)
sys.exit({exit_code})
""")
    exe.chmod(0o755)
    return exe, log


def test_report_without_blender(tmp_path):
    study = PointStudy(tmp_path / "study")
    out = tmp_path / "report"
    res = report.make_report(study, out, n_perm=200, blender="no-such-blender-here")
    page = res["html"].read_text()
    for name in ("scree.png", "scores.png", "null_max.png", "significance_map.png"):
        assert (out / name).stat().st_size > 1000
        assert f'src="{name}"' in page
    assert "is not on this machine" in page and res["renders"] == []
    assert (res["a"], res["b"]) == ("ctl", "pat")
    # the page's numbers are those of the study's own test
    test = study.group_test("group", "ctl", "pat", n_perm=200)
    assert res["significant_fwe"] == int((test.p_fwe < 0.05).sum()) > 0
    assert res["min_p_fwe"] == test.p_fwe.min()
    pca = study.pca()
    assert [m["explained"] for m in res["modes"]] == pytest.approx(pca.explained[:3].tolist())
    saved = json.loads((out / "report.json").read_text())
    assert saved["significant_fdr"] == res["significant_fdr"] == int((test.p_fdr < 0.05).sum())


def test_report_runs_blender_headless_with_the_documented_command(tmp_path):
    study = PointStudy(tmp_path / "study")
    exe, log = fake_blender(tmp_path)
    out = tmp_path / "report"
    res = report.make_report(study, out, n_perm=100, blender=str(exe))
    argv = json.loads(log.read_text())
    assert argv == ["-b", "--python-exit-code", "1", "--python", str(report_renders.BATCH), "--",
                    "--study", str(tmp_path / "study"), "--stats", "group:ctl:pat",
                    "--statistic", "hotelling", "--n-perm", "100", "--seed", "0", "--alpha", "0.05",
                    "--test-procrustes", "rigid", "--shrinkage", "0.0", "--renders", str(out / "renders")]
    assert report_renders.BATCH.name == "batch.py" and report_renders.BATCH.is_file()
    page = res["html"].read_text()
    names = report_renders.render_names()
    assert len(names) == 1 + 3 * 3 + 2 and res["notes"] == []
    for name in names:
        assert f'src="renders/{name}"' in page
    assert len(res["renders"]) == len(names)


def test_report_says_when_blender_fails(tmp_path):
    study = PointStudy(tmp_path / "study")
    exe, _ = fake_blender(tmp_path, exit_code=1, write=False)
    res = report.make_report(study, tmp_path / "report", n_perm=50, blender=str(exe),
                             a="pat", b="ctl")
    page = res["html"].read_text()
    assert "Blender failed (exit 1)" in page and "unrecognized arguments" in page
    assert "renders/mean.png" not in page
    assert (tmp_path / "report" / "scree.png").is_file()


def test_report_refusals(tmp_path):
    study = PointStudy(tmp_path / "study")
    with pytest.raises(SpharmError, match="'site' holds 3 values.*a= and b="):
        report.make_report(study, tmp_path / "r", column="site", renders=False)
    with pytest.raises(SpharmError, match="no column 'dx'"):
        report.make_report(study, tmp_path / "r", column="dx", renders=False)
    assert not os.path.exists(tmp_path / "r")          # nothing written on a refusal


def test_cli_forwards_the_report_options(monkeypatch):
    """`spharm-tools report` passes the options given, and only those (the others keep
    make_report's own defaults)."""
    from spharm_tools.population import cli

    seen = {}

    def record(study, out, **options):
        seen.update(study=study, out=out, options=options)

    monkeypatch.setattr(cli, "make_report", record)   # the name the CLI calls
    assert cli.main(["report", "S", "--out", "D", "--column", "dx", "--a", "ctl",
                     "--n-perm", "99", "--covariates", "age,sex", "--shrinkage", "0", "--no-renders"]) == 0
    assert seen == {"study": "S", "out": "D",
                    "options": {"column": "dx", "a": "ctl", "n_perm": 99, "shrinkage": 0.0,
                                "covariates": ("age", "sex"), "renders": False}}
    assert cli.main(["report", "S", "--out", "D"]) == 0
    assert seen["options"] == {}


def test_blender_child_keeps_its_own_python(tmp_path):
    """Launched from this interpreter (pyenv's in CI), Debian's Blender must still find its
    own Python's packages: the report's renders run in it (batch.py imports numpy)."""
    exe = shutil.which("blender")
    if exe is None:
        pytest.skip("no blender on PATH")
    run = subprocess.run([exe, "-b", "--factory-startup", "--python-exit-code", "1", "--python-expr",
                          "import numpy, sys; print('numpy from', numpy.__file__)"],
                         capture_output=True, text=True, timeout=300, env=report_renders.blender_env())
    assert run.returncode == 0, run.stdout[-600:] + run.stderr[-600:]
    assert "numpy from" in run.stdout
