"""Landmark-guided SPHARM registration (paper section 4) and landmark-free FOE alignment.

Object space (section 4, first paragraph): ``align_landmarks`` scales the individual so that
its landmarks' centroid size equals the template's, then fits the landmarks rigidly in the
least-squares sense (ICP with known correspondence: one closed-form Kabsch step, no
reflection).

Parameter space (sections 4.1-4.3): ``stps`` is Wahba's thin-plate pseudo-spline (m = 2,
eqs. 4-6) as a warp of the sphere; ``register_landmarks`` runs BSTPS, HSTPS, R-BSTPS or
R-HSTPS and scores every candidate with ``distortion_costs`` (eqs. 7-10) under the selection
rule of 4.2.3 (worst ADC, then average ADC, worst LDC, average LDC; the number of flipped
faces is compared first, so an unfolded result always beats a folded one).

Displacement schemes (``scheme=``):
  "tangent" (default) the geodesic displacement of each landmark, a tangent vector at it, is
            splined in 3D, projected on the tangent plane of each point and applied with the
            exponential map. No pole or date-line singularity; rotating landmarks and points
            together rotates the result.
  "chord"   the chord Q_i - P_i is splined in 3D and X + u(X) is put back on the sphere.
  "angles"  the paper's (delta theta, delta phi) scheme; singular at the poles (which is why
            the paper rotates landmarks away from them).

Choices where the paper is silent:
  * The spin gamma about the pole is not sampled (the paper sets gamma = 0) but set in closed
    form to the spin that best aligns the rotated individual landmarks with the template's
    (spin="zero" keeps the paper's gamma = 0). For the angle scheme a spin changes nothing but
    the delta-phi wrap; for the equivariant schemes it makes the search over (alpha, beta)
    complete.
  * R-variants: each landmark set is rotated so that its own minimiser of max_i |P . P_i|
    becomes the north pole (4.3.3); of the two minimisers +-P of the individual's set, and for
    the spin, the choice closest to the rotated template landmarks is taken. With the
    rotation-equivariant schemes the template's rotation cancels when the result is rotated
    back, so R-HSTPS differs from HSTPS only by where the rotation samples fall.
  * HSTPS samples the axes of icosphere levels 1..max_level (42, 162, 642, 2562), level 1
    exhaustively, later levels only within one level-(r-1) spacing of the current top_k, and
    stops when a level does not improve the best; the unrotated net is a candidate too.
  * Candidates are scored on the individual's own mesh when it has at most search_faces faces,
    otherwise on an icosphere with about search_faces faces (the warp's distortion does not
    depend on the mesh it is measured on, up to sampling); the final top_k are re-scored on the
    full mesh.
  * fold_free (default True for every method): a result flipping only a few faces (at most
    max(64, M/200); slivers of the input map, which any warp that is not affine at their
    scale flips, or small overlaps near landmarks) is untangled locally: vertices of the
    flipped faces, never a landmark vertex, move to maximise the smallest orientation margin
    of their 1-ring (into its kernel), the movable set growing ring by ring until no face is
    flipped (res.repaired counts the vertices moved). Otherwise the displacement is
    split into 2, 4, ..., max_steps STPS steps along the landmarks' geodesics (a composition
    of near-identity warps), each again untangled if needed; landmarks still land exactly.
  * Every returned map is certified: no flipped face AND a signed spherical area of 4 pi (a
    warp of landmarks in another order can flip nothing and still cover the sphere several
    times). Otherwise RegistrationFoldError is raised; it carries the best uncertified result
    and names the landmark pairs at fault (targets that coincide, or the pairs whose
    arrangement differs most between the two spheres). The paper's methods as published
    (fold_free=False, folded maps with infinite worst costs as in its Table 3) are reached
    through that error's result. Why one default for every method: a default that depends on
    the method is a second copy of it, and an uncertified map must never pass silently.
"""
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from . import _native, _validate
from .distortion import distortion_costs
from .errors import RegistrationFoldError, SpharmError
from .expansion import expand
from .reconstruction import reconstruct
from .sh_rotation import rotate_coefficients

METHODS = _native.REGISTER_METHODS  # RegisterMethod's names, in the core's order
DEFAULT_METHOD = _validate.option_defaults(_native.RegisterOptions)["method"]
SCHEMES = _native.STPS_SCHEMES  # StpsScheme's names (the core parses and checks them)


def _landmarks(X, name, tol=1e-2):
    """(n, 3) landmark positions on the sphere, normalised (published targets are rounded)."""
    A = _validate.points(X, name)
    r = np.linalg.norm(A, axis=1)
    bad = np.flatnonzero(np.abs(r - 1) > tol)
    if bad.size:
        raise SpharmError(f"{name} must lie on the unit sphere: row {int(bad[0])} has norm {r[bad[0]]:.6g}")
    return A / r[:, None]


