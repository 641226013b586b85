"""The package version, once: bl_info (3.x add-ons) and the study store read it (Blender 4.2+
removes bl_info from an extension once loaded, so nothing may import it from the package)."""
VERSION = (0, 1, 0)
