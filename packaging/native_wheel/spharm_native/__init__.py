"""The native core of spharm-tools (`spharm_native._native`), for its Blender extension:
the add-on imports it as `spharm_tools._native` (see spharm_tools/_load_native.py)."""
