"""A real Blender UI session (under Xvfb) driving the threaded, cancellable path of a long
operator, as a user would from the panel: invoke Expand and let it finish; invoke it again on a
big job and press Esc. Writes what it saw as JSON and quits. test_ui_session.py runs it:

    xvfb-run -a blender --enable-event-simulate FILE.blend --python tests/blender/ui_session.py -- OUT.json
"""
import json
import os
import sys
import traceback
from pathlib import Path

import bpy

here = Path(__file__).resolve().parent
sys.path[:0] = [str(here.parents[1] / "addon"), str(here)]
out_path = sys.argv[sys.argv.index("--") + 1]
seen = {}


def view3d():
    window = bpy.context.window_manager.windows[0]
    area = next(a for a in window.screen.areas if a.type == 'VIEW_3D')
    region = next(r for r in area.regions if r.type == 'WINDOW')
    return window, area, region


def invoke_expand(degree, method):
    window, area, region = view3d()
    s = bpy.context.scene.spharm
    s.degree, s.expand_method = degree, method
    with bpy.context.temp_override(window=window, area=area, region=region):
        return bpy.ops.spharm.expand('INVOKE_DEFAULT')


def steps():
    """A generator of steps; each yield waits for the next timer tick."""
    import spharm_tools
    from helpers import activate, blob
    from spharm_tools.blender import storage

    spharm_tools.register()
    obj = activate(blob("ui_blob", level=6))
    seen["invoke"] = sorted(invoke_expand(10, "lsf"))
    seen["running_after_invoke"] = bpy.context.window_manager.spharm_job.running
    while bpy.context.window_manager.spharm_job.running:
        yield
    seen["degree_after_finish"] = storage.load_coefficients(obj.data)[1].get("degree")
    invoke_expand(90, "cg")  # long enough to cancel: 8281 unknowns on 41K vertices
    yield
    window, _, _ = view3d()
    window.event_simulate('ESC', 'PRESS', x=400, y=400)
    window.event_simulate('ESC', 'RELEASE', x=400, y=400)
    while bpy.context.window_manager.spharm_job.running:
        yield
    seen["degree_after_cancel"] = storage.load_coefficients(obj.data)[1].get("degree")


def tick(it=steps()):
    try:
        next(it)
        return 0.2
    except StopIteration:
        pass
    except Exception:
        seen["error"] = traceback.format_exc()
    Path(out_path).write_text(json.dumps(seen))
    os._exit(0)


bpy.app.timers.register(tick, first_interval=1.0)
