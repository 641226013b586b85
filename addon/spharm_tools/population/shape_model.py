"""The statistical shape model of corresponding points: generalised Procrustes alignment,
the mean shape and principal component analysis (in point space and in SPHARM coefficient
space), with the checks of their inputs and the mean surface's vertex normals.

Inputs are stacks of corresponding points X (n, P, 3) float (subject i's point p corresponds
to every other subject's point p, e.g. a study's reconstructions on one sampling mesh) or of
coefficients C (n, (L+1)^2, 3) complex (row l*l + l + m, orthonormal complex harmonics, see
spharm_tools.expansion). Nothing here imports bpy. The tests on the same points are in
inference.py, their out-of-core runs in streaming.py; `analyses.Analyses` gives a study the
functions of both by name.
"""
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import SpharmError
from ..rigid import kabsch

PROCRUSTES_MODES = ("similarity", "rigid", "none")
SPACES = ("points", "coefficients")
# Mean and modes describe shape, so size is removed by default (a group test keeps it:
# inference.TEST_PROCRUSTES).
SHAPE_PROCRUSTES = "similarity"
_Y00 = 1.0 / math.sqrt(4.0 * math.pi)


# ----------------------------------------------------------------------------- checks
def _points(X, name="X", offset=0):
    """X checked as (n, P, 3) finite real points, as float64 (rows offset.. of a study in the
    messages); a `PointSource` passes as it is (streaming.Points checks each block it reads)."""
    if isinstance(X, PointSource):
        return X
    X = np.asarray(X)
    if X.ndim != 3 or X.shape[2] != 3 or not np.issubdtype(X.dtype, np.number) \
            or np.iscomplexobj(X):
        raise SpharmError(f"{name} must be a real (n subjects, P points, 3) array, got shape "
                          f"{X.shape} of {X.dtype}")
    X = X.astype(np.float64, copy=False)
    if X.shape[0] < 1 or X.shape[1] < 1:
        raise SpharmError(f"{name} holds no subjects or no points (shape {X.shape})")
    bad = ~np.isfinite(X).all(axis=(1, 2))
    if bad.any():
        raise SpharmError(f"{name} has non-finite coordinates in subject rows "
                          f"{(np.flatnonzero(bad)[:10] + offset).tolist()}")
    return X


class PointSource:
    """Corresponding points (n subjects, P points, 3) as the tests (inference's
    `_linear_test`) read them: point chunk by point chunk. inference's `_Resident` holds
    them in memory (one chunk); streaming.Points reads them from a store a block at a time,
    never all at once.
    shape (n, P, 3); subset(keep) the subjects where the boolean keep (n,) is True;
    aligned(procrustes) the same points after generalised Procrustes (`_gpa`'s algorithm),
    which has mean() the aligned mean (P, 3) and chunks(), yielding (a, b, X[:, a:b])
    over the points, aligned. resident: whether all points are in memory (one chunk)."""
    resident = True
    shape = (0, 0, 3)

    def __len__(self):
        return self.shape[0]


def _choice(value, allowed, name):
    if value not in allowed:
        raise SpharmError(f"{name} must be one of {', '.join(map(repr, allowed))}, "
                          f"got {value!r}")
    return value


def _weights(weights, P):
    if weights is None:
        return None
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (P,) or not np.isfinite(w).all() or (w < 0).any() or w.sum() <= 0:
        raise SpharmError(f"weights must be {P} finite non-negative numbers (one per point), "
                          f"not all zero; got shape {w.shape}")
    return w


# ----------------------------------------------------------------------------- Procrustes
def _gpa(Y, mode, w, tau, tol, max_iter):
    """Generalised Procrustes of row sets Y (n, R, 3) under the inner product weighted by w
    (R,); a translation t moves row r by tau_r t. Returns aligned (n, R, 3) and transforms.
    (streaming.procrustes runs the same steps, `_centred` to `_frame`, over subject blocks.)"""
    n = Y.shape[0]
    if mode == "none":
        return Y.copy(), _identity(n)
    t, size, scale, Yc = _centred(Y, mode, w, tau)
    mean = Yc[0]
    for _ in range(max_iter):
        new = _rotated_sum(Yc, mean, w) / n
        settled = _settled(new, mean, w, tol)
        mean = new
        if settled:
            break
    R = kabsch(Yc, mean, w)
    R, t_raw, transforms, _ = _frame(R, np.matmul(Yc, R).mean(axis=0), Y.mean(axis=0), t,
                                     scale, size, mode, w, tau)
    if mode == "similarity":
        Yc = Yc * size.mean()
    out = np.matmul(Yc, R)
    out += tau[None, :, None] * t_raw
    return out, transforms


