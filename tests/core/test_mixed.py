"""Repeated measures (population.mixed, Study.mixed) against statsmodels' MixedLM (REML,
random intercept per subject) on a few points, and the permutation inference on planted
and null longitudinal cohorts."""
import warnings

import numpy as np
import pytest

from spharm_tools.errors import SpharmError
from spharm_tools.population import mixed as mx
from study_stub import ArrayStudy

sm = pytest.importorskip("statsmodels.api")


def longitudinal(seed, S=12, P=6, rate=0.0, tau=1.0, unbalanced=True):
    """S subjects, 2-4 scans each (unbalanced), time in years; a subject offset of SD tau
    per coordinate, residual SD 0.3, a rate of change `rate` along x at the first 2 points."""
    rng = np.random.default_rng(seed)
    scans = rng.integers(2, 5, S) if unbalanced else np.full(S, 3)
    subject = np.repeat([f"s{i:02d}" for i in range(S)], scans)
    time = np.concatenate([np.sort(rng.uniform(0, 4, k)) for k in scans])
    age = np.repeat(rng.uniform(60, 80, S), scans) + time
    blk = np.repeat(np.arange(S), scans)
    X = tau * rng.normal(size=(S, P, 3))[blk] + 0.3 * rng.normal(size=(len(blk), P, 3))
    X[:, :2, 0] += rate * time[:, None]
    return X, time, subject, age


def mixedlm(y, D, groups):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sm.MixedLM(y, D, groups=groups).fit(reml=True)


