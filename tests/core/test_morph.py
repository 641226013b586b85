"""sp.morph (coarse-to-fine blend of two coefficient sets) and sp.landmark_points (weighted
means of landmark groups), against SciPy's harmonics and plain numpy."""
import numpy as np
import pytest
from scipy import special

import spharm_tools.core as sp


def scipy_surface(C, S):
    """sum_lm C[l*l+l+m] Y_lm(S) with SciPy's complex orthonormal harmonics (Condon-Shortley),
    real part, as the library's reconstruction claims to be."""
    theta = np.arccos(np.clip(S[:, 2], -1, 1))
    phi = np.mod(np.arctan2(S[:, 1], S[:, 0]), 2 * np.pi)
    L = int(np.sqrt(len(C))) - 1
    out = np.zeros((len(S), 3), dtype=complex)
    for l in range(L + 1):
        for m in range(-l, l + 1):
            if hasattr(special, "sph_harm_y"):
                Y = special.sph_harm_y(l, m, theta, phi)
            else:  # SciPy < 1.15
                Y = special.sph_harm(m, l, phi, theta)
            out += np.outer(Y, C[l * l + l + m])
    return out.real


def real_surface_coefficients(rng, L, scale):
    """Coefficients of a real surface: C_{l,-m} = (-1)^m conj(C_{l,m})."""
    C = np.zeros(((L + 1) ** 2, 3), dtype=complex)
    for l in range(L + 1):
        for m in range(0, l + 1):
            c = (rng.normal(size=3) + 1j * rng.normal(size=3)) * scale / (1 + l)
            if m == 0:
                c = c.real.astype(complex)
            C[l * l + l + m] = c
            C[l * l + l - m] = (-1) ** m * np.conj(c)
    C[1:4] += np.eye(3) * 2  # a sphere-like first degree
    return C


@pytest.fixture
def pair():
    rng = np.random.default_rng(7)
    return real_surface_coefficients(rng, 6, 0.3), real_surface_coefficients(rng, 8, 0.5)


def test_stages_replace_low_degrees_by_the_individuals(pair):
    Ct, Ci = pair
    S, _ = sp.icosphere(2)
    m = sp.morph(Ct, Ci, S, stages=(4, 1, 4, 9, -2))
    assert m.degrees == [1, 4, 6]  # sorted, merged, outside 0..5 dropped, the full degree last
    assert m.stages.shape == (3, len(S), 3)
    K = 49  # degree 6, the lower of the two
    assert np.allclose(m.basis, scipy_surface(Ct[:K], S), atol=1e-9)
    for d, V in zip(m.degrees, m.stages):
        mixed = Ct[:K].copy()
        mixed[: (d + 1) ** 2] = Ci[: (d + 1) ** 2]
        assert np.allclose(V, scipy_surface(mixed, S), atol=1e-9), d
    # the last stage is the individual truncated at the morph degree
    assert np.allclose(m.stages[-1], scipy_surface(Ci[:K], S), atol=1e-9)


def test_explicit_degree_and_identity(pair):
    Ct, Ci = pair
    S, _ = sp.icosphere(1)
    m = sp.morph(Ct, Ci, S, degree=3)
    assert m.degrees == [3] and np.allclose(m.stages[0], scipy_surface(Ci[:16], S), atol=1e-9)
    same = sp.morph(Ct, Ct, S, stages=(2,))
    assert np.allclose(same.stages, same.basis[None], atol=1e-12)  # nothing to morph


def test_morph_refusals_name_the_argument(pair):
    Ct, Ci = pair
    S, _ = sp.icosphere(1)
    with pytest.raises(sp.SpharmError, match=r"morph degree 7 must be in 0\.\.6"):
        sp.morph(Ct, Ci, S, degree=7)
    with pytest.raises(sp.SpharmError, match="stages must be integer"):
        sp.morph(Ct, Ci, S, stages=("a",))
    with pytest.raises(sp.SpharmError, match="C_individual"):
        sp.morph(Ct, Ci[:10], S)


def test_landmark_points_are_weighted_means():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(30, 3))
    groups = [([4], [1.0]), ([1, 2, 9], [0.5, 0.25, 0.25])]
    P = sp.landmark_points(X, groups)
    assert np.allclose(P[0], X[4])
    assert np.allclose(P[1], 0.5 * X[1] + 0.25 * X[2] + 0.25 * X[9])
    U = X / np.linalg.norm(X, axis=1, keepdims=True)
    Q = sp.landmark_points(U, groups, on_sphere=True)
    mean = 0.5 * U[1] + 0.25 * U[2] + 0.25 * U[9]
    assert np.allclose(Q[1], mean / np.linalg.norm(mean))
    assert np.allclose(np.linalg.norm(Q, axis=1), 1)


def test_landmark_points_refusals_name_the_landmark():
    S = np.array([[0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0]])
    with pytest.raises(sp.SpharmError, match="LM_2's vertices average to the sphere centre"):
        sp.landmark_points(S, [([2], [1]), ([0, 1], [1, 1])], on_sphere=True, names=["LM_1", "LM_2"])
    with pytest.raises(sp.SpharmError, match=r"LM_1 names a vertex outside 0\.\.2"):
        sp.landmark_points(S, [([3], [1])], names=["LM_1"])
    with pytest.raises(sp.SpharmError, match="group 0 has weights"):
        sp.landmark_points(S, [([0, 1], [0, 0])])
