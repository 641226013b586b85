"""The general linear model per point (population.glm), shape regression and TFCE
(population.tfce) against independent oracles: statsmodels' OLS and multivariate OLS per
point, group_test as the two-group case, a per-level connected-components evaluation of
TFCE's defining integral (scipy.sparse.csgraph), and a planted cluster."""
import numpy as np
import pytest
import scipy.sparse
import scipy.sparse.csgraph

import spharm_tools.core as sp
from spharm_tools.errors import SpharmError
from spharm_tools.population import glm as lm
from spharm_tools.population import inference
from spharm_tools.population import tfce as tf
from spharm_tools.population.synthetic import bump, cap_angle
from study_stub import ArrayStudy

sm = pytest.importorskip("statsmodels.api")


@pytest.fixture(scope="module")
def sphere():
    V, F = sp.icosphere(3)                    # 642 points
    return np.asarray(V), np.asarray(F)


def cohort(seed, n=14, P=8, m=2, slope=0.05):
    rng = np.random.default_rng(seed)
    age = rng.uniform(50, 80, n)
    Z = rng.normal(size=(n, m)) + 0.02 * age[:, None]
    X = rng.normal(size=(n, P, 3))
    X[:, :3] += slope * age[:, None, None] * np.array([1.0, -0.5, 0.2])
    X += 0.3 * Z[:, :1, None]
    return X, age, Z


