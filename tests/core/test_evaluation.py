"""sp.shape_model_quality against direct numpy formulas on small data and against cases whose
answer is known: identical shapes (in any pose and size), pure rotations, two planted modes,
and points that slide along one surface (the point-to-surface measures see no error)."""
import numpy as np
import pytest

import spharm_tools.core as sp
from spharm_tools.population.evaluation import unit_rms
from spharm_tools.population.synthetic import random_rotation

KEYS = ("compactness", "generalization", "specificity", "generalization_surface", "specificity_surface")


def base(level=2):
    S, F = sp.icosphere(level)
    return S * np.array([1.8, 1.1, 0.7]) + 0.2 * S[:, :1] ** 2, np.asarray(F)


def posed(X, rng):
    """X in a random pose and size."""
    return rng.uniform(0.5, 2) * X @ random_rotation(rng).T + rng.normal(size=3)


def test_matches_direct_formulas():
    rng = np.random.default_rng(1)
    X0, F = base(1)
    X = np.stack([X0 + 0.05 * rng.normal(size=X0.shape) for _ in range(7)])
    q = sp.shape_model_quality(X, F, k_max=4, n_samples=50, seed=3)
    # the alignment: a similarity transform of each shape, unit RMS radius
    Y = unit_rms(X)
    assert np.allclose(np.sqrt(np.mean(np.sum(Y ** 2, axis=2), axis=1)), 1)
    for x, y in zip(X, Y):
        xc = x - x.mean(axis=0)
        s = np.linalg.lstsq(xc, y, rcond=None)[0]     # y = xc s: s a scaled rotation
        assert np.allclose(xc @ s, y, atol=1e-10)
        assert np.allclose(s.T @ s / (s.T @ s)[0, 0], np.eye(3), atol=1e-10)
    Z = Y.reshape(len(Y), -1)
    lam = np.sort(np.linalg.eigvalsh(np.cov(Z.T)))[::-1]
    np.testing.assert_allclose(q["compactness"], np.cumsum(lam)[:4] / lam.sum(), rtol=1e-8)
    gen = np.zeros(4)
    for i in range(len(Z)):
        R = np.delete(Z, i, axis=0)
        m = R.mean(axis=0)
        w, V = np.linalg.eigh(np.cov(R.T))
        V = V[:, np.argsort(w)[::-1]]
        for k in range(1, 5):
            rec = m + V[:, :k] @ np.linalg.lstsq(V[:, :k], Z[i] - m, rcond=None)[0]
            gen[k - 1] += np.mean(np.linalg.norm((rec - Z[i]).reshape(-1, 3), axis=1)) / len(Z)
    np.testing.assert_allclose(q["generalization"], gen, rtol=1e-8)
    # specificity: the same random draws, the nearest shape by brute force
    r = np.random.default_rng(3)
    w, V = np.linalg.eigh(np.cov(Z.T))
    V, w = V[:, np.argsort(w)[::-1]], np.sort(w)[::-1]
    V = V * np.sign(V[np.argmax(np.abs(V), axis=0), np.arange(V.shape[1])])   # the stated sign
    for k in range(1, 5):
        b = r.standard_normal((50, k)) * np.sqrt(w[:k])
        spec = 0
        for s in Z.mean(axis=0) + b @ V[:, :k].T:
            j = np.argmin([np.sum((s - z) ** 2) for z in Z])
            spec += np.mean(np.linalg.norm((s - Z[j]).reshape(-1, 3), axis=1)) / 50
        assert q["specificity"][k - 1] == pytest.approx(spec, rel=1e-8)
    for key in KEYS:
        assert q[key].shape == (4,)
    assert np.all(q["generalization_surface"] <= q["generalization"] + 1e-12)
    assert np.all(q["specificity_surface"] <= q["specificity"] + 1e-12)


def test_identical_shapes_in_any_pose_have_no_error():
    rng = np.random.default_rng(2)
    X0, F = base()
    q = sp.shape_model_quality(np.stack([posed(X0, rng) for _ in range(6)]), F, n_samples=20)
    for key in KEYS[1:]:
        assert np.abs(q[key]).max() < 1e-8, key
    assert len(q["compactness"]) == 4                 # default k_max: n - 2


def test_pure_rotations_are_one_shape():
    rng = np.random.default_rng(3)
    X0, F = base()
    X = np.stack([X0 @ random_rotation(rng).T for _ in range(5)])
    q = sp.shape_model_quality(X, F, k_max=2, n_samples=20)
    assert np.abs(q["generalization"]).max() < 1e-8
    assert np.abs(q["specificity_surface"]).max() < 1e-8


