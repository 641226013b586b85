"""The headless pipeline (addon/spharm_tools/batch.py) and the bundled example it runs on."""
import importlib.util
import json
import re
import shutil
import subprocess

import numpy as np
import pytest

import bpy
import spharm_tools.core as sp
from spharm_tools import batch
from spharm_tools.blender import morph, storage

from conftest import ROOT
from helpers import blender_env

pytestmark = pytest.mark.slow  # see the development loop in README

LANDMARKS = [0, 1500, 3000, 4500, 6000, 7500, 9000, 10000]  # shared vertex numbering


def fsaverage_args(data, tmp_path):
    """fsaverage5 white (template) and pial (individual): same vertex numbering, one sphere."""
    lm = tmp_path / "lm.json"
    lm.write_text(json.dumps({"landmark_vertices": LANDMARKS}))
    m, s = data / "meshes", str(data / "spheres" / "fsaverage5_sphere_lh.ply")
    return ["--template", str(m / "fsaverage5_white_lh.ply"), "--template-sphere", s,
            "--template-landmarks", str(lm), "--individual", str(m / "fsaverage5_pial_lh.ply"),
            "--individual-sphere", s, "--individual-landmarks", str(lm)]


def test_batch_on_mesh_files_writes_morph_and_render(ctx, data, tmp_path, capsys):
    out, png = tmp_path / "out.blend", tmp_path / "morph.png"
    argv = fsaverage_args(data, tmp_path) + [
        "--degree", "6", "--stages", "2", "--lod", "3", "--level", "2", "--register", "bstps",
        "--frames", "1", "20", "--output", str(out), "--render", str(png),
        "--resolution", "64", "48", "--samples", "1"]
    assert batch.main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    steps = [ln.split(":")[0] for ln in lines if re.match(r"[a-z]+: ", ln) and not ln.endswith("%")]
    assert steps == ["load", "check", "parameterize", "expand", "check", "parameterize", "expand",
                     "register", "reconstruct", "morph", "save", "render"]
    assert png.stat().st_size > 0
    bpy.ops.wm.open_mainfile(filepath=str(out))
    m = bpy.data.objects["morph_fsaverage5_white_lh_fsaverage5_pial_lh"]
    assert [k.name for k in m.data.shape_keys.key_blocks] == ["Basis", "L2", "L6"]
    assert morph.key_value_keyframes(m, "L6") == [(1, 0), (10, 0), (20, 1)]
    assert len(m.data.vertices) == 162
    assert m["spharm_morph"]["registered"] == 1
    assert len(bpy.data.objects["fsaverage5_pial_lh_L3"].data.vertices) == 162
    ind = bpy.data.objects["fsaverage5_pial_lh"]
    assert sorted(g.name for g in ind.vertex_groups) == [f"LM_{k:02d}" for k in range(1, 9)]
    assert storage.load_dict(ind.data, storage.REGISTRATION)["landmark_error_deg"] < 1


def test_batch_refuses_an_invalid_mesh(ctx, data, tmp_path, capsys):
    argv = fsaverage_args(data, tmp_path)[:6] + [
        "--individual", str(data / "invalid" / "neg_eight_genus2.ply"), "--proxy", "never",
        "--output", str(tmp_path / "x.blend")]
    assert batch.main(argv) == 1
    assert "genus" in capsys.readouterr().err
    assert not (tmp_path / "x.blend").exists()


@pytest.mark.skipif(shutil.which("blender") is None, reason="no blender executable on PATH")
def test_batch_command_line_exit_codes(tmp_path):
    cmd = ["blender", "--background", "--factory-startup", "--python-exit-code", "1",
           "--python", str(ROOT / "addon" / "spharm_tools" / "batch.py"), "--"]
    bad = subprocess.run(cmd + ["--blend", str(tmp_path / "missing.blend"), "--template", "a",
                                "--individual", "b", "--output", str(tmp_path / "o.blend")],
                         capture_output=True, text=True, timeout=120,
                         env=blender_env())
    assert bad.returncode == 1 and "error:" in bad.stderr


@pytest.mark.skipif(shutil.which("blender") is None, reason="no blender executable on PATH")
@pytest.mark.parametrize("first", ["multiprocessing", "spharm_tools.population.store"])
def test_a_script_using_the_population_layer_exits_cleanly(tmp_path, first):
    """Blender 3.x frees a --python script's __main__ namespace; multiprocessing (which zarr's
    codecs import) aliases __mp_main__ to it, and Blender crashed at exit (139) reading it,
    in whichever order the script imports them."""
    second = "multiprocessing" if first != "multiprocessing" else "spharm_tools.population.store"
    script = tmp_path / "uses_store.py"
    script.write_text(f"import sys\nsys.path.insert(0, {str(ROOT / 'addon')!r})\n"
                      f"import {first}\nimport {second}\nprint('imported')\n")
    run = subprocess.run(["blender", "--background", "--factory-startup", "--python-exit-code", "1",
                          "--python", str(script)], capture_output=True, text=True, timeout=120,
                         env=blender_env())
    assert "imported" in run.stdout
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]


def load_example_builder():
    spec = importlib.util.spec_from_file_location("make_example", ROOT / "blend_examples" / "make_example.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_bundled_example_is_a_valid_pair(ctx):
    tpl, ind = load_example_builder().make_pair(template_level=3, individual_level=3)
    for obj in (tpl, ind):
        V = np.array([v.co for v in obj.data.vertices])
        F = np.array([p.vertices[:] for p in obj.data.polygons])
        sp.check_mesh(V, F)
        assert storage.load_dict(obj.data, storage.QUALITY)["flipped"] == 0
        assert [g.name for g in obj.vertex_groups] == [f"LM_{k:02d}" for k in range(1, 9)]
