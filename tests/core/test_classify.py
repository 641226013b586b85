"""Classification from shape (population.classify, Study.classify): on generated cohorts
with a known linear separation the cross-validated accuracy is the Bayes rate within its
binomial error and the direction is the separating one; on null cohorts the permutation
p-value is uniform over repeated draws (Kolmogorov-Smirnov)."""
import numpy as np
import pytest
import scipy.stats

from spharm_tools.errors import SpharmError
from study_stub import ArrayStudy

pytest.importorskip("sklearn")
from spharm_tools.population import classify as cl  # noqa: E402


def separated(seed, n_a, n_b, P=4, delta=2.0):
    """Two Gaussian groups of (P, 3) points, unit isotropic noise, means delta apart along
    a unit direction u: the Bayes rate is Phi(delta / 2)."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(P, 3))
    u /= np.linalg.norm(u)
    X = rng.normal(size=(n_a + n_b, P, 3))
    X[:n_a] += delta * u
    return X, np.array(["a"] * n_a + ["b"] * n_b), u


@pytest.mark.slow
@pytest.mark.parametrize("method,cv", [("lda", "loo"), ("svm", 5), ("logistic", 5)])
def test_accuracy_is_the_bayes_rate(method, cv):
    n = 300
    X, labels, u = separated(1, n // 2, n // 2)
    bayes = scipy.stats.norm.cdf(1.0)
    res = cl.classify(X, labels, "a", "b", method, cv=cv, n_perm=0)
    assert abs(res.accuracy - bayes) < 3 * np.sqrt(bayes * (1 - bayes) / n) + 0.02, res.accuracy
    assert abs(np.sum(res.direction * u)) > 0.9                      # the separating direction
    assert np.sum(res.direction * u) > 0                              # positive: towards a
    assert np.array_equal(res.predicted == "a", res.scores > 0)
    assert res.scores.shape == (n,) and (res.n_a, res.n_b) == (n // 2, n // 2)
    proj = np.tensordot(X, res.direction, axes=([1, 2], [0, 1]))
    assert np.isclose(res.direction_sd, proj.std(ddof=1))


def test_pca_features_and_nonlinear_svm():
    X, labels, u = separated(2, 60, 60, P=30, delta=3.0)
    bayes = scipy.stats.norm.cdf(1.5)
    for method, features in (("lda", "pca:5"), ("svm_rbf", "points")):
        res = cl.classify(X, labels, "a", "b", method, features, cv=4, n_perm=0)
        assert res.accuracy > bayes - 0.15, (method, res.accuracy)
    assert res.direction is None


@pytest.mark.slow  # see the development loop in README
def test_null_p_values_are_uniform():
    p = []
    for seed in range(20):
        X, labels, _ = separated(100 + seed, 8, 8, P=2, delta=0.0)
        p.append(cl.classify(X, labels, "a", "b", "lda", cv=2, n_perm=19, seed=seed).p_value)
    p = np.array(p)
    assert p.min() >= 1 / 20 and p.max() <= 1
    assert scipy.stats.kstest(p, "uniform").pvalue > 0.01, np.sort(p)
    # a real separation is significant
    X, labels, _ = separated(7, 8, 8, P=2, delta=4.0)
    res = cl.classify(X, labels, "a", "b", "lda", cv=2, n_perm=19)
    assert res.p_value == 1 / 20 and res.null.shape == (19,)


@pytest.mark.slow  # 2 s: cross-validated permutation scores
def test_study_classify_and_refusals():
    X, labels, u = separated(3, 10, 12, P=5, delta=4.0)
    ids = np.array([f"s{i}" for i in range(22)])
    study = ArrayStudy(X, {"id": ids, "group": labels})
    res = study.classify("group", "a", "b", n_perm=19)
    assert res.accuracy > 0.8 and res.p_value == 1 / 20 and list(res.ids) == list(ids)
    assert res.direction.shape == (5, 3) and res.chance == 12 / 22
    with pytest.raises(SpharmError, match="method"):
        study.classify("group", "a", "b", method="tree")
    with pytest.raises(SpharmError, match="features"):
        study.classify("group", "a", "b", features="pca:x")
    with pytest.raises(SpharmError, match="cv"):
        study.classify("group", "a", "b", cv="kfold")
    with pytest.raises(SpharmError, match="11-fold.*10"):
        study.classify("group", "a", "b", cv=11)
    with pytest.raises(SpharmError, match="'c' has 0"):
        study.classify("group", "a", "c")
    with pytest.raises(SpharmError, match="at most"):
        study.classify("group", "a", "b", features="pca:30", cv=2)
