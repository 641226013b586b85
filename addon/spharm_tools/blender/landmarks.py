"""Landmark tools: landmarks are vertex groups named with the panel's prefix (see
api.landmarks). Add one from the selected vertices in Edit Mode, remove it, list the
object's landmarks (select, rename by double-click, jump to), compare the template's and the
individual's names, and draw them in the viewport as labelled points.

The drawing is a viewport overlay (no objects added to the user's scene); its positions are
computed when the landmarks change through these tools or the overlay is switched on, not on
every redraw.
"""
import re

import bmesh
import bpy
import numpy as np

from .. import core as sp
from ..errors import SpharmError
from . import mesh_io


def _prefix(context):
    return context.scene.spharm.landmark_prefix


def next_name(obj, prefix):
    """The next free `<prefix>nn` name of obj: one past the highest number in use, two digits
    at least (LM_01, LM_02, ..., LM_10)."""
    used = [int(m.group(1)) for g in obj.vertex_groups
            if (m := re.fullmatch(re.escape(prefix) + r"(\d+)", g.name))]
    return f"{prefix}{max(used, default=0) + 1:02d}"


def selected_vertices(obj):
    """Indices of the selected vertices of obj (its edit mesh in Edit Mode)."""
    if obj.mode == 'EDIT':
        bm = bmesh.from_edit_mesh(obj.data)
        return [v.index for v in bm.verts if v.select]
    sel = np.zeros(len(obj.data.vertices), dtype=bool)
    obj.data.vertices.foreach_get("select", sel)
    return np.flatnonzero(sel).tolist()


def add_landmark(obj, vertices, name):
    """A vertex group `name` holding `vertices` (weight 1); in Edit Mode through the edit
    mesh's deform layer, so the user stays in Edit Mode."""
    if not len(vertices):
        raise SpharmError("select the landmark's vertex first (Edit Mode, vertex select)")
    if obj.vertex_groups.get(name) is not None:
        raise SpharmError(f"{obj.name} already has a vertex group {name!r}: pick another name")
    group = obj.vertex_groups.new(name=name)
    if obj.mode == 'EDIT':
        bm = bmesh.from_edit_mesh(obj.data)
        layer = bm.verts.layers.deform.verify()
        bm.verts.ensure_lookup_table()
        for i in vertices:
            bm.verts[i][layer][group.index] = 1.0
        bmesh.update_edit_mesh(obj.data)
    else:
        group.add([int(i) for i in vertices], 1.0, 'REPLACE')
    obj.vertex_groups.active_index = group.index
    return group


def landmark_names(obj, prefix):
    """Landmark names of obj in natural order, up to date in Edit Mode too."""
    if obj.mode == 'EDIT':
        obj.update_from_editmode()
    return [n for n, _, _ in mesh_io.landmark_groups(obj, prefix)]


def match(tpl, ind, prefix):
    """(only on tpl, only on ind): landmark names found on one side only, in natural order."""
    a, b = landmark_names(tpl, prefix), landmark_names(ind, prefix)
    return [n for n in a if n not in b], [n for n in b if n not in a]


def positions(obj, prefix):
    """[(name, world position)] of obj's landmarks (weighted mean of each group)."""
    if obj.mode == 'EDIT':
        obj.update_from_editmode()
    groups = mesh_io.landmark_groups(obj, prefix)
    if not groups:
        return []
    V = mesh_io.mesh_arrays(obj)[0]
    P = sp.landmark_points(V, [(ix, w) for _, ix, w in groups], names=[n for n, _, _ in groups])
    M = np.array(obj.matrix_world)
    W = P @ M[:3, :3].T + M[:3, 3]
    return [(n, tuple(p)) for (n, _, _), p in zip(groups, W)]


# --- operators ----------------------------------------------------------------------------

