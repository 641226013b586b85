"""Spherical parameterization (placeholder until the parameterization work lands)."""


def parameterize(V, F, method=None, progress=None, **options):
    raise NotImplementedError("parameterize is not implemented yet")


def parameterization_quality(V, F, S):
    raise NotImplementedError("parameterization_quality is not implemented yet")
