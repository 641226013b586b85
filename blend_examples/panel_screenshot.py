"""Screenshot of the SPHARM sidebar in Blender's real UI (for docs/panel.png).

Needs a display: run under Xvfb on a machine without one, on a .blend the demo wrote (a file
given on the command line also keeps the splash screen away):

    xvfb-run -a -s "-screen 0 1600x900x24" blender out/morph.blend \
        --python blend_examples/panel_screenshot.py -- --output docs/panel.png
"""
import argparse
import os
import sys
import traceback
from pathlib import Path

import bpy

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "addon"))

argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
p = argparse.ArgumentParser()
p.add_argument("--output", required=True)
p.add_argument("--active", default="individual", help="object to select (default %(default)s)")
p.add_argument("--template", default="template")
args = p.parse_args(argv)


def sidebar_first():
    """Put the SPHARM tab first in the 3D View sidebar (the first tab is the active one in
    Blender 3.x, which has no Python access to the active tab): re-register the other
    sidebar panels after ours."""
    others = [c for c in bpy.types.Panel.__subclasses__()
              if getattr(c, "bl_space_type", "") == 'VIEW_3D' and getattr(c, "bl_region_type", "") == 'UI'
              and getattr(c, "bl_category", "") != "SPHARM" and getattr(c, "is_registered", False)]
    roots = [c for c in others if not getattr(c, "bl_parent_id", "")]
    children = [c for c in others if getattr(c, "bl_parent_id", "")]
    for c in children + roots:
        bpy.utils.unregister_class(c)
    for c in roots + children:
        bpy.utils.register_class(c)


def setup():
    scene = bpy.context.scene
    ind, tpl = bpy.data.objects.get(args.active), bpy.data.objects.get(args.template)
    scene.spharm.template = tpl
    scene.spharm.morph_degrees = "3,6"
    for o in bpy.context.view_layer.objects:
        o.select_set(o == ind)
    bpy.context.view_layer.objects.active = ind
    scene.frame_set((scene.frame_start + scene.frame_end) // 2)
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == 'VIEW_3D':
                area.spaces.active.show_region_ui = True
                area.spaces.active.shading.type = 'SOLID'
                region = next(r for r in area.regions if r.type == 'WINDOW')
                with bpy.context.temp_override(window=window, area=area, region=region):
                    bpy.ops.view3d.view_all()
                for r in area.regions:
                    if r.type == 'UI' and hasattr(r, "active_panel_category"):
                        r.active_panel_category = "SPHARM"
                    r.tag_redraw()


def guarded(step):
    """Run a step from a timer; any error ends Blender with exit code 1 (a UI session would
    otherwise stay open)."""
    def call():
        try:
            step()
        except Exception:
            traceback.print_exc()
            os._exit(1)
        return None

    return call


def shoot():
    window = bpy.context.window_manager.windows[0]
    area = next(a for a in window.screen.areas if a.type == 'VIEW_3D')
    with bpy.context.temp_override(window=window, area=area):
        bpy.ops.screen.screenshot(filepath=str(Path(args.output).resolve()))
    print(f"screenshot: {args.output}")
    bpy.ops.wm.quit_blender()


def start():
    import spharm_tools

    spharm_tools.register()
    sidebar_first()


guarded(start)()
bpy.app.timers.register(guarded(setup), first_interval=1.0)
bpy.app.timers.register(guarded(shoot), first_interval=4.0)
