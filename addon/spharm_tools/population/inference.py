"""Inference on corresponding points: per-point tests with permutation inference, the
engine (`_linear_test`) that `group_test` here, `glm.glm` and, in its own permutation
scheme, `mixed.mixed` share, their result (`GroupTest`), the max-statistic family-wise
correction and the false discovery rate. Inputs as in shape_model.py (points X (n, P, 3), or
a `shape_model.PointSource` read point chunk by point chunk); the tested subjects are
aligned first by shape_model's Procrustes. Nothing here imports bpy.

Group test (``group_test``), per sampling point p, for subjects of group a against group b:
  * model: y_ip = mu_p + g_i beta_p + z_i Gamma_p + e_ip, with g_i = 1 in group a and 0 in
    group b, z_i the covariates (the MANCOVA case), e_ip i.i.d. with a d x d covariance;
    y is the 3-D point (statistic="hotelling", d = 3) or its displacement along the mean
    surface's outward normal (statistic="normal_t", d = 1);
  * statistic: Hotelling's T^2 = beta^T Cov(beta)^-1 beta of the group coefficient (with no
    covariates exactly the two-sample T^2 = n_a n_b / n (mean_a - mean_b)^T S_pooled^-1
    (mean_a - mean_b)); for d = 1 the signed t = sqrt(T^2) sign(beta);
  * permutations: Freedman & Lane (1983), the scheme Winkler et al. (2014) recommend: the
    residuals of the model without the group term are permuted and the full model refitted.
    Without covariates it is the plain relabeling of subjects (exact); with covariates it is
    approximately exact and keeps the covariates' effect out of the null distribution. When
    there are no covariates and n_perm is at least the number of distinct relabelings
    C(n_a + n_b, n_a), every relabeling is enumerated once (an exact test) instead;
  * p: per point, (1 + #{permuted statistic >= observed}) / (1 + n_perm) (exact enumeration:
    #{...} / C(n, n_a), the identity included); two-sided for "normal_t" (on |t|);
  * p_fwe: family-wise over the surface by the maximum statistic (Nichols & Holmes 2002);
  * p_fdr: Benjamini-Hochberg, scipy.stats.false_discovery_control on p;
  * effect: beta for the 3-D points, the (covariate-adjusted) mean difference a - b;
  * shrinkage lambda (Hotelling only; 0, the textbook T^2, by default): the residual
    covariance M_p of each point gets a ridge of lambda times its mean variance,
    M_p + lambda tr(M_p) / 3 I (a ridge, not a convex blend, so that the whitened statistic
    stays below its bound of 1 and T^2 finite). On registered points the 3 x 3 covariance
    is nearly singular along the surface (the registration puts every subject's point
    where the template's is, so tangential variance is a few thousandths of the normal
    one), and T^2 then flags tangential differences of that size, registration responses
    rather than shape (measured in bench/results/planted_bump.md). The permutation
    p-values stay exact for any lambda: every relabeling is scored by the same statistic.

Computation: the residuals of each point are whitened once (their 3 x 3 Gram matrix to the
identity), after which a permutation's statistic at every point is a function of rows of one
matrix product, (permuted design columns) x (whitened residuals), evaluated for a chunk of
permutations at a time in float64 (chunk memory bounded by ``chunk_bytes``). Chunks are
independent tasks with their own seeds (spawned from ``seed``), so a dask.distributed client
runs them in parallel and returns the same numbers as the serial loop.
"""
import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import SpharmError
from . import tfce as tf
from ..reconstruction import vertex_normals
from .shape_model import PROCRUSTES_MODES, PointSource, _align, _choice, _points

STATISTICS = ("hotelling", "normal_t")
# A group test keeps size, because size differences (atrophy, growth) are often the finding
# (mean and modes remove it: shape_model.SHAPE_PROCRUSTES).
TEST_PROCRUSTES = "rigid"
# Hotelling's covariance ridge: none (the textbook T^2) on points from anywhere; on points a
# study registered (Study.test_shrinkage), the middle of the flat range measured on the
# planted bump, 0.02 to 0.2 (bench/results/planted_bump.md).
TEST_SHRINKAGE = 0.0
REGISTERED_SHRINKAGE = 0.1
N_PERM = 10000
ALPHA = 0.05  # significance level: significant(), the report's and the add-on's maps
CHUNK_BYTES = 64 << 20
# Statistics within this (on the scale [0, 1] of the whitened statistic) count as ties, so
# that relabelings equal in exact arithmetic (a <-> b swaps) compare equal after rounding.
_TIE = 1e-10