@pytest.mark.slow  # 1.3 s
def test_two_planted_modes():
    """Shapes = base + a_i m1 + b_i m2 (two smooth normal fields): two modes explain all of
    it, and a third adds nothing."""
    rng = np.random.default_rng(4)
    X0, F = base()
    n = X0 / np.linalg.norm(X0, axis=1, keepdims=True)
    m1 = 0.1 * np.sin(2 * X0[:, :1]) * n
    m2 = 0.1 * np.cos(3 * X0[:, 1:2]) * n
    a, b = rng.normal(size=(2, 12))
    X = np.stack([posed(X0 + a[i] * m1 + 0.5 * b[i] * m2, rng) for i in range(12)])
    q = sp.shape_model_quality(X, F, k_max=4, n_samples=50)
    assert q["compactness"][1] > 0.995
    assert q["compactness"][0] < 0.97
    assert q["generalization"][1] < 0.1 * q["generalization"][0]
    assert q["generalization"][3] == pytest.approx(q["generalization"][1], abs=2e-3)
    assert np.all(np.diff(q["compactness"]) >= -1e-12)


@pytest.mark.slow  # 1.3 s
def test_sliding_along_the_surface_costs_nothing_on_the_surface():
    """Points of one sphere slid along it (twists about random axes by angles c z'^2, even
    in z' so that the points' centroid stays at the centre): point to point the model sees
    large errors, point to surface only the triangulation's sag and the chords' shrinking."""
    rng = np.random.default_rng(5)
    S, F = sp.icosphere(3)
    X = []
    for _ in range(6):
        R = random_rotation(rng)
        P = S @ R.T
        a = rng.normal(scale=0.4) * P[:, 2] ** 2
        c, s = np.cos(a), np.sin(a)
        X.append(np.stack([c * P[:, 0] - s * P[:, 1], s * P[:, 0] + c * P[:, 1], P[:, 2]], axis=1) @ R)
    q = sp.shape_model_quality(np.stack(X), np.asarray(F), k_max=2, n_samples=30)
    assert q["generalization_surface"][0] < 0.1 * q["generalization"][0]
    assert q["specificity_surface"][0] < 0.1 * q["specificity"][0]


def test_refuses_bad_input():
    X0, F = base(1)
    X = np.stack([X0] * 4)
    with pytest.raises(sp.SpharmError, match="k_max"):
        sp.shape_model_quality(X, F, k_max=3)
    with pytest.raises(sp.SpharmError, match="faces"):
        sp.shape_model_quality(X, F + 1000)
    with pytest.raises(sp.SpharmError, match="at least 3"):
        sp.shape_model_quality(X[:2], F)


@pytest.mark.slow
def test_report_carries_the_curves(tmp_path):
    """make_report writes the evaluation's curves and numbers (report.json) for a study with
    Study.evaluate, and says which chain ran."""
    import json

    from spharm_tools.population import analyses, report
    from study_stub import with_analyses

    @with_analyses
    class Points:
        path = str(tmp_path / "study")

        def __init__(self):
            V, F = (np.asarray(a) for a in sp.icosphere(2))
            self.sampling = (V, F)
            rng = np.random.default_rng(0)
            self._X = V * np.array([2.0, 1.2, 0.8]) + rng.normal(scale=0.03, size=(8, len(V), 3))
            self.analyses = analyses.Analyses(self)

        def points(self):
            return self._X

        def table(self):
            return {"id": np.array([f"s{i}" for i in range(8)]), "group": np.array(["a", "b"] * 4),
                    "method": np.array(["r-hstps+refine"] * 8), "landmark_residual": np.full(8, 1e-5)}

        def evaluate(self, k_max=None):
            return sp.shape_model_quality(self._X, self.sampling[1], k_max, n_samples=20)

    study = Points()
    res = report.make_report(study, tmp_path / "r", n_perm=50, renders=False)
    q = json.loads((tmp_path / "r" / "report.json").read_text())["correspondence_quality"]
    want = study.evaluate()
    for key in KEYS:
        assert q[key] == pytest.approx(want[key].tolist())
    assert q["methods"] == ["r-hstps+refine"] and q["landmark_residual_max"] == 1e-5
    assert (tmp_path / "r" / "evaluation.png").stat().st_size > 1000
    assert 'src="evaluation.png"' in res["html"].read_text()
