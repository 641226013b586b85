"""Mesh files in and out (placeholder until the mesh-check work lands)."""


def load_mesh(path):
    raise NotImplementedError("load_mesh is not implemented yet")
