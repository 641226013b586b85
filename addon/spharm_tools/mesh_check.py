"""Genus-0 mesh validation (placeholder until the mesh-check work lands)."""


def check_mesh(V, F):
    raise NotImplementedError("check_mesh is not implemented yet")
