"""Objects for the add-on tests: generated star-shaped blobs and shared meshes."""
import os
import sys

import numpy as np

import bpy
import spharm_tools.core as sp
from spharm_tools.blender import api, mesh_io


def blob_vertices(S, a=0.3, b=0.2):
    """A star-shaped surface over unit vectors S: its exact sphere map is S itself."""
    return S * (1 + a * S[:, [0]] ** 2 + b * S[:, [2]] + 0.1 * S[:, [1]] ** 3)


def blob(name, level=3, a=0.3, b=0.2, landmarks=0, rotate=None):
    """A blob object on icosphere(level) with its sphere map stored (turned by the rotation
    matrix `rotate` if given, which registration then has to undo) and `landmarks` vertex
    groups LM_01.. on fixed directions of the surface."""
    S, F = sp.icosphere(level)
    obj = mesh_io.new_mesh_object(name, blob_vertices(S, a, b), F)
    api.set_sphere(obj, S if rotate is None else S @ rotate.T)
    for k, d in enumerate(sp.icosphere(0)[0][:landmarks]):
        obj.vertex_groups.new(name=f"LM_{k + 1:02d}").add([int(np.argmax(S @ d))], 1.0, 'REPLACE')
    return obj


def activate(obj):
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    return obj


def read_mesh(path):
    import spharm_tools.core as sp

    return sp.load_mesh(str(path))


def mesh_object(path, name=None):
    V, F = read_mesh(path)
    return mesh_io.new_mesh_object(name or path.stem, V, F)


def coords(obj):
    return mesh_io.mesh_arrays(obj)[0]


def blender_env():
    """Environment for starting Debian's Blender from these tests: it finds its Python's prefix
    through PATH, so leave out the bin folder a pyenv interpreter running them puts first."""
    own_bin = os.path.join(sys.prefix, "bin")
    path = [p for p in os.environ["PATH"].split(os.pathsep) if sys.prefix == "/usr" or p != own_bin]
    return dict(os.environ, PATH=os.pathsep.join(path))
