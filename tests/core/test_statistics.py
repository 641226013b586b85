"""Population statistics (spharm_tools.population.shape_model and .inference) against
independent oracles: direct numpy formulas for Hotelling's T^2 and the MANCOVA coefficient
test, SciPy's t-test and Benjamini-Hochberg, exact enumeration of all relabelings, planted
effects and planted modes on cohorts with known correspondence, Parseval between point and
coefficient space."""
import inspect
import itertools
import math

import numpy as np
import pytest
import scipy.linalg
import scipy.spatial
import scipy.special
import scipy.stats
from scipy.spatial.transform import Rotation

import spharm_tools.core as sp
from spharm_tools.errors import SpharmError
from spharm_tools.population import analyses, inference, shape_model
from spharm_tools.population.synthetic import bump, cap_angle, dice, ellipsoid, planted_bump_cohort, smooth_fields
from study_stub import with_analyses


# ----------------------------------------------------------------------------- helpers
def direct_hotelling(X, in_a):
    """Two-sample Hotelling T^2 per point by the textbook formula."""
    A, B = X[in_a], X[~in_a]
    na, nb = len(A), len(B)
    out = []
    for p in range(X.shape[1]):
        a, b = A[:, p], B[:, p]
        S = ((a - a.mean(0)).T @ (a - a.mean(0)) + (b - b.mean(0)).T @ (b - b.mean(0))) \
            / (na + nb - 2)
        D = a.mean(0) - b.mean(0)
        out.append(na * nb / (na + nb) * D @ np.linalg.solve(S, D))
    return np.array(out)


def direct_mancova(Y, g, Z):
    """T^2 (or t^2 for 1-D Y) of the group coefficient in the linear model [1, g, Z] per
    point, by least squares: beta^T (Sigma * [(D^T D)^-1]_gg)^-1 beta, and beta."""
    D = np.column_stack([np.ones(len(g)), g, Z])
    cgg = np.linalg.inv(D.T @ D)[1, 1]
    stats, betas = [], []
    for p in range(Y.shape[1]):
        B = np.linalg.lstsq(D, Y[:, p], rcond=None)[0]
        E = Y[:, p] - D @ B
        S = E.T @ E / (len(g) - D.shape[1])
        stats.append(B[1] @ np.linalg.solve(np.atleast_2d(S) * cgg, np.atleast_1d(B[1])))
        betas.append(B[1])
    return np.array(stats), np.array(betas)


@pytest.fixture(scope="module")
def sampling():
    V, F = sp.icosphere(3)                    # 642 points
    return np.asarray(V), np.asarray(F)


# ----------------------------------------------------------------------------- Procrustes
def test_procrustes_recovers_similarity_transforms():
    rng = np.random.default_rng(0)
    base = rng.normal(size=(40, 3))
    R = Rotation.random(6, random_state=1).as_matrix()
    X = np.stack([(1 + k) * base @ R[k].T + rng.normal(size=3) for k in range(6)])
    Y, T = shape_model.procrustes(X, "similarity", return_transforms=True)
    assert np.abs(Y - Y[0]).max() < 1e-10 * np.abs(Y).max()          # all the same shape
    back = T["scale"][:, None, None] * np.einsum("nij,npj->npi", T["rotation"], X) \
        + T["translation"][:, None, :]
    np.testing.assert_allclose(back, Y, atol=1e-10)
    np.testing.assert_allclose(np.linalg.det(T["rotation"]), 1.0)     # proper, no mirror
    # the mean keeps the inputs' mean centroid size
    size = lambda A: np.sqrt(((A - A.mean(0)) ** 2).sum())
    assert math.isclose(size(Y[0]), np.mean([size(x) for x in X]), rel_tol=1e-12)
    # rigid keeps each size; the pairwise oracle is SciPy's orthogonal Procrustes
    Yr = shape_model.procrustes(X[:2], "rigid")
    Rq, _ = scipy.linalg.orthogonal_procrustes(X[1] - X[1].mean(0), X[0] - X[0].mean(0))
    np.testing.assert_allclose(size(Yr[1]), size(X[1]))
    a0, a1 = Yr[0] - Yr[0].mean(0), Yr[1] - Yr[1].mean(0)
    Rr, _ = scipy.linalg.orthogonal_procrustes(a1, a0)
    np.testing.assert_allclose(Rr, np.eye(3), atol=1e-8)   # nothing left to rotate
    assert np.linalg.det(Rq) > 0


