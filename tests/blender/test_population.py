"""The population view in Blender (blender/population*.py): the mean shape with driven mode
keys and their sweep, the population morph and subject objects, group statistics as
attributes, colour attributes and a material, the panel's operators and the headless
`batch.py --study`. A small study is made here from numpy arrays (the Study API: points(),
sampling, table(), pca(), group_test()), so the oracles are plain numpy formulas."""
import math
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import bpy
import spharm_tools.core as sp
from spharm_tools import batch
from spharm_tools.blender import morph, population
from spharm_tools.errors import SpharmError
from spharm_tools.population import analyses, shape_model, view

from conftest import ROOT
from helpers import blender_env


@dataclass
class PCA:
    mean: np.ndarray
    modes: np.ndarray
    variance: np.ndarray
    explained: np.ndarray
    scores: np.ndarray


@dataclass
class GroupResult:
    statistic: np.ndarray
    p: np.ndarray
    p_fwe: np.ndarray
    p_fdr: np.ndarray
    effect: np.ndarray
    test: str = "hotelling"
    n_a: int = 4
    n_b: int = 4


class FakeStudy:
    """n subjects on icosphere(level): an ellipsoid with two random smooth modes; group b
    carries a bump. pca() is the plain SVD of the points; group_test() returns fixed fields
    (a smooth p map with its lowest values at the bump) recording how it was called."""

    def __init__(self, path, n=8, level=2, seed=1, bump=0.3, noise=0.02):
        rng = np.random.default_rng(seed)
        self.path = str(path)
        S, self.F = sp.icosphere(level)
        self.S = S
        base = S * np.array([2.0, 1.2, 1.0])
        fields = [S * S[:, [0]], S * (S[:, [2]] ** 2)]
        w = rng.normal(size=(n, 2)) * [0.3, 0.1]
        self.ids = [f"s{i:02d}" for i in range(n)]
        self.groups = np.array(["a", "b"] * n)[:n]
        bump = np.exp(-20 * np.sum((S - [1, 0, 0]) ** 2, axis=1))[:, None] * S * bump
        self.X = np.stack([base + w[i, 0] * fields[0] + w[i, 1] * fields[1]
                           + (self.groups[i] == "b") * bump for i in range(n)])
        self.X += rng.normal(scale=noise, size=self.X.shape)
        self.bump = bump
        self.calls = []

    subjects = property(lambda self: list(self.ids))
    sampling = property(lambda self: (self.S, self.F))

    def points(self):
        return self.X

    def template_points(self):
        return self.X[0] * 1.01

    def table(self):
        return {"id": np.array(self.ids), "group": self.groups}

    def pca(self, k=None, **options):
        n, P, _ = self.X.shape
        mean = self.X.mean(axis=0)
        U, s, Vt = np.linalg.svd((self.X - mean).reshape(n, -1), full_matrices=False)
        var = s ** 2 / (n - 1)
        return PCA(mean, Vt[:k].reshape(k, P, 3), var[:k], var[:k] / var.sum(), U[:, :k] * s[:k])

    def group_test(self, column, a, b, **options):
        self.calls.append((column, a, b, options))
        near = np.linalg.norm(self.bump, axis=1)
        p_fwe = np.clip(0.5 - 5 * near, 0.002, 1.0)
        return GroupResult(statistic=40 * near, p=p_fwe / 2, p_fwe=p_fwe, p_fdr=p_fwe / 1.5,
                    effect=self.bump.copy())