class _Resident(PointSource):
    """Points (n, P, 3) in memory as a `PointSource`: one chunk of all points."""

    def __init__(self, X):
        self.X, self.shape = X, X.shape

    def subset(self, keep):
        return _Resident(self.X[keep])

    def aligned(self, procrustes):
        return _Resident(_align(self.X, procrustes, None)[0])

    def mean(self):
        return self.X.mean(axis=0)

    def chunks(self):
        yield 0, self.shape[1], self.X


# ----------------------------------------------------------------------------- group test
@dataclass(frozen=True)
class GroupTest:
    """Result of `group_test`, per sampling point p (P points).

    statistic (P,): Hotelling's T^2, or the signed t along the normal ("normal_t");
    p, p_fwe, p_fdr (P,): permutation p-value, family-wise (max statistic) and
    Benjamini-Hochberg adjusted; effect (P, 3): the (covariate-adjusted) mean difference
    a - b; max_null (n_perm,): the permutation distribution of the maximum over the surface
    of T^2 (or of |t|). Settings: test, a, b, n_a, n_b, n_perm (relabelings used), exact
    (every relabeling enumerated), covariates (names), seed, procrustes, dof (residual
    degrees of freedom), permutation (the scheme), normals (P, 3) for "normal_t", shrinkage
    (Hotelling's covariance shrinkage).
    A test of a numeric regressor (`glm.glm`) has regressor (its name), a = b = None, n_a the
    subjects tested and n_b = 0, and effect the displacement per unit of the regressor.
    effect_size (P,): the standardised effect, sqrt(beta^T Sigma^-1 beta) with Sigma the
    residual covariance (Hotelling's shrunk one), per unit of a group indicator (Mahalanobis
    distance; Cohen's d for "normal_t") or per standard deviation of a numeric regressor;
    signed for "normal_t". With TFCE (tfce=True): tfce (P,) the observed scores (signed for
    "normal_t"), p_fwe by the maximum score, max_null_tfce (n_perm,) its permutation
    distribution, p_fwe_points the point-wise max-statistic p_fwe, tfce_options E, H.
    A repeated-measures test (`mixed.mixed`) has variance_ratio (P,), the random
    intercept's variance over the residual's.
    """
    statistic: np.ndarray
    p: np.ndarray
    p_fwe: np.ndarray
    p_fdr: np.ndarray
    effect: np.ndarray
    max_null: np.ndarray = field(repr=False)
    test: str
    a: object
    b: object
    n_a: int
    n_b: int
    n_perm: int
    exact: bool
    covariates: tuple
    seed: int
    procrustes: str
    dof: int
    permutation: str = "freedman-lane"
    normals: np.ndarray = field(default=None, repr=False)
    shrinkage: float = 0.0
    regressor: str = None
    effect_size: np.ndarray = field(default=None, repr=False)
    tfce: np.ndarray = field(default=None, repr=False)
    p_fwe_points: np.ndarray = field(default=None, repr=False)
    max_null_tfce: np.ndarray = field(default=None, repr=False)
    tfce_options: dict = None
    variance_ratio: np.ndarray = field(default=None, repr=False)

    def significant(self, alpha=ALPHA, correction="fwe"):
        """Boolean mask (P,) of the points with p_fwe (correction="fwe"), p_fdr ("fdr") or
        uncorrected p ("none") below alpha."""
        key = {"fwe": "p_fwe", "fdr": "p_fdr", "none": "p"}
        return getattr(self, key[_choice(correction, tuple(key), "correction")]) < alpha


def _group_mask(labels, value, name, present):
    mask = labels == value
    if not np.any(mask):
        mask = labels.astype(str) == str(value)
    if not np.any(mask):
        raise SpharmError(f"group {name}={value!r} has no subjects; the values present are "
                          f"{', '.join(map(repr, present))}")
    return mask


