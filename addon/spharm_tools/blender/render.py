"""The render rig of the headless scripts (batch.py and population_batch.py): a camera
framing an object, a sun and a plain world (setup_render), and a strip of rendered frames
side by side in one PNG (render_strip)."""
from pathlib import Path

import bpy
import numpy as np
from mathutils import Vector

from ..errors import SpharmError
from . import mesh_io


def setup_render(scene, obj, args):
    """Camera framing obj, a sun, a plain world; the chosen engine at the chosen size."""
    M = np.array(obj.matrix_world)
    P = np.vstack([np.array([k.co for k in kb.data]) for kb in obj.data.shape_keys.key_blocks]
                  if obj.data.shape_keys else [mesh_io.mesh_arrays(obj)[0]])
    P = P @ M[:3, :3].T + M[:3, 3]
    lo, hi = P.min(axis=0), P.max(axis=0)
    centre, size = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    cam = bpy.data.objects.new("SPHARM camera", bpy.data.cameras.new("SPHARM camera"))
    scene.collection.objects.link(cam)
    direction = np.array([0.9, -1.6, 0.7]) / np.linalg.norm([0.9, -1.6, 0.7])
    cam.location = centre + direction * size * 1.4
    cam.rotation_euler = _look_rotation(direction)
    scene.camera = cam
    mat = bpy.data.materials.new("SPHARM surface")
    mat.diffuse_color = (0.35, 0.55, 0.8, 1.0)  # Workbench
    if mat.node_tree is None:  # Blender 5 materials always have nodes
        mat.use_nodes = True
    bsdf = mat.node_tree.nodes.get("Principled BSDF")
    if bsdf is not None:
        bsdf.inputs["Base Color"].default_value = (0.35, 0.55, 0.8, 1.0)
    obj.data.materials.append(mat)
    sun = bpy.data.objects.new("SPHARM sun", bpy.data.lights.new("SPHARM sun", 'SUN'))
    sun.data.energy = 4.0
    sun.rotation_euler = _look_rotation(np.array([0.5, -0.3, 1.0]))
    scene.collection.objects.link(sun)
    if scene.world is None:
        scene.world = bpy.data.worlds.new("SPHARM world")
    scene.world.color = (0.05, 0.05, 0.06)
    r = scene.render
    r.resolution_x, r.resolution_y, r.resolution_percentage = *args.resolution, 100
    r.image_settings.file_format = 'PNG'
    if args.engine == "CYCLES":
        r.engine = 'CYCLES'
        scene.cycles.samples = args.samples
        scene.cycles.use_denoising = False  # Debian's Blender has no OpenImageDenoise
        scene.cycles.device = 'CPU'
    else:
        r.engine = 'BLENDER_WORKBENCH'


def _look_rotation(back):
    """Euler rotation turning an object's +Z towards `back` (its -Z looks the other way)."""
    return Vector(back).to_track_quat('Z', 'Y').to_euler()


def render_strip(scene, frames, path):
    """Render each frame and write them side by side as one PNG; checks the file exists
    (Blender exits 0 even when rendering fails)."""
    tiles = []
    for f in frames:
        scene.frame_set(f)
        bpy.ops.render.render()
        result = bpy.data.images["Render Result"]
        tmp = str(Path(path).with_suffix(f".frame{f}.png"))
        result.save_render(filepath=tmp)
        img = bpy.data.images.load(tmp)
        px = np.empty(img.size[0] * img.size[1] * 4, dtype=np.float32)
        img.pixels.foreach_get(px)
        tiles.append(px.reshape(img.size[1], img.size[0], 4))
        bpy.data.images.remove(img)
        Path(tmp).unlink()
    strip = np.concatenate(tiles, axis=1)
    out = bpy.data.images.new("SPHARM strip", strip.shape[1], strip.shape[0], alpha=True)
    out.pixels.foreach_set(strip.ravel())
    out.filepath_raw, out.file_format = str(path), 'PNG'
    out.save()
    if not Path(path).is_file() or Path(path).stat().st_size == 0:
        raise SpharmError(f"rendering wrote no image at {path}")