@pytest.mark.slow  # 9-13 s: many mixed-model fits
def test_normal_t_matches_statsmodels_mixedlm():
    X, time, subject, age = longitudinal(1, rate=0.2)
    age = np.random.default_rng(3).normal(size=len(time))    # a per-scan covariate
    normals = np.random.default_rng(2).normal(size=(X.shape[1], 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    res = mx.mixed(X, time, subject, "normal_t", n_perm=99, covariates=age, normals=normals,
                   procrustes="none", name="time")
    D = np.column_stack([np.ones(len(time)), age, time])
    for p in range(X.shape[1]):
        fit = mixedlm(X[:, p] @ normals[p], D, subject)
        ratio = float(np.asarray(fit.cov_re)[0, 0]) / fit.scale
        np.testing.assert_allclose(res.variance_ratio[p], ratio, rtol=2e-3, atol=1e-4)
        np.testing.assert_allclose(res.effect[p] @ normals[p], fit.fe_params[2], rtol=1e-4, atol=1e-8)
        # The t: the coefficient over its GLS standard error at MixedLM's variance components,
        # sqrt(scale [(D^T V^-1 D)^-1]_tt) (nlme's and lme4's); MixedLM's own tvalues take the
        # standard error from the observed information of all parameters, a little larger.
        V = np.eye(len(time)) + ratio * (subject[:, None] == subject[None, :])
        cov = fit.scale * np.linalg.inv(D.T @ np.linalg.solve(V, D))
        np.testing.assert_allclose(res.statistic[p], fit.fe_params[2] / np.sqrt(cov[2, 2]), rtol=1e-4)
        np.testing.assert_allclose(res.statistic[p], fit.tvalues[2], rtol=0.03)
    assert res.permutation == "within-subject" and res.regressor == "time"
    assert res.dof == len(time) - 3


def test_hotelling_is_the_gls_mancova_at_the_reml_ratio():
    """The 3-D case against dense matrices: the ratio maximises the REML likelihood of
    Cov(vec Y) = Sigma (x) V(gamma) (scipy's bounded scalar minimiser on the dense
    expression), and T^2 is the MANCOVA statistic of the data whitened by V^(-1/2)
    (scipy.linalg.sqrtm)."""
    import scipy.linalg
    import scipy.optimize

    X, time, subject, age = longitudinal(6, S=8, P=3, rate=0.2)
    cov = np.random.default_rng(1).normal(size=len(time))
    res = mx.mixed(X, time, subject, n_perm=19, covariates=cov, procrustes="none")
    D = np.column_stack([np.ones(len(time)), cov, time])
    n, k = D.shape
    same = subject[:, None] == subject[None, :]
    for p in range(X.shape[1]):
        Y = X[:, p]

        def reml(t):
            V = np.eye(n) + np.exp(t) * same
            Vi = np.linalg.inv(V)
            A = D.T @ Vi @ D
            B = np.linalg.solve(A, D.T @ Vi @ Y)
            E = Y - D @ B
            return 0.5 * ((n - k) * np.linalg.slogdet(E.T @ Vi @ E)[1]
                          + 3 * np.linalg.slogdet(V)[1] + 3 * np.linalg.slogdet(A)[1])

        t = scipy.optimize.minimize_scalar(reml, bounds=(-8, 6), method="bounded",
                                           options={"xatol": 1e-10}).x
        np.testing.assert_allclose(res.variance_ratio[p], np.exp(t), rtol=1e-4)
        W = np.real(scipy.linalg.inv(scipy.linalg.sqrtm(np.eye(n) + res.variance_ratio[p] * same)))
        Ds, Ys = W @ D, W @ Y
        B = np.linalg.lstsq(Ds, Ys, rcond=None)[0]
        E = Ys - Ds @ B
        S = E.T @ E / (n - k)
        t2 = B[2] @ np.linalg.solve(S * np.linalg.inv(Ds.T @ Ds)[2, 2], B[2])
        np.testing.assert_allclose(res.statistic[p], t2, rtol=1e-8)
        np.testing.assert_allclose(res.effect[p], B[2], rtol=1e-8, atol=1e-12)


@pytest.mark.slow  # 9-13 s: many mixed-model fits
def test_rate_of_change_is_found_and_the_null_is_not():
    X, time, subject, age = longitudinal(4, S=14, P=20, rate=0.35)
    res = mx.mixed(X, time, subject, n_perm=300, seed=1, procrustes="none")
    assert (res.p_fwe[:2] < 0.01).all() and (res.p_fwe[2:] > 0.05).mean() > 0.9
    np.testing.assert_allclose(res.effect[:2, 0], 0.35, atol=0.08)
    # the subject offsets are large: the model sees them, the plain GLM drowns in them
    assert np.median(res.variance_ratio) > 3
    lows = []
    for seed in range(6):
        X0, time0, subject0, _ = longitudinal(10 + seed, S=10, P=10)
        lows.append(mx.mixed(X0, time0, subject0, n_perm=99, seed=seed, procrustes="none").p_fwe.min())
    assert np.mean(np.array(lows) < 0.05) <= 2 / 6


def test_between_subject_regressor_and_study_mixed():
    X, time, subject, age = longitudinal(5, S=12, P=4)
    group = np.where(np.isin(subject, np.unique(subject)[:6]), 1.0, 0.0)
    X[group == 1, :2, 1] += 3.0
    res = mx.mixed(X, group, subject, "hotelling", n_perm=199, procrustes="none")
    assert res.permutation == "between-subject"
    assert (res.p[:2] < 0.05).all()

    scans = ArrayStudy(X, {"subject": subject, "time": time, "age": age})
    out = scans.mixed("time", covariates=("age",), n_perm=49)
    ref = mx.mixed(X, time, subject, n_perm=49, covariates=age[:, None], covariate_names=("age",),
                   procrustes="none", name="time")
    np.testing.assert_array_equal(out.statistic, ref.statistic)
    np.testing.assert_array_equal(out.p, ref.p)
    with pytest.raises(SpharmError, match="not numeric"):
        scans.mixed("subject")
    with pytest.raises(SpharmError, match="no column 'patient'"):
        scans.mixed("time", subject="patient")
    with pytest.raises(SpharmError, match="one scan"):
        mx.mixed(X, time, np.arange(len(time)), n_perm=9)
