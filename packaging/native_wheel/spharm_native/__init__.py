"""The native core of spharm-tools for its Blender extension, once per x86-64 level
(`spharm_native.v2._native`, `v3`, `v4`): the add-on imports the level it picks as
`spharm_tools._native` (see spharm_tools/_load_native.py)."""
