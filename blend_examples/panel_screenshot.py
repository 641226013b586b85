"""Screenshot of the SPHARM sidebar in Blender's real UI at its default width (docs/panel.png).

Needs a display: run under Xvfb on a machine without one, on a .blend the demo wrote (a file
given on the command line also keeps the splash screen away). Blender 3.x has no Python access
to the sidebar's active tab, so the script clicks it with a simulated event, which needs
--enable-event-simulate:

    xvfb-run -a -s "-screen 0 1600x1400x24" blender --enable-event-simulate out/morph.blend \
        --python blend_examples/panel_screenshot.py -- --output docs/panel.png
"""
import argparse
import sys
from pathlib import Path

import bpy

sys.path[:0] = [str(Path(__file__).resolve().parents[1] / "addon"), str(Path(__file__).resolve().parent)]
from ui_shots import guarded, shoot, show_tab  # noqa: E402

argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
p = argparse.ArgumentParser()
p.add_argument("--output", required=True)
p.add_argument("--active", default="individual", help="object to select (default %(default)s)")
p.add_argument("--template", default="template")
args = p.parse_args(argv)


def setup():
    scene = bpy.context.scene
    ind, tpl = bpy.data.objects.get(args.active), bpy.data.objects.get(args.template)
    scene.spharm.template = tpl
    scene.spharm.morph_degrees = "2,6,12"
    scene.spharm.show_landmarks = True
    for o in bpy.context.view_layer.objects:
        o.select_set(o == ind)
    bpy.context.view_layer.objects.active = ind
    scene.frame_set((scene.frame_start + scene.frame_end) // 2)
    for o in bpy.data.objects:
        if o.type in {'CAMERA', 'LIGHT'} or (o.hide_render and o not in (ind, tpl)):
            o.hide_set(True)  # the batch's render rig and level-of-detail objects
        elif "spharm_morph" in o:  # the morph sits on the template: show it beside it
            o.location.x -= 4.0
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == 'VIEW_3D':
                area.spaces.active.show_region_ui = True
                area.spaces.active.shading.type = 'SOLID'
                region = next(r for r in area.regions if r.type == 'WINDOW')
                with bpy.context.temp_override(window=window, area=area, region=region):
                    bpy.ops.view3d.view_all()
                for r in area.regions:
                    if r.type == 'UI':
                        show_tab(window, r, "SPHARM")
                    r.tag_redraw()


def shoot_and_quit():
    shoot(args.output)
    bpy.ops.wm.quit_blender()


def start():
    import spharm_tools

    spharm_tools.register()


guarded(start)()
def setup_then_shoot():
    setup()
    bpy.app.timers.register(guarded(shoot_and_quit), first_interval=3.0)  # after the UI has redrawn


bpy.app.timers.register(guarded(setup_then_shoot), first_interval=1.0)
