"""Repeated measures: a linear mixed model per point with a random intercept per subject
(several scans of one subject share it), fitted by REML, and permutation inference that
keeps the subjects' blocks.

Model per sampling point p, scan j of subject i:
    y_ij = mu + x_ij beta + z_ij Gamma + b_i + e_ij,
    e_ij ~ N(0, Sigma), b_i ~ N(0, gamma Sigma) (gamma >= 0, the variance ratio),
with y the 3-D point (statistic="hotelling", the random intercept's covariance taken
proportional to the residual one, so one ratio per point) or its displacement along the
mean's normal ("normal_t": exactly the random-intercept model of statsmodels' MixedLM).
Given gamma, V_i = I + gamma J per subject and V_i^(-1/2) y subtracts theta_i = 1 -
1/sqrt(1 + n_i gamma) times the subject's mean from each scan (n_i its scans), after
which the model is ordinary least squares; so gamma is found per point by maximising the
REML profile

    l(gamma) = -1/2 [ (N - k) log det S(gamma) + d sum_i log(1 + n_i gamma) + d log det(D*^T D*) ]

(S the transformed residuals' d x d scatter, D* the transformed design of k columns), on
a grid of log gamma then by golden-section search, all points at once; gamma = 0 (no
subject effect) is a candidate too. The statistic is the regressor's T^2 (or t) of that
generalised least-squares fit, with the REML residual variance, as `group_test`'s.

Permutations (gamma kept per point at its fitted value): a regressor that varies within
subjects (time, age at scan) is permuted within each subject's scans; one constant within
each subject (a diagnosis) is permuted between subjects, every scan of a subject keeping
the subject's value. p, max-statistic p_fwe and Benjamini-Hochberg p_fdr as in
`group_test`.
"""
import numpy as np

from ..errors import SpharmError
from .inference import (CHUNK_BYTES, GroupTest, N_PERM, TEST_PROCRUSTES, _TIE, _check_options,
                        _design, _test_normals, _whiten)
from .shape_model import _align, _points

GRID = np.linspace(-10.0, 8.0, 37)    # log gamma
GOLDEN_STEPS = 40


def _blocks(subjects):
    subjects = np.asarray(subjects).astype(str)
    names, blk = np.unique(subjects, return_inverse=True)
    return names, blk, np.bincount(blk)


def _theta(gamma, sizes, blk):
    """(P, n) the share of its subject's mean subtracted from each scan."""
    return 1.0 - 1.0 / np.sqrt(1.0 + sizes[blk][None, :] * gamma[:, None])


def _transform(A, theta, blk, S):
    """V^(-1/2) A per point: A (n, c) shared or (P, n, c) per point -> (P, n, c)."""
    shared = A.ndim == 2
    counts = np.bincount(blk, minlength=S).astype(np.float64)
    if shared:
        mean = np.zeros((S, A.shape[1]))
        np.add.at(mean, blk, A)
        mean = (mean / counts[:, None])[blk]                  # (n, c)
        return A[None] - theta[..., None] * mean[None]
    mean = np.zeros((A.shape[0], S, A.shape[2]))
    np.add.at(mean, (slice(None), blk), A)
    mean = (mean / counts[None, :, None])[:, blk]
    return A - theta[..., None] * mean


def _profile(gamma, Y, D, blk, sizes):
    """REML profile (P,) at per-point ratios gamma (P,); Y (P, n, d), D (n, k)."""
    S = len(sizes)
    theta = _theta(gamma, sizes, blk)
    Ys = _transform(Y, theta, blk, S)
    Ds = _transform(D, theta, blk, S)
    A = np.einsum("pnk,pnl->pkl", Ds, Ds)
    B = np.linalg.solve(A, np.einsum("pnk,pnd->pkd", Ds, Ys))
    E = Ys - np.einsum("pnk,pkd->pnd", Ds, B)
    Sc = np.einsum("pni,pnj->pij", E, E)
    n, k = D.shape
    d = Y.shape[2]
    logdet = lambda M: np.linalg.slogdet(M)[1]
    return -0.5 * ((n - k) * logdet(Sc) + d * np.log1p(sizes[None, :] * gamma[:, None]).sum(1)
                   + d * logdet(A))