# ----------------------------------------------------------------------------- GLM
def test_glm_matches_statsmodels_ols_per_point():
    from statsmodels.multivariate.multivariate_ols import _MultivariateOLS

    X, age, Z = cohort(1)
    n, P, _ = X.shape
    res = lm.glm(X, age, n_perm=99, covariates=Z, procrustes="none", name="age")
    D = np.column_stack([np.ones(n), age, Z])
    normals = np.random.default_rng(2).normal(size=(P, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    nt = lm.glm(X, age, "normal_t", n_perm=99, covariates=Z, normals=normals, procrustes="none")
    L = np.zeros((1, D.shape[1]))
    L[0, 1] = 1.0
    for p in range(P):
        fits = [sm.OLS(X[:, p, j], D).fit() for j in range(3)]
        np.testing.assert_allclose(res.effect[p], [f.params[1] for f in fits], rtol=0, atol=1e-10)
        # Hotelling's T^2 of one coefficient = dof x the Hotelling-Lawley trace
        mv = _MultivariateOLS(X[:, p], D).fit().mv_test([("age", L)])
        hlt = mv.results["age"]["stat"].loc["Hotelling-Lawley trace", "Value"]
        np.testing.assert_allclose(res.statistic[p], res.dof * hlt, rtol=1e-10)
        y = X[:, p] @ normals[p]
        fit = sm.OLS(y, D).fit()
        np.testing.assert_allclose(nt.statistic[p], fit.tvalues[1], rtol=1e-10)
        # the standardised effect: |beta| in residual SDs per SD of age
        np.testing.assert_allclose(nt.effect_size[p], fit.params[1] * age.std(ddof=1)
                                   / np.sqrt(fit.scale), rtol=1e-10)
    assert res.regressor == "age" and res.dof == n - 4 and res.a is None and not res.exact
    assert res.covariates == ("covariate 0", "covariate 1")


def test_glm_slope_is_found_and_the_null_is_not():
    X, age, Z = cohort(3, n=30, P=40, slope=0.2)
    res = lm.glm(X, age, n_perm=500, covariates=Z[:, :1], procrustes="none")
    assert (res.p_fwe[:3] < 0.01).all() and (res.p_fwe[3:] > 0.05).mean() > 0.9
    rng = np.random.default_rng(4)
    null = lm.glm(X, rng.permutation(age), n_perm=200, procrustes="none")
    assert null.p_fwe.min() > 0.01


def test_glm_of_two_groups_is_group_test():
    X, age, Z = cohort(5, n=12, P=6)
    labels = np.array(["ctl", "pat"] * 6)
    g = (labels == "pat").astype(float)
    gt = inference.group_test(X, labels, "pat", "ctl", n_perm=300, covariates=Z, seed=3,
                              procrustes="none")
    # the same design by a numeric indicator: the same statistic, effect and permutations
    num = lm.glm(X, g, n_perm=300, covariates=Z, seed=3, procrustes="none")
    np.testing.assert_allclose(num.statistic, gt.statistic, rtol=1e-12)
    np.testing.assert_allclose(num.effect, gt.effect, atol=1e-12)
    np.testing.assert_array_equal(num.p, gt.p)
    np.testing.assert_array_equal(num.p_fwe, gt.p_fwe)
    # the Mahalanobis distance of the adjusted group difference, by least squares
    D = np.column_stack([np.ones(12), g, Z])
    for p in range(X.shape[1]):
        B = np.linalg.lstsq(D, X[:, p], rcond=None)[0]
        E = X[:, p] - D @ B
        S = E.T @ E / (12 - D.shape[1])
        np.testing.assert_allclose(gt.effect_size[p], np.sqrt(B[1] @ np.linalg.solve(S, B[1])),
                                   rtol=1e-10)


def test_study_glm_and_regress(sphere):
    V, F = sphere
    rng = np.random.default_rng(6)
    n = 16
    age = rng.uniform(50, 80, n)
    sex = np.array(["f", "m"] * 8)
    direction = rng.normal(size=(len(V), 3))
    X = V[None] * (1 + 0.01 * (age[:, None, None] - 65)) + 0.02 * direction * (sex == "m")[:, None, None]
    X = X + 0.001 * rng.normal(size=X.shape)
    study = ArrayStudy(X, {"age": age, "sex": sex, "group": np.array(["a"] * 8 + ["b"] * 8)}, F)
    res = study.glm("age", covariates=("sex",), n_perm=50)
    assert res.regressor == "age" and res.covariates == ("sex=m",)
    np.testing.assert_allclose(res.effect, 0.01 * V, atol=2e-4)
    # a column of two values: group_test of the second value against the first, bit for bit
    two = study.glm("sex", n_perm=50, seed=2)
    ref = study.group_test("sex", "m", "f", n_perm=50, seed=2)
    for key in ("statistic", "p", "p_fwe", "p_fdr", "effect"):
        np.testing.assert_array_equal(getattr(two, key), getattr(ref, key))
    # fitted shapes: the sphere scaled by age, sex at its mean (half the offset)
    shapes = study.regress("age", [55.0, 75.0], covariates=("sex",))
    assert shapes.shape == (2, len(V), 3)
    for s, a in zip(shapes, (55.0, 75.0)):
        np.testing.assert_allclose(s, V * (1 + 0.01 * (a - 65)) + 0.01 * direction, atol=2e-3)
    with pytest.raises(SpharmError, match="not numeric"):
        study.regress("sex", [1.0])
    table = dict(study.table(), site=np.array(["x", "y", "z", "w"] * 4))
    with pytest.raises(SpharmError, match="4 values"):
        ArrayStudy(X, table, F).glm("site", n_perm=10)
    with pytest.raises(SpharmError, match="constant"):
        ArrayStudy(X, dict(table, one=np.ones(n)), F).glm("one", n_perm=10)


# ----------------------------------------------------------------------------- TFCE
def tfce_by_levels(h, F, areas, E, H):
    """The defining integral level by level: at each distinct value, the connected
    components of {h >= level} (scipy csgraph on the induced subgraph), their areas, and
    the exact integral of area^E t^H over the interval below the level."""
    P = len(h)
    i = np.concatenate([F[:, 0], F[:, 1], F[:, 2]])
    j = np.concatenate([F[:, 1], F[:, 2], F[:, 0]])
    A = scipy.sparse.coo_matrix((np.ones(len(i)), (i, j)), shape=(P, P)).tocsr()
    out = np.zeros(P)
    levels = np.unique(h[h > 0])
    lower = np.concatenate([[0.0], levels[:-1]])
    for lo, hi in zip(lower, levels):
        on = np.flatnonzero(h >= hi)
        _, lab = scipy.sparse.csgraph.connected_components(A[on][:, on], directed=False)
        extent = np.bincount(lab, weights=areas[on])[lab]
        out[on] += extent ** E * (hi ** (H + 1) - lo ** (H + 1)) / (H + 1)
    return out


@pytest.mark.parametrize("E,H", [(1.0, 2.0), (0.5, 2.0), (2.0, 1.0)])
def test_tfce_equals_its_defining_integral(sphere, E, H):
    V, F = sphere
    rng = np.random.default_rng(7)
    Vd = V * (1 + 0.2 * rng.normal(size=(len(V), 1)) ** 2)        # areas not all equal
    h = np.clip(rng.normal(size=len(V)) + 2 * bump(V, V[0], 0.6), 0, None)
    h[:5] = h[5]                                                  # ties
    areas = tf.vertex_areas(Vd, F)
    got = tf.tfce(h, Vd, F, E=E, H=H)
    np.testing.assert_allclose(got, tfce_by_levels(h, F, areas, E, H), rtol=1e-10, atol=1e-14)
    # signed: each sign's clusters on their own
    t = rng.normal(size=len(V)) * 2
    neg = tfce_by_levels(np.clip(-t, 0, None), F, areas, E, H)
    pos = tfce_by_levels(np.clip(t, 0, None), F, areas, E, H)
    np.testing.assert_allclose(tf.tfce(t, Vd, F, E=E, H=H), pos - neg, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(areas.sum(), 0.5 * np.linalg.norm(np.cross(
        Vd[F[:, 1]] - Vd[F[:, 0]], Vd[F[:, 2]] - Vd[F[:, 0]]), axis=1).sum())


def test_tfce_finds_a_planted_cluster_with_fewer_subjects(sphere):
    """A broad, shallow cap: TFCE finds most of it with 8 + 8 subjects, where the point-wise
    max-statistic test finds a few points, and still finds less of it with 24 + 24."""
    V, F = sphere
    mask = cap_angle(V, V[np.argmax(V[:, 2])]) < 0.5
    rng = np.random.default_rng(8)

    def run(n, seed, tfce):
        X = np.repeat(V[None], 2 * n, axis=0) + 0.05 * rng.normal(size=(2 * n, len(V), 3)) * V[None]
        X[:n] += 0.05 * (mask[:, None] * V)[None]
        labels = np.array(["a"] * n + ["b"] * n)
        return inference.group_test(X, labels, "a", "b", "normal_t", n_perm=500, seed=seed,
                                    normals=V, faces=F, procrustes="none", tfce=tfce)

    points, cluster = [], []
    for seed in range(3):
        res = run(8, seed, True)
        assert res.tfce.shape == (len(V),) and res.tfce_options == {"E": 1.0, "H": 2.0}
        points.append((res.p_fwe_points < 0.05)[mask].mean())
        cluster.append((res.p_fwe < 0.05)[mask].mean())
        assert (res.p_fwe < 0.05)[~mask].mean() < 0.02          # nothing far from the cap
        assert res.max_null_tfce.shape == (500,)
    more = run(24, 9, False)
    assert np.mean(cluster) > 0.5 > 0.15 > np.mean(points), (cluster, points)
    assert (more.p_fwe < 0.05)[mask].mean() < np.mean(cluster)


def test_tfce_refusals(sphere):
    V, F = sphere
    X = np.repeat(V[None], 6, axis=0) + 0.01 * np.random.default_rng(1).normal(size=(6, len(V), 3))
    labels = np.array(["a", "b"] * 3)
    with pytest.raises(SpharmError, match="faces"):
        inference.group_test(X, labels, "a", "b", n_perm=10, tfce=True)
    with pytest.raises(SpharmError, match="tfce must be"):
        inference.group_test(X, labels, "a", "b", n_perm=10, faces=F, tfce={"E": 1, "h": 2})
