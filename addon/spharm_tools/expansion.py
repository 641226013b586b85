"""SPHARM basis and expansion (paper sections 2 and 3), bpy-free.

Conventions: theta polar angle in [0, pi], phi = atan2(y, x) in [0, 2 pi); complex
orthonormal harmonics with the Condon-Shortley phase (as SciPy and SPHARM-MAT); coefficient
row l*l + l + m; a surface's coefficients are ((L+1)^2, 3) complex128.
"""
import numpy as np

from . import _native, _validate
from .errors import SpharmError

METHODS = _native.EXPAND_METHODS  # the names the native parser takes (ExpandMethod)
DEFAULT_METHOD = _validate.option_defaults(_native.ExpandOptions)["method"]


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


def fast_pass_available():
    """Whether this build has expand's method "fast" (built with ducc0's transforms)."""
    return _native.fast_pass_available()


def expand(V, S, L, method=None, *, progress=None, return_info=False, **options):
    """Least-squares SPHARM coefficients of the surface V (N, 3) mapped to sphere points S.

    method (default {method!r}):
      "auto": the fastest method that reaches the exact least-squares answer: "fast"
             first (in builds that have it, fast_pass_available()) while its observed rate
             beats the exact methods' cost; then the direct solve for small degrees;
             otherwise preconditioned conjugate gradients while their observed rate beats
             the direct solve's cost, handing over to the direct solve on very uneven
             samplings.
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
      "fast": the same conjugate gradients with every pass through NUFFT-based
             spherical-harmonic transforms of relative accuracy fast_eps, O(N + L^3) a
             pass instead of O(N L^2); stops once the estimated excess of the squared
             residual over the least-squares optimum is below fast_excess of it (or at tol,
             or after max_iter passes). Raises SpharmError in builds without it.
    Options (keywords; defaults are the native ExpandOptions'): {options}.
    progress: optional callable(fraction) returning True/False/None; False cancels (raises
    Cancelled).
    Returns C ((L+1)^2, 3) complex128, or (C, info) with return_info=True, info holding the
    method used ("lsf", "irf", "cg" or "fast": auto says which ran), iterations (CG passes,
    IRF sweeps or lsf refinement steps), the final relative normal-equation residual (0
    after a plain direct solve) and regularization: 0 for the exact
    least-squares answer, > 0 where lsf's Gram matrix was too ill-conditioned for it (thin
    parts of a map) and the stable fit with that weight of a Laplace-Beltrami l(l+1) penalty
    (relative to the Gram matrix's mean diagonal) is returned instead.
    Raises SpharmError naming the argument or option at fault (a degree the sampling cannot
    determine, an unknown method, ...).
    """
    V = _validate.points(V, "V")
    S = _validate.unit_vectors(S, "S")
    L = _validate.degree(L)
    if len(V) != len(S):
        raise SpharmError(f"V has {len(V)} rows but S has {len(S)}: they must correspond")
    o = _validate.options(_native.ExpandOptions, "expand", dict(options, method=method))
    out = _native.expand(V, S, L, o, progress)
    C = out.pop("coeffs")
    return (C, out) if return_info else C


_validate.document(expand, _native.ExpandOptions)
