"""Installs the packaged add-on zip into a fresh Blender profile as a user would, enables it,
and runs check, parameterize, expand, register and morph on a shared mesh through its
operators. Writes what it saw as JSON. test_extension.py starts it in a new process:

    python3 extension_session.py ZIP MESH OUT.json          (bpy module 4.2+: an extension)
    blender -b --python extension_session.py -- ZIP MESH OUT.json   (3.x: a legacy add-on)

With MESH `-` it only installs and enables, and records the error enabling raised (a zip
without a module for this Python must be refused with a message naming the Pythons).

Its profile comes from the environment (BLENDER_USER_RESOURCES, or BLENDER_USER_SCRIPTS
for 3.x), so nothing of the user's own Blender is touched.
"""
import importlib
import json
import sys
import traceback

import bpy

args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
zip_path, mesh_path, out_path = args[:3]
seen = {"blender": bpy.app.version_string, "python": "%d.%d" % sys.version_info[:2]}


def install():
    """The package's module name once installed and enabled; the error enabling raised, if
    any, goes to seen["enable_error"]."""
    import addon_utils

    if bpy.app.version >= (4, 2, 0):
        bpy.ops.extensions.package_install_files(repo="user_default", filepath=zip_path,
                                                 enable_on_install=False)
        name = "bl_ext.user_default.spharm_tools"
    else:
        bpy.ops.preferences.addon_install(filepath=zip_path)
        name = "spharm_tools"

    def failed(exc):
        seen["enable_error"] = str(exc)
    addon_utils.enable(name, default_set=True, handle_error=failed)
    seen["enabled"] = name in bpy.context.preferences.addons
    return name


def run():
    name = install()
    if mesh_path == "-":
        return
    pkg = importlib.import_module(name)
    native = importlib.import_module(name + "._native")
    seen["package"], seen["native"], seen["isa"] = pkg.__file__, native.__file__, pkg.native_isa()
    sp = importlib.import_module(name + ".core")
    storage = importlib.import_module(name + ".blender.storage")
    mesh_io = importlib.import_module(name + ".blender.mesh_io")
    import numpy as np

    V, F = sp.load_mesh(mesh_path)  # meshio from the bundled wheels where Blender has none
    c, s_ = np.cos(0.5), np.sin(0.5)
    R = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]])
    Vi = (V * [1.2, 1.0, 0.9]) @ R.T  # the individual: stretched and turned
    objs = {}
    for who, X in (("template", V), ("individual", Vi)):
        obj = mesh_io.new_mesh_object(who, X, F)
        for k, i in enumerate(np.linspace(0, len(V) - 1, 8).astype(int)):
            obj.vertex_groups.new(name=f"LM_{k + 1:02d}").add([int(i)], 1.0, 'REPLACE')
        objs[who] = obj
    s = bpy.context.scene.spharm
    s.template, s.degree, s.reg_method, s.ico_level = objs["template"], 10, "bstps", 3
    for who in ("template", "individual"):
        bpy.context.view_layer.objects.active = objs[who]
        for op in ("check_mesh", "parameterize", "expand"):
            seen[f"{op} {who}"] = sorted(getattr(bpy.ops.spharm, op)())
    seen["register"] = sorted(bpy.ops.spharm.register())
    seen["landmarks"] = storage.load_dict(objs["individual"].data, storage.REGISTRATION).get("landmarks")
    seen["morph"] = sorted(bpy.ops.spharm.morph())
    m = bpy.context.active_object
    seen["shape_keys"] = [k.name for k in m.data.shape_keys.key_blocks]


try:
    run()
except Exception:
    seen["error"] = traceback.format_exc()
with open(out_path, "w") as f:
    json.dump(seen, f)
