"""Correspondence refinement: a smooth, fold-free warp of a subject's sphere so that its
surface, sampled on the template's sampling mesh, lands on the template's points.

Why: an equal-area map spreads any local change of area (a bump) over the whole sphere, so
two shapes that differ only locally get maps that differ globally, and sample points with
the same index stop corresponding far from the change (NOTES section 10). After object and
parameter alignment (align_shrec, or landmarks and register_landmarks), this step moves the
subject's sample points on its own sphere instead.

The warp: w(s) = (s + u(s)) / |s + u(s)|, u a tangent field spanned by the gradients and
curls of the real harmonics of degrees 1..warp_degree (each field scaled to unit L2 norm
over the sphere; the degree-1 curls are the rotations). Its coefficients minimise
    E = sum_i a_i rho(|P_i (Ro X(w(s_i)) + t - Y(s_i))|) / sum_i a_i
        + smoothness * R^2 * sum_k (l_k (l_k + 1) / 2)^2 alpha_k^2
(a_i the spherical areas of the sample points, Y the template, R^2 its mean squared radius
so that `smoothness` has no unit, rho Tukey's biweight (or Huber's loss) so that a local
difference such as a bump is an outlier the warp does not chase, P_i = I - (1 - nu) n_i n_i^T
with n_i the template's normal at sample i: a residual counts its component along the
template's normal with weight nu = normal_weight, since a local difference of shape lies
mostly along the normal and a full match of it slides the points along the surface towards
it), by Gauss-Newton with
iteratively re-weighted residuals; each step also refits the object rotation and
translation (Ro, t) by weighted Kabsch (positions in full) when rigid=True. A step is taken only if it lowers
E and keeps the warped sampling mesh bijective (parameterization_quality of the sampling mesh and its warped copy: no face
flipped, signed areas summing to 4 pi), so the result is certified fold-free.
"""
from dataclasses import dataclass
from typing import Optional

import numpy as np

from . import _validate
from .errors import SpharmError
from .expansion import expand, sph_harm, sphere_angles, vertex_sphere_areas
from .parameterization import parameterization_quality
from .reconstruction import reconstruct, vertex_normals
from .rigid import kabsch
from .sampling import icosphere


@dataclass
class Correspondence:
    """Result of refine_correspondence.

    sphere (P, 3): the warped sample points w(s_i) on the subject's sphere; points (P, 3):
    the correspondence points Ro X(w(s_i)) + t in the template's frame; faces (M, 3): the
    sampling mesh; object_rotation Ro, translation t; rms_before / rms_after: area-weighted
    RMS distance to the template's points at the same sample index, before (identity warp,
    same rigid fit) and after; iterations; converged (the last relative decrease of E was
    below tol, or no descent step was left; False when max_iter ran out or only folding
    steps would have lowered E); quality: parameterization_quality of the sampling mesh
    and the warped sampling (its 'bijective' is True by construction); warp: the field's
    coefficients; coeffs: the subject re-expanded on the refined correspondence when
    coeffs_degree was given (X_refined(s) = points at s); landmark_residual: with landmarks,
    the largest angle (rad) between a held landmark's warped position w(p_j) and its
    target q_j, else None.
    """
    sphere: np.ndarray
    points: np.ndarray
    faces: np.ndarray
    object_rotation: np.ndarray
    translation: np.ndarray
    rms_before: float
    rms_after: float
    iterations: int
    converged: bool
    quality: dict
    warp: np.ndarray
    coeffs: Optional[np.ndarray] = None
    landmark_residual: Optional[float] = None


def _tangent_frame(P):
    """Two orthonormal tangent vectors at each unit vector P (N, 3)."""
    a = np.where(np.abs(P[:, 2:3]) < 0.9, np.array([[0.0, 0, 1]]), np.array([[1.0, 0, 0]]))
    e1 = np.cross(a, P)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(P, e1)


def _real_harmonics(L, P):
    """Real orthonormal harmonics of degrees 1..L at P: (N, (L+1)^2 - 1) and their degrees."""
    Y = sph_harm(L, *sphere_angles(P))
    cols, deg = [], []
    for l in range(1, L + 1):
        for m in range(-l, l + 1):
            y = Y[:, l * l + l + abs(m)]
            cols.append(y.real if m == 0 else np.sqrt(2) * (y.real if m > 0 else y.imag))
            deg.append(l)
    return np.array(cols).T, np.array(deg)


