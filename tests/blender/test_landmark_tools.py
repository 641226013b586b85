"""Landmark tools in Edit Mode (add, remove, list, jump, match, overlay) and the one-click
morph of the selected pair, driven through their operators."""
from types import SimpleNamespace

import numpy as np
import pytest

import bpy
from spharm_tools.blender import landmarks, mesh_io, storage

from helpers import activate, blob, coords


def edit_select(obj, vertices):
    """Edit Mode on obj with exactly `vertices` selected."""
    mesh_io.select_elements(obj, vertices)
    assert obj.mode == 'EDIT'


def members(obj, name):
    if obj.mode == 'EDIT':
        obj.update_from_editmode()
    return mesh_io.vertex_groups(obj)[name][0].tolist()


def test_add_numbers_on_from_the_highest(ctx):
    obj = activate(blob("b", level=2))
    edit_select(obj, [5])
    assert bpy.ops.spharm.landmark_add() == {'FINISHED'}
    edit_select(obj, [7])
    bpy.ops.spharm.landmark_add()
    assert obj.mode == 'EDIT'  # the user stays in Edit Mode
    assert members(obj, "LM_01") == [5] and members(obj, "LM_02") == [7]
    obj.vertex_groups.new(name="LM_09")
    edit_select(obj, [11])
    bpy.ops.spharm.landmark_add()
    assert members(obj, "LM_10") == [11]
    edit_select(obj, [12, 13])
    bpy.ops.spharm.landmark_add(name="nose_tip")
    assert members(obj, "nose_tip") == [12, 13]
    assert obj.vertex_groups.active.name == "nose_tip"


def test_add_refuses_no_selection_and_a_taken_name(ctx):
    obj = activate(blob("b", level=2))
    edit_select(obj, [])
    with pytest.raises(RuntimeError, match="select the landmark's vertex"):
        bpy.ops.spharm.landmark_add()
    edit_select(obj, [3])
    bpy.ops.spharm.landmark_add(name="LM_01")
    with pytest.raises(RuntimeError, match="already has a vertex group 'LM_01'"):
        bpy.ops.spharm.landmark_add(name="LM_01")
    assert [g.name for g in obj.vertex_groups] == ["LM_01"]


def test_remove_only_landmarks(ctx):
    obj = activate(blob("b", level=2, landmarks=3))
    obj.vertex_groups.active_index = obj.vertex_groups["LM_02"].index
    assert bpy.ops.spharm.landmark_remove() == {'FINISHED'}
    assert [g.name for g in obj.vertex_groups] == ["LM_01", "LM_03"]
    obj.vertex_groups.new(name="weights")
    obj.vertex_groups.active_index = obj.vertex_groups["weights"].index
    with pytest.raises(RuntimeError, match="pick a landmark"):
        bpy.ops.spharm.landmark_remove()
    assert "weights" in obj.vertex_groups


def test_list_shows_landmarks_in_natural_order(ctx):
    obj = activate(blob("b", level=2))
    for name in ("LM_10", "other", "LM_2", "LM_1"):
        obj.vertex_groups.new(name=name)
    ul = SimpleNamespace(bitflag_filter_item=1 << 30)  # UIList.bitflag_filter_item, an RNA constant
    flags, order = landmarks.SPHARM_UL_landmarks.filter_items(ul, ctx, obj, "vertex_groups")
    assert [bool(f) for f in flags] == [True, False, True, True]
    shown = sorted((order[i], g.name) for i, g in enumerate(obj.vertex_groups) if flags[i])
    assert [n for _, n in shown] == ["LM_1", "LM_2", "LM_10"]


def test_jump_selects_the_landmark(ctx):
    obj = activate(blob("b", level=2, landmarks=4))
    obj.vertex_groups.active_index = obj.vertex_groups["LM_03"].index
    assert bpy.ops.spharm.landmark_jump() == {'FINISHED'}
    assert obj.mode == 'EDIT'
    bpy.ops.object.mode_set(mode='OBJECT')
    assert [v.index for v in obj.data.vertices if v.select] == members(obj, "LM_03")