def _identity(n):
    """The transforms of mode "none" for n subjects."""
    return {"rotation": np.broadcast_to(np.eye(3), (n, 3, 3)).copy(), "scale": np.ones(n),
            "translation": np.zeros((n, 3))}


def _centred(Y, mode, w, tau, offset=0):
    """`_gpa`'s first step on subjects Y (B, R, 3) (rows offset.. of the study): the
    least-squares translations t (B, 3), sizes (B,), scales (B,) and the centred (for
    "similarity": unit size) rows."""
    wt = w * tau
    t = np.tensordot(Y, wt, axes=(1, 0)) / (wt @ tau)          # least-squares translation
    Yc = Y - tau[None, :, None] * t[:, None, :]
    size = np.sqrt(np.einsum("nri,nri->nr", Yc, Yc) @ w)
    if mode == "similarity":
        if (size <= 0).any():
            raise SpharmError("similarity Procrustes needs shapes of non-zero size; subjects "
                              f"{(np.flatnonzero(size <= 0)[:10] + offset).tolist()} collapse "
                              "to a point")
        scale = 1.0 / size
    else:
        scale = np.ones(len(Y))
    return t, size, scale, Yc * scale[:, None, None]


def _rotated_sum(Yc, mean, w):
    """The sum over subjects of the centred rows Yc (B, R, 3), each rotated onto mean."""
    return np.matmul(Yc, kabsch(Yc, mean, w)).sum(axis=0)


def _settled(new, mean, w, tol):
    """Whether the iterated mean moved by at most tol relative (`_gpa`'s stopping rule)."""
    change = np.sqrt(w @ ((new - mean) ** 2).sum(1))
    return change <= tol * max(np.sqrt(w @ (new ** 2).sum(1)), np.finfo(float).tiny)


def _frame(R, aligned_mean, raw, t, scale, size, mode, w, tau):
    """`_gpa`'s result in the input's frame, from the rotations R (n, 3, 3) of the centred
    rows onto the converged mean, their rotated average aligned_mean (R, 3) and the plain
    average raw (R, 3) of the inputs: the aligned mean is placed rigidly onto raw (so already
    aligned inputs stay put) and, for similarity, scaled to the mean size of the inputs.
    Returns the final rotations (row-vector convention), the translation of the frame
    (3,), the transforms and the mean (R, 3) of the aligned rows."""
    wt = w * tau
    t_raw = (wt @ raw) / (wt @ tau)
    Q = kabsch(aligned_mean[None], raw - tau[:, None] * t_raw, w)[0]
    R = R @ Q
    mean = aligned_mean @ Q
    if mode == "similarity":
        scale = scale * size.mean()
        mean = mean * size.mean()
    rotation = np.swapaxes(R, 1, 2)                           # column-vector convention
    translation = t_raw[None, :] - scale[:, None] * np.einsum("nij,nj->ni", rotation, t)
    transforms = {"rotation": rotation, "scale": scale, "translation": translation}
    return R, t_raw, transforms, mean + tau[:, None] * t_raw


def procrustes(X, mode=SHAPE_PROCRUSTES, *, weights=None, tol=1e-12, max_iter=100,
               return_transforms=False):
    """Generalised Procrustes alignment of corresponding point sets.

    X (n, P, 3); mode "similarity" (translation, rotation and scale: every shape is scaled to
    the same centroid size), "rigid" (translation and rotation) or "none" (returned as is).
    weights (P,) optional non-negative point weights (e.g. sphere areas); uniform by default.
    Each shape is rotated (proper rotations only, no reflections) onto the iterated mean
    until the mean changes by less than tol relative. The result is expressed in the input's
    frame: the aligned mean lies rigidly on the plain average of the inputs, at their mean
    centroid size for "similarity".
    Returns the aligned points (n, P, 3); with return_transforms=True also a dict of
    rotation (n, 3, 3), scale (n,) and translation (n, 3) with aligned_i = scale_i *
    rotation_i @ x + translation_i for each point x of subject i.
    """
    Y, transforms = _align(_points(X), mode, weights, tol, max_iter)
    return (Y, transforms) if return_transforms else Y