def test_procrustes_keeps_aligned_input_in_place():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(1, 30, 3)) + 5.0
    X = np.repeat(X, 4, axis=0) + rng.normal(scale=1e-3, size=(4, 30, 3))
    Y = shape_model.procrustes(X, "rigid")
    assert np.abs(Y - X).max() < 1e-2            # only the small noise is aligned away
    with pytest.raises(SpharmError, match="procrustes"):
        shape_model.procrustes(X, "affine")
    with pytest.raises(SpharmError, match="non-finite.*\\[2\\]"):
        shape_model.procrustes(np.where(np.arange(4)[:, None, None] == 2, np.nan, X))


# ----------------------------------------------------------------------------- PCA
@pytest.mark.parametrize("n, P", [(9, 4), (20, 2)])      # n <= 3P (Gram route), n > 3P (SVD)
def test_pca_matches_covariance_eigenvectors(n, P):
    rng = np.random.default_rng(2)
    X = rng.normal(size=(n, P, 3)) * np.array([1.0, 2.0, 0.5])
    res = shape_model.pca(X, procrustes="none")
    k = min(n - 1, 3 * P)
    D = (X - X.mean(0)).reshape(n, -1)
    vals, vecs = np.linalg.eigh(np.cov(D, rowvar=False))             # 3P x 3P oracle
    vals, vecs = vals[::-1][:k], vecs[:, ::-1][:, :k]
    np.testing.assert_allclose(res.variance, vals, rtol=1e-10)
    flat = res.modes.reshape(k, -1)
    np.testing.assert_allclose(np.abs(np.sum(flat * vecs.T, axis=1)), 1.0, atol=1e-8)
    np.testing.assert_allclose(res.scores, D @ flat.T, atol=1e-10)
    np.testing.assert_allclose(res.explained.sum(), 1.0)
    np.testing.assert_allclose(np.linalg.norm(flat, axis=1), 1.0)
    np.testing.assert_allclose(res.mean, X.mean(0))
    np.testing.assert_allclose(res.shape(0, 2.0), X.mean(0) + 2 * np.sqrt(vals[0]) *
                               res.modes[0])
    with pytest.raises(SpharmError, match="k must be"):
        shape_model.pca(X, k=k + 1)


def test_pca_recovers_two_planted_modes(sampling):
    S, _ = sampling
    rng = np.random.default_rng(3)
    P = len(S)
    base = ellipsoid(S)
    # two orthonormal smooth deformations free of infinitesimal rigid motions (which rigid
    # Procrustes rightly removes): orthogonal to the translations and rotations of the base
    rigid = [np.broadcast_to(e, (P, 3)) for e in np.eye(3)] + [np.cross(e, base)
                                                               for e in np.eye(3)]
    Q, _ = np.linalg.qr(np.stack([r.ravel() for r in rigid], axis=1))
    fields = smooth_fields(S, rng, 2, 1.0).reshape(2, -1).T
    fields -= Q @ (Q.T @ fields)
    planted, _ = np.linalg.qr(fields)                                  # (3P, 2)
    n = 40
    scores = rng.normal(size=(n, 2)) * np.array([0.6, 0.4])
    X = base + (scores @ planted.T).reshape(n, P, 3) + rng.normal(scale=0.002,
                                                                   size=(n, P, 3))
    R = Rotation.random(n, random_state=4).as_matrix()
    X = np.einsum("nij,npj->npi", R, X) + rng.normal(size=(n, 1, 3))   # random rigid motion
    res = shape_model.pca(X, k=2, procrustes="rigid")
    # the aligned frame is that of the inputs' average, a rotation of the generating frame:
    # find it from the mean and rotate the planted modes into it
    Rm, _ = scipy.linalg.orthogonal_procrustes(base - base.mean(0), res.mean - res.mean.mean(0))
    rotated = np.stack([(planted[:, j].reshape(P, 3) @ Rm).ravel() for j in range(2)], axis=1)
    angles = np.degrees(scipy.linalg.subspace_angles(res.modes.reshape(2, -1).T, rotated))
    assert angles.max() < 10, angles
    assert res.explained[:2].sum() > 0.9
    # without the alignment the random rotations dominate: the planted modes are not found
    raw = shape_model.pca(X, k=2, procrustes="none")
    assert np.degrees(scipy.linalg.subspace_angles(raw.modes.reshape(2, -1).T,
                                                   rotated)).max() > 30