def variance_ratio(Y, D, subjects):
    """The REML variance ratio gamma (P,) of the random intercept per point; Y (n, P, d),
    D (n, k) the fixed-effects design (with its intercept)."""
    _, blk, sizes = _blocks(subjects)
    Yp = np.ascontiguousarray(np.swapaxes(np.asarray(Y, dtype=np.float64), 0, 1))
    P = Yp.shape[0]
    vals = np.stack([_profile(np.full(P, np.exp(t)), Yp, D, blk, sizes) for t in GRID])
    best = vals.argmax(axis=0)
    lo = GRID[np.maximum(best - 1, 0)]
    hi = GRID[np.minimum(best + 1, len(GRID) - 1)]
    r = (np.sqrt(5.0) - 1) / 2
    a, b = hi - r * (hi - lo), lo + r * (hi - lo)
    fa = _profile(np.exp(a), Yp, D, blk, sizes)
    fb = _profile(np.exp(b), Yp, D, blk, sizes)
    for _ in range(GOLDEN_STEPS):
        left = fa > fb                                   # the maximum lies in [lo, b]
        hi = np.where(left, b, hi)
        lo = np.where(left, lo, a)
        b_new = np.where(left, a, lo + r * (hi - lo))
        a_new = np.where(left, hi - r * (hi - lo), b)
        fb_new = np.where(left, fa, np.nan)
        fa_new = np.where(left, np.nan, fb)
        a, b = a_new, b_new
        need_a, need_b = np.isnan(fa_new), np.isnan(fb_new)
        fa = np.where(need_a, _profile(np.exp(a), Yp, D, blk, sizes), fa_new)
        fb = np.where(need_b, _profile(np.exp(b), Yp, D, blk, sizes), fb_new)
    t = (lo + hi) / 2
    gamma = np.exp(t)
    zero = _profile(np.zeros(P), Yp, D, blk, sizes)
    return np.where(zero >= _profile(gamma, Yp, D, blk, sizes), 0.0, gamma)


class _Fit:
    """Per point: the transformed nuisance basis Q (P, n, 1 + m), the whitened reduced-model
    residuals W (P, n, d) and theta (P, n); `stats` scores regressors (B, n)."""

    def __init__(self, Y, N, gamma, blk, sizes):
        self.blk, self.S, self.sizes = blk, len(sizes), sizes
        self.theta = _theta(gamma, sizes, blk)
        Ns = _transform(N, self.theta, blk, self.S)
        self.Q = np.linalg.qr(Ns)[0]
        Ys = _transform(np.ascontiguousarray(np.swapaxes(Y, 0, 1)), self.theta, blk, self.S)
        self.R = Ys - np.einsum("pnk,pkd->pnd", self.Q, np.einsum("pnk,pnd->pkd", self.Q, Ys))
        self.W = np.swapaxes(_whiten(np.swapaxes(self.R, 0, 1), Y.shape[2]), 0, 1)

    def regressor(self, x):
        """The regressors x (B, n) transformed and made orthogonal to the nuisance: (B, P, n)."""
        means = np.stack([np.bincount(self.blk, weights=row, minlength=self.S) for row in x]) / self.sizes
        g = x[:, None, :] - self.theta[None] * means[:, self.blk][:, None, :]
        return g - np.einsum("bpk,pnk->bpn", np.einsum("bpn,pnk->bpk", g, self.Q), self.Q)

    def stats(self, x):
        """Whitened statistic s (B, P) and the sign of the coefficient (B, P) of x (B, n)."""
        rg = self.regressor(x)
        c = np.einsum("bpn,bpn->bp", rg, rg)
        u = np.einsum("bpn,pnd->bpd", rg, self.W) / np.sqrt(np.maximum(c, 1e-300))[..., None]
        return (u * u).sum(-1), np.sign(u[..., 0]), c