def _align(X, mode, weights, tol=1e-12, max_iter=100):
    """`procrustes` on checked points X: (aligned, transforms)."""
    if isinstance(X, PointSource):
        raise SpharmError("these points are read out of core (a streaming.Points): align them "
                          "with streaming.procrustes, or pass them as an (n, P, 3) array")
    _choice(mode, PROCRUSTES_MODES, "procrustes")
    P = X.shape[1]
    w = _weights(weights, P)
    return _gpa(X, mode, np.ones(P) if w is None else w, np.ones(P), tol, max_iter)


def mean_shape(X, procrustes=SHAPE_PROCRUSTES, *, weights=None):
    """The mean (P, 3) of the corresponding point sets X (n, P, 3) after generalised
    Procrustes alignment of the given mode (see `procrustes`)."""
    return _align(_points(X), procrustes, weights)[0].mean(axis=0)


# ----------------------------------------------------------------------------- PCA
@dataclass(frozen=True)
class ShapePCA:
    """Principal modes of variation of a population.

    mean (P, 3) (or ((L+1)^2, 3) complex in coefficient space); modes (k, P, 3), unit norm in
    the analysis' inner product (Euclidean over all coordinates, or weighted by `weights`;
    in coefficient space the L2 norm of the surface function over the sphere); variance (k,)
    the eigenvalues (sample variance, divisor n - 1, of the scores); explained (k,) the
    fraction of the total variance; scores (n, k) the subjects' coordinates along the modes.
    A mode's sign makes its largest-magnitude coordinate positive.
    """
    mean: np.ndarray
    modes: np.ndarray
    variance: np.ndarray
    explained: np.ndarray
    scores: np.ndarray
    procrustes: str
    space: str = "points"
    weights: np.ndarray = None
    coefficient_mean: np.ndarray = field(default=None, repr=False)
    coefficient_modes: np.ndarray = field(default=None, repr=False)

    @property
    def sigma(self):
        """Standard deviation of the scores along each mode, sqrt(variance)."""
        return np.sqrt(self.variance)

    def shape(self, index, sigma):
        """The shape mean + sigma * sqrt(variance[index]) * modes[index] (index 0 is mode 1)."""
        return self.mean + sigma * self.sigma[index] * self.modes[index]


def _pca(Y, k, w):
    """PCA of aligned rows Y (n, R, 3) under the inner product weighted by w (R,), by the
    SVD of the n x 3R centred (and sqrt(w)-scaled) data matrix."""
    n, R, _ = Y.shape
    k = _pca_k(n, R, k)
    mean = Y.mean(axis=0)
    sw = np.sqrt(w)
    D = (Y - mean).reshape(n, 3 * R)
    if not np.all(w == 1):
        D *= np.repeat(sw, 3)[None, :]
    total = float(np.vdot(D, D))
    if n <= D.shape[1]:
        U, S = _gram_svd(D @ D.T, k)
        Vt = _right_vectors(U, S, D)
    else:
        U, S, Vt = np.linalg.svd(D, full_matrices=False)
        U, S, Vt = U[:, :k], S[:k], Vt[:k]
    return (mean,) + _pca_result(U, S, Vt, total, sw)


def _pca_k(n, R, k):
    """The number of modes k of a PCA of n subjects of R rows: checked, None for all."""
    if n < 2:
        raise SpharmError(f"PCA needs at least 2 subjects, got {n}")
    kmax = min(n - 1, 3 * R)
    if k is None:
        k = kmax
    if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or not 1 <= k <= kmax:
        raise SpharmError(f"k must be an integer from 1 to {kmax} (n - 1 for {n} subjects), "
                          f"got {k!r}")
    return k


def _gram_svd(G, k, in_place=False):
    """The k leading left singular vectors U (n, k) and values S (k,) of D from its n x n
    Gram matrix G = D D^T = U S^2 U^T (the method of snapshots): one matrix product and an
    n x n eigenproblem instead of LAPACK's SVD of the n x 3P matrix. Singular values below
    sqrt(eps) S_1 lose relative precision (their variance is at rounding level anyway).
    in_place: G (Fortran order) is overwritten and only the k leading eigenpairs are
    computed (scipy's syevr: no second n x n array; streaming.pca's Gram method)."""
    if in_place:
        import scipy.linalg  # scipy is optional (pyproject's formats extra): imported on use
        n = len(G)
        lam, U = scipy.linalg.eigh(G, overwrite_a=True, check_finite=False,
                                   subset_by_index=(n - k, n - 1), driver="evr")
    else:
        lam, U = np.linalg.eigh(G)
    # (contiguous copies: numpy multiplies negatively strided views without BLAS)
    return (np.ascontiguousarray(U[:, ::-1][:, :k]),
            np.sqrt(np.clip(lam[::-1][:k], 0, None)))


