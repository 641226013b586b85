"""Rotation of SPHARM coefficients by Wigner-D matrices (the parameter-space rotation of
SHREC, Shen et al. 2007, the paper's ref. [21]).

Convention: ``rotate_coefficients(C, R)`` rotates the *parameterization*: it returns C' with
X'(s) = X(R^T s), i.e. the surface point that sat at sphere point s now sits at R s. This is
what re-expanding on the rotated map gives, ``expand(V, S @ R.T, L)``, and what
``align_foe``'s map rotation Q does (its S2 = S @ Q.T). An object-space rotation Ro of the
surface is ``C @ Ro.T`` (it acts on the x, y, z columns); the two commute.

The native core applies D^l(R) as z-rotation, fixed 90-degree turn K, z-rotation, K^T,
z-rotation (ZYZ Euler angles of R; K's matrices from Wigner's d^l(pi/2) by the stable
three-term recurrence in l, cached), never forming D for the coefficients it rotates.
"""
import numpy as np

from . import _native, _validate
from .errors import SpharmError
from .rigid import nearest_rotation


def euler_zyz(alpha, beta, gamma):
    """The rotation Rz(alpha) @ Ry(beta) @ Rz(gamma) (active, right-handed, radians)."""
    def rz(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    c, s = np.cos(beta), np.sin(beta)
    ry = np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])
    return rz(alpha) @ ry @ rz(gamma)


def rotation(R, name="R", tol=1e-6):
    """R as a proper 3x3 rotation matrix (float64), or a (alpha, beta, gamma) ZYZ triple
    turned into one. A matrix within tol of a rotation is projected onto the nearest one;
    anything else (a reflection, a scaled or sheared matrix) raises SpharmError."""
    try:
        A = np.asarray(R, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise SpharmError(f"{name} must be a 3x3 rotation matrix or 3 Euler angles: {e}") from None
    if A.shape == (3,):
        return euler_zyz(*A)
    if A.shape != (3, 3):
        raise SpharmError(f"{name} must be a 3x3 rotation matrix or 3 ZYZ Euler angles, got shape {A.shape}")
    if not np.isfinite(A).all():
        raise SpharmError(f"{name} has NaN or Inf entries")
    err = np.abs(A.T @ A - np.eye(3)).max()
    if err > tol or np.linalg.det(A) < 0:
        raise SpharmError(f"{name} is not a rotation (|R^T R - I| = {err:.3g}, det = {np.linalg.det(A):.6g}); "
                          "pass an orthogonal matrix with determinant +1")
    return nearest_rotation(A)


def rotate_coefficients(C, R):
    """Coefficients of the surface with its parameterization rotated by R.

    C: ((L+1)^2, 3) complex coefficients. R: a 3x3 rotation matrix, or ZYZ Euler angles
    (alpha, beta, gamma) meaning Rz(alpha) Ry(beta) Rz(gamma). Returns C' ((L+1)^2, 3)
    complex128 with X'(s) = X(R^T s) (module docstring): degree by degree C'_l = D^l C_l
    with D^l unitary, so the coefficient-space (= surface L2) distances are unchanged, and
    rotate(rotate(C, R2), R1) = rotate(C, R1 @ R2).
    """
    C, _ = _validate.coefficients(C)
    return _native.rotate_coefficients(C, rotation(R))


def wigner_real(R, L):
    """The real-basis Wigner blocks G^0..G^L of R (list of (2l+1, 2l+1) arrays, rows and
    columns m = -l..l): u_l(R s) = G^l u_l(s) for the real orthonormal basis of the expansion
    (u_l0 = Y_l0, u_lm = sqrt 2 Re Y_lm, u_l,-m = sqrt 2 Im Y_lm, m > 0)."""
    return _native.wigner_real(rotation(R), _validate.degree(L))