# ---------------------------------------------------------------- object space

def align_landmarks(V_ind, lm_ind_xyz, lm_tpl_xyz, scale=True):
    """Object-space alignment of an individual to a template by corresponding landmarks.

    scale=True multiplies by the ratio of landmark centroid sizes (RMS distance to the
    centroid), template over individual; then the least-squares rotation (no reflection) and
    translation take the individual's landmarks onto the template's.
    Returns (Vn, T): the moved vertices and the 4x4 transform, Vn = (T @ [V, 1]^T)^T[:, :3].
    """
    V = _validate.points(V_ind, "V_ind")
    A = _validate.points(lm_ind_xyz, "lm_ind_xyz")
    B = _validate.points(lm_tpl_xyz, "lm_tpl_xyz")
    if A.shape != B.shape:
        raise SpharmError(f"lm_ind_xyz {A.shape} and lm_tpl_xyz {B.shape} must correspond row by row")
    fit = _native.align_landmarks(A, B, bool(scale))
    T = np.asarray(fit["T"])
    return V @ T[:3, :3].T + T[:3, 3], T


# ---------------------------------------------------------------- STPS

class STPS:
    """Wahba's spherical thin-plate pseudo-spline warp (m = 2) taking P_i to Q_i.

    u(X) maps sphere points X (k, 3) to their new unit-vector positions; u.field(X) is the
    splined displacement itself ((k, 3) tangent/chord vectors, or (k, 2) (dtheta, dphi)).
    """

    def __init__(self, P, Q, scheme="tangent"):
        P = _landmarks(P, "P")
        Q = _landmarks(Q, "Q")
        if P.shape != Q.shape:
            raise SpharmError(f"P {P.shape} and Q {Q.shape} must correspond row by row")
        self._warp = _native.Stps(P, Q, scheme)
        self.scheme, self.P, self.Q = scheme, P, Q

    def __call__(self, X):
        return self._warp(_landmarks(X, "X", tol=1e-6))

    def field(self, X):
        return self._warp.field(_landmarks(X, "X", tol=1e-6))


def stps(P, Q, scheme="tangent"):
    """The STPS warp taking unit vectors P (n, 3) to Q (n, 3); see STPS."""
    return STPS(P, Q, scheme)


def stps_kernel(z):
    """Wahba's pseudo-spline kernel R(z) = (q2(z) - 1/3) / (4 pi), m = 2 (eq. 4)."""
    return _native.stps_kernel(np.asarray(z, dtype=np.float64))


def pole_point(L):
    """Section 4.3.3: the unit P minimising max_i |P . L_i| (landmarks L (n, 3)); the
    R-variants rotate P to the north pole. Either sign of P is a minimiser."""
    return np.asarray(_native.pole_point(_landmarks(L, "L")))


def selection_order(costs):
    """Indices of a list of distortion-cost dicts, best first, by the selection rule of 4.2.3
    (flipped faces first, then worst ADC, average ADC, worst LDC, average LDC)."""
    return list(_native.selection_order([dict(c) for c in costs]))


# ---------------------------------------------------------------- parameter space

@dataclass
class Registration:
    """Result of register_landmarks.

    sphere: the individual's new map (N, 3); costs: distortion_costs of it against the
    original map; rotation: the rigid rotation applied to the individual's net before the
    warp, in the template's frame; template_rotation: the R-variants' pole rotation of the
    template (identity otherwise); landmark_error: max angle (rad) between moved and target
    landmarks, measured on the warp (landmark vertices never move in the untangling; a
    landmark inside a face follows its vertices); steps: STPS steps of the warp (1 unless fold avoidance split it); candidates:
    rotations scored; levels: HSTPS levels run; search_faces: faces of the scoring mesh;
    repaired: vertices moved by the local untangling of fold_free (0 when none was needed);
    coeffs: SPHARM coefficients recomputed on the new map when V and L were given;
    area_sum: the map's signed spherical area (4 pi: the sphere covered once); certified: no
    flipped face and area_sum 4 pi (always True for a returned Registration).
    """
    sphere: np.ndarray
    costs: dict
    rotation: np.ndarray
    landmark_error: float
    method: str
    scheme: str
    steps: int = 1
    candidates: int = 0
    levels: int = 0
    search_faces: int = 0
    repaired: int = 0
    template_rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    coeffs: Optional[np.ndarray] = None
    area_sum: float = 4 * np.pi
    certified: bool = True

    @property
    def folded(self):
        """True unless the map is certified (no flipped face and area_sum 4 pi)."""
        return not self.certified


