"""Is Blender's UI responsive while a long step runs, and does it show progress? In Debian's
Blender with its real UI (under Xvfb): loads a big mesh, invokes Parameterize as the panel does
(worker thread + modal timer), records the gaps between ticks of a 0.1 s UI timer and the
progress the panel shows, takes a screenshot of the window after a few seconds, then presses Esc.

    xvfb-run -a -s "-screen 0 1600x1000x24" blender --enable-event-simulate EMPTY.blend \
        --python bench/ui_progress.py -- MESH OUT.json SHOT.png [idle] [bounds] [no-yield]

`idle`: no job, the viewport redrawn at each tick (the cost of drawing alone). `bounds`: the
mesh drawn as its bounding box, so software OpenGL's cost of drawing 134K vertices drops out
and the gaps are what our job costs the UI. `no-yield`: the job's worker keeps its normal CPU
priority (operators._yield_cpu_to_the_ui patched out), to compare.
"""
import json
import os
import statistics
import sys
import time
import traceback
from pathlib import Path

import bpy

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "addon"))
mesh_path, out_path, shot_path, *mode = sys.argv[sys.argv.index("--") + 1:]
IDLE, BOUNDS, NO_YIELD = "idle" in mode, "bounds" in mode, "no-yield" in mode
seen = {"ticks": [], "progress": [], "mode": mode, "load_start": os.getloadavg()}


def view3d():
    window = bpy.context.window_manager.windows[0]
    area = next(a for a in window.screen.areas if a.type == 'VIEW_3D')
    return window, area, next(r for r in area.regions if r.type == 'WINDOW')


def steps():
    import spharm_tools
    import spharm_tools.core as sp
    from spharm_tools.blender import mesh_io

    spharm_tools.register()
    if NO_YIELD:
        from spharm_tools.blender import operators
        operators._yield_cpu_to_the_ui = lambda: None
    V, F = sp.load_mesh(mesh_path)
    obj = mesh_io.new_mesh_object(Path(mesh_path).stem, V, F)
    if BOUNDS:
        obj.display_type = 'BOUNDS'
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    seen["vertices"] = len(V)
    window, area, region = view3d()
    area.spaces.active.show_region_ui = True
    with bpy.context.temp_override(window=window, area=area, region=region):
        bpy.ops.view3d.view_all()
    start = time.perf_counter()
    if IDLE:
        while time.perf_counter() - start < 20:
            area.tag_redraw()
            yield
        return
    with bpy.context.temp_override(window=window, area=area, region=region):
        seen["invoke"] = sorted(bpy.ops.spharm.parameterize('INVOKE_DEFAULT'))
    shot = False
    while bpy.context.window_manager.spharm_job.running:
        job = bpy.context.window_manager.spharm_job
        seen["progress"].append(round(job.progress, 4))
        if not shot and time.perf_counter() - start > 8:
            with bpy.context.temp_override(window=window, area=area):
                bpy.ops.screen.screenshot(filepath=shot_path)
            shot = True
        if time.perf_counter() - start > 20 and "esc_at" not in seen:
            seen["esc_at"] = time.perf_counter() - start
            window.event_simulate('ESC', 'PRESS', x=400, y=400)
            window.event_simulate('ESC', 'RELEASE', x=400, y=400)
        yield
    seen["ended_after"] = time.perf_counter() - start
    seen["map_stored"] = "spharm_sphere" in obj.data.attributes


def tick(it=steps()):
    seen["ticks"].append(time.perf_counter())
    try:
        next(it)
        return 0.1
    except StopIteration:
        pass
    except Exception:
        seen["error"] = traceback.format_exc()
    t = seen.pop("ticks")
    gaps = [b - a for a, b in zip(t[1:], t[2:])]  # after the mesh load
    if gaps:
        q = statistics.quantiles(gaps, n=10) if len(gaps) > 1 else gaps * 9
        seen["tick_gap_s"] = {"median": statistics.median(gaps), "p90": q[-1], "max": max(gaps), "n": len(gaps)}
    seen["load_end"] = os.getloadavg()
    Path(out_path).write_text(json.dumps(seen, indent=1))
    os._exit(0)


bpy.app.timers.register(tick, first_interval=1.0)