class _LandmarkOp:
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == 'MESH'

    def active_landmark(self, context):
        """The landmark picked in the list (the active vertex group), or None, reported."""
        group = context.active_object.vertex_groups.active
        if group is None or not group.name.startswith(_prefix(context)):
            self.report({'ERROR'}, f"pick a landmark (a group named {_prefix(context)}...) in the list")
            return None
        return group


class SPHARM_OT_landmark_add(_LandmarkOp, bpy.types.Operator):
    """Make a landmark of the selected vertex (Edit Mode): a vertex group named the next
    free prefix number, or the name given"""
    bl_idname = "spharm.landmark_add"
    bl_label = "Add Landmark"

    name: bpy.props.StringProperty(name="Name", default="",
                                   description="Landmark name; empty: the next free prefix number (LM_01, LM_02, ...)")

    def execute(self, context):
        obj = context.active_object
        name = self.name.strip() or next_name(obj, _prefix(context))
        try:
            add_landmark(obj, selected_vertices(obj), name)
        except SpharmError as e:
            self.report({'ERROR'}, str(e))
            return {'CANCELLED'}
        refresh_overlay(context)
        self.report({'INFO'}, f"landmark {name} added")
        return {'FINISHED'}


class SPHARM_OT_landmark_remove(_LandmarkOp, bpy.types.Operator):
    """Remove the active landmark (the vertex group selected in the list)"""
    bl_idname = "spharm.landmark_remove"
    bl_label = "Remove Landmark"

    def execute(self, context):
        group = self.active_landmark(context)
        if group is None:
            return {'CANCELLED'}
        name = group.name
        context.active_object.vertex_groups.remove(group)
        refresh_overlay(context)
        self.report({'INFO'}, f"landmark {name} removed")
        return {'FINISHED'}


class SPHARM_OT_landmark_jump(_LandmarkOp, bpy.types.Operator):
    """Select the active landmark's vertices in Edit Mode and frame them in the view"""
    bl_idname = "spharm.landmark_jump"
    bl_label = "Jump to Landmark"

    def execute(self, context):
        obj, group = context.active_object, self.active_landmark(context)
        if group is None:
            return {'CANCELLED'}
        if obj.mode == 'EDIT':
            obj.update_from_editmode()
        ix = mesh_io.vertex_groups(obj)[group.name][0]
        mesh_io.select_elements(obj, ix)
        if context.area is not None and context.area.type == 'VIEW_3D':
            bpy.ops.view3d.view_selected()
        self.report({'INFO'}, f"{group.name}: vertex {', '.join(map(str, ix[:5]))}")
        return {'FINISHED'}


class SPHARM_OT_landmark_match(_LandmarkOp, bpy.types.Operator):
    """Compare the landmark names of the template and the active object (individual); lists
    the names found on one side only"""
    bl_idname = "spharm.landmark_match"
    bl_label = "Match Landmarks"
    bl_options = {'REGISTER'}

    def execute(self, context):
        s, ind = context.scene.spharm, context.active_object
        if s.template is None or s.template == ind:
            self.report({'ERROR'}, "pick a Template object other than the active object")
            return {'CANCELLED'}
        only_t, only_i = match(s.template, ind, s.landmark_prefix)
        s.landmark_mismatch = "; ".join(
            f"only on {o.name}: {', '.join(n)}" for o, n in ((s.template, only_t), (ind, only_i)) if n)
        if s.landmark_mismatch:
            self.report({'WARNING'}, s.landmark_mismatch)
        else:
            n = len(landmark_names(ind, s.landmark_prefix))
            self.report({'INFO'}, f"{n} landmarks, the same names on {s.template.name} and {ind.name}")
        return {'FINISHED'}