class StatsStudy(FakeStudy):
    """The same subjects with the real analyses in place of the fakes: an analyses.Analyses
    over them, held and delegated to as Study holds and delegates its own."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.analyses = analyses.Analyses(self)


for _name in ("mean", "pca", "group_test", "glm", "mixed", "classify", "regress",
              "test_procrustes", "test_shrinkage"):
    setattr(StatsStudy, _name, analyses.delegate(_name))


@pytest.fixture
def study(tmp_path):
    population._open.clear()
    return FakeStudy(tmp_path / "hippo")


def evaluated(obj):
    """Vertex positions of obj after shape keys and drivers (the depsgraph's result)."""
    bpy.context.view_layer.update()
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = ev.to_mesh()
    co = np.empty(3 * len(me.vertices), dtype=np.float32)
    me.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    return co.reshape(-1, 3).astype(np.float64)


def coords(obj):
    co = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
    obj.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def test_mean_with_driven_mode_keys_and_a_sweep(ctx, study):
    mean = population.load_study(study, k=3, subjects="none")
    pca = study.pca(3)
    assert mean.name == "hippo_mean" and len(mean.data.vertices) == 162
    assert np.abs(coords(mean) - pca.mean).max() < 1e-5
    keys = mean.data.shape_keys.key_blocks
    assert [k.name for k in keys] == ["Basis", "Mode 1", "Mode 2", "Mode 3"]
    assert all((k.slider_min, k.slider_max) == (-1, 1) for k in keys[1:])
    ui = mean.id_properties_ui("Mode 2 (sigma)").as_dict()
    assert (ui["min"], ui["max"]) == (-3, 3)
    sd = np.sqrt(pca.variance)
    # the property (in sigma) drives the key: both signs, against mean + s sd_k mode_k
    for k, s in ((2, -1.5), (3, 2.5)):
        population.set_mode(mean, k, s)
        want = pca.mean + s * sd[k - 1] * pca.modes[k - 1]
        assert np.abs(evaluated(mean) - want).max() < 1e-4 * np.abs(want).max()
        population.set_mode(mean, k, 0.0)
    # mode 1 is keyframed 0, +3, -3, 0 over the sweep frames
    (fc,) = population.mode_fcurves(mean)
    assert fc.data_path == '["Mode 1 (sigma)"]'
    assert [tuple(p.co) for p in fc.keyframe_points] == [(1, 0), (25, 3), (73, -3), (97, 0)]
    for frame, s in ((25, 3.0), (73, -3.0)):
        ctx.scene.frame_set(frame)
        want = pca.mean + s * sd[0] * pca.modes[0]
        assert np.abs(evaluated(mean) - want).max() < 1e-4 * np.abs(want).max()
    info = mean[population.STUDY_KEY]
    assert info["subjects"] == 8 and np.allclose(info["explained"], pca.explained)
    assert np.allclose(np.array(mean.data.attributes["spharm_sphere"].data[5].vector), study.S[5], atol=1e-6)


def test_modes_are_capped_at_subjects_minus_one(ctx, tmp_path):
    population._open.clear()
    small = FakeStudy(tmp_path / "small", n=3)
    mean = population.load_study(small, k=5, subjects="none")
    assert [k.name for k in mean.data.shape_keys.key_blocks[1:]] == ["Mode 1", "Mode 2"]


def test_subjects_as_population_morph_and_objects(ctx, study):
    mean = population.load_study(study, k=2, subjects="both", frames_per_subject=10)
    pm = bpy.data.objects["hippo_population"]
    assert [k.name for k in pm.data.shape_keys.key_blocks] == ["Basis"] + study.ids
    assert np.abs(coords(pm) - coords(mean)).max() < 1e-6  # Basis: the mean
    frames = list(pm[population.MORPH_KEY]["frames"])
    assert frames == list(range(1, 82, 10))
    assert morph.key_value_keyframes(pm, "s03") == [(1, 0), (31, 0), (41, 1), (51, 0)]
    for j in (0, 3, 7):  # at its frame, the morph is subject j
        ctx.scene.frame_set(frames[j + 1])
        assert np.abs(evaluated(pm) - study.X[j]).max() < 1e-4
    col = bpy.data.collections["hippo subjects"]
    names = [o.name for o in col.objects]
    assert names == ["hippo_template"] + study.ids
    assert np.abs(coords(col.objects["s05"]) - study.X[5]).max() < 1e-5
    assert len({tuple(o.location) for o in col.objects}) == len(names)  # laid out, not stacked
    assert (ctx.scene.frame_start, ctx.scene.frame_end) == (1, 97)


def test_group_statistics_as_attributes_material_and_legend(ctx, study, tmp_path):
    mean = population.load_study(study, k=2, subjects="none")
    population.group_test(mean, "group", "a", "b", n_perm=99)
    assert study.calls == [("group", "a", "b", {"n_perm": 99})]
    want = study.group_test("group", "a", "b")
    me = mean.data
    read = lambda name: np.array([d.value for d in me.attributes[name].data])  # noqa: E731
    assert np.allclose(read("spharm_p_fwe"), -np.log10(want.p_fwe), atol=1e-5)
    assert np.allclose(read("spharm_p_fdr"), -np.log10(want.p_fdr), atol=1e-5)
    assert np.allclose(read("spharm_statistic"), want.statistic, atol=1e-4)
    assert np.allclose(read("spharm_effect"), np.linalg.norm(want.effect, axis=1), atol=1e-5)
    # the colour attribute: grey where p_fwe >= 0.05, hot colours where below
    colours = np.array([d.color for d in me.color_attributes["spharm_p_fwe_color"].data])
    grey = view.srgb_to_linear(view.NOT_SIGNIFICANT)
    sig = want.p_fwe < 0.05
    assert 0 < sig.sum() < len(sig)
    assert np.allclose(colours[~sig, :3], grey, atol=1e-4)
    assert np.all(colours[sig, 0] > colours[sig, 2] + 0.3)  # red/yellow, not grey
    info = mean[population.TEST_KEY]
    assert info["significant_fwe"] == sig.sum() and info["column"] == "group"
    assert math.isclose(info["min_p_fwe"], want.p_fwe.min(), rel_tol=1e-9)
    # the material reads the attribute through Map Range and ColorRamp (shown: p_fwe)
    assert me.materials[0].name == "hippo_mean statistics"
    nodes = me.materials[0].node_tree.nodes
    assert nodes["SPHARM attribute"].attribute_name == "spharm_p_fwe"
    fmax = info["fields"]["p_fwe"]["vmax"]
    assert math.isclose(fmax, max(-np.log10(want.p_fwe.min()), -np.log10(want.p_fdr.min())), rel_tol=1e-6)
    assert math.isclose(nodes["SPHARM range"].inputs[2].default_value, fmax, rel_tol=1e-6)
    ramp = nodes["SPHARM ramp"].color_ramp
    cut = -math.log10(0.05) / fmax
    below, above = ramp.evaluate(cut - 0.01), ramp.evaluate(cut + 0.01)
    assert np.allclose(below[:3], grey, atol=1e-3) and above[0] > above[2] + 0.3
    assert me.color_attributes.active_color.name == "spharm_p_fwe_color"
    # switching from the panel's enum shows another field
    ctx.view_layer.objects.active = mean
    ctx.scene.spharm_population.show = "effect"
    assert nodes["SPHARM attribute"].attribute_name == "spharm_effect"
    assert me.color_attributes.active_color.name == "spharm_effect_color"
    ctx.scene.spharm_population.show = "none"
    assert me.materials[0] is None
    legend = population.write_legend(mean, "p_fwe", tmp_path / "legend.png")
    assert Path(legend).stat().st_size > 1000


def test_population_survives_save_and_reload(ctx, study, tmp_path):
    mean = population.load_study(study, k=2, subjects="keys")
    population.group_test(mean, "group", "a", "b")
    path = str(tmp_path / "pop.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    mean = bpy.data.objects["hippo_mean"]
    pca = study.pca(2)
    population.set_mode(mean, 2, 1.0)
    want = pca.mean + np.sqrt(pca.variance[1]) * pca.modes[1]
    assert np.abs(evaluated(mean) - want).max() < 1e-4 * np.abs(want).max()
    assert mean.data.materials[0].node_tree.nodes["SPHARM attribute"].attribute_name == "spharm_p_fwe"
    assert "spharm_p_fwe_color" in mean.data.color_attributes
    assert len(population.mode_fcurves(mean)) == 1


def test_refusals_leave_the_scene_alone(ctx, study, tmp_path):
    with pytest.raises(SpharmError, match="not a study folder"):
        population.load_study(str(tmp_path / "nowhere"))
    with pytest.raises(SpharmError, match="at least 1"):
        population.load_study(study, k=0)
    with pytest.raises(SpharmError, match="subjects must be one of"):
        population.load_study(study, subjects="grid")
    assert len(bpy.data.objects) == 0
    other = bpy.data.objects.new("plain", bpy.data.meshes.new("plain"))
    with pytest.raises(SpharmError, match="not a study's mean shape"):
        population.group_test(other, "group", "a", "b")
    mean = population.load_study(study, k=1, subjects="none")
    with pytest.raises(SpharmError, match="needs a Column"):
        population.group_test(mean, "group", "a", "")
    with pytest.raises(SpharmError, match="no statistic"):
        population.show_statistic(mean, "p_fwe")
    assert population.TEST_KEY not in mean


def test_panel_operators(ctx, study, tmp_path):
    s = ctx.scene.spharm_population
    s.study_path = str(tmp_path / "missing")
    with pytest.raises(RuntimeError, match="not a study folder"):  # reported as an error
        bpy.ops.spharm.load_study()
    mean = population.load_study(study, k=2, subjects="none")
    ctx.view_layer.objects.active = mean
    s.column, s.group_a, s.group_b, s.n_perm, s.statistic = "group", "a", "b", 50, "normal_t"
    assert bpy.ops.spharm.population_test() == {'FINISHED'}
    assert study.calls[-1] == ("group", "a", "b", {"statistic": "normal_t", "n_perm": 50, "covariates": ()})
    assert mean.data.materials[0].node_tree.nodes["SPHARM attribute"].attribute_name == "spharm_p_fwe"


def test_batch_study_writes_blend_and_renders(ctx, study, tmp_path, capsys):
    population.open_study(study)  # the reader batch.py opens by its folder
    out, renders = tmp_path / "pop.blend", tmp_path / "renders"
    argv = ["--study", study.path, "--stats", "group:a:b", "--n-perm", "20", "--output", str(out),
            "--renders", str(renders), "--resolution", "32", "24", "--samples", "1", "--modes", "2"]
    assert batch.main(argv) == 0
    text = capsys.readouterr().out
    assert "stats: group a (4) vs b (4)" in text
    assert study.calls == [("group", "a", "b", {"n_perm": 20})]
    assert "the study has 2 modes: no renders of mode 3" in text
    names = ["mean.png", "significance.png", "significance_legend.png"] + [
        f"mode{k}_{t}.png" for k in (1, 2) for t in ("m2", "0", "p2")]
    assert sorted(p.name for p in renders.iterdir()) == sorted(names)
    assert all((renders / n).stat().st_size > 0 for n in names)
    # a mode render differs from the mean's, the significance map from both
    px = {n: np.asarray(bpy.data.images.load(str(renders / n)).pixels[:]) for n in
          ("mean.png", "mode1_p2.png", "mode1_0.png", "significance.png")}
    assert np.abs(px["mode1_0.png"] - px["mean.png"]).max() < 1e-6
    assert np.abs(px["mode1_p2.png"] - px["mean.png"]).max() > 0.05
    assert np.abs(px["significance.png"] - px["mean.png"]).max() > 0.05
    bpy.ops.wm.open_mainfile(filepath=str(out))
    mean = bpy.data.objects["hippo_mean"]
    assert mean[population.TEST_KEY]["shown"] == "p_fwe"
    assert [k.name for k in bpy.data.objects["hippo_population"].data.shape_keys.key_blocks[1:]] == study.ids
    assert len(bpy.data.collections["hippo subjects"].objects) == 9


def test_report_renders_from_the_reports_own_test_settings(ctx, study, tmp_path, capsys):
    # The report's Blender command line carries every setting of its group test, so the
    # rendered significance map is the page's test, not the defaults.
    from types import SimpleNamespace
    from spharm_tools.population import report_renders
    population.open_study(study)
    test = SimpleNamespace(test="normal_t", n_perm=252, seed=7, procrustes="similarity", shrinkage=0.25)
    cmd = report_renders.blender_command("blender", study.path, "group", "a", "b", test, ("age", "site"), 0.01,
                                 tmp_path / "renders")
    argv = cmd[cmd.index("--") + 1:]
    argv = argv[:argv.index("--renders")] + ["--output", str(tmp_path / "r.blend"), "--modes", "1"]
    assert batch.main(argv) == 0
    assert study.calls == [("group", "a", "b", {"statistic": "normal_t", "n_perm": 252,
                                                "covariates": ("age", "site"), "seed": 7,
                                                "procrustes": "similarity", "shrinkage": 0.25})]
    assert "at p_fwe < 0.01" in capsys.readouterr().out


def test_batch_study_refuses_a_bad_stats_spec(ctx, study, tmp_path, capsys):
    population.open_study(study)
    assert batch.main(["--study", study.path, "--stats", "group:a", "--output", str(tmp_path / "x.blend")]) == 1
    assert "COLUMN:A:B" in capsys.readouterr().err
    assert not (tmp_path / "x.blend").exists()


def test_with_the_statistics_layer(ctx, tmp_path):
    population._open.clear()
    st = StatsStudy(tmp_path / "real", n=12, bump=1.0)
    mean = population.load_study(st, k=2, subjects="none")
    pca = shape_model.pca(st.points(), 2)
    assert np.abs(coords(mean) - pca.mean).max() < 1e-5
    population.set_mode(mean, 1, -2.0)
    want = pca.shape(0, -2.0)
    assert np.abs(evaluated(mean) - want).max() < 1e-4 * np.abs(want).max()
    test = population.group_test(mean, "group", "a", "b", n_perm=200, seed=3)
    fwe = np.array([d.value for d in mean.data.attributes["spharm_p_fwe"].data])
    assert np.allclose(fwe, -np.log10(test.p_fwe), atol=1e-5)
    bump = np.linalg.norm(st.bump, axis=1)
    significant = test.p_fwe < 0.05
    assert significant.any() and bump[significant].min() > 0.5  # at the planted bump only
    assert mean[population.TEST_KEY]["n_a"] == 6 and mean[population.TEST_KEY]["n_perm"] == test.n_perm


def test_a_written_render_gets_its_legend(ctx, study, tmp_path):
    """The add-on's render_write handler puts the shown statistic's colour bar beside each
    image Blender writes, and nothing beside a render that shows no statistic."""
    mean = population.load_study(study, k=1, subjects="none")
    population.group_test(mean, "group", "a", "b")
    scene = ctx.scene
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    scene.collection.objects.link(cam)
    scene.camera, cam.location, cam.rotation_euler = cam, (0, -8, 0), (math.pi / 2, 0, 0)
    scene.render.engine, scene.cycles.samples, scene.cycles.use_denoising = 'CYCLES', 1, False
    scene.render.resolution_x, scene.render.resolution_y = 16, 12
    scene.frame_start = scene.frame_end = 2
    scene.render.filepath = str(tmp_path / "frame_")
    bpy.ops.render.render(animation=True)
    assert (tmp_path / "frame_0002.png").is_file()
    assert (tmp_path / "frame_0002_legend.png").stat().st_size > 1000
    population.show_statistic(mean, None)
    scene.render.filepath = str(tmp_path / "plain.png")
    bpy.ops.render.render(write_still=True)
    assert (tmp_path / "plain.png").is_file() and not (tmp_path / "plain_legend.png").exists()


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("blender") is None, reason="needs Debian's blender")
@pytest.mark.skipif(bool(bpy.app.binary_path), reason="run from the bpy-module session only")
def test_batch_study_in_debian_blender_on_a_real_study(tmp_path):
    """The chain the report runs: a study made by run_cohort (5 generated subjects), read by
    Debian's Blender (its Python with zarr), PCA, group test and Cycles renders."""
    from spharm_tools.population import Study, run_cohort
    from spharm_tools.population.synthetic import make_cohort

    S, F = sp.icosphere(2)
    cohort = make_cohort(S * (1 + 0.3 * S[:, [0]] ** 2 + 0.2 * S[:, [2]]), F, tmp_path / "cohort", 5, seed=2)
    study = tmp_path / "study"
    summary = run_cohort(cohort.manifest, study, workers=0, degree=4, level=2, progress=False, log=lambda s: None)
    assert len(summary["done"]) == 5, summary["failed"]
    renders = tmp_path / "renders"
    run = subprocess.run(["blender", "-b", "--factory-startup", "--python-exit-code", "1", "--python",
                          str(ROOT / "addon" / "spharm_tools" / "batch.py"), "--", "--study", str(study),
                          "--stats", "group:a:b", "--n-perm", "50", "--modes", "1", "--renders",
                          str(renders), "--resolution", "32", "24", "--samples", "1"],
                         capture_output=True, text=True, timeout=300, env=blender_env())
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert "stats: group a (3) vs b (2)" in run.stdout
    names = ["mean.png", "mode1_m2.png", "mode1_0.png", "mode1_p2.png", "significance.png",
             "significance_legend.png"]
    assert sorted(p.name for p in renders.iterdir()) == sorted(names)
    assert all((renders / n).stat().st_size > 0 for n in names)
    assert (tmp_path / "study.blend").stat().st_size > 0  # the default output, beside the study
    assert len(Study(study).points()) == 5
