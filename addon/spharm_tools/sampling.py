"""Sampling meshes of the unit sphere (paper figs. 1(g), 1(h), 8)."""
from . import _native
from .errors import SpharmError


def icosphere(level):
    """Icosahedral subdivision: level 0 is the icosahedron (12 vertices); level k has
    10 * 4^k + 2 vertices and 20 * 4^k outward-oriented faces. Returns (V, F)."""
    if not isinstance(level, int) or isinstance(level, bool):
        raise SpharmError(f"level must be an integer, got {level!r}")
    return _native.icosphere(level)


def latlong_grid(n_theta, n_phi):
    """Closed latitude-longitude grid: n_theta rows of polar angle from 0 to pi (the first and
    last are the poles, one vertex each), n_phi columns of azimuth 2 pi j / n_phi.
    (n_theta - 2) * n_phi + 2 vertices, outward faces. Returns (V, F)."""
    for name, v in (("n_theta", n_theta), ("n_phi", n_phi)):
        if not isinstance(v, int) or isinstance(v, bool):
            raise SpharmError(f"{name} must be an integer, got {v!r}")
    return _native.latlong_grid(n_theta, n_phi)