def mixed(X, regressor, subjects, statistic="hotelling", n_perm=N_PERM, covariates=None,
          seed=0, normals=None, *, faces=None, covariate_names=None, name="regressor",
          procrustes=TEST_PROCRUSTES, chunk_bytes=CHUNK_BYTES):
    """The repeated-measures test (module docstring) of the numeric regressor (n,) on the
    scans X (n, P, 3), scans grouped by `subjects` (n,); covariates, statistic, normals or
    faces, procrustes as `inference.group_test` (no shrinkage, no TFCE). Returns a
    `inference.GroupTest` with permutation "within-subject" or "between-subject" and
    variance_ratio (P,) the fitted gamma; effect (P, 3) the displacement per unit of the
    regressor (for time: the rate of change)."""
    from scipy.stats import false_discovery_control  # scipy is optional (pyproject's formats extra): imported on use

    X = _points(X)
    n, P, _ = X.shape
    _check_options(statistic, procrustes, 0.0, n_perm)
    x = np.asarray(regressor, dtype=np.float64)
    if x.shape != (n,) or not np.isfinite(x).all():
        raise SpharmError(f"the regressor {name!r} must hold one finite number per scan ({n})")
    subjects = np.asarray(subjects)
    if subjects.shape != (n,):
        raise SpharmError(f"subjects must name one subject per scan ({n}), got shape {subjects.shape}")
    names_s, blk, sizes = _blocks(subjects)
    Zc, names = _design(covariates, n, covariate_names, np.ones(n, bool))
    m = Zc.shape[1]
    d = 3 if statistic == "hotelling" else 1
    dof = n - 2 - m
    if dof < d or len(names_s) < 2:
        raise SpharmError(f"the mixed model with {m} covariates needs at least {d + 2 + m} scans "
                          f"of at least 2 subjects, got {n} scans of {len(names_s)}")
    within = any(np.ptp(x[blk == i]) > 0 for i in range(len(sizes)))
    if sizes.max() < 2:
        raise SpharmError("every subject has one scan: use glm (no repeated measures)")
    X = _align(X, procrustes, None)[0]
    if d == 1:
        normals = _test_normals(normals, faces, X)
        Y = np.einsum("npi,pi->np", X, normals)[..., None]
    else:
        Y = X
    N = np.column_stack([np.ones(n), Zc])
    if np.linalg.matrix_rank(np.column_stack([N, x])) < N.shape[1] + 1:
        raise SpharmError(f"{name!r} is constant or collinear with the covariates {names}")
    gamma = variance_ratio(Y, np.column_stack([N, x]), subjects)
    fit = _Fit(Y, N, gamma, blk, sizes)
    s_obs, sign, c = (a[0] for a in fit.stats(x[None]))

    rng = np.random.default_rng(seed)
    per_chunk = max(1, int(chunk_bytes // (8 * P * n * 4)))
    base = np.argsort(blk, kind="stable")
    first = np.array([np.flatnonzero(blk == i)[0] for i in range(len(sizes))])
    counts = np.zeros(P)
    maxima = []
    for start in range(0, n_perm, per_chunk):
        B = min(per_chunk, n_perm - start)
        if within:
            idx = np.argsort(blk[None, :] + rng.random((B, n)), axis=1)
            rows = np.empty((B, n), dtype=np.intp)
            rows[:, base] = idx
            xb = x[rows]
        else:
            xb = x[first][rng.permuted(np.tile(np.arange(len(sizes)), (B, 1)), axis=1)][:, blk]
        s = fit.stats(xb)[0]
        counts += (s >= s_obs[None] - _TIE).sum(axis=0)
        maxima.append(s.max(axis=1))
    maxima = np.concatenate(maxima)
    exceed = n_perm - np.searchsorted(np.sort(maxima), s_obs - _TIE, side="left")
    p, p_fwe = (1 + counts) / (1 + n_perm), (1 + exceed) / (1 + n_perm)

    def to_stat(s):
        s = np.clip(s, 0.0, 1.0 - 1e-15)
        return dof * s / (1.0 - s)

    t2 = to_stat(s_obs)
    # the 3-D effect under each point's fitted ratio
    fit3 = fit if d == 3 else _Fit(X, N, gamma, blk, sizes)
    rg = fit3.regressor(x[None])[0]
    effect = np.einsum("pn,pnd->pd", rg, fit3.R) / c[:, None]
    size = np.sqrt(t2 / c) * float(np.std(x, ddof=1))
    if d == 1:
        value, max_null, size = sign * np.sqrt(t2), np.sqrt(to_stat(maxima)), sign * size
    else:
        value, max_null = t2, to_stat(maxima)
    return GroupTest(value, p, p_fwe, false_discovery_control(p, method="bh"), effect,
                     max_null, statistic, None, None, n, 0, int(n_perm), False, names, seed,
                     procrustes, dof, permutation="within-subject" if within else "between-subject",
                     normals=normals if d == 1 else None, regressor=name, effect_size=size,
                     variance_ratio=gamma)
