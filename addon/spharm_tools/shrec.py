"""Landmark-free SPHARM registration by rotation search in coefficient space (SHREC, Shen,
Huang, Makedon & Saykin 2007, the paper's ref. [21]).

Two surfaces are compared through their coefficients: by Parseval, the squared L2 distance
over the sphere of X and Y is the squared Frobenius distance of their coefficients. For a
parameter rotation Rp (``rotate_coefficients``) the best object rotation Ro is closed form
(Kabsch on the coefficient rows of degrees >= 1, no reflection), so the search runs over
parameter rotations only, each scored by the distance after its best object rotation.

The search (choices where the 2007 paper and the issue are silent are marked *):
  1. Level 1 is exhaustive: the 42 axes of icosphere level 1 moved to the north pole, each
     with round(3.5 * 2) = 7 spins about it (294 rotations), plus the identity and the three
     half-turns about x, y, z (the sign ambiguity left by first-order-ellipsoid alignment).
  2. * The best candidates of level 1 that lie at least `basin_angle` apart (parameter
     rotation angle) seed `n_starts` independent searches. Each runs levels 2..max_level
     around its current best R: rotations D @ R, D taking an axis of icosphere level r within
     one level-(r-1) spacing of the north pole to it, with spins within one level-(r-1) spin
     step at level-r resolution (round(3.5 * 2^r) spins per turn). Composing on the left keeps
     the local grid free of the axis parameterization's singularity.
  3. * Each seed's best is refined by BFGS over a rotation vector (R = expm(w) R_best) at the
     full degree, with central-difference gradients evaluated in one batched native call.
  4. The best refined seed wins; the second-best seed (another basin) is reported as
     `runner_up`, so a shape with a symmetry, whose basins are equally good, is flagged
     `ambiguous` instead of being aligned at random without a word.
The search levels score degrees 1..search_degree (a low-pass view that is cheap and
smooth); refinement and the reported distances use 1..degree.
"""
import functools
from dataclasses import dataclass, field

import numpy as np

from . import _native, _validate
from .errors import SpharmError
from .rigid import nearest_rotation
from .sh_rotation import rotate_coefficients

_FOUR_PI = 4 * np.pi


@dataclass
class ShrecAlignment:
    """Result of align_shrec.

    coeffs: the aligned coefficients, X_al(s) = scale * Ro X(Rp^T s) + translation (the
    centroid moved onto the template's), at C's degree. param_rotation Rp (3x3): as in
    rotate_coefficients. object_rotation Ro (3x3). scale (1 unless scale=True).
    translation (3,). distance: RMS distance over the sphere, sqrt(d2 / 4 pi), between the
    centred aligned surface and the centred template at `degree` (d2 the squared coefficient
    distance of degrees 1..degree); initial_distance: the same before any rotation.
    runner_up: the refined distance of the best seed that ended at least basin_angle from
    the winner (inf if none did); ambiguous: runner_up <= (1 + ambiguity_tol) * distance, the template cannot tell
    the two alignments apart (a symmetric shape); runner_up_rotation: its Rp.
    candidates: rotations scored; degree, search_degree: the degrees used.
    """
    coeffs: np.ndarray
    param_rotation: np.ndarray
    object_rotation: np.ndarray
    scale: float
    translation: np.ndarray
    distance: float
    initial_distance: float
    runner_up: float
    ambiguous: bool
    candidates: int
    degree: int
    search_degree: int
    runner_up_rotation: np.ndarray = field(default_factory=lambda: np.full((3, 3), np.nan))