# ----------------------------------------------------------------------------- Parseval
def real_coefficients(rng, n, L, decay=1.0):
    """Coefficients (n, (L+1)^2, 3) of random real surfaces (c_l,-m = (-1)^m conj c_lm)."""
    K = (L + 1) ** 2
    C = np.zeros((n, K, 3), complex)
    for l in range(L + 1):
        amp = 1.0 if l == 0 else decay / l ** 1.5
        for m in range(0, l + 1):
            c = rng.normal(scale=amp, size=(n, 3)) + 1j * rng.normal(scale=amp, size=(n, 3))
            if m == 0:
                c = c.real + 0j
            C[:, l * l + l + m] = c
            C[:, l * l + l - m] = (-1) ** m * np.conj(c)
    C[:, 2] += 3.0        # a common ellipsoid-like degree-1 part: shapes of similar size
    C[:, 1] += 2.0 - 2.0j
    C[:, 3] += -2.0 - 2.0j
    return C


def scipy_reconstruct(C, S):
    """Real surface points (P, 3) of coefficients C at unit vectors S, with SciPy's Y_lm."""
    theta = np.arccos(np.clip(S[:, 2], -1, 1))
    phi = np.mod(np.arctan2(S[:, 1], S[:, 0]), 2 * np.pi)
    L = math.isqrt(C.shape[-2]) - 1
    Y = np.stack([scipy.special.sph_harm_y(l, m, theta, phi)
                  for l in range(L + 1) for m in range(-l, l + 1)], axis=1)
    return np.real(Y @ C)


def gauss_legendre_sphere(n_theta, n_phi):
    x, w = np.polynomial.legendre.leggauss(n_theta)
    phi = 2 * np.pi * np.arange(n_phi) / n_phi
    st_, ct = np.sqrt(1 - x ** 2), x
    S = np.stack([np.outer(st_, np.cos(phi)), np.outer(st_, np.sin(phi)),
                  np.outer(ct, np.ones(n_phi))], axis=-1).reshape(-1, 3)
    return S, np.repeat(w, n_phi) * 2 * np.pi / n_phi


@pytest.mark.parametrize("mode", ["none", "rigid", "similarity"])
def test_coefficient_pca_equals_weighted_point_pca_on_exact_quadrature(mode):
    rng = np.random.default_rng(5)
    L, n = 6, 12
    C = real_coefficients(rng, n, L)
    S, w = gauss_legendre_sphere(L + 2, 2 * L + 2)    # exact for products of degree 2L
    X = np.stack([scipy_reconstruct(c, S) for c in C])
    pts = shape_model.pca(X, procrustes=mode, weights=w)
    coef = shape_model.pca_coefficients(C, procrustes=mode)
    np.testing.assert_allclose(coef.variance, pts.variance, rtol=1e-9)
    np.testing.assert_allclose(coef.explained, pts.explained, rtol=1e-9)
    np.testing.assert_allclose(scipy_reconstruct(coef.mean, S), pts.mean, atol=1e-9)
    k = 6      # the leading, well-separated modes: equal up to sign
    for j in range(k):
        mc = scipy_reconstruct(coef.modes[j], S)
        sign = np.sign(np.sum(w[:, None] * mc * pts.modes[j]))
        np.testing.assert_allclose(sign * mc, pts.modes[j], atol=1e-7)
        np.testing.assert_allclose(sign * coef.scores[:, j], pts.scores[:, j], atol=1e-7)
    # without the weights (not an inner product of functions) the two disagree
    plain = shape_model.pca(X, procrustes=mode)
    assert not np.allclose(plain.explained[:3], coef.explained[:3], rtol=1e-3)