def _design(covariates, n, names, keep):
    """Covariate matrix (n, m) float and names, from None, an (n,) or (n, m) array; rows
    outside `keep` (subjects not tested) may be missing."""
    if covariates is None:
        return np.zeros((n, 0)), ()
    Z = np.asarray(covariates, dtype=np.float64)
    Z = Z.reshape(n, -1) if Z.ndim == 1 and Z.size == n else Z
    if Z.ndim != 2 or Z.shape[0] != n:
        raise SpharmError(f"covariates must have one row per subject ({n}), got shape "
                          f"{np.shape(covariates)}")
    bad = ~np.isfinite(Z).all(axis=1) & keep
    if bad.any():
        raise SpharmError(f"covariates are missing or not finite in subject rows "
                          f"{np.flatnonzero(bad)[:10].tolist()}")
    names = tuple(names) if names is not None else tuple(f"covariate {j}"
                                                         for j in range(Z.shape[1]))
    return Z, names


def _whiten(R, d, shrinkage=0.0):
    """R (n, P, d) residuals -> R_p M_p^(-1/2) with M_p = R_p^T R_p plus `shrinkage` times
    its mean variance (module docstring); directions without variance (relative 1e-12 of
    the largest over all points) map to zero."""
    return _whitened(R, _whitener(_residual_gram(R), d, shrinkage))


def _residual_gram(R):
    """M_p = R_p^T R_p (P, d, d) of the residuals R (n, P, d)."""
    Rt = np.ascontiguousarray(np.swapaxes(R, 0, 1))         # (P, n, d)
    return np.matmul(np.swapaxes(Rt, 1, 2), Rt)


def _whitened(R, W):
    """The residuals R (n, P, d) times their points' whiteners W (P, d, d)."""
    Rt = np.ascontiguousarray(np.swapaxes(R, 0, 1))
    return np.swapaxes(np.matmul(Rt, W), 0, 1)


def _whitener(M, d, shrinkage=0.0):
    """M_p^(-1/2) (P, d, d) of the residual Gram matrices M (P, d, d) (see `_whiten`)."""
    if shrinkage:
        mean_var = np.trace(M, axis1=1, axis2=2) / d
        M = M + shrinkage * mean_var[:, None, None] * np.eye(d)
    vals, vecs = np.linalg.eigh(M)
    floor = 1e-12 * max(vals.max(), np.finfo(float).tiny)
    inv = np.divide(1.0, np.sqrt(np.maximum(vals, floor)), out=np.zeros_like(vals),
                    where=vals > floor)
    return np.einsum("pik,pk,pjk->pij", vecs, inv, vecs)


def _quadratic(u, w):
    """s = u^T (I - sum_j w_j w_j^T)^-1 u per permutation and point. u (B, P, d),
    w (B, m, P, d) the whitened nuisance-covariate components (m may be 0)."""
    if w.shape[1] == 0:
        return (u * u).sum(axis=-1)
    if u.shape[-1] == 1:
        S = 1.0 - (w[..., 0] ** 2).sum(axis=1)
        return np.divide(u[..., 0] ** 2, S, out=np.zeros_like(S), where=S > 1e-12)
    S = np.eye(3) - np.einsum("bmpi,bmpj->bpij", w, w)
    a, b_, c = S[..., 0, 0], S[..., 0, 1], S[..., 0, 2]
    d, e, f = S[..., 1, 1], S[..., 1, 2], S[..., 2, 2]
    A, B, Cc = d * f - e * e, c * e - b_ * f, b_ * e - c * d   # adjugate of the symmetric S
    D, E, F = a * f - c * c, b_ * c - a * e, a * d - b_ * b_
    det = a * A + b_ * B + c * Cc
    x, y, z = u[..., 0], u[..., 1], u[..., 2]
    num = (A * x * x + D * y * y + F * z * z + 2 * (B * x * y + Cc * x * z + E * y * z))
    return np.divide(num, det, out=np.zeros_like(det), where=det > 1e-12)


