"""SPHARM basis and expansion (paper sections 2 and 3), bpy-free.

Conventions: theta polar angle in [0, pi], phi = atan2(y, x) in [0, 2 pi); complex
orthonormal harmonics with the Condon-Shortley phase (as SciPy and SPHARM-MAT); coefficient
row l*l + l + m; a surface's coefficients are ((L+1)^2, 3) complex128.
"""
import numpy as np

from . import _native, _validate
from .errors import SpharmError

METHODS = ("auto", "lsf", "irf", "cg")


def sph_harm(L, theta, phi):
    """Y[i, l*l+l+m] = Y_l^m(theta[i], phi[i]) for l <= L: (N, (L+1)^2) complex128."""
    L = _validate.degree(L)
    theta = np.ascontiguousarray(theta, dtype=np.float64).ravel()
    phi = np.ascontiguousarray(phi, dtype=np.float64).ravel()
    if theta.shape != phi.shape:
        raise SpharmError(f"theta and phi must have the same length ({theta.size} != {phi.size})")
    return _native.sph_harm(L, theta, phi)


def sphere_angles(S):
    """(theta, phi) of unit vectors S (N, 3): theta = polar angle, phi in [0, 2 pi)."""
    S = _validate.points(S, "S")
    theta = np.arctan2(np.hypot(S[:, 0], S[:, 1]), S[:, 2])
    phi = np.mod(np.arctan2(S[:, 1], S[:, 0]), 2 * np.pi)
    return theta, phi


def vertex_sphere_areas(S, F):
    """Spherical area around each vertex (a third of each incident spherical triangle), which
    sums to 4 pi for a bijective map: the quadrature weights of the sampling."""
    a, b, c = S[F[:, 0]], S[F[:, 1]], S[F[:, 2]]
    num = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = 1 + np.einsum("ij,ij->i", a, b) + np.einsum("ij,ij->i", b, c) + np.einsum("ij,ij->i", c, a)
    area = np.abs(2 * np.arctan2(num, den))
    w = np.zeros(len(S))
    for k in range(3):
        np.add.at(w, F[:, k], area / 3)
    return w


def expand(V, S, L, method="auto", *, irf_initial_degree=10, irf_band=5, irf_passes=200,
           irf_tol=1e-3, tol=1e-11, max_iter=300, max_gram_gb=4.0, progress=None,
           return_info=False):
    """Least-squares SPHARM coefficients of the surface V (N, 3) mapped to sphere points S.

    method:
      "auto" (default): the fastest method that reaches the exact least-squares answer:
             the direct solve for small degrees; otherwise preconditioned conjugate
             gradients while their observed rate beats the direct solve's cost, handing
             over to the direct solve on very uneven samplings.
      "lsf": exact least squares by the normal equations, the Gram matrix built from the
             points' moments to degree 2L (time O(N L^2 + L^6), the same for any
             sampling), solved to relative normal-equation residual tol; memory
             (L+1)^4 * 12 bytes, refused above max_gram_gb.
      "irf": the paper's iterative residual fitting: degrees 0..irf_initial_degree fitted
             first, then bands of irf_band degrees fitted to the residual; sweeps repeat
             (at most irf_passes) until a sweep lowers the residual by less than irf_tol
             (relative). irf_passes=1 is the paper's single sweep.
      "cg":  preconditioned conjugate gradients to relative normal-equation residual tol
             (at most max_iter passes).
    progress: optional callable(fraction) returning False to cancel (raises Cancelled).
    Returns C ((L+1)^2, 3) complex128, or (C, info) with return_info=True, info holding the
    method used, iterations (CG passes, IRF sweeps or lsf refinement steps) and the final
    relative residual (0 after a plain direct solve).
    """
    V = _validate.points(V, "V")
    S = _validate.unit_vectors(S, "S")
    L = _validate.degree(L)
    if method not in METHODS:
        raise SpharmError(f"unknown method {method!r}: choose one of {', '.join(METHODS)}")
    if len(V) != len(S):
        raise SpharmError(f"V has {len(V)} rows but S has {len(S)}: they must correspond")
    out = _native.expand(V, S, L, method, int(irf_initial_degree), int(irf_band), int(irf_passes),
                         float(irf_tol), float(tol), int(max_iter), float(max_gram_gb) * 1e9,
                         progress)
    C = out.pop("coeffs")
    return (C, out) if return_info else C