def test_coefficient_pca_matches_area_weighted_icosphere_pca():
    rng = np.random.default_rng(6)
    L, n = 6, 12
    C = real_coefficients(rng, n, L)
    V, F = sp.icosphere(4)
    V = np.asarray(V)
    w = sp.vertex_sphere_areas(V, np.asarray(F))
    X = np.stack([np.asarray(sp.reconstruct(c, V)) for c in C])
    pts = shape_model.pca(X, weights=w)
    coef = shape_model.pca_coefficients(C)
    np.testing.assert_allclose(coef.variance[:4], pts.variance[:4], rtol=2e-2)
    modes_c = np.stack([np.asarray(sp.reconstruct(m, V)) for m in coef.modes[:3]])
    angles = np.degrees(scipy.linalg.subspace_angles(
        (modes_c * np.sqrt(w)[:, None]).reshape(3, -1).T,
        (pts.modes[:3] * np.sqrt(w)[:, None]).reshape(3, -1).T))
    assert angles.max() < 3, angles


# ----------------------------------------------------------------------------- group test
def small_data(seed, n_a=5, n_b=5, P=6):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n_a + n_b, P, 3))
    X[:n_a, :2] += 1.0
    labels = np.array(["a"] * n_a + ["b"] * n_b)
    return X, labels


def test_hotelling_matches_direct_formula():
    X, labels = small_data(7, 6, 8, 9)
    res = inference.group_test(X, labels, "a", "b", n_perm=50, procrustes="none")
    np.testing.assert_allclose(res.statistic, direct_hotelling(X, labels == "a"), rtol=1e-10)
    np.testing.assert_allclose(res.effect, X[labels == "a"].mean(0) - X[labels == "b"].mean(0),
                               atol=1e-12)
    assert res.dof == 12 and (res.n_a, res.n_b) == (6, 8) and not res.exact


def test_shrunk_hotelling_matches_direct_formula_and_exact_enumeration():
    # The shrunk statistic by hand: total residual scatter M (about the grand mean) plus a
    # ridge of its mean variance, s = u^T M_l^-1 u with u the group contrast, T = dof s / (1 - s);
    # its exact p-values are those of the same formula over all 252 relabelings.
    X, labels = small_data(9)
    lam, n = 0.3, len(X)

    def direct(mask):
        g = mask - mask.mean()
        out = []
        for p in range(X.shape[1]):
            Y = X[:, p] - X[:, p].mean(0)
            M = Y.T @ Y
            M = M + lam * np.trace(M) / 3 * np.eye(3)
            u = g @ Y / np.sqrt(g @ g)
            q = u @ np.linalg.solve(M, u)
            out.append((n - 2) * q / (1 - q))
        return np.array(out)

    T = direct((labels == "a").astype(float))
    res = inference.group_test(X, labels, "a", "b", n_perm=10000, procrustes="none", shrinkage=lam)
    np.testing.assert_allclose(res.statistic, T, rtol=1e-10)
    assert res.shrinkage == lam and res.exact
    count = np.zeros(X.shape[1])
    for combo in itertools.combinations(range(n), 5):
        count += direct(np.isin(np.arange(n), combo).astype(float)) >= T * (1 - 1e-9)
    np.testing.assert_allclose(res.p, count / 252, atol=1e-12)
    # lambda = 0 is the textbook T^2; the normal t is unaffected; out-of-range refused
    plain = inference.group_test(X, labels, "a", "b", n_perm=50, procrustes="none", shrinkage=0)
    np.testing.assert_allclose(plain.statistic, direct_hotelling(X, labels == "a"), rtol=1e-10)
    normals = np.tile([0.0, 0.0, 1.0], (X.shape[1], 1))
    nt = [inference.group_test(X, labels, "a", "b", "normal_t", n_perm=50, normals=normals,
                               procrustes="none", shrinkage=lam_).statistic for lam_ in (0, lam)]
    np.testing.assert_array_equal(nt[0], nt[1])
    # groups far apart (the contrast is most of the scatter): T^2 and its null stay finite
    Y = X.copy()
    Y[labels == "a"] += 50.0
    sep = inference.group_test(Y, labels, "a", "b", n_perm=10000, procrustes="none", shrinkage=0.5)
    assert np.isfinite(sep.statistic).all() and np.isfinite(sep.max_null).all()
    for bad in (-0.1, 1.5, "0.1", True):
        with pytest.raises(SpharmError, match="shrinkage"):
            inference.group_test(X, labels, "a", "b", n_perm=50, shrinkage=bad)