def register_landmarks(S_ind, F_ind, lm_ind_sphere, lm_tpl_sphere, method=None, *, V=None, L=None,
                       expand_options=None, progress=None, **options):
    """Warp the individual's spherical map so that its landmarks land on the template's.

    S_ind (N, 3) unit vectors and F_ind (M, 3) faces: the individual's map. lm_ind_sphere:
    the individual's landmarks on S_ind, as (n, 3) points or as n vertex indices into S_ind;
    lm_tpl_sphere (n, 3): their targets on the template's sphere. method (default
    {method!r}): "bstps", "hstps", "r-bstps", "r-hstps".
    Options (keywords; defaults are the native RegisterOptions': {options}):
      scheme: "tangent", "chord", "angles" (the paper's); spin: "fit" (closed-form spin
      about the pole) or "zero" (the paper's gamma = 0); top_k: candidates kept per HSTPS
      level; max_level: finest icosphere level of rotation axes; search_faces: scoring-mesh
      size (module docstring); fold_free with max_steps and repair_faces (-1: max(64, M/200);
      0 disables the local untangling): fold avoidance.
    V and L: the individual's surface and a degree, to recompute its SPHARM coefficients on
    the new map (res.coeffs, by expand(V, res.sphere, L, **expand_options)).
    progress: callable(fraction) -> True/False/None; False cancels (raises Cancelled); long
    fold-avoidance loops report at least every ~0.1 s.
    Returns a certified Registration (no flipped face, the sphere covered once); raises
    RegistrationFoldError when no certified warp exists or was found (it names the landmark
    pairs at fault and carries the best uncertified result), SpharmError for bad input (an
    option out of range is refused by the core's one check, RegisterOptions::validate).
    """
    S = _validate.unit_vectors(S_ind, "S_ind")
    F = _validate.faces(F_ind, len(S), "F_ind")
    idx = np.asarray(lm_ind_sphere)
    if idx.ndim == 1 and idx.size and np.issubdtype(idx.dtype, np.integer):
        bad = np.flatnonzero((idx < 0) | (idx >= len(S)))
        if bad.size:
            raise SpharmError(f"lm_ind_sphere[{int(bad[0])}] = {int(idx[bad[0]])}: landmark vertex "
                              f"indices must lie in 0..{len(S) - 1}")
        P = S[idx]
    else:
        P = _landmarks(lm_ind_sphere, "lm_ind_sphere")
    Q = _landmarks(lm_tpl_sphere, "lm_tpl_sphere")
    if P.shape != Q.shape:
        raise SpharmError(f"{len(P)} individual landmarks but {len(Q)} template landmarks")
    o = _validate.options(_native.RegisterOptions, "register_landmarks", dict(options, method=method))
    if (V is None) != (L is None):
        raise SpharmError("pass both V and L to recompute the coefficients, or neither")
    if V is not None:
        V = _validate.points(V, "V")
        if len(V) != len(S):
            raise SpharmError(f"V has {len(V)} vertices but S_ind has {len(S)}")
    out = _native.register_landmarks(S, F, P, Q, o, progress)
    res = Registration(sphere=out["sphere"], costs=distortion_costs(S, out["sphere"], F),
                       rotation=out["rotation"], landmark_error=float(out["landmark_error"]),
                       method=o.method, scheme=o.scheme, steps=out["steps"],
                       candidates=out["candidates"], levels=out["levels"],
                       search_faces=out["search_faces"], repaired=out["repaired"],
                       template_rotation=out["template_rotation"],
                       area_sum=float(out["area_sum"]), certified=bool(out["certified"]))
    if not res.certified:
        raise RegistrationFoldError(_fold_message(o, res, out["fault"], out["fault_pairs"]), res,
                                    out["fault_pairs"])
    if V is not None:
        res.coeffs = expand(V, res.sphere, L, **(expand_options or {}))
    return res


def _fold_message(o, res, fault, pairs):
    """What went wrong with an uncertified registration and what to change."""
    named = ", ".join(f"({i}, {j})" for i, j in pairs)
    if fault == "coincident_targets":
        return (f"template landmarks {named} coincide while the individual's do not: no "
                "bijective map takes two points to one; remove or correct one of each pair in "
                "lm_tpl_sphere")
    what = (f"flips {res.costs['flipped']} faces" if fault == "flipped_faces" else
            f"flips no face but covers the sphere {res.area_sum / (4 * np.pi):.3g} times")
    how = (f"the best {o.method} warp ({res.steps} STPS steps) {what}"
           if o.fold_free else f"{o.method} without fold_free {what}")
    blame = (f"landmark pairs {named} are arranged differently on the two spheres: check that "
             "lm_ind_sphere[i] and lm_tpl_sphere[i] are the same landmark"
             if pairs else "the landmarks' arrangement agrees on both spheres")
    fix = ("; or raise max_steps/top_k" if o.fold_free else "; pass fold_free=True for a certified map")
    return f"no certified (fold-free, single-covering) map: {how}; {blame}{fix}"


