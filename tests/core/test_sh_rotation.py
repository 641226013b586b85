"""Wigner-D rotation of SPHARM coefficients (sp.rotate_coefficients) against independent
oracles: SciPy's harmonics evaluated at rotated points, re-expansion on the rotated map, the
closed form of a rotation about z; unitarity, composition and identity up to degree 100."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.special import sph_harm_y

import spharm_tools.core as sp


def random_coeffs(L, rng):
    """Coefficients of a real surface: c_l,-m = (-1)^m conj(c_lm)."""
    C = np.zeros(((L + 1) ** 2, 3), complex)
    for l in range(L + 1):
        C[l * l + l] = rng.normal(size=3)
        for m in range(1, l + 1):
            c = rng.normal(size=3) + 1j * rng.normal(size=3)
            C[l * l + l + m] = c
            C[l * l + l - m] = (-1) ** m * np.conj(c)
    return C


def scipy_surface(C, S):
    """sum_lm C_lm Y_lm(S) with SciPy's harmonics (Condon-Shortley, orthonormal)."""
    L = int(np.sqrt(len(C))) - 1
    theta = np.arccos(np.clip(S[:, 2], -1, 1))
    phi = np.arctan2(S[:, 1], S[:, 0])
    X = np.zeros((len(S), 3), complex)
    for l in range(L + 1):
        for m in range(-l, l + 1):
            X += np.outer(sph_harm_y(l, m, theta, phi), C[l * l + l + m])
    return X


def unit(n, rng):
    S = rng.normal(size=(n, 3))
    return S / np.linalg.norm(S, axis=1, keepdims=True)


def test_matches_scipy_harmonics_at_rotated_points():
    rng = np.random.default_rng(1)
    L = 16
    C = random_coeffs(L, rng)
    R = Rotation.random(random_state=2).as_matrix()
    S = unit(200, rng)
    C2 = sp.rotate_coefficients(C, R)
    # X'(s) = X(R^T s): the point at s moved to R s.
    X_rot = scipy_surface(C, S @ R)          # rows R^T s
    X_new = scipy_surface(C2, S)
    assert np.abs(X_new - X_rot).max() < 1e-10 * np.abs(X_rot).max()
    assert np.abs(X_new.imag).max() < 1e-10  # still a real surface


def test_matches_reexpansion_on_the_rotated_map():
    rng = np.random.default_rng(3)
    L = 10
    C = random_coeffs(L, rng)
    S, _ = sp.icosphere(3)                   # 642 points, exact least squares for L = 10
    V = sp.reconstruct(C, S)
    R = Rotation.random(random_state=4).as_matrix()
    C_map = sp.expand(V, S @ R.T, L, method="lsf")
    assert np.abs(sp.rotate_coefficients(C, R) - C_map).max() < 1e-10 * np.abs(C).max()


def test_rotation_about_z_is_a_phase():
    rng = np.random.default_rng(5)
    L = 30
    C = random_coeffs(L, rng)
    a = 0.7
    Rz = Rotation.from_euler("z", a).as_matrix()
    m = np.concatenate([np.arange(-l, l + 1) for l in range(L + 1)])
    expected = C * np.exp(-1j * m * a)[:, None]   # Y_lm(theta, phi - a) = e^{-i m a} Y_lm
    assert np.abs(sp.rotate_coefficients(C, Rz) - expected).max() < 1e-12


@pytest.mark.parametrize("L", [40, 100])
def test_unitary_composes_and_identity(L):
    rng = np.random.default_rng(L)
    C = random_coeffs(L, rng)
    R1, R2 = Rotation.random(2, random_state=L).as_matrix()
    C1 = sp.rotate_coefficients(C, R1)
    # unitary degree by degree
    for l in (1, L // 2, L):
        rows = slice(l * l, (l + 1) ** 2)
        assert np.linalg.norm(C1[rows]) == pytest.approx(np.linalg.norm(C[rows]), rel=1e-11)
    scale = np.abs(C).max()
    assert np.abs(sp.rotate_coefficients(C1, R2.T @ R1.T) - sp.rotate_coefficients(C, R2.T)).max() < 1e-10 * scale
    assert np.abs(sp.rotate_coefficients(sp.rotate_coefficients(C, R2), R1)
                  - sp.rotate_coefficients(C, R1 @ R2)).max() < 1e-10 * scale
    assert np.abs(sp.rotate_coefficients(C, np.eye(3)) - C).max() < 1e-14 * scale
    assert np.abs(sp.rotate_coefficients(C1, R1.T) - C).max() < 1e-10 * scale


def test_wigner_blocks_orthogonal_at_degree_85():
    R = Rotation.random(random_state=9).as_matrix()
    G = sp.wigner_real(R, 85)
    for l in (1, 20, 85):
        assert np.abs(G[l].T @ G[l] - np.eye(2 * l + 1)).max() < 1e-11


def test_euler_angles_are_zyz_intrinsic():
    ang = (0.3, 1.1, -2.0)
    R = sp.euler_zyz(*ang)
    assert np.allclose(R, Rotation.from_euler("ZYZ", ang).as_matrix(), atol=1e-14)
    C = random_coeffs(8, np.random.default_rng(0))
    assert np.allclose(sp.rotate_coefficients(C, ang), sp.rotate_coefficients(C, R), atol=1e-13)


def test_commutes_with_object_rotation():
    rng = np.random.default_rng(11)
    C = random_coeffs(12, rng)
    Rp, Ro = Rotation.random(2, random_state=12).as_matrix()
    a = sp.rotate_coefficients(C @ Ro.T, Rp)
    b = sp.rotate_coefficients(C, Rp) @ Ro.T
    assert np.abs(a - b).max() < 1e-12


@pytest.mark.parametrize("bad, what", [
    (np.diag([1.0, 1.0, -1.0]), "not a rotation"),
    (2 * np.eye(3), "not a rotation"),
    (np.eye(2), "3x3"),
    ([[np.nan, 0, 0], [0, 1, 0], [0, 0, 1]], "NaN"),
])
def test_refuses_what_is_not_a_rotation(bad, what):
    C = random_coeffs(3, np.random.default_rng(0))
    with pytest.raises(sp.SpharmError, match=what):
        sp.rotate_coefficients(C, bad)


def test_refuses_bad_coefficients_and_leaves_input_alone():
    C = random_coeffs(4, np.random.default_rng(0))
    keep = C.copy()
    sp.rotate_coefficients(C, Rotation.random(random_state=0).as_matrix())
    assert np.array_equal(C, keep)
    with pytest.raises(sp.SpharmError, match=r"\(L\+1\)\^2"):
        sp.rotate_coefficients(C[:5], np.eye(3))
