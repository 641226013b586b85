"""Mesh files in and out: the front door of spharm_tools.formats, whose one table
(MESH_FORMATS) holds every mesh format, PLY, OBJ, OFF and STL among them."""
from .formats import load_mesh, save_mesh  # noqa: F401
