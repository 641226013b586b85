"""Argument checks shared by the bpy-free API: numpy in, clear ValueError out."""
import numpy as np

from .errors import SpharmError


def points(X, name, allow_empty=False):
    """(N, 3) finite float64 array, C-contiguous."""
    try:
        A = np.ascontiguousarray(X, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise SpharmError(f"{name} must be an (N, 3) array of numbers: {e}") from None
    if A.ndim != 2 or A.shape[1] != 3:
        raise SpharmError(f"{name} must have shape (N, 3), got {A.shape}")
    if A.shape[0] == 0 and not allow_empty:
        raise SpharmError(f"{name} is empty")
    if not np.isfinite(A).all():
        bad = int(np.flatnonzero(~np.isfinite(A).all(axis=1))[0])
        raise SpharmError(f"{name} has NaN or Inf coordinates (first at row {bad})")
    return A


def unit_vectors(S, name="S", tol=1e-6):
    """(N, 3) unit vectors; a clear error for anything else."""
    A = points(S, name)
    r = np.linalg.norm(A, axis=1)
    bad = np.flatnonzero(np.abs(r - 1) > tol)
    if bad.size:
        raise SpharmError(
            f"{name} must hold unit vectors: row {int(bad[0])} has norm {r[bad[0]]:.6g} "
            f"({bad.size} rows off); divide by np.linalg.norm({name}, axis=1, keepdims=True)")
    return A


def faces(F, n_vertices, name="F"):
    """(M, 3) int32 triangle indices into n_vertices vertices."""
    A = np.asarray(F)
    if A.ndim != 2 or A.shape[1] != 3:
        raise SpharmError(f"{name} must have shape (M, 3) (triangles), got {A.shape}")
    if A.shape[0] == 0:
        raise SpharmError(f"{name} is empty")
    if not np.issubdtype(A.dtype, np.integer):
        if not np.issubdtype(A.dtype, np.floating) or not np.all(np.isfinite(A)) or np.any(A != np.round(A)):
            raise SpharmError(f"{name} must hold integer vertex indices")
    A = A.astype(np.int64)
    lo, hi = int(A.min()), int(A.max())
    if lo < 0 or hi >= n_vertices:
        row = int(np.flatnonzero((A < 0).any(axis=1) | (A >= n_vertices).any(axis=1))[0])
        raise SpharmError(
            f"{name} row {row} indexes a vertex outside 0..{n_vertices - 1} (indices span {lo}..{hi})")
    return np.ascontiguousarray(A, dtype=np.int32)


def degree(L, name="L", maximum=2000):
    if isinstance(L, bool) or not isinstance(L, (int, np.integer)):
        raise SpharmError(f"{name} must be an integer degree, got {L!r}")
    L = int(L)
    if L < 0 or L > maximum:
        raise SpharmError(f"{name} must be in 0..{maximum}, got {L}")
    return L


def coefficients(C, name="C"):
    """((L+1)^2, 3) complex128 coefficients; returns (array, L)."""
    A = np.ascontiguousarray(C, dtype=np.complex128)
    if A.ndim != 2 or A.shape[1] != 3:
        raise SpharmError(f"{name} must have shape ((L+1)^2, 3), got {A.shape}")
    L = int(round(np.sqrt(A.shape[0]))) - 1
    if L < 0 or (L + 1) ** 2 != A.shape[0]:
        raise SpharmError(f"{name} must have (L+1)^2 rows, got {A.shape[0]}")
    if not np.isfinite(A).all():
        raise SpharmError(f"{name} has NaN or Inf entries")
    return A, L
