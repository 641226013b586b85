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
from .mesh_check import check_mesh

METHODS = ("equal_area", "low_stretch")

# Named options of parameterize() and their defaults (see its docstring).
OPTIONS = {
    "length_weight": None,
    "area_power": 1.0,
    "level_growth": 1.2,
    "level_sweeps": 2,
    "level_global_steps": 20,
    "final_sweeps": 4,
    "global_steps": 30,
    "vertex_iterations": 3,
    "tolerance": 1e-4,
}


def _check(V, F):
    """The shared mesh check: a MeshError naming the defect before any work is done."""
    check_mesh(V, F)


def parameterize(V, F, method="equal_area", progress=None, *, initial=None, **options):
    """Map each vertex of the closed genus-0 mesh (V, F) to a unit vector.

    Inputs (not modified):
      V  (N, 3) vertex positions; F (M, 3) triangles (outward or inward faces: the map is
         oriented like the surface).
      method
        "equal_area" (default): area distortion first, with a small length term
                     (length_weight 0.3) that keeps triangles from shearing.
        "low_stretch": area and length distortion balanced (length_weight 1).
      progress  optional callable(fraction) -> bool; returning False cancels (Cancelled).
      initial   optional (N, 3) sphere map with the same faces (e.g. a FreeSurfer sphere):
                it must be bijective; it is only improved (the energy never increases).
    Options (all optional, defaults work on every shared mesh):
      length_weight       weight of the symmetric Dirichlet (length distortion) term
                          against the area term; None = the method's default.
      area_power          p of the area term a (r^p + r^-p) / p (r = sphere / surface area
                          fraction); p > 1 weighs the worst faces more. Default 1.
      level_growth        relax the whole map each time the vertex count grows by this
                          factor while refining (> 1). Default 1.2.
      level_sweeps        vertex-local sweeps at each level. Default 2.
      level_global_steps  L-BFGS steps at each level (from 100 vertices). Default 20.
      final_sweeps        rounds at full resolution, each global_steps L-BFGS steps and one
                          local sweep (plus extra work around the worst faces). Default 4.
      global_steps        L-BFGS steps per final round. Default 30.
      vertex_iterations   descent steps per vertex visit. Default 3.
      tolerance           stop the final rounds when the energy falls by less than this
                          fraction in a round. Default 1e-4.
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
    if method not in METHODS:
        raise SpharmError(f"unknown method {method!r}: choose one of {', '.join(METHODS)}")
    unknown = sorted(set(options) - set(OPTIONS))
    if unknown:
        raise SpharmError(f"unknown option(s) {', '.join(unknown)}: known are {', '.join(OPTIONS)}")
    o = dict(OPTIONS, **options)
    if o["length_weight"] is None:
        o["length_weight"] = 0.3 if method == "equal_area" else 1.0
    if not (float(o["level_growth"]) > 1):
        raise SpharmError(f"level_growth must be > 1, got {o['level_growth']}")
    for k in ("level_sweeps", "level_global_steps", "final_sweeps", "global_steps"):
        if int(o[k]) < 0:
            raise SpharmError(f"{k} must be >= 0, got {o[k]}")
    if int(o["vertex_iterations"]) < 1:
        raise SpharmError(f"vertex_iterations must be >= 1, got {o['vertex_iterations']}")
    if float(o["length_weight"]) < 0 or float(o["area_power"]) <= 0 or float(o["tolerance"]) < 0:
        raise SpharmError("length_weight and tolerance must be >= 0 and area_power > 0")
    _check(V, F)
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
    try:
        return _native.parameterize(
            V, F, method, float(o["length_weight"]), float(o["area_power"]),
            float(o["level_growth"]), int(o["level_sweeps"]), int(o["level_global_steps"]),
            int(o["final_sweeps"]), int(o["vertex_iterations"]), int(o["global_steps"]),
            float(o["tolerance"]), S0, progress)
    except ValueError as e:  # the core's std::invalid_argument
        raise SpharmError(str(e)) from None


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
    q = dict(distortion_costs(F, V, S, after_is_sphere=True))
    c = _native.certify_sphere_map(V, F, S)
    q["area_sum"] = float(c["area_sum"])
    q["bijective"] = bool(c["bijective"])
    return q
