"""The analyses in Blender (blender/population.py, population_ui.py): a regression's
trajectory object whose slider, named after the column, shows the fitted shape at its value
(oracle: Study.regress at that value), keyframed as a sweep; a classification's direction
key and scores; a GLM's and a mixed model's maps and keys; the panel's operator."""
import numpy as np
import pytest

import bpy
from spharm_tools.blender import morph, population
from spharm_tools.population import analyses, view

from test_population import StatsStudy, coords, evaluated


class AgeStudy(StatsStudy):
    """StatsStudy's subjects with an age that scales them, and two scans per subject."""

    def __init__(self, path, n=12):
        super().__init__(path, n=n, bump=1.0)
        self.analyses = analyses.Analyses(self, procrustes="none")
        rng = np.random.default_rng(4)
        self.age = rng.uniform(55, 85, n)
        self.X = self.X * (1 + 0.01 * (self.age[:, None, None] - 70))
        self.subject = np.array([f"p{i // 2}" for i in range(n)])

    def table(self):
        return {"id": np.array(self.ids), "group": self.groups, "age": self.age,
                "subject": self.subject}


@pytest.fixture
def age_study(tmp_path):
    population._open.clear()
    return AgeStudy(tmp_path / "aging")


def test_trajectory_slider_shows_the_fitted_shape(ctx, age_study):
    mean = population.load_study(age_study, k=2, subjects="none")
    job = population.RegressJob(mean, "age", label="age (years)")
    traj = job.finish(job.run())
    at = view.trajectory_values(age_study.age)
    assert traj["age (years)"] == pytest.approx(at[0])
    keys = [k.name for k in traj.data.shape_keys.key_blocks]
    assert keys == ["Basis"] + [view.trajectory_key("age (years)", a) for a in at[1:]]
    for value in (at[0], 0.5 * (at[1] + at[2]), 71.3, at[-1]):
        population.set_trajectory(traj, value)
        want = age_study.regress("age", [value])[0]
        assert np.abs(evaluated(traj) - want).max() < 1e-4 * np.abs(want).max(), value
    fc = [f for f in morph.fcurves(traj) if f.data_path == '["age (years)"]']
    assert len(fc) == 1
    values = [k.co[1] for k in fc[0].keyframe_points]
    assert values == pytest.approx([at[0], at[-1], at[0]])
    info = population.analyses(mean)["trajectory age"]
    assert info["object"] == traj.name and info["values"] == pytest.approx(list(at))


def test_trajectory_expressions_are_the_linear_interpolation():
    at = [50.0, 60.0, 75.0, 90.0]
    for v in (50.0, 55.0, 60.0, 70.0, 89.0, 90.0):
        w = [eval(e, {"min": min, "max": max}, {"v": v}) for e in view.trajectory_expressions(at)]
        assert sum(w) == pytest.approx(1.0)
        assert np.dot(w, at) == pytest.approx(v)


@pytest.mark.slow  # 9-13 s: many mixed-model fits
def test_glm_and_mixed_maps_and_keys(ctx, age_study):
    mean = population.load_study(age_study, k=2, subjects="none")
    job = population.LinearModelJob(mean, "age", "glm", n_perm=99)
    test = job.finish(job.run())
    fwe = np.array([d.value for d in mean.data.attributes["spharm_p_fwe"].data])
    assert np.allclose(fwe, -np.log10(test.p_fwe), atol=1e-5)
    assert "spharm_effect_size" in mean.data.attributes and test.regressor == "age"
    assert population.field(mean, "effect").label == "|displacement per unit of age|"
    job = population.LinearModelJob(mean, "age", "mixed", n_perm=49, subject="subject")
    test = job.finish(job.run())
    name = population.rate_name("age")
    kb = mean.data.shape_keys.key_blocks[name]
    span = np.ptp(age_study.age)
    base = coords(mean)
    co = np.empty(3 * len(base), dtype=np.float32)
    kb.data.foreach_get("co", co)
    assert np.abs(co.reshape(-1, 3) - base - span * test.effect).max() < 1e-4 * np.abs(base).max()
    assert set(population.analyses(mean)) == {"glm age", "mixed age"}


@pytest.mark.slow  # 1.4 s
def test_classification_direction_key_and_scores(ctx, age_study):
    pytest.importorskip("sklearn")
    mean = population.load_study(age_study, k=2, subjects="none")
    job = population.ClassifyJob(mean, "group", "a", "b", method="lda", n_perm=19)
    res = job.run()
    kb = job.finish(res)
    assert kb.name == "LDA direction"
    prop = population.direction_property("lda")
    mean[prop] = 2.0
    want = coords(mean) + 2.0 * res.direction_sd * res.direction
    assert np.abs(evaluated(mean) - want).max() < 1e-4 * np.abs(want).max()
    info = population.analyses(mean)["classify group"]
    assert info["accuracy"] == pytest.approx(res.accuracy) and len(info["scores"]) == 12


def test_panel_runs_an_analysis(ctx, age_study):
    from spharm_tools.blender import population_ui

    mean = population.load_study(age_study, k=2, subjects="none")
    s = bpy.context.scene.spharm_population
    s.analysis, s.variable, s.label = "regress", "age", "age (years)"
    job = population_ui.analysis_job(mean, s)
    obj = job.finish(job.run())
    assert obj["spharm_trajectory"]["label"] == "age (years)"
    line = population_ui.analysis_line("trajectory age", population.analyses(mean)["trajectory age"])
    assert obj.name in line


@pytest.mark.slow  # see the development loop in README
def test_batch_regress_glm_classify_renders(ctx, age_study, tmp_path, capsys):
    from spharm_tools import batch

    pytest.importorskip("sklearn")
    population.open_study(age_study)
    out, renders = tmp_path / "aging.blend", tmp_path / "renders"
    argv = ["--study", age_study.path, "--regress", "age", "--regress-label", "age (years)",
            "--glm", "age", "--classify", "group:a:b", "--n-perm", "19", "--subjects", "none",
            "--output", str(out), "--renders", str(renders), "--resolution", "32", "24",
            "--samples", "1", "--modes", "1"]
    assert batch.main(argv) == 0
    text = capsys.readouterr().out
    assert "regress: aging_age (years): slider 'age (years)'" in text
    assert "glm: age:" in text and "classify: group a vs b, lda: accuracy" in text
    names = {f"regress_p{q}.png" for q in view.RENDER_PERCENTILES} | {"significance.png"}
    assert names <= {p.name for p in renders.iterdir()}
    px = {n: np.asarray(bpy.data.images.load(str(renders / n)).pixels[:]) for n in
          ("regress_p10.png", "regress_p90.png")}
    assert np.abs(px["regress_p10.png"] - px["regress_p90.png"]).max() > 0.02
    bpy.ops.wm.open_mainfile(filepath=str(out))
    mean = bpy.data.objects["aging_mean"]
    assert set(population.analyses(mean)) == {"trajectory age", "glm age", "classify group"}
    assert "LDA direction" in mean.data.shape_keys.key_blocks
