"""spharm-tools: SPHARM surface modeling and landmark-guided registration for Blender.

Outside Blender, use `spharm_tools.core` (no bpy needed). Inside Blender this package is the
add-on; bpy is imported only when Blender registers it.
"""
import sys

from . import _load_native

if "bpy" in sys.modules:
    # Blender 3.x runs a --python script in a __main__ module whose namespace it frees when
    # the script ends. multiprocessing's first import (zarr's codecs and Dask import it)
    # aliases __mp_main__ to that module, and Blender's add-on shutdown then reads the freed
    # namespace and crashes (exit 139, after the script's work is saved). Imported here, and
    # the alias dropped: a parent process never needs it (spawned children make their own).
    import multiprocessing  # noqa: F401
    if sys.modules.get("__mp_main__") is sys.modules.get("__main__"):
        del sys.modules["__mp_main__"]

# The native module of an in-tree build, of the installed spharm_native wheel, or of a wheel
# bundled in a legacy add-on zip; ImportError naming the Python versions if none fits.
_load_native.load(__name__, __path__[0])
native_isa = _load_native.native_isa  # which build was loaded: "x86-64-v4", ..., "in-tree build"

bl_info = {
    "name": "SPHARM Tools",
    "author": "spharm-tools developers",
    "version": (0, 1, 0),  # a literal: see _version.py
    "blender": (3, 4, 0),
    "location": "View3D > Sidebar > SPHARM",
    "description": "SPHARM modeling, registration and morphing of surfaces",  # longer is cut in Preferences
    "category": "Mesh",
}


def register():
    from .blender import register as _register

    _register()


def unregister():
    from .blender import unregister as _unregister

    _unregister()