def warp_basis(L, S, h=1e-5):
    """Tangent fields at S (N, 3): grad Y_k and S x grad Y_k for the real harmonics of
    degrees 1..L, each scaled by 1/sqrt(l(l+1)) (unit L2 norm over the sphere).
    Returns (B (N, 3, K), degrees (K,)); surface gradients by central differences."""
    e1, e2 = _tangent_frame(S)
    grad = 0
    for e in (e1, e2):
        plus = S + h * e
        minus = S - h * e
        Yp, deg = _real_harmonics(L, plus / np.linalg.norm(plus, axis=1, keepdims=True))
        Ym, _ = _real_harmonics(L, minus / np.linalg.norm(minus, axis=1, keepdims=True))
        grad = grad + ((Yp - Ym) / (2 * h))[:, None, :] * e[:, :, None]
    grad = grad / np.sqrt(deg * (deg + 1.0))
    curl = np.cross(S[:, :, None], grad, axis=1)
    return np.concatenate([grad, curl], axis=2), np.concatenate([deg, deg])


_BASES = {}


def cached_warp_basis(L, S):
    """warp_basis(L, S), read-only, kept for the last two (L, S): a cohort warps every
    subject on the same sampling."""
    S = np.ascontiguousarray(S, dtype=np.float64)
    key = (int(L), S.shape, S.tobytes())
    out = _BASES.get(key)
    if out is None:
        out = warp_basis(L, S)
        for a in out:
            a.setflags(write=False)
        if len(_BASES) >= 2:
            _BASES.pop(next(iter(_BASES)))
        _BASES[key] = out
    return out


def _kabsch(X, Y, w):
    """Ro, t minimising sum_i w_i |Ro X_i + t - Y_i|^2 (proper rotation)."""
    wn = w / w.sum()
    mx, my = wn @ X, wn @ Y
    Ro = np.ascontiguousarray(kabsch((X - mx)[None], Y - my, wn)[0].T)  # column vectors
    return Ro, my - Ro @ mx


# Weight of the held landmarks (refine_correspondence(landmarks=)): a landmark off its target
# by 0.01 rad costs 0.1 R^2, a hundred times the usual residual energy, so landmarks stay
# within a few thousandths of a radian (the residual is measured and returned).
LANDMARK_WEIGHT = 1e3


ROBUST = {"tukey": 4.685, "huber": 1.345}   # tuning constants: 95% efficiency at the normal

# Weight of a residual's component along the template's normal (module docstring): with 1
# (positions matched in full) a planted bump slides its neighbours' points towards it and a
# group test finds the sliding too (bench/results/correspondence_normal_weight.md).
NORMAL_WEIGHT = 0.3


def _robust_weights(r, how, scale):
    """IRLS weights of the residual norms r (P, 3) for the loss `how` at tuning * scale. A
    rejected point keeps a weight of 1e-6, so that no sample drops out of the solve."""
    a = np.linalg.norm(r, axis=1)
    c = ROBUST[how] * scale
    if how == "huber":
        return np.where(a <= c, 1.0, c / np.maximum(a, 1e-300))
    u = a / c
    return np.where(u < 1, (1 - u * u) ** 2, 1e-6)


def _normal_equations(D, M, rig, a, r):
    """J^T diag(a) J and J^T diag(a) r for the residuals' Jacobian J_p = [D_p M_p | rig_p]:
    D (two (P, 3): dX along the tangent frame), M (two (P, K): the frame coordinates of the
    warp fields), rig (P, 3, 6) or None. J_p's warp block has rank 2, so the warp block of
    J^T J is N^T N with N (2P x K) = the rows M_p scaled by the Cholesky factor of
    a_p D_p^T D_p (2 x 2), a third of the work of the (3P x K) Jacobian's Gram matrix."""
    K = M[0].shape[1]
    n = K + (0 if rig is None else rig.shape[2])
    A, g = np.empty((n, n)), np.empty(n)
    g00, g01, g11 = (a * np.einsum("pi,pi->p", D[e], D[f]) for e, f in ((0, 0), (0, 1), (1, 1)))
    l11 = np.sqrt(g00)
    l21 = np.divide(g01, l11, out=np.zeros_like(g01), where=l11 > 0)
    l22 = np.sqrt(np.maximum(g11 - l21 ** 2, 0))
    N = np.concatenate([l11[:, None] * M[0] + l21[:, None] * M[1], l22[:, None] * M[1]])
    A[:K, :K] = N.T @ N
    Maw = [M[e] * a[:, None] for e in range(2)]
    g[:K] = Maw[0].T @ np.einsum("pi,pi->p", D[0], r) + Maw[1].T @ np.einsum("pi,pi->p", D[1], r)
    if rig is not None:
        ra = rig * a[:, None, None]
        A[:K, K:] = sum(Maw[e].T @ np.einsum("pi,pij->pj", D[e], rig) for e in range(2))
        A[K:, :K] = A[:K, K:].T
        A[K:, K:] = np.einsum("pij,pik->jk", ra, rig)
        g[K:] = np.einsum("pij,pi->j", ra, r)
    return A, g