def test_match_lists_names_on_one_side(ctx):
    tpl = blob("tpl", level=2, landmarks=3)
    ind = activate(blob("ind", level=2, landmarks=2))
    ind.vertex_groups.new(name="LM_99").add([0], 1.0, 'REPLACE')
    s = ctx.scene.spharm
    s.template = tpl
    assert bpy.ops.spharm.landmark_match() == {'FINISHED'}
    assert s.landmark_mismatch == "only on tpl: LM_03; only on ind: LM_99"
    tpl.vertex_groups["LM_03"].name = "LM_99"
    bpy.ops.spharm.landmark_match()
    assert s.landmark_mismatch == ""


def test_overlay_draws_the_landmarks_of_both(ctx):
    tpl = blob("tpl", level=2, landmarks=2)
    ind = activate(blob("ind", level=2, landmarks=3))
    ind.location = (2.0, 0.0, 0.0)
    ctx.view_layer.update()
    s = ctx.scene.spharm
    s.template = tpl
    s.show_landmarks = True
    assert landmarks.overlay_shown()
    pts = landmarks._overlay["points"]
    assert [n for n, _, _ in pts] == ["LM_01", "LM_02", "LM_03", "LM_01", "LM_02"]
    V = coords(ind)
    k = members(ind, "LM_03")[0]
    assert np.allclose(pts[2][1], V[k] + [2.0, 0.0, 0.0], atol=1e-6)  # world position
    assert pts[0][2] != pts[3][2]  # individual and template in their own colours
    s.show_landmarks = False
    assert not landmarks.overlay_shown()


def selected_pair(ctx, landmarks_ind=8, mapped=True):
    tpl = blob("tpl", a=0.3, landmarks=8)
    ind = blob("ind", a=0.6, b=-0.1, landmarks=landmarks_ind)
    if not mapped:
        for o in (tpl, ind):
            o.data.attributes.remove(o.data.attributes[storage.SPHERE])
    ctx.view_layer.update()  # bases for the new objects, so that they can be selected
    for o in ctx.view_layer.objects:
        o.select_set(o in (tpl, ind))
    ctx.view_layer.objects.active = tpl
    s = ctx.scene.spharm
    s.degree, s.reg_method, s.ico_level, s.frame_end = 6, "bstps", 2, 30
    return tpl, ind


@pytest.mark.parametrize("mapped", [True, False])
def test_morph_selected_runs_the_whole_chain(ctx, mapped):
    tpl, ind = selected_pair(ctx, mapped=mapped)
    before = coords(tpl), coords(ind)
    assert bpy.ops.spharm.morph_selected() == {'FINISHED'}
    m = ctx.active_object
    assert m.name == "morph_tpl_ind" and m["spharm_morph"]["registered"] == 1
    assert [k.name for k in m.data.shape_keys.key_blocks] == ["Basis", "L6"]
    assert storage.load_coefficients(tpl.data)[1]["degree"] == 6
    info = storage.load_dict(ind.data, storage.REGISTRATION)
    assert info["template"] == "tpl" and info["method"] == "bstps" and info["landmarks"] == 8
    assert storage.load_sphere(tpl.data) is not None and storage.load_sphere(ind.data) is not None
    if not mapped:
        assert storage.load_dict(ind.data, storage.QUALITY)["flipped"] == 0
    assert all(np.array_equal(a, b) for a, b in zip(before, (coords(tpl), coords(ind))))


def test_morph_selected_failing_leaves_both_as_they_were(ctx):
    tpl, ind = selected_pair(ctx)
    ind.vertex_groups["LM_04"].name = "LM_44"
    n = len(bpy.data.objects)
    with pytest.raises(RuntimeError, match="landmark names differ"):
        bpy.ops.spharm.morph_selected()
    assert len(bpy.data.objects) == n
    assert storage.COEFFS not in tpl.data  # the template's expansion was rolled back
    assert storage.SPHERE_REGISTERED not in ind.data.attributes


def test_morph_selected_needs_two_meshes(ctx):
    tpl = activate(blob("tpl", level=2))
    assert not bpy.ops.spharm.morph_selected.poll()