def _right_vectors(U, S, D):
    """The right singular vectors Vt (k, columns) of D (n, columns) given U and S: U^T D / S
    (column by column, so a chunk of D's columns gives that chunk of Vt)."""
    return (U.T @ D) / np.where(S > 0, S, np.inf)[:, None]


def _pca_result(U, S, Vt, total, sw):
    """modes (k, R, 3), variance, explained and scores of the SVD U S Vt of the centred,
    sqrt(w)-scaled n x 3R data of total sum of squares `total`; each mode's sign makes its
    largest-magnitude coordinate positive."""
    n, k = U.shape
    flip = np.sign(Vt[np.arange(k), np.abs(Vt).argmax(axis=1)])
    flip[flip == 0] = 1.0
    U, Vt = U * flip, Vt * flip[:, None]
    modes = Vt.reshape(k, len(sw), 3)
    inv = np.divide(1.0, sw, out=np.zeros_like(sw), where=sw > 0)
    modes = modes * inv[None, :, None]
    variance = S ** 2 / (n - 1)
    explained = S ** 2 / total if total > 0 else np.zeros(k)
    return modes, variance, explained, U * S


def pca(X, k=None, procrustes=SHAPE_PROCRUSTES, *, weights=None):
    """Principal component analysis of corresponding point sets X (n, P, 3) after
    generalised Procrustes alignment (mode as in `procrustes`), by the singular value
    decomposition of the n x 3P centred data matrix (the 3P x 3P covariance is never formed).

    k: the number of modes kept (default all, n - 1). weights (P,) optional: the inner product
    sum_p w_p x_p . y_p (with sphere-area weights summing to 4 pi this is the L2 product of
    surface functions, the one coefficient space has by Parseval). Returns a `ShapePCA`.
    """
    X = _points(X)
    P = X.shape[1]
    w = _weights(weights, P)
    Y = _align(X, procrustes, w)[0]
    mean, modes, variance, explained, scores = _pca(Y, k, np.ones(P) if w is None else w)
    return ShapePCA(mean, modes, variance, explained, scores, procrustes, "points", w)


def _coefficients(C, name="C"):
    C = np.asarray(C)
    K = C.shape[1] if C.ndim == 3 else 0
    L = math.isqrt(K) - 1 if K else -1
    if C.ndim != 3 or C.shape[2] != 3 or (L + 1) ** 2 != K or C.shape[0] < 1:
        raise SpharmError(f"{name} must be (n subjects, (L+1)^2, 3) coefficients, got shape "
                          f"{C.shape}")
    C = C.astype(np.complex128, copy=False)
    bad = ~np.isfinite(C).all(axis=(1, 2))
    if bad.any():
        raise SpharmError(f"{name} has non-finite coefficients in subject rows "
                          f"{np.flatnonzero(bad)[:10].tolist()}")
    return C


def pca_coefficients(C, k=None, procrustes=SHAPE_PROCRUSTES):
    """PCA of SPHARM coefficients C (n, (L+1)^2, 3) complex in the L2 inner product of surface
    functions over the sphere, sum_lm Re(conj(c_lm) . d_lm) (Parseval for the orthonormal
    basis): the same analysis as `pca` on points of an exact quadrature with its weights.
    Procrustes acts on the coefficients directly: a rotation of the object multiplies the
    three coordinate columns, a translation moves the l = 0 row only (by sqrt(4 pi) t).
    Returns a `ShapePCA` whose mean ((L+1)^2, 3) and modes (k, (L+1)^2, 3) are complex.
    """
    C = _coefficients(C)
    _choice(procrustes, PROCRUSTES_MODES, "procrustes")
    n, K, _ = C.shape
    Y = np.concatenate([C.real, C.imag], axis=1)   # isometric real form (n, 2K, 3)
    tau = np.zeros(2 * K)
    tau[0] = 1.0 / _Y00
    Y, _ = _gpa(Y, procrustes, np.ones(2 * K), tau, 1e-12, 100)
    mean, modes, variance, explained, scores = _pca(Y, k, np.ones(2 * K))
    cmean = mean[:K] + 1j * mean[K:]
    cmodes = modes[:, :K] + 1j * modes[:, K:]
    return ShapePCA(cmean, cmodes, variance, explained, scores, procrustes, "coefficients",
                    None, cmean, cmodes)
