"""Steps 5 and 6: landmark vertex groups, registration to a template, and the shape-key morph
with its keyframes."""
import numpy as np
import pytest

import bpy
import spharm_tools.core as sp
from spharm_tools.blender import api, morph, storage

from helpers import activate, blob, coords


def expanded_pair(ctx, degree=8, landmarks=6, **ind):
    tpl = blob("tpl", a=0.3, landmarks=landmarks)
    ind = blob("ind", a=0.6, b=-0.1, landmarks=landmarks, **ind)
    s = ctx.scene.spharm
    s.degree, s.template = degree, tpl
    for obj in (tpl, ind):
        activate(obj)
        bpy.ops.spharm.expand()
    activate(ind)
    return tpl, ind


def test_landmark_naming_rule(ctx):
    obj = blob("b", level=2)
    for name in ("LM_10", "LM_2", "other", "LM_1", "LM_empty"):
        g = obj.vertex_groups.new(name=name)
        if name != "LM_empty":
            g.add([len(obj.vertex_groups)], 1.0, 'REPLACE')
    assert api.landmarks(obj) == ["LM_1", "LM_2", "LM_10"]  # prefix, natural order, no empties
    assert api.landmarks(obj, prefix="oth") == ["other"]


def test_morph_shape_keys_and_keyframes(ctx):
    tpl, ind = expanded_pair(ctx)
    s = ctx.scene.spharm
    s.sampling, s.ico_level, s.frame_start, s.frame_end, s.morph_degrees = "icosphere", 3, 1, 31, "2, 4"
    before = coords(tpl), coords(ind)
    assert bpy.ops.spharm.morph() == {'FINISHED'}
    m = ctx.active_object
    keys = m.data.shape_keys.key_blocks
    assert [k.name for k in keys] == ["Basis", "L2", "L4", "L8"]
    assert len(m.data.vertices) == 642
    assert morph.key_value_keyframes(m, "L2") == [(1, 0), (11, 1), (21, 0)]
    assert morph.key_value_keyframes(m, "L4") == [(1, 0), (11, 0), (21, 1), (31, 0)]
    assert morph.key_value_keyframes(m, "L8") == [(1, 0), (21, 0), (31, 1)]
    # Basis is the template and the last key the individual, on the same sampling mesh
    S2, _ = sp.icosphere(3)
    Ct, _ = storage.load_coefficients(tpl.data)
    Ci, _ = storage.load_coefficients(ind.data)
    co = lambda kb: np.array([v.co for v in kb.data])  # noqa: E731
    assert np.abs(co(keys["Basis"]) - sp.reconstruct(Ct, S2)).max() < 1e-5
    assert np.abs(co(keys["L8"]) - sp.reconstruct(Ci, S2)).max() < 1e-5
    mixed = Ct.copy()
    mixed[:9] = Ci[:9]  # degrees 0..2 from the individual
    assert np.abs(co(keys["L2"]) - sp.reconstruct(mixed, S2)).max() < 1e-5
    # the animation drives the values
    for frame, values in ((1, (0, 0, 0)), (21, (0, 1, 0)), (31, (0, 0, 1))):
        ctx.scene.frame_set(frame)
        assert [round(keys[n].value, 6) for n in ("L2", "L4", "L8")] == list(values)
    assert (ctx.scene.frame_start, ctx.scene.frame_end) == (1, 31)
    assert all(np.array_equal(a, b) for a, b in zip(before, (coords(tpl), coords(ind))))