def refine_correspondence(C, C_template, sampling=4, *, warp_degree=10, smoothness=1e-6, robust="tukey",
                          rigid=True, max_iter=40, tol=1e-3, coeffs_degree=None, landmarks=None,
                          landmark_weight=LANDMARK_WEIGHT, normal_weight=NORMAL_WEIGHT):
    """Warp the subject's sphere so that its sampled surface matches the template's points.

    C, C_template: ((L+1)^2, 3) complex coefficients, already aligned (object and parameter
    space; e.g. align_shrec's coeffs). sampling: an icosphere level (default 4) or a sphere
    mesh (S (P, 3) unit vectors, F (M, 3) faces, fold-free). warp_degree (10): highest degree of
    the tangent field. smoothness (1e-6): weight of the bending penalty (module docstring);
    a stronger penalty leaves part of the map's distortion in place, more of it in the
    subjects whose maps a local change distorted most, which a group test then reports as a
    difference far from the change (bench/results/planted_bump.md). Folds are excluded by
    the certification of every step, not by the penalty.
    robust ("tukey"): the loss, "tukey" (biweight; a point off by more than 4.685 robust
    standard deviations, 1.4826 * median residual, stops pulling), "huber" (bounded pull
    beyond 1.345 of them) or False (least squares); True means "tukey". With Huber's, a
    local difference still pulls the warp, and with it the subject's whole correspondence
    (BENCHMARKS.md, the planted bump). rigid
    (True): refit the object rotation and translation each step. max_iter (40), tol (1e-3):
    Gauss-Newton stopping. coeffs_degree: if given, also re-expand the refined points on S at
    this degree (needs (degree+1)^2 <= P).
    landmarks: None, or (p, q), two (J, 3) arrays of unit vectors: hold the warp at the
    landmarks, w(p_j) = q_j (p_j the template's landmark positions on its sphere, q_j the
    subject's on its own), by the penalty landmark_weight * R^2 * mean_j |w(p_j) - q_j|^2
    added to E (LANDMARK_WEIGHT by default). Landmarks add to the shape match, they do not
    replace it; the largest remaining angle is Correspondence.landmark_residual.
    normal_weight (NORMAL_WEIGHT): in [0, 1], the weight of a residual's component along the
    template's normal (module docstring); 1 matches positions in full.
    Returns a Correspondence. The inputs are not modified.
    """
    C, L = _validate.coefficients(C, "C")
    Ct, _ = _validate.coefficients(C_template, "C_template")
    if isinstance(sampling, (int, np.integer)) and not isinstance(sampling, bool):
        S, F = icosphere(int(sampling))
    else:
        try:
            S, F = sampling
        except (TypeError, ValueError):
            raise SpharmError("sampling must be an icosphere level or a tuple (S, F) of a sphere mesh") from None
    S = _validate.unit_vectors(S, "sampling S")
    F = _validate.faces(F, len(S), "sampling F")
    warp_degree = _validate.degree(warp_degree, "warp_degree")
    if warp_degree < 1:
        raise SpharmError("warp_degree must be >= 1")
    if not np.isfinite(smoothness) or smoothness < 0:
        raise SpharmError(f"smoothness must be a finite number >= 0, got {smoothness!r}")
    if coeffs_degree is not None:
        coeffs_degree = _validate.degree(coeffs_degree, "coeffs_degree")
        if (coeffs_degree + 1) ** 2 > len(S):
            raise SpharmError(f"coeffs_degree {coeffs_degree} needs at least {(coeffs_degree + 1) ** 2} "
                              f"sample points; the sampling has {len(S)}: lower it or refine the sampling")
    if robust is True:
        robust = "tukey"
    if robust not in (False, None) and (not isinstance(robust, str) or robust not in ROBUST):
        raise SpharmError(f"robust must be one of {', '.join(map(repr, ROBUST))} or False, got {robust!r}")
    if landmarks is not None:
        try:
            Pl, Ql = landmarks
        except (TypeError, ValueError):
            raise SpharmError("landmarks must be a pair (p, q) of (J, 3) unit-vector arrays") from None
        Pl = _validate.unit_vectors(Pl, "landmarks p")
        Ql = _validate.unit_vectors(Ql, "landmarks q")
        if Pl.shape != Ql.shape:
            raise SpharmError(f"landmarks p and q differ in shape ({Pl.shape} and {Ql.shape}): "
                              "give one target q_j per landmark p_j")
        if not np.isfinite(landmark_weight) or landmark_weight <= 0:
            raise SpharmError(f"landmark_weight must be a finite number > 0, got {landmark_weight!r}")
    if not np.isfinite(normal_weight) or not 0 <= normal_weight <= 1:
        raise SpharmError(f"normal_weight must be a number in [0, 1], got {normal_weight!r}")
    q0 = parameterization_quality(S, F, S)
    if not q0["bijective"]:
        raise SpharmError("the sampling mesh is not a bijective sphere mesh "
                          f"({q0['flipped']} faces flipped against the others, signed areas sum to "
                          f"{q0['area_sum']:.6g}, not 4 pi): pass an icosphere level or a fold-free (S, F)")

    area = vertex_sphere_areas(S, F)
    Y = reconstruct(Ct, S)
    R2 = float(area @ np.sum((Y - area @ Y / area.sum()) ** 2, axis=1) / area.sum())
    B, deg = cached_warp_basis(warp_degree, S)
    K = B.shape[2]
    normal = vertex_normals(Y, F)

    def along_surface(v):
        """P_i v_i for v (P, 3) or (P, 3, k): the normal component scaled by normal_weight."""
        if v.ndim == 2:
            return v - (1 - normal_weight) * np.sum(v * normal, axis=1, keepdims=True) * normal
        return v - (1 - normal_weight) * np.einsum("pi,pik->pk", normal, v)[:, None, :] * normal[:, :, None]

    Lam = smoothness * R2 * (deg * (deg + 1.0) / 2) ** 2
    if landmarks is not None:
        Bl, _ = warp_basis(warp_degree, Pl)
        cl = landmark_weight * R2 / len(Pl)

    def held(alpha):
        """The warped landmarks w(p_j) and their residuals w(p_j) - q_j."""
        Zl = Pl + Bl @ alpha
        Wl = Zl / np.linalg.norm(Zl, axis=1, keepdims=True)
        return Zl, Wl, Wl - Ql

    def evaluate(alpha, Ro=None, t=None, weights=None):
        U = B @ alpha
        Z = S + U
        W = Z / np.linalg.norm(Z, axis=1, keepdims=True)
        X = reconstruct(C, W)
        if rigid and Ro is None:
            Ro, t = _kabsch(X, Y, area if weights is None else area * weights)
        elif Ro is None:
            Ro, t = np.eye(3), np.zeros(3)
        r = along_surface(X @ Ro.T + t - Y)
        return W, X, Ro, t, r, Z

    def energy(r, alpha, weights):
        a = area * weights
        e = float(a @ np.sum(r * r, axis=1) / a.sum() + Lam @ alpha ** 2)
        if landmarks is not None:
            e += cl * float(np.sum(held(alpha)[2] ** 2))
        return e

    alpha = np.zeros(K)
    W, X, Ro, t, r, Z = evaluate(alpha)
    d = X @ Ro.T + t - Y
    rms_before = float(np.sqrt(area @ np.sum(d * d, axis=1) / area.sum()))
    weights = np.ones(len(S))
    converged, it = False, 0
    h = 1e-5
    for it in range(1, max_iter + 1):
        if robust:
            scale = 1.4826 * float(np.median(np.linalg.norm(r, axis=1)))
            weights = _robust_weights(r, robust, max(scale, 1e-12 * np.sqrt(R2)))
            W, X, Ro, t, r, Z = evaluate(alpha, weights=weights)
        E0 = energy(r, alpha, weights)
        # Jacobian of the residuals: dX/d(tangent) at W by central differences, times the
        # tangent part of each basis field at W (the derivative of the normalisation).
        e1, e2 = _tangent_frame(W)
        nz = np.linalg.norm(Z, axis=1)
        D, M = [], []
        for e in (e1, e2):
            Xp = reconstruct(C, (W + h * e) / np.linalg.norm(W + h * e, axis=1, keepdims=True))
            Xm = reconstruct(C, (W - h * e) / np.linalg.norm(W - h * e, axis=1, keepdims=True))
            D.append(along_surface(((Xp - Xm) / (2 * h)) @ Ro.T))   # P dX/de (P, 3)
            M.append(np.einsum("pj,pjk->pk", e, B) / nz[:, None])   # de/dalpha (P, K)
        rig = None
        if rigid:
            # The rigid fit is re-solved exactly (Kabsch) for each trial warp, so the step
            # is that of the joint problem in (warp, small rotation, translation) with the
            # rigid part dropped (variable projection): without the coupling the warp and
            # the rigid fit zig-zag and Gauss-Newton converges only linearly.
            Xr = X @ Ro.T
            rig = np.zeros((len(S), 3, 6))
            rig[:, 0, 1], rig[:, 0, 2], rig[:, 1, 2] = Xr[:, 2], -Xr[:, 1], Xr[:, 0]
            rig[:, :, :3] -= np.swapaxes(rig[:, :, :3], 1, 2)     # d(w x Xr)/dw = -[Xr]x
            rig[:, :, 3:] = np.eye(3)
            rig = along_surface(rig)
        a = area * weights / np.sum(area * weights)
        A, g = _normal_equations(D, M, rig, a, r)
        A[:K, :K] += np.diag(Lam)
        g[:K] += Lam * alpha
        if landmarks is not None:
            # d w(p_j) / d alpha = (I - w w^T) B(p_j) / |z|: the normalisation's derivative
            Zl, Wl, rl = held(alpha)
            Jl = (Bl - Wl[:, :, None] * np.einsum("pj,pjk->pk", Wl, Bl)[:, None, :]) \
                / np.linalg.norm(Zl, axis=1)[:, None, None]
            A[:K, :K] += cl * np.einsum("pjk,pjl->kl", Jl, Jl)
            g[:K] += cl * np.einsum("pjk,pj->k", Jl, rl)
        step = -np.linalg.solve(A, g)[:K]
        accepted = folded = False
        for _ in range(12):
            trial = alpha + step
            Wt, Xt, Rot, tt, rt, Zt = evaluate(trial, None if rigid else Ro, None if rigid else t, weights)
            if energy(rt, trial, weights) < E0:
                if parameterization_quality(S, F, Wt)["bijective"]:
                    accepted = True
                    break
                folded = True
            step = step / 2
        if not accepted:
            # No descent left at this linearisation is convergence; a descent that only
            # folding forbids is not.
            converged = not folded
            break
        alpha, W, X, Ro, t, r, Z = trial, Wt, Xt, Rot, tt, rt, Zt
        E1 = energy(r, alpha, weights)
        if E0 - E1 <= tol * E0:
            converged = True
            break

    quality = parameterization_quality(S, F, W)
    if not quality["bijective"]:  # only accepted (certified) steps are ever kept
        raise RuntimeError("refine_correspondence: the kept warp is not bijective (a defect)")
    points = X @ Ro.T + t
    rms_after = float(np.sqrt(area @ np.sum((points - Y) ** 2, axis=1) / area.sum()))
    coeffs = expand(points, S, coeffs_degree) if coeffs_degree is not None else None
    lres = None
    if landmarks is not None:
        lres = float(np.max(np.arccos(np.clip(np.sum(held(alpha)[1] * Ql, axis=1), -1, 1))))
    return Correspondence(sphere=W, points=points, faces=F, object_rotation=Ro, translation=t,
                          rms_before=rms_before, rms_after=rms_after, iterations=it,
                          converged=converged, quality=quality, warp=alpha, coeffs=coeffs,
                          landmark_residual=lres)