def rotation_angle(R1, R2):
    """Angle (rad) of the rotation R1^T R2."""
    c = (np.trace(np.asarray(R1).T @ np.asarray(R2)) - 1) / 2
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def _to_north(p):
    """The smallest rotation taking unit vector p to (0, 0, 1) (a half-turn about x for -z)."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(p, z)
    s, c = np.linalg.norm(v), float(p @ z)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    K = _skew(v / s)
    return np.eye(3) + s * K + (1 - c) * K @ K


def _skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0.0]])


def _expm(w):
    """Rodrigues: the rotation by |w| about w/|w|."""
    t = np.linalg.norm(w)
    if t < 1e-15:
        return np.eye(3) + _skew(w)
    K = _skew(w / t)
    return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K


def _rz(g):
    c, s = np.cos(g), np.sin(g)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _spins(level):
    return int(round(3.5 * 2 ** level))


def _axes(level):
    V, F = _native.icosphere(level)
    V = np.asarray(V)
    e = np.asarray(F)
    spacing = float(np.mean(np.arccos(np.clip(np.einsum("ij,ij->i", V[e[:, 0]], V[e[:, 1]]), -1, 1))))
    return V, spacing


def _frozen(fn):
    """fn's array, computed once per argument and read-only (every search reuses it)."""
    @functools.lru_cache(maxsize=None)
    def cached(*args):
        a = fn(*args)
        a.setflags(write=False)
        return a
    return functools.wraps(fn)(cached)


@_frozen
def level1_rotations():
    """Level 1 of the search: 42 axes x 7 spins, then identity and the three half-turns."""
    axes, _ = _axes(1)
    n = _spins(1)
    Rs = [_rz(2 * np.pi * k / n) @ _to_north(p) for p in axes for k in range(n)]
    Rs += [np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])]
    return np.array(Rs)


@_frozen
def local_rotations(level):
    """The level-r perturbations D (level >= 2): axes of icosphere level r within one
    level-(r-1) spacing of the north pole, moved to it, times spins within one level-(r-1)
    spin step; the identity included."""
    axes, _ = _axes(level)
    _, coarse = _axes(level - 1)
    near = axes[np.arccos(np.clip(axes[:, 2], -1, 1)) <= coarse * (1 + 1e-9)]
    n, n0 = _spins(level), _spins(level - 1)
    ks = [k for k in range(-n, n + 1) if abs(k / n) <= 1 / n0 + 1e-12]
    Ds = [np.eye(3)] + [_rz(2 * np.pi * k / n) @ _to_north(p) for p in near for k in ks]
    return np.array(Ds)


class _Scorer:
    def __init__(self, C, Ct, scale):
        self.C, self.Ct, self.scale = C, Ct, bool(scale)
        self.count = 0

    def __call__(self, Rs, degree):
        Rs = np.ascontiguousarray(np.asarray(Rs, dtype=np.float64).reshape(-1, 9))
        self.count += len(Rs)
        d2, Ro, sc = _native.score_rotations(self.C, self.Ct, Rs, int(degree), self.scale)
        return np.asarray(d2), np.asarray(Ro).reshape(-1, 3, 3), np.asarray(sc)


def _refine(score, R0, degree, gtol, h=1e-4, max_iter=60):
    """BFGS over w with R = expm(w) R0, central-difference gradients in one native call."""
    from scipy.optimize import minimize

    steps = np.vstack([np.eye(3), -np.eye(3)]) * h

    def f_and_g(w):
        base = _expm(w)
        Rs = [base @ R0] + [_expm(d) @ base @ R0 for d in steps]
        d2, _, _ = score(np.array(Rs), degree)
        return d2[0], (d2[1:4] - d2[4:7]) / (2 * h)

    res = minimize(f_and_g, np.zeros(3), jac=True, method="BFGS",
                   options=dict(maxiter=max_iter, gtol=gtol))
    return nearest_rotation(_expm(res.x) @ R0)


