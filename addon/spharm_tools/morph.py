"""Morph between two registered surfaces (paper section 5: template -> individual), and the
landmark positions that registration and the morph carry between meshes.

Both work on numpy arrays only; the Blender add-on turns the stages into shape keys.
"""
from collections import namedtuple

import numpy as np

from . import _validate
from .errors import SpharmError
from .reconstruction import reconstruct

Morph = namedtuple("Morph", "degrees basis stages")
Morph.__doc__ = """Result of `morph`: `degrees` (ascending ints, the last one the full degree),
`basis` (K, 3) the template at the full degree, `stages` (len(degrees), K, 3) the surface of
each stage at the sampling points."""


def morph(C_template, C_individual, points, degree=None, stages=()):
    """A coarse-to-fine morph of the template into the individual on sphere points `points`.

    C_template, C_individual: ((L+1)^2, 3) complex coefficients on corresponding maps (the
    individual registered to the template). degree: the full morph degree (default: the lower
    expansion degree of the two). stages: intermediate degrees (those outside 0..degree-1 are
    dropped, repeats merged). Stage d is the template with its degrees 0..d replaced by the
    individual's, reconstructed at the full degree, so stage `degree` is the individual and the
    stages, played one after another, change coarse shape first and detail last.
    Returns a `Morph` (degrees, basis, stages)."""
    Ct, Lt = _validate.coefficients(C_template, "C_template")
    Ci, Li = _validate.coefficients(C_individual, "C_individual")
    Lmax = min(Lt, Li)
    L = Lmax if degree is None else _validate.degree(degree, "degree")
    if L > Lmax:
        raise SpharmError(f"morph degree {L} must be in 0..{Lmax} (the lower expansion degree "
                          f"of C_template, {Lt}, and C_individual, {Li})")
    try:
        wanted = {int(d) for d in stages}
    except (TypeError, ValueError):
        raise SpharmError(f"stages must be integer degrees, got {stages!r}") from None
    degrees = sorted(d for d in wanted if 0 <= d < L) + [L]
    K = (L + 1) ** 2
    basis = reconstruct(Ct[:K], points)
    out = np.empty((len(degrees),) + basis.shape)
    for k, d in enumerate(degrees):
        Cm = Ct[:K].copy()
        Cm[: (d + 1) ** 2] = Ci[: (d + 1) ** 2]
        out[k] = reconstruct(Cm, points)
    return Morph(degrees, basis, out)


def landmark_points(X, groups, on_sphere=False, names=None):
    """(n, 3) positions of n landmark groups on the points X (N, 3): each group is a pair
    (vertex indices, weights) and lands on the weighted mean of its vertices. With
    on_sphere=True (X a sphere map) the means are projected back to the unit sphere.
    names (optional, one a group) only serve the error messages."""
    X = _validate.points(X, "X")
    P = np.empty((len(groups), 3))
    for k, (ix, w) in enumerate(groups):
        what = names[k] if names is not None else f"group {k}"
        ix = np.asarray(ix, dtype=np.int64).ravel()
        w = np.asarray(w, dtype=np.float64).ravel()
        if ix.size == 0 or w.shape != ix.shape:
            raise SpharmError(f"landmark {what} needs one weight per vertex and at least one vertex")
        if ix.min() < 0 or ix.max() >= len(X):
            raise SpharmError(f"landmark {what} names a vertex outside 0..{len(X) - 1}")
        if not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise SpharmError(f"landmark {what} has weights that do not sum to a positive number")
        P[k] = w @ X[ix] / w.sum()
    if on_sphere:
        r = np.linalg.norm(P, axis=1, keepdims=True)
        bad = np.flatnonzero(r[:, 0] < 1e-9)
        if bad.size:
            what = names[bad[0]] if names is not None else f"group {bad[0]}"
            raise SpharmError(f"landmark {what}'s vertices average to the sphere centre: "
                              "use one vertex or vertices close together")
        P = P / r
    return P
