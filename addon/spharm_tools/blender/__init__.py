"""Everything of spharm-tools that imports bpy: the add-on's UI and the scripting API (api)."""
import bpy

from . import io_formats, operators, panels, population_ui, properties


def register():
    properties.register()
    for c in operators.classes + panels.classes:
        bpy.utils.register_class(c)
    population_ui.register()
    io_formats.register()


def unregister():
    io_formats.unregister()
    population_ui.unregister()
    for c in reversed(operators.classes + panels.classes):
        bpy.utils.unregister_class(c)
    properties.unregister()
