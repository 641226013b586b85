"""The planted-bump generator's options (synthetic.py), against their definitions: the
Gaussian profile, the degree of the smooth fields, and what counts as far."""
import numpy as np
import pytest

from spharm_tools.population.synthetic import FAR, bump, cap_angle, planted_bump_cohort, smooth_fields
from spharm_tools.sampling import icosphere

S = np.asarray(icosphere(3)[0])
CENTRE = np.array([0.0, 0.0, 1.0])


def test_gaussian_profile_is_the_gaussian_of_the_angle():
    sigma = 0.25
    theta = cap_angle(S, CENTRE)
    np.testing.assert_allclose(bump(S, CENTRE, sigma, "gaussian"), np.exp(-theta ** 2 / (2 * sigma ** 2)))
    # half height at sigma sqrt(2 ln 2)
    half = np.array([[np.sin(sigma * np.sqrt(2 * np.log(2))), 0, np.cos(sigma * np.sqrt(2 * np.log(2)))]])
    np.testing.assert_allclose(bump(half, CENTRE, sigma, "gaussian"), 0.5)


def _poly_residual(field, terms):
    x, y, z = S.T
    full = np.stack([x, y, z, x * y, y * z, z * x, x * x - y * y, 3 * z * z - 1,
                     x * y * z, x ** 3, y ** 3, z ** 3, np.ones(len(S))], axis=1)
    A = full[:, terms]
    coef = np.linalg.lstsq(A, field, rcond=None)[0]
    return np.abs(A @ coef - field).max()


@pytest.mark.parametrize("degree,terms", [(1, [0, 1, 2]), (2, list(range(8)) + [12])])
def test_field_degree_bounds_the_polynomial_degree(degree, terms):
    rng = np.random.default_rng(0)
    f = smooth_fields(S, rng, 1, 1.0, degree)[0]
    assert _poly_residual(f, terms) < 1e-10          # within the span of degree <= `degree`
    g = smooth_fields(S, np.random.default_rng(0), 1, 1.0, 3)[0]
    assert _poly_residual(g, terms) > 1e-2           # the cubic field is not


def test_far_region_follows_the_profile(tmp_path):
    coh = planted_bump_cohort(tmp_path, 2, level=2, profile="gaussian", radius=0.25, field_degree=2)
    planted, far = coh.regions(coh.V)
    ang = cap_angle(coh.V, coh.centre)
    assert np.array_equal(far, ang > FAR["gaussian"] * 0.25)
    assert np.array_equal(planted, ang <= 0.25 * np.sqrt(2 * np.log(2)) + 1e-12)
    # the generated bump: group b minus group a's base is the Gaussian along the normals,
    # nothing of it left beyond the far angle (1% of the height at 3 sigma)
    assert bump(coh.V[far], coh.centre, 0.25, "gaussian").max() < np.exp(-4.5) + 1e-12
