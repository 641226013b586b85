"""Spherical parameterization (paper section 2): a bijective, near equal-area map of a closed
genus-0 mesh onto the unit sphere, and its quality report.

The method (native/include/spharm/parameterize.hpp): a progressive mesh collapses the
shortest edges down to a tetrahedron, then vertices are split back one by one, each placed
where none of its faces folds; the map is relaxed on the way (vertex-local descent, and
Laplacian-preconditioned L-BFGS on the whole mesh) on an energy that balances area
distortion with length distortion. Every step that would fold a face is refused, and the
result is certified (every face positively oriented, spherical areas summing to 4 pi) before
it is returned.
"""
import numpy as np

from . import _native, _validate
from .distortion import distortion_costs
from .errors import SpharmError

METHODS = _native.PARAMETERIZE_METHODS  # the names the native parser takes (ParameterizeMethod)
LENGTH_TERMS = _native.LENGTH_TERMS  # ParameterizeOptions.length_term's names


def parameterize(V, F, method=None, progress=None, *, initial=None, **options):
    """Map each vertex of the closed genus-0 mesh (V, F) to a unit vector.

    Inputs (not modified):
      V  (N, 3) vertex positions; F (M, 3) triangles (outward or inward faces: the map is
         oriented like the surface).
      method (default {method!r})
        "equal_area": area distortion first, with a small length term
                     (length_weight <equal_area>) that keeps triangles from shearing.
        "low_stretch": area and length distortion balanced (length_weight <low_stretch>).
      progress  optional callable(fraction) -> bool; returning False cancels (Cancelled).
      initial   optional (N, 3) sphere map with the same faces (e.g. a FreeSurfer sphere):
                it must be bijective; it is only improved (the energy never increases).
    Options (keywords; their defaults, the native ParameterizeOptions', work on every shared
    mesh: {options}):
      length_weight       weight of the length distortion term against the area term;
                          negative or None = the method's default.
      length_term         "symmetric": |J|^2 + |J^-1|^2 (symmetric Dirichlet: lengths neither
                          stretched nor squeezed on the sphere); "stretch": |J^-1|^2 alone
                          (the L2 stretch Praun and Hoppe minimise: only surface lengths
                          squeezed on the sphere cost).
      area_power          p of the area term a (r^p + r^-p) / p (r = sphere / surface area
                          fraction); p > 1 weighs the worst faces more.
      level_growth        relax the whole map each time the vertex count grows by this
                          factor while refining (> 1).
      level_sweeps        vertex-local sweeps at each level.
      level_global_steps  L-BFGS steps at each level (from 100 vertices).
      final_sweeps        rounds at full resolution, each global_steps L-BFGS steps and one
                          local sweep (plus extra work around the worst faces).
      global_steps        L-BFGS steps per final round.
      vertex_iterations   descent steps per vertex visit.
      tolerance           stop the final rounds when the energy falls by less than this
                          fraction in a round.
    Speed: the defaults favour quality on hard shapes (long limbs, e.g. horse_48k); on
    rounder shapes level_growth=1.5, level_sweeps=1, final_sweeps=2 gives the same quality
    in about 60% of the time (measured: igea_134k 27 s, chinese_lion_50k 13 s on the shared
    2-core machine), but horse_48k then keeps ADC 2.03 / 71.6 instead of 1.26 / 11.3.
    Returns S (N, 3) float64 unit vectors, certified bijective.
    Raises SpharmError / MeshError for unusable input (not genus 0, open, non-manifold,
    bad shapes, unknown method or option, a non-bijective initial sphere), Cancelled when
    progress returns False, RuntimeError if the map could not be certified (never returned).
    The result is deterministic for the same input.
    """
    V = _validate.points(V, "V")
    F = _validate.faces(F, len(V))
    o = _validate.options(_native.ParameterizeOptions, "parameterize", dict(options, method=method))
    # The mesh is checked once, by the core, before any work: its spharm::MeshError is MeshError.
    if initial is None:
        S0 = np.zeros((0, 3))
    else:
        S0 = _validate.points(initial, "initial")
        if S0.shape != V.shape:
            raise SpharmError(f"initial has shape {S0.shape}, V has {V.shape}: they must correspond")
        r = np.linalg.norm(S0, axis=1)
        if not np.all(r > 0):
            raise SpharmError("initial has a zero row: it must hold sphere points")
        S0 = S0 / r[:, None]
    return _native.parameterize(V, F, o, S0, progress)


for _m in METHODS:  # each method's own length weight, from the core (method_length_weight)
    parameterize.__doc__ = parameterize.__doc__.replace(f"<{_m}>", f"{_native.method_length_weight(_m):g}")
_validate.document(parameterize, _native.ParameterizeOptions)


def parameterization_quality(V, F, S):
    """Quality of the sphere map S (N, 3) of the mesh (V, F).

    Returns a dict:
      flipped     faces whose sphere triangle is not oriented like the surface's (judged by
                  the surface's signed volume, so inward-facing meshes are handled)
      adc_avg, adc_worst, ldc_avg, ldc_worst   the paper's eqs. 7-10 for the map from the
                  surface (areas normalised to total 1) to the sphere chord triangles (areas
                  normalised to total 1); the worst costs are infinite if any face flipped
      degenerate  zero-area surface faces (skipped by the costs)
      area_sum    the signed spherical areas, summed (4 pi for a bijective map)
      bijective   True when no face is flipped and area_sum is 4 pi (to 1e-8 relative)
    """
    V = _validate.points(V, "V")
    S = _validate.points(S, "S")
    if S.shape != V.shape:
        raise SpharmError(f"S has shape {S.shape}, V has {V.shape}: they must correspond")
    F = _validate.faces(F, len(V))
    q = dict(distortion_costs(V, S, F, after_is_sphere=True))
    c = _native.certify_sphere_map(V, F, S)
    q["area_sum"] = float(c["area_sum"])
    q["bijective"] = bool(c["bijective"])
    return q
