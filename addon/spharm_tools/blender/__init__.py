"""Everything of spharm-tools that imports bpy: the add-on's UI and the scripting API (api)."""
import bpy

from . import io_formats, operators, panels, properties


def register():
    properties.register()
    for c in operators.classes + panels.classes:
        bpy.utils.register_class(c)
    io_formats.register()


def unregister():
    io_formats.unregister()
    for c in reversed(operators.classes + panels.classes):
        bpy.utils.unregister_class(c)
    properties.unregister()