def test_morph_survives_save_and_reload(ctx, tmp_path):
    expanded_pair(ctx, degree=4)
    ctx.scene.spharm.ico_level = 2
    bpy.ops.spharm.morph()
    path = str(tmp_path / "morph.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    m = bpy.data.objects["morph_tpl_ind"]
    assert [k.name for k in m.data.shape_keys.key_blocks] == ["Basis", "L4"]
    assert morph.key_value_keyframes(m, "L4") == [(1, 0), (60, 1)]


def test_morph_without_template_or_coefficients_is_refused(ctx):
    tpl, ind = expanded_pair(ctx, degree=4)
    ctx.scene.spharm.template = None
    n = len(bpy.data.objects)
    with pytest.raises(RuntimeError, match="pick a Template"):
        bpy.ops.spharm.morph()
    ctx.scene.spharm.template = tpl
    del ind.data[storage.COEFFS]
    with pytest.raises(RuntimeError, match="Expand it first"):
        bpy.ops.spharm.morph()
    assert len(bpy.data.objects) == n


def test_register_needs_matching_landmarks(ctx):
    tpl, ind = expanded_pair(ctx, degree=4)
    ind.vertex_groups["LM_03"].name = "LM_99"
    with pytest.raises(RuntimeError, match="landmark names differ.*LM_99"):
        bpy.ops.spharm.register()
    assert storage.SPHERE_REGISTERED not in ind.data.attributes


@pytest.mark.parametrize("method", ["object", "bstps", "r-hstps"])
def test_register_then_morph(ctx, method):
    """The individual's map is rotated against the template's: registration must bring its
    landmarks back onto the template's on the sphere; the morph then uses registered data."""
    c, s_ = np.cos(0.4), np.sin(0.4)
    R = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]])
    tpl, ind = expanded_pair(ctx, degree=6, landmarks=12, rotate=R)
    S_before = storage.load_sphere(ind.data)
    ctx.scene.spharm.reg_method = method
    assert bpy.ops.spharm.register() == {'FINISHED'}
    info = storage.load_dict(ind.data, storage.REGISTRATION)
    assert info["template"] == "tpl" and info["landmarks"] == 12
    S_reg = storage.load_sphere(ind.data, storage.SPHERE_REGISTERED)
    assert np.abs(np.linalg.norm(S_reg, axis=1) - 1).max() < 1e-5
    assert np.array_equal(storage.load_sphere(ind.data), S_before)  # the map it started from
    if method != "object":
        gi = {n: ix[0] for n, ix, _ in api.mesh_io.landmark_groups(ind, "LM_")}
        gt = {n: ix[0] for n, ix, _ in api.mesh_io.landmark_groups(tpl, "LM_")}
        St = storage.load_sphere(tpl.data)
        err = [np.degrees(np.arccos(np.clip(S_reg[gi[n]] @ St[gt[n]], -1, 1))) for n in gi]
        assert max(err) < 2.0
        assert any(k.startswith("cost_") for k in info)
    C_reg, meta = storage.load_coefficients(ind.data, storage.COEFFS_REGISTERED)
    assert meta["degree"] == 6
    ctx.scene.spharm.ico_level = 2
    bpy.ops.spharm.morph()
    assert ctx.active_object["spharm_morph"]["registered"] == 1


def test_reconstruction_keeps_landmarks_and_registers_again(ctx):
    """Every step works on its results: a reconstruction of the individual carries its
    landmarks, its map and coefficients, and registers to the template like the original."""
    tpl, ind = expanded_pair(ctx, degree=6, landmarks=12)
    ctx.scene.spharm.ico_level = 3
    bpy.ops.spharm.reconstruct()
    rec = ctx.active_object
    assert api.landmarks(rec) == api.landmarks(ind)
    S_ind, S_rec = storage.load_sphere(ind.data), storage.load_sphere(rec.data)
    for name, ix, _ in api.mesh_io.landmark_groups(rec, "LM_"):
        orig = ind.vertex_groups[name].index
        v = next(v.index for v in ind.data.vertices if any(g.group == orig for g in v.groups))
        assert S_rec[ix[0]] @ S_ind[v] > np.cos(np.radians(10))  # the nearest of 642 points
    ctx.scene.spharm.reg_method = "bstps"
    assert bpy.ops.spharm.register() == {'FINISHED'}
    assert storage.load_dict(rec.data, storage.REGISTRATION)["landmarks"] == 12
