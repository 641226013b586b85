"""Area and length distortion costs of a mesh map (paper section 4.2, eqs. 7-10)."""
from . import _native, _validate


def distortion_costs(S_before, S_after, F, after_is_sphere=True):
    """ADC/LDC of the piecewise-linear map taking each triangle of S_before to S_after.

    Inputs (the house's (V, F) order: the vertex arrays first, then the faces):
      S_before, S_after  (N, 3) the same vertices before and after the map (e.g. the surface
                         V and its sphere map S)
      F                  (M, 3) triangles shared by both
      after_is_sphere    orient S_after's triangles by det[a, b, c] (points around the
                         origin) instead of by their normals against S_before's
    Both meshes are normalised to total area 1. Returns a dict: adc_avg (eq. 7), adc_worst
    (eq. 8), ldc_avg (eq. 9), ldc_worst (eq. 10), flipped (triangles of S_after whose
    orientation disagrees with S_before's; any makes the worst costs infinite), degenerate
    (zero-area triangles of S_before, skipped).
    """
    S0 = _validate.points(S_before, "S_before")
    S1 = _validate.points(S_after, "S_after")
    if S0.shape != S1.shape:
        raise _validate.SpharmError(f"S_before {S0.shape} and S_after {S1.shape} must correspond")
    return _native.distortion_costs(S0, S1, _validate.faces(F, len(S0)), bool(after_is_sphere))