class SPHARM_UL_landmarks(bpy.types.UIList):
    """The active object's landmark groups; double-click renames, the active row is the
    object's active vertex group."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        row = layout.row(align=True)
        row.prop(item, "name", text="", emboss=False, icon='EMPTY_SINGLE_ARROW')

    def filter_items(self, context, data, propname):
        groups = getattr(data, propname)
        prefix = _prefix(context)
        flags = [self.bitflag_filter_item if g.name.startswith(prefix) else 0 for g in groups]
        order = bpy.types.UI_UL_list.sort_items_helper(
            [(i, g.name) for i, g in enumerate(groups)], key=lambda t: mesh_io.natural_key(t[1]))
        return flags, order


# --- the overlay --------------------------------------------------------------------------

_overlay = {"handlers": [], "points": []}


def overlay_points(context):
    """[(name, world position, colour)] the overlay draws: the active object's landmarks and
    the template's, each in its own colour."""
    s, out = context.scene.spharm, []
    shown = [(context.active_object, (1.0, 0.55, 0.1, 1.0))]
    if s.template is not None and s.template != context.active_object:
        shown.append((s.template, (0.2, 0.7, 1.0, 1.0)))
    for obj, colour in shown:
        if obj is not None and obj.type == 'MESH':
            out += [(n, p, colour) for n, p in positions(obj, s.landmark_prefix)]
    return out


def refresh_overlay(context):
    if _overlay["handlers"]:
        _overlay["points"] = overlay_points(context)


def _draw_points():
    import gpu  # drawing modules: used only when a viewport draws the overlay
    from gpu_extras.batch import batch_for_shader

    pts = _overlay["points"]
    if not pts:
        return
    name = 'UNIFORM_COLOR' if bpy.app.version >= (4, 0, 0) else '3D_UNIFORM_COLOR'
    shader = gpu.shader.from_builtin(name)
    gpu.state.point_size_set(9.0)
    gpu.state.depth_test_set('NONE')
    for colour in {c for _, _, c in pts}:
        batch = batch_for_shader(shader, 'POINTS', {"pos": [p for _, p, c in pts if c == colour]})
        shader.uniform_float("color", colour)
        batch.draw(shader)
    gpu.state.point_size_set(1.0)


def _draw_labels():
    import blf  # (as gpu above)
    from bpy_extras.view3d_utils import location_3d_to_region_2d

    region, rv3d = bpy.context.region, bpy.context.region_data
    if rv3d is None:
        return
    blf.size(0, 13) if bpy.app.version >= (4, 0, 0) else blf.size(0, 13, 72)
    for name, p, colour in _overlay["points"]:
        xy = location_3d_to_region_2d(region, rv3d, p)
        if xy is not None:
            blf.color(0, *colour)
            blf.position(0, xy[0] + 6, xy[1] + 6, 0)
            blf.draw(0, name)


def set_overlay(context, show):
    """Add or remove the viewport draw handlers of the landmark overlay."""
    for h, kind in _overlay["handlers"]:
        bpy.types.SpaceView3D.draw_handler_remove(h, kind)
    _overlay["handlers"], _overlay["points"] = [], []
    if show:
        _overlay["handlers"] = [
            (bpy.types.SpaceView3D.draw_handler_add(_draw_points, (), 'WINDOW', 'POST_VIEW'), 'WINDOW'),
            (bpy.types.SpaceView3D.draw_handler_add(_draw_labels, (), 'WINDOW', 'POST_PIXEL'), 'WINDOW')]
        _overlay["points"] = overlay_points(context)
    for area in context.screen.areas if context.screen else ():
        if area.type == 'VIEW_3D':
            area.tag_redraw()


def overlay_shown():
    return bool(_overlay["handlers"])


classes = (SPHARM_OT_landmark_add, SPHARM_OT_landmark_remove, SPHARM_OT_landmark_jump,
           SPHARM_OT_landmark_match, SPHARM_UL_landmarks)


def unregister_overlay():
    for h, kind in _overlay["handlers"]:
        bpy.types.SpaceView3D.draw_handler_remove(h, kind)
    _overlay["handlers"], _overlay["points"] = [], []
