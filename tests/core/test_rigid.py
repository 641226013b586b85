"""The Python layer's one Kabsch solve (rigid.kabsch) against SciPy's rotation fit, the nearest
rotation it rests on (rigid.nearest_rotation) against SciPy's polar decomposition and, for a
reflection, against sampled rotations, and the rigid fit built on it (correspondence._kabsch)
recovering a known motion."""
import numpy as np
from scipy.linalg import polar
from scipy.spatial.transform import Rotation

from spharm_tools.correspondence import _kabsch
from spharm_tools.rigid import kabsch, nearest_rotation


def test_kabsch_matches_scipy_align_vectors():
    rng = np.random.default_rng(5)
    Y = rng.normal(size=(4, 50, 3))
    target = rng.normal(size=(50, 3))
    w = rng.random(50)
    R = kabsch(Y, target, w)
    for i in range(4):
        # row vectors: Y_r R ~ target_r, i.e. R^T y_r ~ target_r as columns
        want, _ = Rotation.align_vectors(target, Y[i], weights=w)
        assert np.allclose(R[i].T, want.as_matrix(), atol=1e-10)
        assert np.isclose(np.linalg.det(R[i]), 1.0)


def test_kabsch_never_reflects():
    X = np.random.default_rng(1).normal(size=(30, 3))
    mirrored = X * np.array([1.0, 1.0, -1.0])
    R = kabsch(X[None], mirrored, np.ones(30))[0]
    assert np.isclose(np.linalg.det(R), 1.0)


def test_rigid_fit_recovers_a_known_motion():
    rng = np.random.default_rng(2)
    X = rng.normal(size=(40, 3))
    Ro = Rotation.from_rotvec([0.3, -1.1, 0.7]).as_matrix()
    t = np.array([0.5, -2.0, 1.5])
    R, tt = _kabsch(X, X @ Ro.T + t, rng.random(40) + 0.1)
    assert np.allclose(R, Ro, atol=1e-12) and np.allclose(tt, t, atol=1e-12)


def test_nearest_rotation_of_a_perturbed_rotation_is_its_polar_factor():
    rng = np.random.default_rng(3)
    Ms = Rotation.random(5, random_state=4).as_matrix() + 1e-3 * rng.normal(size=(5, 3, 3))
    R = nearest_rotation(Ms)
    for i, M in enumerate(Ms):
        assert np.allclose(R[i], polar(M)[0], atol=1e-13)
        assert np.allclose(nearest_rotation(M), R[i], atol=1e-15)


def test_nearest_rotation_of_a_reflection_is_the_best_proper_rotation():
    M = Rotation.from_rotvec([0.4, 1.0, -0.3]).as_matrix() @ np.diag([1.0, 2.0, -3.0])
    R = nearest_rotation(M)
    assert np.isclose(np.linalg.det(R), 1.0) and np.allclose(R.T @ R, np.eye(3), atol=1e-13)
    samples = Rotation.random(5000, random_state=1).as_matrix()
    assert np.einsum("nij,ij->n", samples, M).max() <= np.trace(R.T @ M) + 1e-12