def _permuted(Z, V, rows):
    """The whitened statistic s (B, P) of the relabelings `rows` (B, n) (row i: which
    subject's residual subject i receives, i.e. V[rows[b]]) and the regressor's whitened
    coefficients U[:, 0] (B, P, d) (the design's columns are orthonormal)."""
    B, n = rows.shape
    k = V.shape[1]
    G = V[rows]                                    # (B, n, 1 + m)
    Gt = np.ascontiguousarray(np.swapaxes(G, 1, 2)).reshape(B * k, n)
    P, d = Z.shape[1], Z.shape[2]
    U = (Gt @ Z.reshape(n, P * d)).reshape(B, k, P, d)
    return _quadratic(U[:, 0], U[:, 1:]), U[:, 0]


def _permutation_chunk(Z, V, rows, s_obs):
    """Exceedance counts (P,) and maxima (B,) of the whitened statistic for the relabelings
    `rows` (see `_permuted`)."""
    s = _permuted(Z, V, rows)[0]
    return (s >= s_obs[None, :] - _TIE).sum(axis=0), s.max(axis=1)


def _random_rows(seed_seq, B, n):
    rng = np.random.default_rng(seed_seq)
    return rng.permuted(np.tile(np.arange(n), (B, 1)), axis=1)


def _spec_rows(spec, n):
    return _random_rows(spec[1], spec[2], n) if spec[0] == "random" else spec[1]


def _chunk_task(Z, V, spec, s_obs):
    """One task: spec is ("random", SeedSequence, B) or ("rows", array)."""
    return _permutation_chunk(Z, V, _spec_rows(spec, Z.shape[0]), s_obs)


def _tfce_chunk_task(Z, V, spec, s_obs, graph, dof, signed, options):
    """`_chunk_task` and the maximum |TFCE| (B,) of each relabeling."""
    s, u = _permuted(Z, V, _spec_rows(spec, Z.shape[0]))
    scores = tf.tfce_map(_t_scale(s, dof), graph, np.sign(u[..., 0]) if signed else None,
                         **options)
    return ((s >= s_obs[None, :] - _TIE).sum(axis=0), s.max(axis=1),
            np.abs(scores).max(axis=1))


def _exact_rows(n, n_a, order):
    """Every relabeling of n subjects with n_a of them in group a, as rows for
    `_permutation_chunk`: the subjects of the relabeling's group a read the design rows of
    order[:n_a] (the observed group a), the others those of order[n_a:] (group b)."""
    combos = list(itertools.combinations(range(n), n_a))
    rows = np.empty((len(combos), n), dtype=np.intp)
    for r, S in enumerate(combos):
        rows[r, np.concatenate([S, np.setdiff1d(np.arange(n), S)]).astype(np.intp)] = order
    return rows


def _check_options(statistic, procrustes, shrinkage, n_perm):
    _choice(statistic, STATISTICS, "statistic")
    _choice(procrustes, PROCRUSTES_MODES, "procrustes")
    if isinstance(shrinkage, (bool, np.bool_)) or not isinstance(shrinkage, (int, float, np.integer, np.floating)) \
            or not 0 <= shrinkage <= 1:
        raise SpharmError(f"shrinkage must be a number in [0, 1], got {shrinkage!r}")
    if not isinstance(n_perm, (int, np.integer)) or isinstance(n_perm, bool) or n_perm < 1:
        raise SpharmError(f"n_perm must be a positive integer, got {n_perm!r}")


