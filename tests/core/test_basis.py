"""Spherical-harmonic basis against SciPy (independent implementation) and by quadrature."""
import numpy as np
import pytest
from scipy import special

import spharm_tools.core as sp


def scipy_harmonics(L, theta, phi):
    """SciPy's Y_l^m (complex, orthonormal, Condon-Shortley) in our column order."""
    cols = []
    for l in range(L + 1):
        for m in range(-l, l + 1):
            if hasattr(special, "sph_harm_y"):  # SciPy >= 1.15: (n, m, polar, azimuth)
                cols.append(special.sph_harm_y(l, m, theta, phi))
            else:  # older SciPy: (m, n, azimuth, polar)
                cols.append(special.sph_harm(m, l, phi, theta))
    return np.stack(cols, axis=1)


def random_sphere(n, seed):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 3))
    return X / np.linalg.norm(X, axis=1, keepdims=True)


@pytest.mark.slow
def test_matches_scipy_to_1e10_relative_up_to_degree_85():
    S = random_sphere(300, 1)
    theta, phi = sp.sphere_angles(S)
    L = 85
    Y = sp.sph_harm(L, theta, phi)
    ref = scipy_harmonics(L, theta, phi)
    assert Y.shape == (300, (L + 1) ** 2) and Y.dtype == np.complex128
    # Relative to each column's scale (values near zeros of Y_lm have no relative meaning).
    scale = np.maximum(np.abs(ref).max(axis=0), 1e-300)
    assert np.max(np.abs(Y - ref) / scale) < 1e-10


def test_poles_and_date_line():
    theta = np.array([0.0, np.pi, np.pi / 2, np.pi / 2, 1e-9])
    phi = np.array([0.0, 0.0, 0.0, 2 * np.pi - 1e-12, 3.0])
    Y = sp.sph_harm(20, theta, phi)
    ref = scipy_harmonics(20, theta, phi)
    assert np.allclose(Y, ref, atol=1e-12, rtol=0)


@pytest.mark.slow
def test_orthonormal_and_finite_at_degree_500_by_gauss_legendre_quadrature():
    L = 500
    n_lat, n_lon = L + 1, 2 * L + 2  # exact for products of degree <= 2L
    x, w = np.polynomial.legendre.leggauss(n_lat)
    # Sample a subset of orders to keep the test small; all degrees of each order.
    ms = [0, 1, 7, 250, 499, 500]
    theta = np.arccos(x)
    Y = sp.sph_harm(L, theta, np.zeros_like(theta))  # phi = 0: the Legendre part
    assert np.isfinite(Y).all()
    for m in ms:
        cols = [l * l + l + m for l in range(m, L + 1)]
        P = Y[:, cols].real  # Pbar_lm(cos theta) since e^{i m 0} = 1
        # int |Y|^2 = 2 pi int Pbar^2 dz; Gram of the Legendre part must be I/(2 pi).
        G = (P * w[:, None]).T @ P * 2 * np.pi
        assert np.abs(G - np.eye(len(cols))).max() < 1e-10, m
    # Azimuthal part: e^{i m phi} is orthogonal on n_lon equispaced points for |m|, |m'| <= L.
    phi = 2 * np.pi * np.arange(n_lon) / n_lon
    E = np.exp(1j * np.outer(phi, ms))
    assert np.abs(E.conj().T @ E / n_lon - np.eye(len(ms))).max() < 1e-12


def test_symmetry_negative_orders():
    S = random_sphere(50, 2)
    Y = sp.sph_harm(12, *sp.sphere_angles(S))
    for l in range(13):
        for m in range(1, l + 1):
            assert np.allclose(Y[:, l * l + l - m], (-1) ** m * np.conj(Y[:, l * l + l + m]), atol=1e-14)


@pytest.mark.parametrize("bad", [-1, 2.5, "3", True])
def test_bad_degree_refused(bad):
    with pytest.raises(ValueError):
        sp.sph_harm(bad, np.zeros(2), np.zeros(2))


def test_mismatched_angles_refused():
    with pytest.raises(ValueError):
        sp.sph_harm(3, np.zeros(2), np.zeros(3))
