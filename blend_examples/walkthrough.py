"""The screenshots of docs/blender.md's walk-through, taken in Blender's real UI as a user would
go: install the zip, import two meshes, check them, place landmarks, match them, Morph
Selected, look at the morph, render it. Run by scripts/docs_screenshots.sh (Xvfb, a fresh
profile, an empty .blend so no splash):

    xvfb-run -a -s "-screen 0 1400x1300x24" blender --enable-event-simulate EMPTY.blend \
        --python blend_examples/walkthrough.py -- --zip dist/spharm_tools-0.1.0-linux_x64.zip \
        --meshes FOLDER --out docs/walkthrough
The two meshes are the bundled example's creatures (make_example.py), written as PLY files
first by `blender -b --python walkthrough.py -- --prepare --meshes FOLDER`; the landmarks are
placed with the panel's + button on the vertices make_example picks.
"""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import bpy
from mathutils import Euler

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from ui_shots import box_of, guarded, shoot, show_tab, smaller, view3d  # noqa: E402

argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
p = argparse.ArgumentParser()
p.add_argument("--zip", help="the packaged add-on (scripts/package_extension.sh)")
p.add_argument("--prepare", action="store_true", help="only write the meshes (blender -b)")
p.add_argument("--meshes", required=True, help="folder for the two PLY files")
p.add_argument("--out", help="folder of the screenshots")
p.add_argument("--degree", type=int, default=20)
p.add_argument("--panel", help="also this PNG: the whole panel at the end (docs/panel.png)")
args = p.parse_args(argv)
OUT = Path(args.out or ".").resolve()


def area(kind, window=None):
    window = window or bpy.context.window_manager.windows[0]
    return next(a for a in window.screen.areas if a.type == kind)


def region(a, kind):
    return next(r for r in a.regions if r.type == kind)


def override():
    window, a, r = view3d()
    return bpy.context.temp_override(window=window, area=a, region=r)


def activate(obj, *others):
    for o in bpy.context.view_layer.objects:
        o.select_set(o == obj or o in others)
    bpy.context.view_layer.objects.active = obj


def frame_all(space):
    """View All, a little farther: the sidebar covers the view's right edge."""
    with override():
        bpy.ops.view3d.view_all()
    space.region_3d.view_distance *= 1.3


def wait(seconds):
    """Ticks of the UI for `seconds` (redraws happen in between)."""
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        yield


def write_meshes():
    """--prepare (blender -b): the example's template and individual as PLY files in
    --meshes, and landmarks.json: each one's landmark positions, in order."""
    sys.path.insert(0, str(HERE.parent / "addon"))
    import make_example
    from spharm_tools.blender import mesh_io
    import spharm_tools.core as sp

    bpy.ops.wm.read_homefile(use_empty=True)
    landmarks = {}
    for obj in make_example.make_pair(radial_maps=False):
        V, F, _ = mesh_io.mesh_arrays(obj)
        sp.save_mesh(Path(args.meshes) / f"{obj.name}.ply", V, F)
        groups = mesh_io.vertex_groups(obj)
        landmarks[obj.name] = [V[groups[g][0][0]].tolist() for g in sorted(groups)]
    (Path(args.meshes) / "landmarks.json").write_text(json.dumps(landmarks))


def install():
    """Step 1: Preferences > Add-ons > Install..., tick the add-on; shot of the Preferences."""
    import addon_utils

    bpy.context.preferences.use_preferences_save = False  # the session's profile is thrown away
    bpy.ops.preferences.addon_install(filepath=str(Path(args.zip).resolve()))
    addon_utils.enable("spharm_tools", default_set=True)
    for mod in addon_utils.modules():  # the list's own module records: its entry opened, as a click does
        if mod.__name__ == "spharm_tools":
            addon_utils.module_bl_info(mod)["show_expanded"] = True
    bpy.context.preferences.active_section = 'ADDONS'
    bpy.context.window_manager.addon_search = "SPHARM"
    with override():
        bpy.ops.screen.userpref_show()
    yield from wait(2)
    prefs = bpy.context.window_manager.windows[-1]
    for a in prefs.screen.areas:
        a.tag_redraw()
    yield from wait(2)
    shoot(OUT / "install.png", prefs)
    with bpy.context.temp_override(window=prefs):
        bpy.ops.wm.window_close()
    yield


