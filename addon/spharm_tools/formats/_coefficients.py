"""The coefficient-array check the coefficient readers and save_coefficients share (its own
module, so that a format module needs nothing from the package that loads it)."""
import numpy as np

from ..errors import SpharmError


def coefficient_array(C, name):
    """((L+1)^2, 3) complex128 copy of C; SpharmError naming `name` otherwise."""
    try:
        A = np.array(C, dtype=np.complex128)
    except (TypeError, ValueError) as e:
        raise SpharmError(f"{name} must be a ((L+1)^2, 3) array of numbers: {e}") from None
    if A.ndim != 2 or A.shape[1] != 3 or A.shape[0] == 0:
        raise SpharmError(f"{name} must have shape ((L+1)^2, 3), got {A.shape}")
    L = int(round(np.sqrt(A.shape[0]))) - 1
    if (L + 1) ** 2 != A.shape[0]:
        raise SpharmError(f"{name} has {A.shape[0]} rows, not a square (L+1)^2")
    if not np.isfinite(A).all():
        raise SpharmError(f"{name} has NaN or Inf coefficients")
    return A