def group_test(X, labels, a, b, statistic="hotelling", n_perm=N_PERM, covariates=None,
               seed=0, normals=None, client=None, *, faces=None, covariate_names=None,
               procrustes=TEST_PROCRUSTES, shrinkage=TEST_SHRINKAGE, chunk_bytes=CHUNK_BYTES,
               tfce=False):
    """Per-point two-group test with permutation inference (see the module docstring).

    X (n, P, 3) corresponding points; labels (n,) group labels; a, b the two groups compared
    (subjects with other labels are left out). statistic: "hotelling" (T^2 on the 3-D point)
    or "normal_t" (t on the displacement along the mean surface's outward normal: give
    normals (P, 3), or faces (F, 3) of the sampling mesh to use the vertex normals of the
    aligned mean). n_perm: random relabelings (every relabeling, exactly, when there are no
    covariates and no more than n_perm of them). covariates: None, (n,) or (n, m) numbers
    regressed out with the intercept (names in covariate_names). seed: the permutations'
    random seed (the same seed gives the same p-values with or without a client). client: a
    dask.distributed Client to run the permutation chunks on. procrustes: the alignment of
    the tested subjects first ("rigid" by default, "similarity", or "none"). shrinkage: in
    [0, 1], Hotelling's covariance ridge (module docstring; no effect on "normal_t").
    tfce: True for threshold-free cluster enhancement (E = 1, H = 2) on the sampling mesh
    (needs faces), or a dict {"E": .., "H": ..}; p_fwe is then TFCE's (see `GroupTest`).
    Returns a `GroupTest`.
    """
    X = _points(X)
    n_all = X.shape[0]
    _check_options(statistic, procrustes, shrinkage, n_perm)
    labels = np.asarray(labels)
    if labels.shape != (n_all,):
        raise SpharmError(f"labels must hold one group label per subject ({n_all}), got "
                          f"shape {labels.shape}")
    if a == b:
        raise SpharmError(f"groups a and b must differ, both are {a!r}")
    present = list(dict.fromkeys(labels.tolist()))
    in_a = _group_mask(labels, a, "a", present)
    in_b = _group_mask(labels, b, "b", present)
    keep = in_a | in_b
    Zc, names = _design(covariates, n_all, covariate_names, keep)
    X = X.subset(keep) if isinstance(X, PointSource) else X[keep]
    return _linear_test(X, in_a[keep].astype(np.float64), Zc[keep], names, statistic,
                        n_perm, seed, normals, client, faces, procrustes, shrinkage,
                        chunk_bytes, groups=(a, b), tfce=tfce)


def _test_normals(normals, faces, X):
    """The normals (P, 3) of statistic "normal_t" on the aligned points X (n, P, 3) (or an
    aligned `PointSource`): those given, else the mean surface's (vertex_normals of X's mean
    on faces)."""
    P = X.shape[1]
    if normals is None:
        if faces is None:
            raise SpharmError("statistic 'normal_t' needs the mean surface's normals "
                              "(normals=(P, 3)) or the sampling mesh's faces (faces=)")
        normals = vertex_normals(X.mean() if isinstance(X, PointSource) else X.mean(axis=0),
                                 faces)
    normals = np.asarray(normals, dtype=np.float64)
    if normals.shape != (P, 3):
        raise SpharmError(f"normals must be ({P}, 3), got shape {normals.shape}")
    return normals


