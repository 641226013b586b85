"""Everything of spharm-tools that imports bpy: the add-on's UI and the scripting API (api)."""
import bpy

from . import landmarks, operators, panels, properties

CLASSES = operators.classes + landmarks.classes + panels.classes


def register():
    properties.register()
    for c in CLASSES:
        bpy.utils.register_class(c)


def unregister():
    landmarks.unregister_overlay()
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)
    properties.unregister()
