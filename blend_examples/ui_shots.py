"""Helpers of the scripts that drive Blender's real UI (under Xvfb) for the docs' screenshots
(panel_screenshot.py, walkthrough.py): steps run from timers, the sidebar's tab, cropped shots."""
import os
import traceback
from pathlib import Path

import numpy as np

import bpy


def guarded(step):
    """Run a step from a timer; any error ends Blender with exit code 1 (a UI session would
    otherwise stay open)."""
    def call():
        try:
            return step()
        except Exception:
            traceback.print_exc()
            os._exit(1)

    return call


def view3d(window=None):
    """(window, area, region) of the first 3D View's main region."""
    window = window or bpy.context.window_manager.windows[0]
    area = next(a for a in window.screen.areas if a.type == 'VIEW_3D')
    return window, area, next(r for r in area.regions if r.type == 'WINDOW')


def show_tab(window, region, category):
    if hasattr(region, "active_panel_category"):  # Blender 4.1+
        region.active_panel_category = category
        return
    # 3.x has no Python access to the active tab: click ours, the last of the strip at the
    # sidebar's right edge, after the built-in Item, Tool and View (factory UI scale)
    x, y = region.x + region.width - 14, region.y + region.height - 165
    window.event_simulate('MOUSEMOVE', 'NOTHING', x=x, y=y)
    window.event_simulate('LEFTMOUSE', 'PRESS', x=x, y=y)
    window.event_simulate('LEFTMOUSE', 'RELEASE', x=x, y=y)


def shoot(path, window=None, box=None, width=None):
    """Screenshot of `window` to the PNG `path`, cropped to box = (x, y, w, h) in window
    pixels (from the bottom left, as regions count) and scaled down to `width` pixels."""
    window = window or bpy.context.window_manager.windows[0]
    path = Path(path).resolve()
    with bpy.context.temp_override(window=window, area=window.screen.areas[0]):
        bpy.ops.screen.screenshot(filepath=str(path))
    if box is None and width is None:
        smaller(path)
        return path
    img = bpy.data.images.load(str(path))
    W, H = img.size
    x, y, w, h = box or (0, 0, W, H)
    px = np.empty(W * H * 4, dtype=np.float32)
    img.pixels.foreach_get(px)
    bpy.data.images.remove(img)
    px = np.ascontiguousarray(px.reshape(H, W, 4)[y:y + h, x:x + w])
    out = bpy.data.images.new(path.stem, w, h, alpha=True)
    out.pixels.foreach_set(px.ravel())
    if width and width < w:
        out.scale(width, round(h * width / w))
    out.filepath_raw, out.file_format = str(path), 'PNG'
    out.save()
    bpy.data.images.remove(out)
    smaller(path)
    print(f"screenshot: {path}")
    return path


def smaller(path):
    """Fewer colours, a third of the bytes, where Pillow is importable (Debian's Blender runs
    the system Python, which has it); the file as it is elsewhere."""
    try:
        from PIL import Image
    except ImportError:
        return
    Image.open(path).convert("RGB").quantize(256, dither=Image.Dither.NONE).save(path, optimize=True)


def box_of(*regions):
    """The smallest box (x, y, w, h) holding all the regions (or areas)."""
    x0, y0 = min(r.x for r in regions), min(r.y for r in regions)
    x1, y1 = max(r.x + r.width for r in regions), max(r.y + r.height for r in regions)
    return x0, y0, x1 - x0, y1 - y0