def place_landmarks(obj, points):
    """Steps 3-4: in Edit Mode, each landmark's vertex selected, then the + of the list."""
    import bmesh

    activate(obj)
    with override():
        bpy.ops.object.mode_set(mode='EDIT')
    V = np.array([v.co for v in obj.data.vertices])
    for point in points:
        bm = bmesh.from_edit_mesh(obj.data)
        for v in bm.verts:
            v.select_set(False)
        bm.verts.ensure_lookup_table()
        bm.verts[int(np.argmin(np.linalg.norm(V - point, axis=1)))].select_set(True)
        bmesh.update_edit_mesh(obj.data)
        with override():
            assert bpy.ops.spharm.landmark_add() == {'FINISHED'}
        yield


def steps():
    window, a3d, _ = view3d()
    sidebar = region(a3d, 'UI')
    landmarks = json.loads((Path(args.meshes) / "landmarks.json").read_text())
    yield from install()
    s = bpy.context.scene.spharm

    # Steps 2-3: File > Import > Stanford (.ply), twice; Check Mesh on each.
    for name in ("template", "individual"):
        with override():
            bpy.ops.import_mesh.ply(filepath=str(Path(args.meshes) / f"{name}.ply"))
    tpl, ind = bpy.data.objects["template"], bpy.data.objects["individual"]
    ind.location.x = 6.0
    space = a3d.spaces.active
    space.show_region_ui = True
    space.overlay.show_floor = space.overlay.show_axis_x = space.overlay.show_axis_y = False
    space.region_3d.view_rotation = Euler((np.radians(70), 0, np.radians(10))).to_quaternion()
    show_tab(window, sidebar, "SPHARM")
    for obj in (tpl, ind):
        activate(obj)
        with override():
            bpy.ops.spharm.check_mesh()
    frame_all(space)
    yield from wait(2)
    shoot(OUT / "import.png", window, box_of(a3d))

    # Steps 4-5: landmarks on both; shown, with the template picked, on both.
    for obj in (tpl, ind):
        yield from place_landmarks(obj, landmarks[obj.name])
        with override():
            bpy.ops.object.mode_set(mode='OBJECT')
    activate(ind)
    s.template, s.show_landmarks = tpl, True
    yield from wait(2)
    shoot(OUT / "landmarks.png", window, box_of(a3d))

    # Step 6: Match Landmarks.
    with override():
        bpy.ops.spharm.landmark_match()
    yield from wait(2)
    shoot(OUT / "match.png", window, box_of(sidebar))

    # Step 7: the individual selected, the template active: Morph Selected, its progress.
    activate(tpl, ind)
    s.degree = args.degree
    with override():
        assert bpy.ops.spharm.morph_selected('INVOKE_DEFAULT') == {'RUNNING_MODAL'}
    job = bpy.context.window_manager.spharm_job
    shot = False
    while job.running:
        if not shot and job.progress > 0.1:
            yield from wait(1)
            # down to the status bar (a global area of the window, below the timeline)
            shoot(OUT / "running.png", window, (a3d.x, 0, a3d.width, a3d.y + a3d.height))
            shot = True
        yield
    morph = next(o for o in bpy.data.objects if "spharm_morph" in o)

    # Step 8: the morph half-way, beside the two meshes.
    scene = bpy.context.scene
    frames = list(morph["spharm_morph"]["frames"])
    morph.location.x = -6.0
    activate(tpl)
    scene.frame_set((frames[0] + frames[-1]) // 2)
    frame_all(space)
    yield from wait(2)
    shoot(OUT / "morph.png", window, box_of(a3d, area('DOPESHEET_EDITOR')))
    if args.panel:  # the whole panel, on the registered individual
        activate(ind)
        yield from wait(2)
        shoot(args.panel, window, box_of(sidebar))

    # Step 9: camera, light, F12 on a few frames.
    import importlib
    batch = importlib.import_module("spharm_tools.batch")
    for o in (tpl, ind):
        o.hide_render = True
    morph.location.x = 0.0
    bpy.context.view_layer.update()  # setup_render frames the morph by its matrix_world
    batch.setup_render(scene, morph, argparse.Namespace(resolution=(320, 240), engine="WORKBENCH", samples=1))
    batch.render_strip(scene, np.linspace(frames[0], frames[-1], 4).round().astype(int).tolist(),
                       OUT / "render.png")
    smaller(OUT / "render.png")
    bpy.ops.wm.quit_blender()


def tick(it=steps()):
    try:
        next(it)
        return 0.2
    except StopIteration:
        return None


if args.prepare:
    write_meshes()
else:
    OUT.mkdir(parents=True, exist_ok=True)
    bpy.app.timers.register(guarded(tick), first_interval=1.0)