def test_covariates_match_direct_mancova_and_t():
    rng = np.random.default_rng(8)
    X, labels = small_data(8, 7, 8, 5)
    g = (labels == "a").astype(float)
    Z = np.column_stack([rng.normal(size=15), g + rng.normal(size=15)])
    X = X + 0.7 * Z[:, 1, None, None]
    res = inference.group_test(X, labels, "a", "b", n_perm=50, covariates=Z, procrustes="none")
    t2, beta = direct_mancova(X, g, Z)
    np.testing.assert_allclose(res.statistic, t2, rtol=1e-10)
    np.testing.assert_allclose(res.effect, beta, atol=1e-12)
    normals = rng.normal(size=(5, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    y = np.einsum("npi,pi->np", X, normals)
    res = inference.group_test(X, labels, "a", "b", "normal_t", n_perm=50, normals=normals,
                               procrustes="none")
    ttest = scipy.stats.ttest_ind(y[g == 1], y[g == 0])
    np.testing.assert_allclose(res.statistic, ttest.statistic, rtol=1e-10)
    res = inference.group_test(X, labels, "a", "b", "normal_t", n_perm=50, normals=normals,
                               covariates=Z, procrustes="none")
    t2, beta = direct_mancova(y[..., None], g, Z)
    np.testing.assert_allclose(res.statistic, np.sign(beta[:, 0]) * np.sqrt(t2), rtol=1e-10)


def test_permutation_p_values_equal_exact_enumeration():
    X, labels = small_data(9)
    in_a = labels == "a"
    T = direct_hotelling(X, in_a)
    count, count_max = np.zeros(X.shape[1]), np.zeros(X.shape[1])
    for combo in itertools.combinations(range(10), 5):     # all 252 relabelings
        mask = np.isin(np.arange(10), combo)
        t = direct_hotelling(X, mask)
        count += t >= T * (1 - 1e-9)
        count_max += t.max() >= T * (1 - 1e-9)
    res = inference.group_test(X, labels, "a", "b", n_perm=10000, procrustes="none")
    assert res.exact and res.n_perm == 252
    np.testing.assert_allclose(res.p, count / 252, atol=1e-12)
    np.testing.assert_allclose(res.p_fwe, count_max / 252, atol=1e-12)
    np.testing.assert_allclose(res.p_fdr, scipy.stats.false_discovery_control(count / 252))
    # Monte Carlo with fewer draws than relabelings: within binomial error of the exact p
    mc = inference.group_test(X, labels, "a", "b", n_perm=200, seed=1, procrustes="none")
    assert not mc.exact
    exact = count / 252
    tol = 4 * np.sqrt(exact * (1 - exact) / 200) + 2 / 200
    assert np.all(np.abs(mc.p - exact) <= tol)
    again = inference.group_test(X, labels, "a", "b", n_perm=200, seed=1, procrustes="none")
    np.testing.assert_array_equal(again.p, mc.p)
    other = inference.group_test(X, labels, "a", "b", n_perm=200, seed=2, procrustes="none")
    assert not np.array_equal(other.p, mc.p)


def test_chunking_and_dask_give_the_same_numbers():
    distributed = pytest.importorskip("distributed")
    X, labels = small_data(10, 8, 9, 40)
    ref = inference.group_test(X, labels, "a", "b", n_perm=300, seed=4)
    tiny = inference.group_test(X, labels, "a", "b", n_perm=300, seed=4, chunk_bytes=1)
    # threads keep the test quick; bench/bench_stats.py runs the same on processes
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        par = inference.group_test(X, labels, "a", "b", n_perm=300, seed=4, client=client,
                                   chunk_bytes=8 * 40 * 8 * 40)
    # the chunk size changes which seeds draw which relabelings, not the law: compare the
    # same chunking exactly, and the tiny chunks in distribution
    serial = inference.group_test(X, labels, "a", "b", n_perm=300, seed=4,
                                  chunk_bytes=8 * 40 * 8 * 40)
    np.testing.assert_array_equal(par.p, serial.p)
    np.testing.assert_array_equal(par.max_null, serial.max_null)
    assert np.abs(tiny.p - ref.p).max() < 0.2
    np.testing.assert_allclose(tiny.statistic, ref.statistic)


def planted_cohort(S, rng, n_a, n_b, amplitude=0.0, centre=None, radius=None, F=None):
    """Two groups on the sampling S: the ellipsoid with smooth random deformations and
    noise; group b carries the bump of `amplitude` along the normals (faces F needed)."""
    n = n_a + n_b
    base = ellipsoid(S)
    X = base + smooth_fields(S, rng, n, 0.05) + rng.normal(scale=0.02, size=(n, len(S), 3))
    if amplitude:
        normals = sp.vertex_normals(base, F)
        X[n_a:] += amplitude * bump(S, centre, radius)[:, None] * normals
    return X, np.array(["a"] * n_a + ["b"] * n_b)


def test_planted_bump_found_where_it_is(sampling):
    S, F = sampling
    rng = np.random.default_rng(11)
    centre = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
    radius = 0.35
    X, labels = planted_cohort(S, rng, 10, 10, 0.3, centre, radius, F)
    res = inference.group_test(X, labels, "a", "b", n_perm=2000, seed=0)
    found = res.p_fwe < 0.05
    planted = bump(S, centre, radius) >= 0.5
    assert dice(found, planted) >= 0.7, (found.sum(), planted.sum(), dice(found, planted))
    assert not np.any(found & (cap_angle(S, centre) > 2 * radius))
    # the effect points along the bump (group a - group b = minus the outward bump)
    normals = sp.vertex_normals(ellipsoid(S), F)
    inside = cap_angle(S, centre) < 0.5 * radius
    assert np.all(np.einsum("pi,pi->p", res.effect[inside], normals[inside]) < -0.1)
    # the normal t finds it too, with a negative sign
    nt = inference.group_test(X, labels, "a", "b", "normal_t", n_perm=2000, faces=F)
    assert dice(nt.p_fwe < 0.05, planted) >= 0.7
    assert np.all(nt.statistic[inside] < 0)


@pytest.mark.slow
def test_null_cohorts_keep_the_family_wise_rate():
    S = np.asarray(sp.icosphere(2)[0])
    rng = np.random.default_rng(12)
    draws, hits, hits_cov = 50, 0, 0
    for _ in range(draws):
        X, labels = planted_cohort(S, rng, 8, 8)
        hits += inference.group_test(X, labels, "a", "b", n_perm=199,
                                     seed=int(rng.integers(1 << 30))).p_fwe.min() < 0.05
        # a covariate that moves the shapes and is unbalanced between the groups: with it in
        # the model (Freedman-Lane) the rate holds
        age = rng.normal(size=16) + (labels == "a") * 1.0
        Xc = X + 0.05 * age[:, None, None] * S
        hits_cov += inference.group_test(Xc, labels, "a", "b", n_perm=199, covariates=age,
                                         seed=int(rng.integers(1 << 30))).p_fwe.min() < 0.05
    limit = scipy.stats.binom.ppf(0.99, draws, 0.05)
    assert hits <= limit and hits_cov <= limit, (hits, hits_cov, limit)


def test_confounding_covariate_is_regressed_out(sampling):
    S, _ = sampling
    rng = np.random.default_rng(13)
    X, labels = planted_cohort(S, rng, 10, 10)
    age = 0.5 * rng.normal(size=20) + (labels == "a") * 2.0
    X = X + 0.2 * age[:, None, None] * S
    naive = inference.group_test(X, labels, "a", "b", n_perm=500)
    adjusted = inference.group_test(X, labels, "a", "b", n_perm=500, covariates=age)
    assert naive.significant().mean() > 0.5          # the age effect looks like a group one
    assert adjusted.significant().sum() == 0
    assert adjusted.covariates == ("covariate 0",) and adjusted.dof == 17


def test_group_test_refusals():
    X, labels = small_data(14)
    with pytest.raises(SpharmError, match="'c' has no subjects.*'a', 'b'"):
        inference.group_test(X, labels, "a", "c")
    with pytest.raises(SpharmError, match="normals"):
        inference.group_test(X, labels, "a", "b", "normal_t")
    with pytest.raises(SpharmError, match="at least"):
        inference.group_test(X[[0, 1, 5, 6]], labels[[0, 1, 5, 6]], "a", "b")
    with pytest.raises(SpharmError, match="statistic"):
        inference.group_test(X, labels, "a", "b", "wilcoxon")
    with pytest.raises(SpharmError, match="explain the grouping"):
        inference.group_test(X, labels, "a", "b", covariates=(labels == "a") * 2.0)
    with pytest.raises(SpharmError, match="rows \\[3\\]"):
        inference.group_test(X, labels, "a", "b",
                             covariates=np.where(np.arange(10) == 3, np.nan, 1.0) + np.arange(10))


# ----------------------------------------------------------------------------- a study's analyses
@with_analyses
class FakeStudy:
    """The Study interface (points, coefficients, table, sampling) over arrays."""

    def __init__(self, C, level=3, table=None):
        self._C = C
        V, F = sp.icosphere(level)
        self.sampling = (np.asarray(V), np.asarray(F))
        self._X = np.stack([np.asarray(sp.reconstruct(c, self.sampling[0])) for c in C])
        self._table = table
        self.analyses = analyses.Analyses(self)

    def points(self):
        return self._X

    def coefficients(self, registered=True):
        assert registered
        return self._C

    def table(self):
        return self._table


def test_study_analyses():
    rng = np.random.default_rng(15)
    C = real_coefficients(rng, 12, 5, decay=0.3)
    C[6:, 6] += 0.4                               # a group difference in one coefficient
    table = {"id": np.array([f"s{i}" for i in range(12)]),
             "group": np.array(["ctl"] * 6 + ["pat"] * 6),
             "age": rng.normal(60, 5, size=12),
             "sex": np.array(["f", "m"] * 6)}
    study = FakeStudy(C, 3, table)
    np.testing.assert_allclose(study.mean(), shape_model.mean_shape(study.points()))
    pts = study.pca(k=3)
    coef = study.pca(k=3, space="coefficients")
    assert coef.modes.shape == pts.modes.shape == (3, 642, 3)
    np.testing.assert_allclose(np.linalg.norm(coef.modes.reshape(3, -1), axis=1), 1.0)
    angles = np.degrees(scipy.linalg.subspace_angles(coef.modes.reshape(3, -1).T,
                                                     pts.modes.reshape(3, -1).T))
    assert angles.max() < 10, angles      # equal-area-ish icosphere: close, not equal
    np.testing.assert_allclose(coef.variance, pts.variance, rtol=0.15)
    res = study.group_test("group", "pat", "ctl", n_perm=100, covariates=("age", "sex"))
    assert res.covariates == ("age", "sex=m") and res.dof == 8 and res.a == "pat"
    with pytest.raises(SpharmError, match="no column 'diagnosis'.*'group'"):
        study.group_test("diagnosis", "pat", "ctl")
    with pytest.raises(SpharmError, match="'x' has no subjects.*'ctl', 'pat'"):
        study.group_test("group", "x", "ctl")
    with pytest.raises(SpharmError, match="space"):
        study.pca(space="voxels")


def test_study_holds_its_analyses_and_gives_each_by_name():
    """Study composes its analyses instead of inheriting them: every public method of
    Analyses is on Study with the same signature and (test_procrustes and test_shrinkage
    aside: the study's own, from its settings) the same docstring, and a call goes to the
    object the study holds, with the arguments as given."""
    public = [name for name in vars(analyses.Analyses) if not name.startswith("_")]
    assert {"mean", "pca", "group_test", "glm", "classify", "mixed", "regress"} <= set(public)
    assert sp.Study.__mro__ == (sp.Study, object)          # no base class gives them
    for name in public:
        ours, theirs = getattr(sp.Study, name), getattr(analyses.Analyses, name)
        assert inspect.signature(ours) == inspect.signature(theirs), name
        if name not in ("test_procrustes", "test_shrinkage"):
            assert ours.__doc__ == theirs.__doc__, name

    class Recorder:
        def pca(self, *args, **kwargs):
            return args, kwargs
    study = object.__new__(sp.Study)
    study.analyses = Recorder()
    assert study.pca(3, space="coefficients") == ((3,), {"space": "coefficients"})


PIPELINE_GROUP = 12  # subjects per group: with 8 even the true correspondence finds the bump only in part


@pytest.mark.slow
def test_through_the_pipeline(tmp_path):
    """The planted bump through the whole chain: vertex orders shuffled and shapes rotated at
    random, then parameterization, expansion, alignment to the template and correspondence
    by the cohort runner; the significant region must still be the planted one. The base is
    bent (synthetic.ellipsoid): on the plain ellipsoid, a subject aligned to a template
    without the bump may have its bump at any of the ellipsoid's four symmetric places."""
    cohort = planted_bump_cohort(tmp_path, PIPELINE_GROUP)
    sp.run_cohort(str(cohort.manifest), str(tmp_path / "study"), template="s00", degree=15,
                  level=3, workers=0, progress=False)
    study = sp.Study(str(tmp_path / "study"))
    assert study.test_procrustes() == "none"          # registered: no least-squares re-fit
    assert study.test_shrinkage() == inference.REGISTERED_SHRINKAGE  # ... tangential variance ~0
    assert (study.analyses.test_procrustes(), study.analyses.test_shrinkage()) == \
        ("none", inference.REGISTERED_SHRINKAGE)              # the defaults its analyses use
    res = study.group_test("group", "a", "b", n_perm=1000)
    # Ground truth at each sampling point: the nearest vertex of the template's mesh, moved
    # into the study's frame, is a known vertex of the generating shape.
    distance, where, true_points = cohort.truth(study)
    assert np.median(distance) < 0.05
    planted, _ = cohort.regions(where)
    # The oracle: the same test on the true correspondents (the generating vertices) finds
    # the bump, so the cohort is one where a correct correspondence must find it too.
    truth = inference.group_test(true_points, cohort.groups, "a", "b", n_perm=1000)
    assert dice(truth.p_fwe < 0.05, planted) >= 0.9
    found = res.p_fwe < 0.05
    n_found, overlap, far = cohort.score(where, found)
    facts = (f"{n_found} points significant, {planted.sum()} planted, Dice "
             f"{overlap:.2f}, {far} significant far from the bump")
    steps = study.settings["landmark_free"]
    # NOTES section 10: without refining each map against the template, an equal-area map
    # spreads the bump's area and the group difference shows up far from it; the refinement
    # removes it. This cohort passes; over other seeds and noise levels the pipeline does
    # not always (bench/results/planted_bump.md): known, open.
    assert "refine" in steps.split("+"), f"this build's landmark-free steps: {steps!r}"
    assert far == 0, facts
    assert overlap >= 0.7, facts