def _linear_test(X, g, Zc, names, statistic, n_perm, seed, normals, client, faces,
                 procrustes, shrinkage, chunk_bytes, groups=None, regressor=None, tfce=False):
    """The test engine of `group_test` and `glm.glm` on checked inputs: per point, the
    coefficient of the regressor g (n,) in the model [1, Zc, g] (module docstring).
    groups=(a, b): g is the indicator of group a (exact enumeration possible, effect a - b);
    else g is a numeric regressor named `regressor` (effect: displacement per unit of g).
    tfce: False, True (E = 1, H = 2) or a dict of tfce.tfce's options: p_fwe by the maximum
    TFCE score (tfce module); the point-wise p_fwe then stays in p_fwe_points.
    X: (n, P, 3) points or a `PointSource`, read in two passes over its point chunks (all
    arithmetic is per point but the whitening's floor, set by the first pass, and the
    maxima over the surface, combined over the chunks by max), every chunk scored by the
    same relabelings; TFCE needs all points at once (a resident source)."""
    from scipy.stats import false_discovery_control  # scipy is optional (pyproject's formats extra): imported on use

    X = X if isinstance(X, PointSource) else _Resident(X)
    (n, P, _), m = X.shape, Zc.shape[1]
    what = (f"groups {groups[0]!r} and {groups[1]!r}" if groups is not None
            else f"the test of {regressor!r}")
    d = 3 if statistic == "hotelling" else 1
    dof = n - 2 - m
    if dof < d:
        raise SpharmError(f"{statistic} with {m} covariates needs at least {d + 2 + m} "
                          f"subjects in {what}, got {n}")
    if tfce is not False and not X.resident:
        raise SpharmError("TFCE scores each relabeling over the whole surface at once, and "
                          "these points are read out of core, a chunk of points at a time: "
                          "run TFCE in memory (out_of_core=False, or a larger memory=) or "
                          "test without tfce")

    # Nuisance space (intercept + covariates) and the group regressor orthogonal to it.
    N = np.column_stack([np.ones(n), Zc])
    Q, Rq = np.linalg.qr(N)
    if m and np.abs(np.diag(Rq)).min() <= 1e-10 * np.abs(np.diag(Rq)).max():
        raise SpharmError(f"covariates {names} are collinear (with each other or the "
                          "intercept) within the tested subjects; drop one")
    rg = g - Q @ (Q.T @ g)
    c = rg @ rg
    if c <= 1e-10 * n:
        if groups is None:
            raise SpharmError(f"{regressor!r} is constant, or explained completely by the "
                              f"covariates {names}, within the tested subjects: its effect "
                              "cannot be estimated")
        raise SpharmError(f"the covariates {names} explain the grouping {what} "
                          "completely; the group effect cannot be separated from them")
    X = X.aligned(procrustes)
    if statistic == "normal_t":
        normals = _test_normals(normals, faces, X)
    shrinkage = float(shrinkage) if d == 3 else 0.0
    V = np.column_stack([rg / math.sqrt(c), Q[:, 1:]])

    def residuals(a, b, Xc):
        """The chunk's residuals (n, b - a, 3) and those of the tested response (d)."""
        flat = Xc.reshape(n, -1)
        R3 = (flat - Q @ (Q.T @ flat)).reshape(Xc.shape)
        return R3, (np.einsum("npi,pi->np", R3, normals[a:b])[..., None]
                    if statistic == "normal_t" else R3)

    # Pass 1: the effect and the residual covariances (their largest eigenvalue over all
    # points sets the whitening's floor).
    effect, M = [], []
    for a, b, Xc in X.chunks():
        R3, R = residuals(a, b, Xc)
        effect.append(np.tensordot(rg, R3, axes=(0, 0)) / c)
        M.append(_residual_gram(R))
    effect = np.concatenate(effect)
    W = _whitener(np.concatenate(M), d, shrinkage)
    del M

    if groups is not None:
        n_a = int(g.sum())
        n_b = n - n_a
        order = np.concatenate([np.flatnonzero(g == 1), np.flatnonzero(g == 0)])
        exact = m == 0 and math.comb(n, n_a) <= n_perm
    else:
        n_a, n_b, exact = n, 0, False
    if tfce is not False:
        options = tf.options(tfce)
        if faces is None:
            raise SpharmError("TFCE needs the sampling mesh's faces (faces=(F, 3)): its "
                              "clusters are connected along the surface")
        graph = tf.mesh_graph(X.mean(), faces, P)
    # Bytes per permutation: the product's rows and the temporaries of the quadratic form
    # (over all P points, whatever the chunks: the relabelings do not depend on them).
    per_perm = 8 * P * (V.shape[1] * d + (30 if m and d == 3 else 4))
    per_chunk = max(1, int(chunk_bytes // per_perm))
    if exact:
        rows = _exact_rows(n, n_a, order)
        specs = [("rows", rows[i:i + per_chunk]) for i in range(0, len(rows), per_chunk)]
        total = len(rows)
    else:
        sizes = [min(per_chunk, n_perm - i) for i in range(0, n_perm, per_chunk)]
        seqs = np.random.SeedSequence(seed).spawn(len(sizes))
        specs = [("random", sq, B) for sq, B in zip(seqs, sizes)]
        total = n_perm

    # Pass 2: per chunk, the whitened residuals, the observed statistic (by the same
    # arithmetic as the permuted ones) and every relabeling's.
    s_obs, u_obs, counts, maxima, tmax = [], [], [], np.full(total, -np.inf), None
    for a, b, Xc in X.chunks():
        Z = np.ascontiguousarray(_whitened(residuals(a, b, Xc)[1], W[a:b]))
        U = np.tensordot(V, Z, axes=(0, 0))
        s = _quadratic(U[None, 0], U[None, 1:])[0]
        task, extra = _chunk_task, ()
        if tfce is not False:                    # (one chunk: all points)
            sign_obs = np.sign(U[0, :, 0]) if d == 1 else None
            tfce_obs = tf.tfce_map(_t_scale(s, dof)[None], graph, sign_obs, **options)[0]
            task, extra = _tfce_chunk_task, (graph, dof, d == 1, options)
        parts = _run_tasks(task, Z, V, specs, s, extra, client)
        counts.append(sum(part[0] for part in parts))
        np.maximum(maxima, np.concatenate([part[1] for part in parts]), out=maxima)
        if tfce is not False:
            tmax = np.concatenate([part[2] for part in parts])
        s_obs.append(s)
        u_obs.append(U[0, :, 0])
    s_obs, u_obs, counts = np.concatenate(s_obs), np.concatenate(u_obs), np.concatenate(counts)
    exceed_max = total - np.searchsorted(np.sort(maxima), s_obs - _TIE, side="left")
    if exact:
        p, p_fwe = counts / total, exceed_max / total
    else:
        p, p_fwe = (1 + counts) / (1 + total), (1 + exceed_max) / (1 + total)

    def to_stat(s):
        s = np.clip(s, 0.0, 1.0)
        return np.divide(dof * s, 1.0 - s, out=np.full_like(s, np.inf), where=s < 1.0)

    t2 = to_stat(s_obs)
    if d == 1:
        value = np.sign(u_obs) * np.sqrt(t2)
        max_null = np.sqrt(to_stat(maxima))
    else:
        value, max_null = t2, to_stat(maxima)
    # beta^T Sigma^-1 beta = T^2 / c; per regressor SD for a numeric regressor.
    size = np.sqrt(t2 / c) * (1.0 if groups is not None else float(np.std(g, ddof=1)))
    if d == 1:
        size = np.sign(u_obs) * size
    extra = {}
    if tfce is not False:
        exceed = total - np.searchsorted(np.sort(tmax), np.abs(tfce_obs) * (1 - _TIE), side="left")
        extra = dict(tfce=tfce_obs, p_fwe_points=p_fwe, max_null_tfce=tmax, tfce_options=options)
        p_fwe = exceed / total if exact else (1 + exceed) / (1 + total)
    a, b = groups if groups is not None else (None, None)
    return GroupTest(value, p, p_fwe, false_discovery_control(p, method="bh"), effect,
                     max_null, statistic, a, b, n_a, n_b, total, exact, names, seed,
                     procrustes, dof, normals=normals if d == 1 else None, shrinkage=shrinkage,
                     regressor=regressor, effect_size=size, **extra)


def _run_tasks(task, Z, V, specs, s_obs, extra, client):
    """task(Z, V, spec, s_obs, *extra) for every spec: on the dask.distributed client's
    workers (Z, V, s_obs scattered once) or here, in order."""
    if client is None:
        return [task(Z, V, spec, s_obs, *extra) for spec in specs]
    # (hash=False: fresh keys per call; equal data scattered again, as V is for each point
    # chunk, would share a key with the futures the last call releases)
    Zf, Vf, sf = client.scatter([Z, V, s_obs], broadcast=True, hash=False)
    futures = client.map(task, [Zf] * len(specs), [Vf] * len(specs), specs,
                         [sf] * len(specs), *([e] * len(specs) for e in extra), pure=False)
    return client.gather(futures)


def _t_scale(s, dof):
    """sqrt(T^2) (|t| for one dimension) of whitened statistics s, finite: TFCE's input."""
    s = np.clip(s, 0.0, 1.0 - 1e-12)
    return np.sqrt(dof * s / (1.0 - s))



def _table_column(table, column, n):
    if column not in table:
        raise SpharmError(f"the study's table has no column {column!r}; its columns are "
                          f"{', '.join(map(repr, table))}")
    values = np.asarray(table[column])
    if values.shape[:1] != (n,):
        raise SpharmError(f"column {column!r} has {values.shape[:1]} rows, the study has {n} "
                          "done subjects")
    return values
