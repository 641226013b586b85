"""Everything of spharm-tools that imports bpy: the add-on's UI and the scripting API (api)."""
import bpy

from . import io_formats, landmarks, operators, panels, population_ui, properties

CLASSES = operators.classes + landmarks.classes + panels.classes


def register():
    properties.register()
    for c in CLASSES:
        bpy.utils.register_class(c)
    population_ui.register()
    io_formats.register()


def unregister():
    io_formats.unregister()
    population_ui.unregister()
    landmarks.unregister_overlay()
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)
    properties.unregister()