_validate.document(register_landmarks, _native.RegisterOptions)


# ---------------------------------------------------------------- landmark-free: FOE

_Y1 = np.sqrt(3 / (8 * np.pi))


def _degree1_matrix(C):
    """A (3x3, real) with the degree-1 part of the surface equal to A @ p for unit p:
    Y_1^{+-1} = -+sqrt(3/8pi)(x +- iy), Y_1^0 = sqrt(3/4pi) z (Condon-Shortley)."""
    cm, c0, cp = C[1], C[2], C[3]  # rows l*l + l + m for m = -1, 0, 1
    return np.real(np.stack([_Y1 * (cm - cp), -1j * _Y1 * (cm + cp), np.sqrt(2) * _Y1 * c0], axis=1))


def align_foe(V, S, L, *, return_info=False, coefficients=None, **expand_options):
    """Landmark-free first-order-ellipsoid (FOE) normalisation (Brechbuhler et al. 1995).

    The degree-1 part of the expansion is an ellipsoid x(p) = c + A p, A = U diag(s) W^T.
    The surface is centred (c removed), rotated in object space by U^T and its map rotated by
    W^T, so that the ellipsoid's axes, longest first, lie along x, y, z of the object and the
    parameter point (1, 0, 0) (theta = pi/2, phi = 0) maps onto the longest axis, the north
    pole onto the shortest (A becomes diag(s1, s2, s3)).
    Sign conventions (the SVD fixes each axis only up to a sign shared by object and map):
      * both rotations are proper (det +1); if det A < 0 (map and surface orientations
        disagree) the third semi-axis is reported negative (no rotation removes a reflection);
      * of the four remaining half-turns about a common axis, the one making the third moments
        of the aligned surface over the sphere, mean(x^3) and mean(y^3), non-negative is taken
        (shapes symmetric under such a half-turn, e.g. an exact ellipsoid, stay ambiguous).
    Returns C ((L+1)^2, 3) complex, the coefficients of the normalised surface on the rotated
    map; with return_info=True also a dict: R (object rotation), Q (map rotation, p' = Q p),
    center, axes (s1, s2, +-s3), sphere (the rotated map), vertices (the moved surface).
    coefficients: the expansion of V on S at degree L when the caller already has it (it is
    then used as given, not fitted again; expand_options are ignored).
    """
    V = _validate.points(V, "V")
    S = _validate.unit_vectors(S, "S")
    L = _validate.degree(L)
    if L < 1:
        raise SpharmError("the first-order ellipsoid needs L >= 1")
    if coefficients is None:
        C = expand(V, S, L, **expand_options)
    else:
        C, Lc = _validate.coefficients(coefficients, "coefficients")
        if Lc != L:
            raise SpharmError(f"coefficients are of degree {Lc}, not L = {L}")
    center = np.real(C[0]) / np.sqrt(4 * np.pi)
    U, s, Wt = np.linalg.svd(_degree1_matrix(C))
    W = Wt.T
    if np.linalg.det(U) < 0:  # flip a shared sign: A unchanged
        U[:, 2] *= -1
        W[:, 2] *= -1
    if np.linalg.det(W) < 0:  # orientation disagrees: only the map's axis can flip
        W[:, 2] *= -1
        s = s * np.array([1, 1, -1])
    # Third moments of the aligned surface on a near-uniform sampling of the new map.
    ico, _ = _native.icosphere(4)
    X = (reconstruct(C, ico @ W.T) - center) @ U
    m = np.mean(X ** 3, axis=0)
    D = np.ones(3)
    if m[0] < 0 and m[1] < 0:
        D[[0, 1]] = -1
    elif m[0] < 0:
        D[[0, 2]] = -1
    elif m[1] < 0:
        D[[1, 2]] = -1
    R = (U * D).T          # object rotation: x' = R (x - c)
    Q = (W * D).T          # map rotation: p' = Q p
    V2 = (V - center) @ R.T
    S2 = S @ Q.T
    # The fit on the rotated map is the rotated fit (the basis of each degree only mixes
    # unitarily under a rotation), so rotate the coefficients instead of expanding again.
    C2 = rotate_coefficients(C, Q) @ R.T
    C2[0] -= (R @ center) * np.sqrt(4 * np.pi)
    if return_info:
        return C2, dict(R=R, Q=Q, center=center, axes=s, sphere=S2, vertices=V2)
    return C2