def align_shrec(C, C_template, *, degree=None, search_degree=12, max_level=4, n_starts=6,
                basin_angle=np.pi / 4, scale=False, refine=True, ambiguity_tol=0.05):
    """Align a surface to a template by parameter and object rotation (SHREC; module docstring).

    C, C_template: ((L+1)^2, 3) complex coefficients (any degrees; typically both from
    align_foe, which the level-1 grid does not need but which makes the answer near the
    identity). degree (default the smaller L): degrees 1..degree are compared in refinement
    and in the reported distances; search_degree (12, at most degree): degrees compared by
    the grid levels. max_level (4, in 1..6): finest icosphere level of axes. n_starts (6):
    basins searched, seeded by the best level-1 candidates at least basin_angle (rad) apart
    (more than the 4 half-turn alignments of an ellipsoid, which a near-ellipsoidal shape
    makes nearly equal at the grid's resolution).
    scale: also fit a scale factor (default False: sizes are kept). refine: BFGS refinement
    after the grid (default True). ambiguity_tol (0.05): relative margin for `ambiguous`.
    Returns a ShrecAlignment. C and C_template are not modified.
    """
    C, L = _validate.coefficients(C, "C")
    Ct, Lt = _validate.coefficients(C_template, "C_template")
    if min(L, Lt) < 1:
        raise SpharmError("align_shrec needs coefficients of degree >= 1 in both C and C_template")
    degree = min(L, Lt) if degree is None else _validate.degree(degree, "degree")
    if not 1 <= degree <= min(L, Lt):
        raise SpharmError(f"degree must be in 1..{min(L, Lt)} (the smaller expansion degree), got {degree}")
    search_degree = min(_validate.degree(search_degree, "search_degree"), degree)
    if search_degree < 1:
        raise SpharmError("search_degree must be >= 1")
    for name, v, lo, hi in (("max_level", max_level, 1, 6), ("n_starts", n_starts, 1, 50)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
            raise SpharmError(f"{name} must be an integer in {lo}..{hi}, got {v!r}")
    a = np.ascontiguousarray(C[: (degree + 1) ** 2])
    b = np.ascontiguousarray(Ct[: (degree + 1) ** 2])
    if np.linalg.norm(b[1:]) == 0 or np.linalg.norm(a[1:]) == 0:
        raise SpharmError("a surface with all coefficients of degree >= 1 zero (a point) cannot be aligned")
    score = _Scorer(a, b, scale)
    # BFGS stops when the gradient of d2 is negligible next to the surfaces' own size.
    gtol = 1e-10 * (np.linalg.norm(a[1:]) ** 2 + np.linalg.norm(b[1:]) ** 2)

    # Level 1, exhaustive; seeds in distinct basins.
    R1 = level1_rotations()
    d2, _, _ = score(R1, search_degree)
    seeds = []
    for i in np.argsort(d2, kind="stable"):
        if all(rotation_angle(R1[i], R1[j]) >= basin_angle for j in seeds):
            seeds.append(int(i))
        if len(seeds) == n_starts:
            break

    finals = []
    for i in seeds:
        R, best = R1[i], d2[i]
        for level in range(2, max_level + 1):
            Rs = np.einsum("kij,jl->kil", local_rotations(level), R)
            dl, _, _ = score(Rs, search_degree)
            j = int(np.argmin(dl))
            if dl[j] <= best:
                R, best = Rs[j], dl[j]
        if refine:
            R = _refine(score, R, degree, gtol)
        finals.append(R)
    dfin, Ros, scs = score(np.array(finals), degree)
    order = np.argsort(dfin, kind="stable")
    k = int(order[0])
    Rp, Ro, s = finals[k], Ros[k], float(scs[k])
    d0, _, _ = score(np.eye(3)[None], degree)

    out = s * (rotate_coefficients(C, Rp) @ Ro.T)
    mu, mu_t = np.real(C[0]) / np.sqrt(_FOUR_PI), np.real(Ct[0]) / np.sqrt(_FOUR_PI)
    t = mu_t - s * Ro @ mu
    out[0] = Ct[0].real.astype(np.complex128)
    distance = float(np.sqrt(dfin[k] / _FOUR_PI))
    # Seeds that converged into the winner's basin are not a second answer.
    others = [int(j) for j in order[1:] if rotation_angle(finals[int(j)], Rp) >= basin_angle]
    if others:
        runner_up, runner_rot = float(np.sqrt(dfin[others[0]] / _FOUR_PI)), finals[others[0]]
    else:
        runner_up, runner_rot = float("inf"), np.full((3, 3), np.nan)
    return ShrecAlignment(coeffs=out, param_rotation=Rp, object_rotation=Ro, scale=s, translation=t,
                          distance=distance, initial_distance=float(np.sqrt(d0[0] / _FOUR_PI)),
                          runner_up=runner_up, ambiguous=bool(runner_up <= (1 + ambiguity_tol) * distance),
                          candidates=score.count, degree=degree, search_degree=search_degree,
                          runner_up_rotation=runner_rot)
