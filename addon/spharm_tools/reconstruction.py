"""Reconstruction from SPHARM coefficients and the paper's error measures (section 5.1)."""
import numpy as np

from . import _native, _validate
from .errors import SpharmError


def reconstruct(C, S2, degree=None, progress=None):
    """Surface points at sphere points S2 (K, 3) from coefficients C ((L+1)^2, 3).

    degree: keep only l <= degree (a low-pass filter; equals the expansion truncated there).
    """
    C, L = _validate.coefficients(C)
    S2 = _validate.points(S2, "S2")
    if degree is None:
        degree = L
    degree = _validate.degree(degree, "degree")
    if degree > L:
        raise SpharmError(f"degree {degree} exceeds the expansion degree {L} of C")
    if np.any(np.linalg.norm(S2, axis=1) == 0):
        raise SpharmError("S2 has zero vectors; sphere points must be unit vectors")
    S2 = S2 / np.linalg.norm(S2, axis=1, keepdims=True)
    return _native.reconstruct(C, S2, degree, progress)


def reconstruction_error(V, R):
    """(E_m, E_a) of the paper: max and RMS vertex distance, both point sets moved and
    uniformly scaled so that V's bounding box fits [0, 1]^3 (its longest side 1)."""
    V = _validate.points(V, "V")
    R = _validate.points(R, "R")
    if V.shape != R.shape:
        raise SpharmError(f"V {V.shape} and R {R.shape} must correspond row by row")
    return _native.reconstruction_error(V, R)


def compression_ratio(n_vertices, L):
    """Table 1's CR: (N * 3) / ((L+1)^2 * 2 * 3) (complex coefficients as two reals)."""
    L = _validate.degree(L)
    n = _validate.integer(n_vertices, "n_vertices")
    return _native.compression_ratio(n, L)


def vertex_normals(V, F):
    """Outward unit vertex normals (P, 3) of the triangle mesh (V, F): the area-weighted sum
    of the incident faces' normals (faces counter-clockwise seen from outside)."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F)
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    N = np.zeros_like(V)
    for j in range(3):
        np.add.at(N, F[:, j], fn)
    norm = np.linalg.norm(N, axis=1, keepdims=True)
    return np.divide(N, norm, out=np.zeros_like(N), where=norm > 0)
