"""The package version, once. The study store and bl_info use it; pyproject.toml and
packaging/native_wheel/pyproject.toml read `__version__` from this file when they build.
Two copies must stay literals, because Blender reads them without running this package:
bl_info's "version" (Blender 3.x parses bl_info with ast.literal_eval to list add-ons) and
blender_manifest.toml's. tests/core/test_version.py holds both to this file. Blender 4.2+
removes bl_info from a loaded extension, so nothing may import the version from bl_info."""
__version__ = "0.1.0"
VERSION = tuple(int(part) for part in __version__.split("."))
