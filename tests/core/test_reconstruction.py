"""Reconstruction, truncation, sampling meshes and the paper's error measures."""
import numpy as np
import pytest

import spharm_tools.core as sp

from test_basis import random_sphere
from test_expansion import band_limited


def test_reconstruct_equals_dense_synthesis_and_truncation_is_the_truncated_expansion():
    L = 15
    S = random_sphere(700, 20)
    C, V = band_limited(L, S, 21)
    S2 = random_sphere(300, 22)
    Y2 = sp.sph_harm(L, *sp.sphere_angles(S2))
    assert np.abs(sp.reconstruct(C, S2) - (Y2 @ C).real).max() < 1e-10
    for d in (0, 1, 5, 14):
        K = (d + 1) ** 2
        expected = (Y2[:, :K] @ C[:K]).real
        assert np.abs(sp.reconstruct(C, S2, degree=d) - expected).max() < 1e-10
        assert np.abs(sp.reconstruct(C[:K], S2) - expected).max() < 1e-10


def test_reconstruct_refuses_degree_above_expansion():
    C = np.zeros((16, 3), complex)
    with pytest.raises(ValueError, match="exceeds"):
        sp.reconstruct(C, random_sphere(5, 0), degree=4)
    with pytest.raises(ValueError):
        sp.reconstruct(np.zeros((15, 3)), random_sphere(5, 0))


@pytest.mark.parametrize("level", [0, 1, 2, 4])
def test_icosphere_counts_and_orientation(level):
    V, F = sp.icosphere(level)
    assert V.shape == (10 * 4 ** level + 2, 3) and F.shape == (20 * 4 ** level, 3)
    assert np.allclose(np.linalg.norm(V, axis=1), 1)
    # Outward: every face's det[a, b, c] > 0 and the spherical areas sum to 4 pi.
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    assert (det > 0).all()
    assert sp.vertex_sphere_areas(V, F).sum() == pytest.approx(4 * np.pi, rel=1e-12)
    sp.check_mesh(V, F)  # closed, manifold, genus 0


@pytest.mark.parametrize("n_theta,n_phi", [(3, 3), (10, 20), (33, 64)])
def test_latlong_grid(n_theta, n_phi):
    V, F = sp.latlong_grid(n_theta, n_phi)
    assert len(V) == (n_theta - 2) * n_phi + 2
    assert np.allclose(V[0], [0, 0, 1]) and np.allclose(V[-1], [0, 0, -1])
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    assert (np.einsum("ij,ij->i", a, np.cross(b, c)) > 0).all()
    assert sp.vertex_sphere_areas(V, F).sum() == pytest.approx(4 * np.pi, rel=1e-12)
    theta, phi = sp.sphere_angles(V[1:-1])
    assert np.allclose(np.unique(np.round(theta, 12)), np.pi * np.arange(1, n_theta - 1) / (n_theta - 1))
    sp.check_mesh(V, F)


def test_sampling_arguments_refused():
    for bad in (-1, 11, 2.0):
        with pytest.raises(ValueError):
            sp.icosphere(bad)
    with pytest.raises(ValueError):
        sp.latlong_grid(2, 10)


def test_error_measures_follow_the_paper():
    rng = np.random.default_rng(30)
    V = rng.uniform(-3, 5, size=(100, 3)) * [1, 2, 0.5]
    R = V + rng.normal(scale=0.01, size=V.shape)
    side = (V.max(0) - V.min(0)).max()
    d = np.linalg.norm(V - R, axis=1) / side
    Em, Ea = sp.reconstruction_error(V, R)
    assert Em == pytest.approx(d.max(), rel=1e-12)
    assert Ea == pytest.approx(np.sqrt(np.mean(d ** 2)), rel=1e-12)
    # Invariant to moving and uniformly scaling both.
    assert sp.reconstruction_error(V * 7 + 3, R * 7 + 3) == pytest.approx((Em, Ea), rel=1e-12)


def test_compression_ratio_table_1():
    # Gargoyle: 100,002 vertices at degree 85: 300006 / (7396 * 6) = 6.76.
    assert sp.compression_ratio(100002, 85) == pytest.approx(100002 * 3 / (86 ** 2 * 6))
    assert sp.compression_ratio(100002, 85) == pytest.approx(6.760, abs=1e-3)
