"""Render a grid of meshes side by side into one PNG (Blender, headless, Workbench).

    xvfb-run -a -s "-screen 0 1600x900x24" blender -b --factory-startup --python-exit-code 1 \
        --python bench/figures/render.py -- PANELS.npz OUT.png

PANELS.npz (written by bench/figures/make_figures.py) holds:
  rows, cols          the grid size; cell_px (optional): pixels per cell (default 360)
  title               optional text above the grid
  V<i>, F<i>          panel i's vertices (view frame: x right, y up, z towards the viewer)
                      and triangles; the panel is centred and scaled to fit its cell
  C<i>                optional per-vertex RGB in [0, 1] (default light grey)
  P<i>                optional points (same frame) drawn as small blue balls (landmarks)
  cell<i>             (row, col) of panel i; label<i>: text under it
  flat                optional: flat shading (facets visible, for sampling meshes)
Panels are numbered 0, 1, ... without gaps.
"""
import sys

import bpy
import numpy as np

GREY = (0.8, 0.8, 0.8)
BLUE = (0.1, 0.25, 0.95)
CELL = 1.0      # cell width in scene units
LABEL_H = 0.16  # room under each panel for its label


def to_scene(X):
    """View frame (x right, y up, z to the viewer) -> Blender (camera looks along +y)."""
    return np.stack([X[:, 0], -X[:, 2], X[:, 1]], axis=1)


def add_mesh(name, V, F, rgb, smooth=True):
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(V))
    me.vertices.foreach_set("co", np.ascontiguousarray(V, dtype=np.float32).ravel())
    me.loops.add(3 * len(F))
    me.loops.foreach_set("vertex_index", np.ascontiguousarray(F, dtype=np.int32).ravel())
    me.polygons.add(len(F))
    me.polygons.foreach_set("loop_start", np.arange(0, 3 * len(F), 3, dtype=np.int32))
    me.polygons.foreach_set("loop_total", np.full(len(F), 3, dtype=np.int32))
    me.polygons.foreach_set("use_smooth", np.full(len(F), smooth, dtype=bool))
    me.update(calc_edges=True)
    rgba = np.ones((len(V), 4), dtype=np.float32)
    rgba[:, :3] = rgb
    col = me.color_attributes.new("Col", "FLOAT_COLOR", "POINT")
    col.data.foreach_set("color", rgba.ravel())
    me.color_attributes.active_color = col
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def ball(radius):
    """A small icosphere (vertices, faces) for landmark markers."""
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2, radius=radius)
    ob = bpy.context.active_object
    V = np.array([v.co[:] for v in ob.data.vertices])
    F = np.array([p.vertices[:] for p in ob.data.polygons])
    bpy.data.objects.remove(ob)
    return V, F


def add_text(name, text, x, z, size):
    cu = bpy.data.curves.new(name, "FONT")
    cu.body = text
    cu.size = size
    cu.align_x = "CENTER"
    cu.align_y = "CENTER"
    tmp = bpy.data.objects.new(name + "_tmp", cu)
    bpy.context.scene.collection.objects.link(tmp)
    tmp.rotation_euler = (np.pi / 2, 0, 0)  # face the camera
    bpy.context.view_layer.update()
    me = bpy.data.meshes.new_from_object(tmp.evaluated_get(bpy.context.evaluated_depsgraph_get()))
    bpy.data.objects.remove(tmp)
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    ob.rotation_euler = (np.pi / 2, 0, 0)
    ob.location = (x, -0.6, z)
    col = me.color_attributes.new("Col", "FLOAT_COLOR", "POINT")
    col.data.foreach_set("color", np.tile([0.05, 0.05, 0.05, 1.0], len(me.vertices)).astype(np.float32))
    return ob


def main():
    argv = sys.argv[sys.argv.index("--") + 1:]
    d = np.load(argv[0], allow_pickle=False)
    rows, cols = int(d["rows"]), int(d["cols"])
    px = int(d["cell_px"]) if "cell_px" in d else 360
    title = str(d["title"]) if "title" in d else ""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    row_h = CELL + LABEL_H
    top = 0.18 if title else 0.0
    i = 0
    bV, bF = ball(0.018)
    while f"V{i}" in d:
        V, F = d[f"V{i}"].astype(float), d[f"F{i}"]
        r, c = (int(v) for v in d[f"cell{i}"])
        lo, hi = V.min(axis=0), V.max(axis=0)
        centre, scale = (lo + hi) / 2, 0.9 * CELL / max(hi[0] - lo[0], hi[1] - lo[1])
        off = np.array([c * CELL + CELL / 2, -(r * row_h + CELL / 2 + top), 0.0])  # view frame
        place = lambda X: to_scene((X - centre) * scale + off)
        rgb = d[f"C{i}"] if f"C{i}" in d else np.tile(GREY, (len(V), 1))
        add_mesh(f"panel{i}", place(V), F, rgb, smooth="flat" not in d)
        if f"P{i}" in d:
            P = place(d[f"P{i}"].astype(float))
            for k, p in enumerate(P):
                # nudge each marker towards the camera so it sits on the visible surface
                add_mesh(f"lm{i}_{k}", bV + p + np.array([0, -0.02, 0]), bF, np.tile(BLUE, (len(bV), 1)))
        if f"label{i}" in d:
            add_text(f"label{i}", str(d[f"label{i}"]), off[0], -(r * row_h + CELL + LABEL_H / 2 + top), 0.055)
        i += 1
    if title:
        add_text("title", title, cols * CELL / 2, -top / 2, 0.075)

    width, height = cols * CELL, rows * row_h + top
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    scene.collection.objects.link(cam)
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = max(width, height)
    cam.location = (width / 2, -10, -height / 2)
    cam.rotation_euler = (np.pi / 2, 0, 0)
    scene.camera = cam
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.display.shading.light = "STUDIO"
    scene.display.shading.color_type = "VERTEX"
    scene.display.shading.show_specular_highlight = False
    scene.view_settings.view_transform = "Standard"
    scene.world = bpy.data.worlds.new("w")
    scene.world.color = (1, 1, 1)  # Workbench renders the world colour as the background
    scene.render.film_transparent = False
    scene.render.resolution_x = int(round(px * width / CELL))
    scene.render.resolution_y = int(round(px * height / CELL))
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"
    scene.render.image_settings.compression = 100
    scene.render.filepath = argv[1]
    bpy.ops.render.render(write_still=True)


main()
