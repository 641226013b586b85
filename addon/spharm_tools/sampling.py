"""Sampling meshes of the unit sphere (paper figs. 1(g), 1(h), 8)."""
from . import _native, _validate


def icosphere(level):
    """Icosahedral subdivision: level 0 is the icosahedron (12 vertices); level k has
    10 * 4^k + 2 vertices and 20 * 4^k outward-oriented faces. Returns (V, F).
    level: int or numpy integer, 0..10 (checked by the core)."""
    return _native.icosphere(_validate.integer(level, "level"))


def latlong_grid(n_theta, n_phi):
    """Closed latitude-longitude grid: n_theta rows of polar angle from 0 to pi (the first and
    last are the poles, one vertex each), n_phi columns of azimuth 2 pi j / n_phi.
    (n_theta - 2) * n_phi + 2 vertices, outward faces. Returns (V, F)."""
    return _native.latlong_grid(_validate.integer(n_theta, "n_theta"), _validate.integer(n_phi, "n_phi"))
