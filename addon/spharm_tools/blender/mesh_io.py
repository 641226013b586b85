"""Blender mesh objects <-> numpy arrays (foreach_get/set), point attributes, vertex groups.

Geometry is read from the object's own mesh data in object (local) space; modifiers are
ignored. n-gons are read through Blender's loop triangulation, so face indices of the core
are triangle indices; `tri_polygons` maps them back to Blender polygons.
"""
import re

import bmesh
import bpy
import numpy as np

from ..errors import SpharmError


def mesh_arrays(obj):
    """(V (N, 3) float64, F (M, 3) int64, tri_polygons (M,) int64) of a mesh object."""
    if obj is None or obj.type != 'MESH':
        raise TypeError(f"{getattr(obj, 'name', obj)!r} is not a mesh object")
    me = obj.data
    if obj.mode == 'EDIT':  # edit-mode changes live in the BMesh until flushed
        obj.update_from_editmode()
    V = np.empty(len(me.vertices) * 3, dtype=np.float64)
    me.vertices.foreach_get("co", V)
    me.calc_loop_triangles()
    F = np.empty(len(me.loop_triangles) * 3, dtype=np.int32)
    me.loop_triangles.foreach_get("vertices", F)
    P = np.empty(len(me.loop_triangles), dtype=np.int32)
    me.loop_triangles.foreach_get("polygon_index", P)
    return V.reshape(-1, 3), F.reshape(-1, 3).astype(np.int64), P.astype(np.int64)


def new_mesh_object(name, V, F, collection=None, smooth=True):
    """A new object with a new triangle mesh (V, F), smooth-shaded unless smooth=False, linked
    to `collection` (default: the scene's active collection). Returns the object."""
    V = np.asarray(V, dtype=np.float64).reshape(-1, 3)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(V))
    me.vertices.foreach_set("co", V.astype(np.float32).ravel())
    me.loops.add(3 * len(F))
    me.loops.foreach_set("vertex_index", F.astype(np.int32).ravel())
    me.polygons.add(len(F))
    me.polygons.foreach_set("loop_start", np.arange(0, 3 * len(F), 3, dtype=np.int32))
    if bpy.app.version < (4, 0, 0):  # 4.0 derives polygon sizes from the offsets
        me.polygons.foreach_set("loop_total", np.full(len(F), 3, dtype=np.int32))
    me.update(calc_edges=True)
    me.polygons.foreach_set("use_smooth", np.full(len(F), smooth, dtype=bool))
    obj = bpy.data.objects.new(name, me)
    (collection or bpy.context.collection).objects.link(obj)
    return obj


def set_coords(mesh, V):
    """Overwrite the vertex positions of `mesh` (same vertex count)."""
    mesh.vertices.foreach_set("co", np.asarray(V, dtype=np.float32).ravel())
    mesh.update()


def get_point_attribute(mesh, name):
    """(N, 3) float64 values of a FLOAT_VECTOR point attribute, or None if absent."""
    attr = mesh.attributes.get(name)
    if attr is None or attr.domain != 'POINT' or attr.data_type != 'FLOAT_VECTOR':
        return None
    out = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    attr.data.foreach_get("vector", out)
    return out.reshape(-1, 3).astype(np.float64)


def set_point_attribute(mesh, name, values):
    """Create or overwrite the FLOAT_VECTOR point attribute `name` with values (N, 3)."""
    values = np.asarray(values, dtype=np.float32).reshape(-1, 3)
    if len(values) != len(mesh.vertices):
        raise SpharmError(f"{len(values)} values for {len(mesh.vertices)} vertices")
    attr = mesh.attributes.get(name)
    if attr is not None and (attr.domain != 'POINT' or attr.data_type != 'FLOAT_VECTOR'):
        mesh.attributes.remove(attr)
        attr = None
    if attr is None:
        attr = mesh.attributes.new(name, 'FLOAT_VECTOR', 'POINT')
    attr.data.foreach_set("vector", values.ravel())


def vertex_groups(obj):
    """{group name: (vertex indices, weights)} of all groups, read in one pass (vertex-group
    weights have no foreach_get, and VertexGroup.weight raises for non-members)."""
    names = {g.index: g.name for g in obj.vertex_groups}
    members = {i: ([], []) for i in names}
    for v in obj.data.vertices:
        for g in v.groups:
            if g.group in members and g.weight > 0:
                members[g.group][0].append(v.index)
                members[g.group][1].append(g.weight)
    return {names[i]: (np.array(ix, dtype=np.int64), np.array(w)) for i, (ix, w) in members.items()}


def natural_key(name):
    """Sort key comparing runs of digits as numbers ("LM_2" before "LM_10")."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]


def landmark_groups(obj, prefix):
    """Landmark groups of `obj`: vertex groups whose name starts with `prefix`, in natural name
    order. Returns [(name, vertex indices, weights)]; empty groups are left out."""
    groups = vertex_groups(obj)
    names = sorted((n for n in groups if n.startswith(prefix) and len(groups[n][0])), key=natural_key)
    return [(n, *groups[n]) for n in names]


def select_elements(obj, vertices):
    """Select exactly the given vertices of `obj` in Edit Mode (vertex select), so a user sees
    where a defect is. Done through BMesh: writing edge selection with foreach_set crashes
    bpy 5.0."""
    view_layer = bpy.context.view_layer
    if view_layer.objects.get(obj.name) is None:
        raise SpharmError(f"{obj.name} is not in the view layer: it cannot enter Edit Mode")
    if obj.mode == 'EDIT':
        bpy.ops.object.mode_set(mode='OBJECT')
    for o in view_layer.objects:
        o.select_set(o == obj)
    view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.select_mode(type='VERT')
    bpy.ops.mesh.select_all(action='DESELECT')
    bm = bmesh.from_edit_mesh(obj.data)
    bm.verts.ensure_lookup_table()
    for i in np.asarray(vertices, dtype=np.int64):
        bm.verts[int(i)].select = True
    bm.select_flush_mode()
    bmesh.update_edit_mesh(obj.data)
